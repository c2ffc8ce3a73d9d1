"""The playback panel in-process: the played trial streams body poses and ends with the batch's result."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from studio_fixtures import make_studio, small_candidates, wait_for

from graspstudio.core.sim.trial import run_trial


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    studio.candidates.set_candidates(small_candidates())
    studio.candidates.validate_all().join()
    yield studio
    studio.stop()


def test_play_the_selected_candidate_to_the_batch_outcome(studio):
    panel = studio.playback
    studio.candidates.select_id(1)  # discovery: the bar turns in the fingers
    panel.speed.value = 1.0
    panel.play_button.value = True
    player = panel.player
    assert player is not None and player.candidate.id == 1
    assert not studio.object_handle.visible and panel.root.visible  # the trial replaces the static view
    wait_for(lambda: panel.last_result is not None, timeout=15)
    batch = studio.selection.result
    assert panel.last_result.outcome == batch.outcome == "discovery"
    assert panel.last_result.score == batch.score
    assert "the same" in panel.result.content and "discovery" in panel.result.content
    assert panel.frames_sent > 0
    state = player.state  # the last frame streamed is the trial's final state
    for body, handle in zip(panel.body_ids, panel.body_handles, strict=True):
        assert np.allclose(handle.wxyz, state.data.xquat[body], atol=1e-6)
    assert len(panel.plot.data[0]) > 50 and panel.plot.data[2][-1] > 5.0  # the rotation drift, in degrees
    assert "phase **done**" in panel.status.content


def test_body_nodes_follow_mujoco(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.view.value = "world"
    panel.step_button.value = True  # loads the selection, one tick
    player = panel.player
    for _ in range(30):
        panel.step_button.value = True
    state = player.state
    assert state.tick == 31 and not player.playing
    for body, handle in zip(panel.body_ids, panel.body_handles, strict=True):
        assert np.allclose(handle.position, state.data.xpos[body], atol=1e-6)
        assert np.allclose(handle.wxyz, state.data.xquat[body], atol=1e-6)
    assert panel.contacts.visible  # the fingers touch the bar by now
    panel.view.value = "gripper"
    # g_ref drawn at the candidate's object_T_gripper, whatever the lift did.
    g_ref = list(panel.body_ids).index(state.scene.g_ref_body)
    root = panel.root_pose(state)
    world = np.eye(4)
    world[:3, :3] = state.data.xmat[state.scene.g_ref_body].reshape(3, 3)
    world[:3, 3] = state.data.xpos[state.scene.g_ref_body]
    assert np.allclose(root @ world, player.candidate.object_T_gripper.matrix, atol=1e-9)
    assert g_ref >= 0
    panel.restart_button.value = True
    assert player.state.tick == 0
    panel.stop_button.value = True
    assert panel.player is None and studio.object_handle.visible and not panel.root.visible


def test_pause_and_speed(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.speed.value = 0.5
    panel.play()
    player = panel.player
    assert player.speed == 0.5
    wait_for(lambda: player.state.time_s > 0.2, timeout=5)
    panel.pause_button.value = True
    t = player.state.time_s
    time.sleep(0.1)
    assert not player.playing and player.state.time_s == t
    panel.unload()


def test_a_collision_candidate_shows_its_outcome_at_once(studio):
    panel = studio.playback
    studio.candidates.select_id(2)
    panel.play()
    assert panel.last_result.outcome == "collision" == run_trial(studio.session.scene, panel.candidate).outcome
    assert "collision" in panel.result.content
    panel.unload()
