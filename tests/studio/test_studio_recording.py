"""The recording panel: the selected trial to MP4 through core.render.recording, kept in the run folder's
recordings/ and sent to the browser as a download."""

from __future__ import annotations

import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from studio_fixtures import make_studio, small_candidates

from graspstudio.core.render.backend import rendering_problem


class FakeClient:
    def __init__(self) -> None:
        self.downloads: list[tuple[str, bytes]] = []
        self.notifications: list[tuple[str, str]] = []

    def send_file_download(self, name: str, data: bytes, *args, **kwargs) -> None:
        self.downloads.append((name, data))

    def add_notification(self, title: str, body: str, **kwargs) -> None:
        self.notifications.append((title, body))


@pytest.mark.skipif(rendering_problem() is not None, reason=f"offscreen rendering unavailable: {rendering_problem()}")
def test_record_the_selected_trial_and_download_it(tmp_path):
    studio = make_studio(tmp_path)
    try:
        panel = studio.recording
        assert panel.button.disabled  # nothing selected: nothing to record
        studio.candidates.set_candidates(small_candidates())
        client = FakeClient()
        assert panel.record_async(client=client) is None  # nothing selected yet
        assert client.notifications and client.notifications[-1][0] == "Nothing to record"
        studio.candidates.select_id(0)
        assert panel.button.label == "Record candidate 0 (MP4)" and not panel.button.disabled  # follows the selection
        studio.candidates.select_id(3)
        assert panel.button.label == "Record candidate 3 (MP4)"
        studio.candidates.select_id(0)
        panel.record_async(client=client).join(timeout=120)
        path = panel.last_path
        assert path is not None and path.parent == studio.session.folder.path / "recordings"
        assert path.is_file() and path.stat().st_size > 1000 and path.name.endswith("__good.mp4")
        assert client.downloads == [(path.name, path.read_bytes())]
        assert panel.last_recording.result.outcome == "good"
        assert "Recorded candidate 0" in panel.status.content and not panel.button.disabled
    finally:
        studio.stop()
