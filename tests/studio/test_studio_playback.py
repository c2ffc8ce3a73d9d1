"""The playback panel in-process: a trial computed once and scrubbed; what is shown at a tick is the
batch trial's state at that tick; forces, plots, the verdict, re-trials, compare and the share export."""

from __future__ import annotations

import html
import re
import time

import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import UNSETTLED_CASE, UNSETTLED_DISCOVERY, bundled
from studio_fixtures import make_studio, small_candidates, wait_for

from graspstudio.core.formats.tables import load_config
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial
from graspstudio.core.transforms import quat_to_matrix
from graspstudio.studio.panels.playback import BACK, PAUSE, PLAY, SEEK_CAUSE, STEP, TO_END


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
    panel.transport.value = PLAY  # a click on the play/pause toggle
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
    panel.transport.value = STEP  # loads the selection, one tick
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
    panel.transport.value = TO_END
    while player.tick > 0:
        panel.transport.value = BACK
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


def test_the_phase_bands_lie_under_the_slider_and_seek_to_their_first_tick(studio):
    """Each band is as wide as its ticks' share of the slider's range and carries the tick a click on it
    seeks to (the page script reads it); the strip carries the plots' time axis for the plot cursor."""
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.load_selected()
    timeline = panel.timeline
    content = panel.bands.content
    bands = timeline.phase_bands()
    starts = [int(t) for t in re.findall(r'data-gs-tick="(\d+)"', content)]
    assert starts == [a for _, a, _ in bands]
    widths = [float(w) for w in re.findall(r"flex:0 0 ([0-9.]+)%", content)]
    assert sum(widths) == pytest.approx(100.0, abs=0.01)
    # A band's left edge sits where its first tick sits on the slider's track.
    lefts = np.cumsum([0.0, *widths[:-1]])
    assert np.allclose(lefts, [100.0 * a / timeline.num_ticks for a in starts], atol=1e-3)
    assert f'data-gs-duration="{float(timeline.times_s[-1]):.9g}"' in content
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


def test_seek_to_the_deciding_moment_lands_on_the_verdicts_time_with_the_pad_view(studio):
    panel = studio.playback
    studio.candidates.select_id(1)  # bad: the pads engage only 0.5 mm of the bar's end
    panel.load_selected()
    timeline = panel.timeline
    verdict = timeline.labelled_result.verdict
    assert verdict.rule == Rule.PAD_ENGAGEMENT and verdict.time_s is not None
    tick = timeline.tick_at(verdict.time_s)
    assert not panel.cause_button.disabled and f"{timeline.times_s[tick]:.2f} s" in panel.cause_button.label
    assert panel.cause_button.label.startswith(SEEK_CAUSE)
    panel.speed.value = 0.5
    panel.play()
    panel.cause_button.value = True  # a click
    player = panel.player
    assert player.tick == panel.drawing.view_a.shown_tick == tick and not player.playing
    view = panel.drawing.view_a
    # The pad view: both pad faces outlined and each finger's contact centre with its distance to the edge.
    assert panel.drawing.show_pads.value and all(outline.visible for outline in view.pad_outlines)
    assert set(view.pad_edge_m) == {0, 1}
    assert min(view.pad_edge_m.values()) < panel.context.session.scene.config.rules.min_pad_margin_m
    wait_for(lambda: f"tick **{tick}**/" in panel.status.content, timeout=5)  # the text follows at 10 Hz
    assert f"phase **{verdict.phase}**" in panel.status.content
    panel.drawing.show_pads.value = False
    panel.unload()
    panel.speed.value = 1.0


def test_pause_and_speed(studio):
    panel = studio.playback
    studio.candidates.select_id(0)
    panel.speed.value = 0.5
    panel.play()
    player = panel.player
    assert player.speed == 0.5
    wait_for(lambda: player.time_s > 0.2, timeout=5)
    assert PAUSE in panel.transport.options  # the toggle shows what a click does
    panel.transport.value = PAUSE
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
    labels = [series["label"] for series in panel.plot.series]
    assert labels[:5] == ["t (s)", "translation (mm)", "rotation (deg)", "translation (mm) B", "rotation (deg) B"]
    assert len(panel.plot.data) == len(labels)  # then the bound lines of A's rules
    table = panel.compare.table.content
    assert "≠" in table and "| outcome | good | bad | ≠ |" in table
    # Every judged rule's value in each trial beside its bound; B's deciding rule marked and broken.
    for rule in (Rule.PAD_ENGAGEMENT, Rule.ROTATION, Rule.SLIP):
        assert f"| {rule.value} | " in table
    row = next(line for line in table.splitlines() if line.startswith(f"| {Rule.PAD_ENGAGEMENT.value} |"))
    assert "✗ ◀" in row.split("|")[3] and "≥ 1.50 mm" in row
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
