"""The trial: the ONE stepping function that validates a candidate (docs/design.md §5).

`start_trial` places the object and runs the pre-check; `step_trial` advances the trial by one tick
(`record_every_steps` physics steps: controls are set once per tick, the pose recorded once per tick;
see schedule.py). A batch calls `run_trial` (step to the end); the studio calls `step_trial` at
wall-clock pace; the recorder renders between ticks. All of them therefore compute the same result.

What a tick checks and how the end is judged is the protocol's (protocols.py): this module asks the
trial's judge after every tick, at the end of the hold and at the end of the pushes, and knows no
protocol itself. Once a hold ends as a grasp and the protocol runs pushes (always under `default`, with
`trial.disturb` under `paper`), the same function goes on with six pushes on the object (disturbance.py);
under `default` they are part of the label, under `paper` they only add the `disturbance_*` figures.
"""

from __future__ import annotations

import dataclasses
import math
import time

import mujoco
import numpy as np

from graspstudio.core.sim import rules
from graspstudio.core.sim.disturbance import INSTABILITY_WARNINGS, push_tick
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.schedule import Schedule
from graspstudio.core.sim.state import (
    TrialState,
    depth_m,
    finish,
    max_penetration_m,
    record,
    touching,
    touching_fingers,
)
from graspstudio.core.vocabulary import (
    DISTURB_DIRECTIONS,
    SCORED_OUTCOMES,
    Candidate,
    Mode,
    Outcome,
    Phase,
    TrialResult,
)

__all__ = [
    "TrialState",
    "max_penetration_m",
    "run_trial",
    "start_trial",
    "step_trial",
    "touching_fingers",
    "trial_result",
    "trial_schedule",
]

_BAD_QPOS, _BAD_QVEL, _BAD_QACC = INSTABILITY_WARNINGS


def start_trial(
    scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None, disturb: bool | None = None
) -> TrialState:
    """Place the object at the candidate pose and run the penetration pre-check (no stepping).

    `disturb` turns the disturbance test on or off for this trial where the protocol leaves it optional
    (default: `trial.disturb`)."""
    begin = time.perf_counter()
    data = data if data is not None else scene.new_data()
    inner = candidate.mode == Mode.INNER
    scene.place_object(data, candidate.gripper_T_object, closed=inner)
    schedule = trial_schedule(scene, disturb=disturb)
    state = TrialState(
        scene=scene, candidate=candidate, data=data, schedule=schedule, judge=scene.protocol.judge(scene)
    )
    state.tick_table = schedule.ticks(inner=inner)
    state.weight_n = scene.object_weight_n
    state.records = np.zeros((schedule.hold_end + 2, 8))
    state.start_object_z_m = float(data.qpos[scene.object_qpos.start + 2])
    state.warning_counts = data.warning.number
    depth = max_penetration_m(scene, data)
    bound = scene.config.trial.max_initial_penetration_m
    if depth > bound:
        finish(
            state,
            Outcome.COLLISION,
            f"initial penetration {depth * 1e3:.1f} mm > {bound * 1e3:.1f} mm",
            rules.verdict(Rule.COLLISION, depth, bound, 0.0, Phase.PLACE),
        )
    state.wall_time_s += time.perf_counter() - begin
    return state


def trial_schedule(scene: Scene, *, disturb: bool | None = None) -> Schedule:
    """The schedule a trial of this scene runs (`disturb` as in `start_trial`; the protocol may run the
    pushes always)."""
    return Schedule.from_scene(scene, disturb=scene.protocol.disturbs(scene.config.trial, disturb))


def step_trial(state: TrialState) -> TrialState:
    """Advance the trial by one tick (controls, physics, recording, the judge's checks). No-op once done."""
    if state.done:
        return state
    if state.disturbance is not None:
        return _step_push(state)
    begin = time.perf_counter()
    scene, data, schedule, tick = state.scene, state.data, state.schedule, state.tick
    model = scene.model
    state.phase, finger, lift, floating = state.tick_table[tick]
    ctrl = data.ctrl
    ctrl[scene.finger_actuator] = finger
    ctrl[scene.lift_actuator] = lift
    data.xfrc_applied[scene.object_body, 2] = state.weight_n if floating else 0.0
    onset_pose = None
    if state.record_start_tick is None:
        # Step singly until both fingers touch: a light part can turn within one tick, and motion after
        # first two-finger contact counts against the grasp.
        sensordata = data.sensordata
        for done_steps in range(1, schedule.steps_per_tick + 1):  # noqa: B007 (read after the loop)
            mujoco.mj_step(model, data)
            if all(touching(scene, sensordata)):
                mujoco.mj_kinematics(model, data)
                state.record_start_tick = tick
                onset_pose = _object_pose(scene, data)
                record(state, onset_pose)
                break
        if done_steps < schedule.steps_per_tick:
            mujoco.mj_step(model, data, nstep=schedule.steps_per_tick - done_steps)
            onset_pose = None
    else:
        mujoco.mj_step(model, data, schedule.steps_per_tick)
    state.steps += schedule.steps_per_tick
    state.tick = tick = tick + 1
    state.wall_time_s += time.perf_counter() - begin

    warnings = state.warning_counts  # MuJoCo flags (and resets on) NaN/huge qpos, qvel and qacc itself
    if warnings[_BAD_QPOS] or warnings[_BAD_QVEL] or warnings[_BAD_QACC]:
        now = float(data.time)
        return finish(
            state,
            Outcome.UNSTABLE,
            f"numerical instability at t={data.time:.3f} s ({state.phase})",
            rules.verdict(Rule.NUMERICS, time_s=now, phase=state.phase),
        )
    # One read of what MuJoCo's sensors computed in the last step (scene.add_object_sensors); a tick that
    # ended at contact onset has its kinematics refreshed since, so its pose is the onset record's.
    readings = data.sensordata.tolist()
    depth = depth_m(readings[scene.deepest_contact_adr])
    state.peak_penetration_m = max(state.peak_penetration_m, depth)
    pose = onset_pose or readings[scene.object_pose_adr : scene.object_pose_adr + 7]
    state.judge.after_tick(state, depth, pose, readings)
    if not state.done and state.record_start_tick is not None and tick >= schedule.hold_end:
        state.judge.end_of_hold(state)
    return state


def _object_pose(scene: Scene, data: mujoco.MjData) -> list[float]:
    """The object's centre of mass and orientation (wxyz) in g_ref from the current kinematics."""
    com, quat = np.empty(3), np.empty(4)
    scene.object_in_gripper(data, com, quat)
    return [*com.tolist(), *quat.tolist()]


def _step_push(state: TrialState) -> TrialState:
    """One tick of the disturbance pushes (part of `step_trial`)."""
    begin = time.perf_counter()
    test, schedule = state.disturbance, state.schedule
    state.phase = Phase.DISTURB
    state.tick = push_tick(state.scene, state.data, schedule, test, state.tick, inner=state.inner)
    state.steps += schedule.steps_per_tick
    depth = max_penetration_m(state.scene, state.data)
    state.peak_penetration_m = max(state.peak_penetration_m, depth)
    if state.tick >= schedule.disturb_end:
        state.judge.end_of_pushes(state)
    state.wall_time_s += time.perf_counter() - begin
    return state


def trial_result(state: TrialState) -> TrialResult:
    """The result of a finished trial."""
    if not state.done:
        raise RuntimeError("trial_result() needs a finished trial; call step_trial until state.done")
    full, second = state.full_score, state.second_half_score
    scored = full is not None and state.outcome in SCORED_OUTCOMES
    contact_time = float(state.records[0, 0]) if state.num_records else None
    result = TrialResult(
        candidate_id=state.candidate.id,
        mode=state.candidate.mode,
        outcome=state.outcome or "",
        reason=state.reason,
        score=full.score if scored else 0.0,
        translation_score=full.translation_score if scored else 0.0,
        rotation_score=full.rotation_score if scored else 0.0,
        score_second_half=second.score if scored and second is not None else 0.0,
        speed_m_s=_finite(full.speed_m_s) if scored else None,
        angular_speed_rad_s=_finite(full.angular_speed_rad_s) if scored else None,
        settled_gripper_T_object=(
            state.gripper_T_object()
            if state.outcome not in (Outcome.COLLISION, Outcome.UNSTABLE) and state.disturbance is None
            else None  # after pushes, the settled pose is the hold's (below)
        ),
        contact_time_s=contact_time,
        end_time_s=float(state.data.time),
        lift_m=float(state.data.qpos[state.scene.object_qpos.start + 2]) - state.start_object_z_m,
        max_drift_m=state.max_drift_m,
        steps=state.steps,
        wall_time_s=state.wall_time_s,
        max_penetration_m=state.peak_penetration_m,
        verdict=state.verdict,
        rotation_rad=None if state.motion is None else state.motion.rotation_rad,
        slip_m=None if state.motion is None else state.motion.slip_m,
        pad_margin_m=None if state.pad_margins_m is None else min(state.pad_margins_m),
    )
    test = state.disturbance
    if test is None:
        return result
    # The disturbance test ran: the result is the hold's, plus what the pushes found.
    return dataclasses.replace(
        result,
        settled_gripper_T_object=test.settled_gripper_T_object,
        end_time_s=test.end_time_s,
        lift_m=test.object_z_m - state.start_object_z_m,
        disturbance_passed=not test.failed,
        disturbance_failed=tuple(d for d in DISTURB_DIRECTIONS if d in test.failed),
        disturbance_drift_m=tuple(test.drift_m),
        disturbance_rotation_rad=tuple(test.rotation_rad) if test.ramp_to_g is not None else None,
        load_margin_g=min(test.margin_g) if test.ramp_to_g is not None else None,
        load_margin_by_direction_g=tuple(test.margin_g) if test.ramp_to_g is not None else None,
    )


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def run_trial(
    scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None, disturb: bool | None = None
) -> TrialResult:
    """Validate one candidate: start, step to the end (or the early exit), return the result."""
    state = start_trial(scene, candidate, data=data, disturb=disturb)
    while not state.done:
        step_trial(state)
    return trial_result(state)
