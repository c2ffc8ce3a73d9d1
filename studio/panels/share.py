"""Share panel: export the trial loaded in playback as a self-contained folder (studio/share.py: viser's
static client with the trial embedded, the verdict and plots) into the run folder's shared/, and offer it
as a zip download. Which trial is the app's call (`trial`)."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path
from typing import Callable

import viser

from graspstudio.core.errors import InputError
from graspstudio.core.sim.explain import explain
from graspstudio.studio.context import StudioContext
from graspstudio.studio.share import SharedTrial, export_trial, zip_folder
from graspstudio.studio.trials import NOMINAL

SHARED = "shared"


class SharePanel:
    """Exports the trial `trial()` names."""

    def __init__(self, context: StudioContext, *, trial: Callable[[], SharedTrial | None]) -> None:
        self.context = context
        self.trial = trial
        self.last_export: Path | None = None
        gui = context.server.gui
        with gui.add_folder("Share"):
            self.export_button = gui.add_button(
                "Export trial (HTML)",
                icon=viser.Icon.SHARE,
                hint="a folder that plays in any browser, as a zip download",
            )
            self.export_button.on_click(lambda event: self.export_async(client=event.client))
            self.export_status = gui.add_markdown("")

    def export(self, folder: str | Path | None = None) -> Path:
        """Write the trial's share folder (default: shared/trial_<id>[_<trial>] in the run folder); returns it."""
        shared = self.trial()
        if shared is None:
            raise InputError("load a trial in playback first")
        timeline, label = shared.timeline, shared.label
        session = self.context.session
        in_run_folder = folder is None
        if in_run_folder:
            suffix = "" if label == NOMINAL else "_" + "".join(ch if ch.isalnum() else "_" for ch in label)
            folder = session.folder.path / SHARED / f"trial_{timeline.candidate.id}{suffix}"
        verdict = explain(timeline.labelled_result, session.scene.config, timeline)
        title = f"Trial of candidate {timeline.candidate.id}" + ("" if label == NOMINAL else f" · {label}")
        with session.writing() if in_run_folder else contextlib.nullcontext(), self.context.lock:
            self.last_export = export_trial(
                timeline, session.scene, session.prepared.mesh, verdict, folder, title=title, view=shared.view
            )
        return self.last_export

    def export_async(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Export on a background thread, then send the folder as a zip to the tab that asked."""
        if self.trial() is None:
            self.context.notify("Nothing to export", "load a trial in playback first", client=client)
            return None
        self.export_status.content = "Exporting…"

        def work() -> None:
            try:
                path = self.export()
                data = zip_folder(path)
                self.export_status.content = f"Exported `{path}` ({len(data) / 1e6:.1f} MB zip): open index.html"
                target = client if client is not None else self.context.server
                target.send_file_download(f"{path.name}.zip", data)
            except Exception as exc:
                self.export_status.content = "Export failed."
                self.context.error(exc, client=client, title="Export failed")

        return self.context.run_in_thread(work, name="studio-export")
