"""Recording panel: render the selected trial to MP4 with core's recorder (mujoco.Renderer, headless),
keep it in the run folder's recordings/ and offer it as a download in the browser."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import viser

from graspstudio.core.formats.candidates import Candidate

if TYPE_CHECKING:
    from graspstudio.studio.app import Studio

RECORDINGS = "recordings"


def find_recorder() -> tuple[Any, Any] | None:
    """(record_trial, RecordOptions) from core.render.recorder, or None when the recorder is not available."""
    try:
        from graspstudio.core.render.recorder import RecordOptions, record_trial
    except ImportError:
        return None
    return record_trial, RecordOptions


class RecordingPanel:
    """Records the trial in the playback panel (or else the selected candidate)."""

    def __init__(self, studio: "Studio") -> None:
        self.studio = studio
        gui = studio.server.gui
        self.recorder = find_recorder()
        self.recording = False
        self.last_path: Path | None = None
        self.last_recording: Any = None
        self.thread: threading.Thread | None = None
        self.side_view = gui.add_checkbox("Side view", False)
        self.contacts = gui.add_checkbox("Contacts and forces", True)
        available = self.recorder is not None
        self.button = gui.add_button(
            "Record selected trial (MP4)", icon=viser.Icon.VIDEO, disabled=not available,
            hint="renders headless with mujoco.Renderer, then offers the MP4 as a download" if available
            else "the recorder (core.render.recorder) is not available in this installation",
        )
        self.button.on_click(lambda event: self.record_async(client=event.client))
        self.status = gui.add_markdown("" if available else "Recording is unavailable: core.render.recorder is missing.")

    def on_session(self) -> None:
        """Nothing to rebuild."""

    @property
    def folder(self) -> Path:
        """recordings/ inside the run folder."""
        return self.studio.session.folder.path / RECORDINGS

    def target(self) -> Candidate | None:
        """The trial to record: the one loaded in the playback panel, else the selected candidate."""
        return self.studio.playback.candidate or self.studio.selected_candidate()

    def record(self, candidate: Candidate | None = None) -> Path:
        """Record one trial (blocking) into recordings/; returns the MP4 path."""
        if self.recorder is None:
            raise RuntimeError("the recorder (core.render.recorder) is not available")
        candidate = candidate or self.target()
        if candidate is None:
            from graspstudio.core.errors import InputError

            raise InputError("select a candidate (or load a trial) to record")
        record_trial, RecordOptions = self.recorder
        self.folder.mkdir(parents=True, exist_ok=True)
        options = RecordOptions(side_view=bool(self.side_view.value), contacts=bool(self.contacts.value))
        recording = record_trial(self.studio.session.scene, candidate, options=options, out_dir=self.folder)
        self.last_recording = recording
        self.last_path = Path(recording.path)
        return self.last_path

    def record_async(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Record on a background thread, then send the MP4 to the tab that asked (or all tabs)."""
        if self.recording:
            self.studio.notify("Busy", "a recording is being made", client=client)
            return None
        candidate = self.target()
        if candidate is None:
            self.studio.notify("Nothing to record", "select a candidate first", client=client)
            return None
        self.recording = True
        self.button.disabled = True
        self.status.content = f"Recording candidate {candidate.id}…"

        def work() -> None:
            try:
                path = self.record(candidate)
                outcome = getattr(getattr(self.last_recording, "result", None), "outcome", "")
                self.status.content = f"Recorded candidate {candidate.id} ({outcome}): `{path}`"
                data = path.read_bytes()
                if client is not None:
                    client.send_file_download(path.name, data)
                else:
                    self.studio.server.send_file_download(path.name, data)
            except Exception as exc:
                self.status.content = "Recording failed."
                self.studio.error(exc, client=client, title="Recording failed")
            finally:
                self.recording = False
                self.button.disabled = self.recorder is None

        from graspstudio.studio.app import run_in_thread

        self.thread = run_in_thread(work, name="studio-record")
        return self.thread
