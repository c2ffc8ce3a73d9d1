"""The playback panel in-process: a trial computed once and scrubbed; what is shown at a tick is the
batch trial's state at that tick; forces, plots, the verdict, re-trials, compare and the share export."""

from __future__ import annotations

import html
import time

import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import UNSETTLED_CASE, UNSETTLED_DISCOVERY, bundled
from studio_fixtures import make_studio, small_candidates, wait_for

from graspstudio.core.formats.tables import load_config
from graspstudio.core.sim.explain import EVENT_WINDOW_S, largest_event
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial
from graspstudio.core.transforms import quat_to_matrix


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    studio.candidates.set_candidates(small_candidates())
    studio.candidates.validate_all().join()
    yield studio
    studio.stop()


@pytest.fixture(scope="module")
def heavy_studio(tmp_path_factory):
    """A studio on helpers.UNSETTLED_CASE, with the candidate whose discovery fails its re-validation."""
    name, gripper, overrides = UNSETTLED_CASE
    studio = make_studio(
        tmp_path_factory.mktemp("heavy"),
        source=bundled(name),
        gripper=gripper,
        config=load_config(None, list(overrides)),
    )
    studio.candidates.set_candidates([UNSETTLED_DISCOVERY])
    studio.candidates.validate_all().join()
    yield studio
    studio.stop()


def _shown_equals(panel, xpos, xquat) -> None:
    """The poses the panel sent for the tick shown equal the trial's (1e-9); the scene nodes hold them
    up to viser's own dedupe of pose updates within np.allclose of the last value."""
    ids = panel.body_ids
    assert np.allclose(panel.drawing.view_a.shown_positions, xpos[ids], atol=1e-9, rtol=0)
    assert np.allclose(panel.drawing.view_a.shown_quats, xquat[ids], atol=1e-9, rtol=0)
    for body, handle in zip(ids, panel.body_handles, strict=True):
        assert np.allclose(handle.position, xpos[body]) and np.allclose(handle.wxyz, xquat[body])


def test_play_the_selected_candidate_to_the_batch_outcome(studio):
    panel = studio.playback
    studio.candidates.select_id(1)  # bad: the pads engage only 0.5 mm of the bar's end
    panel.speed.value = 5.0
    panel.play_button.value = True
    player = panel.player
    assert player is not None and player.candidate.id == 1
    assert not studio.object_handle.visible and panel.root.visible  # the trial replaces the static view
    wait_for(lambda: panel.last_result is not None, timeout=15)
    batch = studio.selection.result
    assert panel.last_result.outcome == batch.outcome == "bad"
    assert panel.last_result.score == batch.score
    assert "the same" in panel.result.content and "bad: contact too close to the pad edge" in panel.result.content
    assert panel.drawing.frames_sent > 0
    state = start_trial(studio.session.scene, player.candidate)
    while not state.done:
        step_trial(state)
    assert panel.drawing.view_a.shown_tick == state.tick
    _shown_equals(panel, state.data.xpos, state.data.xquat)  # the last frame shown is the trial's final state
    x, translation, rotation = panel.plot.data[:3]
    assert np.isfinite(rotation).sum() > 50  # the rotation drift, in degrees, from two-finger contact on
    assert "phase **hold**" in panel.status.content  # judged at the end of the hold: not a grasp, no pushes


def test_seek_shows_the_batch_trials_state_forward_and_backward(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.step_button.value = True  # loads the selection, one tick
    player = panel.player
    assert player.tick == 1
    scene = studio.session.scene
    states = {}
    state = start_trial(scene, player.candidate)
    chosen = (7, 31, 64, 120)
    while not state.done:
        step_trial(state)
        if state.tick in chosen:
            states[state.tick] = (np.array(state.data.xpos), np.array(state.data.xquat))
    for tick in (*chosen, *reversed(chosen)):  # forward, then backward
        panel.scrubber.value = tick
        assert player.tick == panel.drawing.view_a.shown_tick == tick
        _shown_equals(panel, *states[tick])
    panel.end_button.value = True
    while player.tick > 0:
        panel.back_button.value = True
        if player.tick in states:  # stepping back one tick at a time shows the same states
            _shown_equals(panel, *states[player.tick])
    assert player.tick == panel.drawing.view_a.shown_tick == 0
    wait_for(lambda: panel.scrubber.value == 0, timeout=5)
    panel.drawing.view.value = "world"
    panel.seek(31)
    assert panel.contacts.visible  # the fingers touch the bar by now
    panel.drawing.view.value = "gripper"
    g_ref = scene.g_ref_body
    root = panel.root_pose(panel.timeline, 31)
    world = np.eye(4)
    world[:3, :3] = quat_to_matrix(states[31][1][g_ref])
    world[:3, 3] = states[31][0][g_ref]
    assert np.allclose(root @ world, player.candidate.object_T_gripper.matrix, atol=1e-9)
    panel.stop_button.value = True
    assert panel.player is None and studio.object_handle.visible and not panel.root.visible


def test_the_plot_time_slider_seeks_to_the_moment_and_follows_the_tick(studio):
    """The plots' time axis as a slider (viser's plots send no clicks): a time seeks to the nearest tick,
    and seeking by any other control moves it to the tick's time."""
    panel = studio.playback
    studio.candidates.select_id(0)
    player = panel.load_selected()
    timeline = panel.timeline
    assert panel.plot_time.max == pytest.approx(timeline.times_s[-1])
    for tick in (40, 12, 90):
        panel.plot_time.value = float(timeline.times_s[tick]) + 0.3 * timeline.tick_s  # the page rounds
        assert player.tick == panel.drawing.view_a.shown_tick == tick
    panel.seek(55)
    wait_for(lambda: panel.plot_time.value == pytest.approx(timeline.times_s[55]), timeout=5)
    assert player.tick == 55
    panel.unload()


def test_force_arrows_follow_the_contact_forces_and_the_grip_plot_has_data(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.load_selected()
    panel.seek(100)  # lifting: both fingers squeeze
    timeline = panel.timeline
    forces = timeline.contact_force_n[timeline.contacts(100)]
    arrows = panel.drawing.view_a.force_points
    assert len(arrows) == len(forces) > 0 and panel.drawing.view_a.forces.visible
    lengths = np.linalg.norm(arrows[:, 1] - arrows[:, 0], axis=1)
    assert np.allclose(lengths, np.linalg.norm(forces, axis=1) * panel.drawing.force_scale, rtol=1e-6)
    assert f"= {panel.drawing.force_reference_n:g} N" in panel.drawing.force_text.content
    grip = panel.plots.handles["grip"].data
    assert np.nanmax(grip[1]) > 1.0 and np.nanmax(grip[2]) > 1.0  # both fingers' grip force, in N
    panel.unload()


def test_seek_to_the_largest_event_shows_the_turn_the_verdict_names(heavy_studio):
    panel = heavy_studio.playback
    heavy_studio.candidates.select_id(UNSETTLED_DISCOVERY.id)  # the 0.5 kg cylinder turns in the lift
    panel.load_selected()
    timeline = panel.timeline
    change, time_s, phase = largest_event(timeline)
    assert abs(change) > 1.0 and f"{change:+.1f}° at {time_s:.2f} s" in panel.event_button.label
    panel.event_button.value = True  # a click
    tick = timeline.tick_at(time_s)
    assert panel.player.tick == panel.drawing.view_a.shown_tick == tick and not panel.player.playing
    # The shown tick sits inside the window of the largest change of rotation.
    window = round(EVENT_WINDOW_S / timeline.tick_s)
    rotation = np.degrees(timeline.drift_rad)
    first = int(np.flatnonzero(np.isfinite(rotation))[0])  # two-finger contact
    turned = [abs(rotation[k] - rotation[max(first, k - window)]) for k in range(tick, tick + window + 1)]
    assert np.nanmax(turned) == pytest.approx(abs(change), abs=1e-9)
    wait_for(lambda: f"tick **{tick}**/" in panel.status.content, timeout=5)  # the text follows at 10 Hz
    assert f"phase **{phase}**" in panel.status.content
    panel.unload()


def test_pause_and_speed(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.speed.value = 0.5
    panel.play()
    player = panel.player
    assert player.speed == 0.5
    wait_for(lambda: player.time_s > 0.2, timeout=5)
    panel.pause_button.value = True
    t = player.time_s
    time.sleep(0.1)
    assert not player.playing and player.time_s == t
    panel.unload()


def test_playing_never_switches_the_lighting_and_the_checkbox_does(studio, monkeypatch):
    """A switch of lighting recompiles every shader in the page: play, pause and the end leave it as the
    user set it; only the checkbox changes it."""
    panel = studio.playback
    calls = []
    monkeypatch.setattr(studio.context, "configure_lighting", lambda *, full: calls.append(full))
    studio.candidates.select_id(0)
    panel.speed.value = 5.0
    panel.play()
    wait_for(lambda: panel.player.time_s > 0.2, timeout=5)
    panel.pause()
    panel.play()
    panel.player.wait_done(timeout=30)
    panel.unload()
    assert calls == []
    panel.drawing.full_lighting.value = True
    panel.drawing.full_lighting.value = False
    assert calls == [True, False]


def test_the_grid_is_hidden_while_playing_unless_asked_for(studio):
    panel, grid = studio.playback, studio.grid_handle
    studio.candidates.select_id(0)
    panel.speed.value = 0.5
    panel.play()
    wait_for(lambda: panel.player.time_s > 0.1 and not grid.visible, timeout=5)
    panel.pause()
    assert grid.visible
    panel.drawing.grid_while_playing.value = True
    panel.play()
    wait_for(lambda: panel.player.time_s > 0.3, timeout=5)
    assert grid.visible
    panel.drawing.grid_while_playing.value = False
    wait_for(lambda: not grid.visible, timeout=5)
    panel.unload()  # stopped while playing: the grid comes back
    assert grid.visible
    panel.speed.value = 1.0


def test_a_collision_candidate_shows_its_outcome_at_once(studio):
    panel = studio.playback
    studio.candidates.select_id(2)
    panel.play()
    assert panel.last_result.outcome == "collision" == run_trial(studio.session.scene, panel.candidate).outcome
    assert "collision: initial penetration" in panel.result.content
    panel.unload()


def test_a_discovery_relabelled_by_its_re_validation_shows_the_batch_label(heavy_studio):
    panel = heavy_studio.playback
    heavy_studio.candidates.select_id(UNSETTLED_DISCOVERY.id)
    batch = heavy_studio.selection.result
    assert batch.outcome == "bad" and batch.verdict.rule == Rule.SETTLED_POSE
    assert batch.reason == label_candidate(heavy_studio.session.scene, UNSETTLED_DISCOVERY).reason
    panel.load_selected()
    assert panel.timeline.result.outcome == "discovery"  # the trial shown moved, then settled
    panel.jump_to_end()
    wait_for(lambda: panel.last_result is not None, timeout=15)
    assert panel.last_result.outcome == batch.outcome and panel.last_result.reason == batch.reason
    text = panel.verdict.content
    assert "**bad: did not settle into a stable grasp: its settled pose re-ran as " in text
    assert "the trial shown ended as **discovery**" in text and "(the same)" in text
    panel.unload()


def test_compare_two_candidates_on_one_timeline(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.load_selected()
    assert "candidate 1" in panel.compare.choice.options
    panel.compare.choice.value = "candidate 1"
    assert panel.compare.timeline is not None and panel.drawing.view_b.visible
    drift = panel.plot.data
    assert len(drift) == 1 + 4 + 1  # t, A's two series, B's two series, the cursor
    assert "≠" in panel.compare.table.content and "| outcome | good | bad | ≠ |" in panel.compare.table.content
    panel.seek(60)
    b = panel.compare.timeline
    for body, handle in zip(panel.drawing.view_b.body_ids, panel.drawing.view_b.body_handles, strict=True):
        assert np.allclose(handle.position, b.xpos[60, body]) and np.allclose(handle.wxyz, b.xquat[60, body])
    panel.compare.choice.value = "none"
    assert panel.compare.timeline is None and not panel.drawing.view_b.visible
    panel.unload()


def test_a_push_opens_as_a_playable_trial_with_its_perturbation_stated(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.load_selected()
    assert "push +z" in panel.compare.trial_choice.options
    panel.compare.trial_choice.value = "push +z"
    assert panel.source.push == "+z" and "disturbance push +z" in panel.compare.perturbation_text.content
    assert panel.timeline.phases[panel.player.tick + 1] == "disturb"
    panel.unload()


def test_the_share_export_is_a_self_contained_folder(studio, tmp_path):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.load_selected()
    folder = studio.share.export(tmp_path / "trial_0")
    names = {p.name for p in folder.iterdir()}
    assert {"index.html", "trial.html", "verdict.txt", "trial.json", "timeline.npz"} <= names
    player = (folder / "trial.html").read_text(encoding="utf-8")
    assert "window.__VISER_EMBED_DATA__=" in player and "ws://" not in player  # the recording is inlined
    index = (folder / "index.html").read_text(encoding="utf-8")
    verdict = (folder / "verdict.txt").read_text(encoding="utf-8").splitlines()[0]
    assert verdict.startswith("good: held at rest through lift, hold and pushes") and html.escape(verdict) in index
    arrays = np.load(folder / "timeline.npz")
    assert np.array_equal(arrays["xpos"], panel.timeline.xpos)
    panel.unload()
