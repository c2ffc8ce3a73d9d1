"""The Studio object: server on 127.0.0.1, scene framed on the object, sessions from a mesh or a run
folder, several tabs sharing one session (server-level state)."""

from __future__ import annotations

import socket
import urllib.request

import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import bundled
from studio_fixtures import free_port, make_studio, small_candidates

from graspstudio.core.run.executors import SerialExecutor
from graspstudio.core.run.pipeline import validate_into_folder
from graspstudio.studio.app import Studio, open_session


def test_serves_the_client_on_localhost(tmp_path):
    studio = make_studio(tmp_path)
    try:
        assert studio.url == f"http://127.0.0.1:{studio.port}"
        page = urllib.request.urlopen(studio.url, timeout=10).read()
        assert b"<html" in page.lower()
        bounds = studio.object_bounds()
        centre = 0.5 * (bounds[0] + bounds[1])
        assert np.allclose(studio.server.initial_camera.look_at, centre)
        distance = np.linalg.norm(studio.server.initial_camera.position - centre)
        assert 1.0 < distance / np.max(bounds[1] - bounds[0]) < 5.0  # framed on the object
        assert studio.grid_handle.position[2] < bounds[0][2]  # the ground grid is below the object
        assert studio.object_handle.visible and len(studio.object_handle.vertices) == len(studio.prepared.mesh.vertices)
        studio.context.notify("hello", "nobody is connected")  # harmless without tabs
    finally:
        studio.stop()
    with socket.socket() as s, pytest.raises(ConnectionRefusedError):  # nobody listens any more
        s.connect(("127.0.0.1", studio.port))


def test_a_run_folder_opens_with_its_results(tmp_path):
    session = open_session(bundled("bar"), out_root=tmp_path)
    candidates = small_candidates()
    session.save_candidates(candidates)
    validate_into_folder(
        spec=session.spec,
        prepared=session.prepared,
        candidates=candidates,
        folder=session.folder,
        executor=SerialExecutor(session.scene),
    )
    studio = Studio(source=session.folder.path, port=free_port(), workers=1)
    try:
        assert studio.out_root == tmp_path
        assert studio.candidates.set.counts()["good"] == 2 and len(studio.candidates.markers.rows) == 6
        # Loading from the GUI: the run folder list and the Load button.
        studio.sources.refresh_run_folders()
        assert studio.sources.run_folders.options == ("bar__parallel_jaw",)
        other = make_studio(tmp_path)
        try:
            assert len(other.candidates.set) == 6  # the same run folder, found by object and gripper
            other.candidates.set_candidates([])
            other.sources.load_run("bar__parallel_jaw")
            assert other.candidates.set.counts()["good"] == 2
            with pytest.raises(Exception, match="not a run folder"):
                other.sources.load_run("../../etc")
        finally:
            other.stop()
    finally:
        studio.stop()


def test_switching_sessions_rebuilds_every_panel(tmp_path):
    studio = make_studio(tmp_path)
    try:
        studio.candidates.set_candidates(small_candidates())
        studio.candidates.select_id(0)
        studio.playback.play()
        cylinder = open_session(bundled("cylinder"), out_root=tmp_path)
        studio.set_session(cylinder)
        assert studio.playback.player is None and studio.object_handle.visible
        assert studio.prepared.name == "cylinder" and len(studio.candidates.set) == 0
        assert studio.authoring.ghost.probe.scene is cylinder.scene
        assert "cylinder" in studio.sources.info.content
        assert studio.selection.candidate is None  # the old session's selection is gone
    finally:
        studio.stop()
