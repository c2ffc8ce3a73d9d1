"""The timeline: the trial computed once, each tick's state kept, equal to the batch trial's states."""

from __future__ import annotations

import numpy as np
from helpers import UNSETTLED_DISCOVERY, bar_candidate

from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.perturbation import Perturbation, perturbed
from graspstudio.core.sim.timeline import record_timeline
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial

CENTRED = bar_candidate([0.0, 0.0, -0.015])


def test_each_row_is_the_trials_state_after_that_many_ticks(bar_scene):
    timeline = record_timeline(bar_scene, CENTRED)
    batch = run_trial(bar_scene, CENTRED)
    assert timeline.result == batch  # the machine's seconds are not part of a result's equality
    chosen = {0, 1, 26, 60, 100, timeline.num_ticks}
    state = start_trial(bar_scene, CENTRED)
    while True:
        if state.tick in chosen:
            k = state.tick
            assert np.allclose(timeline.xpos[k], state.data.xpos, atol=1e-9, rtol=0)
            assert np.allclose(timeline.xquat[k], state.data.xquat, atol=1e-9, rtol=0)
            assert np.array_equal(timeline.qpos[k], state.data.qpos)
            assert timeline.times_s[k] == state.data.time
        if state.done:
            break
        step_trial(state)
    # The default protocol's trial: 2.7 s (135 ticks) to the end of the hold, then six 0.3 s pushes.
    assert state.tick == timeline.num_ticks == 135 + 6 * 15
    bands = [b[0] for b in timeline.phase_bands()]
    assert bands[:5] == ["place", "close", "settle", "lift", "hold"] and len(bands) == 5 + 6


def test_contacts_carry_forces_and_the_fingers_grip(bar_scene):
    timeline = record_timeline(bar_scene, CENTRED)
    k = 100  # in the lift: both fingers squeeze the bar
    rows = timeline.contacts(k)
    forces = timeline.contact_force_n[rows]
    assert len(forces) > 0 and set(timeline.contact_finger[rows]) == {0, 1}
    normals = timeline.contact_normal[rows]
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert (np.einsum("ij,ij->i", forces, normals) >= -1e-9).all()  # contacts push, never pull
    for finger in (0, 1):
        mine = timeline.contact_finger[rows] == finger
        normal_part = np.einsum("ij,ij->i", forces[mine], normals[mine]).sum()
        assert np.isclose(timeline.grip_force_n[k, finger], normal_part)
        assert timeline.grip_force_n[k, finger] > 1.0
    assert timeline.grip_force_n[0].sum() == 0.0  # placed: nothing touches yet
    assert timeline.finger_opening_m[0] > timeline.finger_opening_m[k] > 0.0


def test_a_perturbed_timeline_is_the_perturbed_trial(bar_scene):
    perturbation = Perturbation(friction_scale=0.5, mass_scale=2.0)
    timeline = record_timeline(bar_scene, CENTRED, perturbation=perturbation)
    with perturbed(bar_scene, perturbation):
        batch = run_trial(bar_scene, CENTRED)
    assert timeline.result.score == batch.score and timeline.result.outcome == batch.outcome
    assert timeline.result.score != run_trial(bar_scene, CENTRED).score  # the scene is back as it was


def test_the_disturbance_pushes_are_rows_named_by_direction(bar_scene):
    timeline = record_timeline(bar_scene, CENTRED, disturb=True)
    labels = [b[0] for b in timeline.phase_bands()]
    assert labels[-6:] == [f"disturb {d}" for d in ("+x", "-x", "+y", "-y", "+z", "-z")]
    assert timeline.result.disturbance_passed is not None


def test_a_labelled_timeline_holds_the_batch_label_of_a_discovery(unsettled_scene, bar_scene):
    timeline = record_timeline(unsettled_scene, UNSETTLED_DISCOVERY, label=True)
    batch = label_candidate(unsettled_scene, UNSETTLED_DISCOVERY)
    assert timeline.result.outcome == "discovery"  # the trial played
    assert batch.outcome == "bad" and batch.revalidation_outcome is not None
    assert timeline.labelled_result == batch
    plain = record_timeline(bar_scene, CENTRED, label=True)
    assert plain.label == plain.result and record_timeline(bar_scene, CENTRED).label is None
