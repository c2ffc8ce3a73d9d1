"""The trial in real MuJoCo physics: the meaning of each outcome (docs/design.md §5, §6)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import bar_candidate, trial_fields

from graspstudio.core.grippers.base import CTRL_CLOSED
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.schedule import Schedule
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial, trial_result
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Phase

# Finger pads span z in [-45, 0] mm and y in [-10, 10] mm of g_ref; the bar is 60 x 20 x 20 mm.
CENTRED = bar_candidate([0.0, 0.0, -0.015])
# Bar end overlapping the pads by 2 mm along y, and its top 2 mm above the fingertips: a corner sliver.
EDGE_2MM = bar_candidate([0.0, 0.038, 0.008])
TILTED_25 = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0)
THROUGH_FINGER = bar_candidate([0.0425, 0.0, -0.015])
NOTHING_BETWEEN = bar_candidate([0.0, 0.0, 0.05])


def test_centred_bar_grasp_is_good_and_lifts_the_bar(bar_scene):
    result = run_trial(bar_scene, CENTRED)
    assert result.outcome == "good", result.reason
    assert result.score >= 0.9
    assert result.lift_m >= 0.095


def test_edge_sliver_grasp_is_not_good(bar_scene):
    result = run_trial(bar_scene, EDGE_2MM)
    assert result.outcome in ("fall", "bad"), result.reason


def _flat_against_the_pads_deg(result) -> float:
    rotation = result.settled_gripper_T_object.matrix[:3, :3]
    # The bar's side-face normals (object y and z) in g_ref: one of them must lie along the closing axis.
    closing = np.array([1.0, 0.0, 0.0])
    best = max(abs(rotation[:, 1] @ closing), abs(rotation[:, 2] @ closing))
    return float(np.degrees(np.arccos(min(1.0, best))))


def test_tilted_bar_turns_parallel_to_the_pads_and_is_discovered_under_paper(paper_bar_scene):
    result = run_trial(paper_bar_scene, TILTED_25)
    assert result.outcome == "discovery", result.reason
    assert _flat_against_the_pads_deg(result) <= 5.0


def test_tilted_bar_turned_by_the_closing_jaws_is_a_discovery_by_its_seating(bar_scene):
    # default: the jaws turn a bar commanded 25° off flat against the pads; then it is held still (rotation
    # over lift and hold stays small). The grasp made is not the one commanded: a discovery by the seating
    # rule, whose settled pose (flat against the pads) is what the result stores.
    result = run_trial(bar_scene, TILTED_25)
    assert result.outcome == "discovery" and result.verdict.rule == Rule.SEATING_ROTATION, result.reason
    assert np.degrees(result.seating_rad) == pytest.approx(25.0, abs=3.0)
    assert _flat_against_the_pads_deg(result) <= 5.0
    assert np.degrees(result.rotation_rad) <= bar_scene.config.rules.max_rotation_deg


def test_a_centred_bar_seats_where_it_was_commanded_and_a_shifted_one_is_centred_by_the_jaws(bar_scene):
    centred = run_trial(bar_scene, CENTRED)
    assert centred.outcome == "good" and centred.seating_m < 1e-4 and centred.seating_rad < 1e-3
    # 8 mm toward one finger: the first finger to touch pushes it to the middle, 8 mm from where it was put.
    shifted = run_trial(bar_scene, bar_candidate([0.008, 0.0, -0.015]))
    assert shifted.outcome == "discovery" and shifted.verdict.rule == Rule.SEATING, shifted.reason
    assert shifted.seating_m == pytest.approx(0.008, abs=0.002)


def test_finger_through_the_bar_is_collision_without_stepping(bar_scene):
    state = start_trial(bar_scene, THROUGH_FINGER)
    assert state.done and state.outcome == "collision"
    assert state.steps == 0 and state.data.time == 0.0
    assert run_trial(bar_scene, THROUGH_FINGER).steps == 0


def test_nothing_between_the_fingers_is_no_contact(bar_scene):
    result = run_trial(bar_scene, NOTHING_BETWEEN)
    assert result.outcome == "no_contact"
    # Stopped at the end of closing, not after the whole trial.
    assert result.end_time_s <= bar_scene.config.trial.close_end_s + 1e-9


def test_ring_grasped_from_inside_is_good(ring_scene):
    # Closed fingers (x in [-8, 8] mm) inside the 30 mm hole; the ring's axis along the approach.
    candidate = Candidate(id=0, mode="inner", gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.015], [1, 0, 0, 0]))
    result = run_trial(ring_scene, candidate)
    assert result.outcome == "good", result.reason
    assert result.lift_m >= 0.095


def test_same_candidates_give_identical_results(bar_scene):
    candidates = [CENTRED, EDGE_2MM, TILTED_25]
    first = [run_trial(bar_scene, c) for c in candidates]
    second = [run_trial(bar_scene, c) for c in candidates]
    assert [trial_fields(r.to_dict()) for r in first] == [trial_fields(r.to_dict()) for r in second]


def test_stepping_frame_by_frame_equals_running_to_the_end(bar_scene):
    state = start_trial(bar_scene, TILTED_25)
    phases = []
    while not state.done:
        step_trial(state)
        phases.append(state.phase)
    stepped = trial_fields(trial_result(state).to_dict())
    assert stepped == trial_fields(run_trial(bar_scene, TILTED_25).to_dict())
    assert {"close", "settle", "lift", "hold"} <= set(phases)


def test_too_heavy_object_falls_and_the_trial_stops_early(bar_object):
    # 5 kg against 2 x 20 N of grip at friction 1: it slides out once gravity comes on for the lift.
    import dataclasses

    from graspstudio.core.config import Config
    from graspstudio.core.grippers import ParallelJawGripper
    from graspstudio.core.sim.scene import build_scene

    heavy = dataclasses.replace(
        bar_object, mass_kg=5.0, inertia_kg_m2=bar_object.inertia_kg_m2 * (5.0 / bar_object.mass_kg)
    )
    scene = build_scene(heavy, ParallelJawGripper(), Config())
    result = run_trial(scene, CENTRED)
    assert result.outcome == "fall", result.reason
    assert result.score == 0.0
    assert scene.config.trial.settle_end_s < result.end_time_s < scene.config.trial.hold_end_s
    assert result.max_drift_m > scene.config.trial.fall_distance_m


def test_schedule_closes_then_lifts_with_the_phases_in_order(bar_scene):
    schedule = Schedule.from_scene(bar_scene)
    order = list(Phase)
    for inner in (False, True):
        table = schedule.ticks(inner=inner)
        phases, fingers, lifts, floating = zip(*table, strict=True)
        assert [order.index(p) for p in phases] == sorted(order.index(p) for p in phases)
        closing = fingers if not inner else tuple(CTRL_CLOSED - f for f in fingers)
        assert all(a <= b for a, b in itertools.pairwise(closing))  # a ramp: outer closes, inner opens
        assert closing[schedule.close_end - 1] == CTRL_CLOSED
        assert all(lift == 0.0 for lift in lifts[: schedule.settle_end])
        assert lifts[-1] == pytest.approx(bar_scene.config.trial.lift_height_m)
        assert all(floating[: schedule.settle_end]) and not any(floating[schedule.settle_end :])
    # The disturbance test appends six pushes after the hold, and nothing before it changes.
    pushed = Schedule.from_scene(bar_scene, disturb=True)
    assert pushed.disturb_end == pushed.hold_end + 6 * pushed.disturb_ticks > pushed.hold_end
    assert pushed.ticks(inner=False) == schedule.ticks(inner=False)
