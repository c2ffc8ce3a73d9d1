"""Recording panel: render a trial to MP4 with core's recorder (mujoco.Renderer, headless), keep it in
the run folder's recordings/ and offer it as a download in the browser.

Which trial is the app's call (`target`): the selected candidate, else the trial loaded in playback;
the button names it and follows the selection (the app calls `refresh` when either changes)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import viser

from graspstudio.core.errors import InputError
from graspstudio.core.render.options import RecordOptions
from graspstudio.core.run.recording import Recording, record_trial
from graspstudio.core.vocabulary import Candidate
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL

RECORDINGS = "recordings"
NOTHING_TO_RECORD = "Record (select a candidate first)"


class RecordingPanel:
    """Records the trial `target()` names."""

    def __init__(self, context: StudioContext, *, target: Callable[[], Candidate | None]) -> None:
        self.context = context
        self.target = target
        gui = context.server.gui
        self.recording = False
        self.last_path: Path | None = None
        self.last_recording: Recording | None = None
        self.thread: threading.Thread | None = None
        self.side_view = gui.add_checkbox("Side view", False)
        self.contacts = gui.add_checkbox("Contacts and forces", True)
        self.button = gui.add_button(
            NOTHING_TO_RECORD,
            icon=viser.Icon.VIDEO,
            hint="renders headless with mujoco.Renderer, then offers the MP4 as a download",
        )
        self.button.on_click(lambda event: self.record_async(client=event.client))
        self.status = gui.add_markdown("")
        self.refresh()

    def refresh(self) -> None:
        """Name the trial the button will record (it follows the selection)."""
        candidate = self.target()
        if candidate is None:
            label = NOTHING_TO_RECORD
        elif candidate.source == MANUAL:
            label = "Record the authored grasp (MP4)"
        else:
            label = f"Record candidate {candidate.id} (MP4)"
        if self.button.label != label:  # only changes are sent
            self.button.label = label
        disabled = self.recording or candidate is None
        if self.button.disabled != disabled:
            self.button.disabled = disabled

    @property
    def folder(self) -> Path:
        """recordings/ inside the run folder."""
        return self.context.session.folder.path / RECORDINGS

    def record(self, candidate: Candidate | None = None) -> Path:
        """Record one trial (blocking) into recordings/; returns the MP4 path."""
        candidate = candidate or self.target()
        if candidate is None:
            raise InputError("select a candidate (or load a trial) to record")
        options = RecordOptions(side_view=bool(self.side_view.value), contacts=bool(self.contacts.value))
        with self.context.session.writing():
            self.folder.mkdir(parents=True, exist_ok=True)
            recording = record_trial(self.context.session.scene, candidate, options=options, out_dir=self.folder)
        self.last_recording = recording
        self.last_path = Path(recording.path)
        return self.last_path

    def record_async(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Record on a background thread, then send the MP4 to the tab that asked (or all tabs)."""
        if self.recording:
            self.context.notify("Busy", "a recording is being made", client=client)
            return None
        candidate = self.target()
        if candidate is None:
            self.context.notify("Nothing to record", "select a candidate first", client=client)
            return None
        self.recording = True
        self.button.disabled = True
        self.status.content = f"Recording candidate {candidate.id}…"

        def work() -> None:
            try:
                path = self.record(candidate)
                outcome = self.last_recording.result.outcome if self.last_recording is not None else ""
                self.status.content = f"Recorded candidate {candidate.id} ({outcome}): `{path}`"
                data = path.read_bytes()
                if client is not None:
                    client.send_file_download(path.name, data)
                else:
                    self.context.server.send_file_download(path.name, data)
            except Exception as exc:
                self.status.content = "Recording failed."
                self.context.error(exc, client=client, title="Recording failed")
            finally:
                self.recording = False
                self.refresh()

        self.thread = self.context.run_in_thread(work, name="studio-record")
        return self.thread
