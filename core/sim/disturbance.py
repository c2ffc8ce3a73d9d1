"""The disturbance test: six pushes on the held object after the hold, each from the state at its end.

Once a trial ends the hold as `good` or `discovery`, `step_trial` goes on with six pushes of
`disturb_force_mg` × m·g on the object's centre of mass along +x, -x, +y, -y, +z, -z of g_ref,
`disturb_duration_s` each, each push starting again from the state at the end of the hold. A push fails
when the object's centre of mass moves more than its drift bound in the gripper, or turns more than its
rotation bound (the push stops there); the protocol sets the bounds and judges what the pushes found
(protocols.py): under `paper` the bound is `fall_distance_m` and the trial keeps the hold's outcome; under
`default` a grasp failing any push is `bad`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspstudio.core.transforms import Pose, quat_angle_float
from graspstudio.core.vocabulary import DISTURB_AXES, DISTURB_DIRECTIONS

if TYPE_CHECKING:
    from graspstudio.core.sim.scene import Scene
    from graspstudio.core.sim.schedule import Schedule

PAPER_PUSH_RULE = (
    "a push of {trial_disturb_force_mg:g} × m·g fails when the object moves more than "
    "{trial_fall_distance_mm:.0f} mm in the gripper (trial.fall_distance_m)"
)
"""The load test's rule under the `paper` protocol (`begin_disturbance`'s default bound; rules.PUSH_RULE
is the `default` protocol's), written against score.score_values."""
INSTABILITY_WARNINGS = tuple(
    int(w)
    for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
)
"""MuJoCo's warnings (indices into data.warning) for a qpos, qvel or qacc it found NaN or huge and reset
the data on: the trial is unstable from there."""
ONSET_FRACTION = 0.1
"""A ramped push's motion has begun once it passes this fraction of its bound (0.5 mm of the 5 mm drift, 1° of
the 10° rotation): the margin is the load there, since a part needs time to slip all the way to the bound."""
RAMP_KNEE_G = 2.0
RAMP_KNEE_FRACTION = 2.0 / 3.0
"""A ramped push spends RAMP_KNEE_FRACTION of its duration rising to RAMP_KNEE_G, the rest rising to the cap: slowly
through the loads that decide a label (1 g) and that industrial robots reach (2-5 g), since a part needs time
to start moving once a load passes what it holds (measured on a 1 kg bar held at its end: onsets within
0.1-0.2 g of those of a ramp ten times slower, against 0.3-0.6 g for a linear 0.3 s ramp to 10 g)."""
# What a push restores before it starts: everything that integrates, but not the clock (time runs on).
_DISTURB_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION) & ~int(mujoco.mjtState.mjSTATE_TIME)


@dataclass(eq=False)
class DisturbanceTest:
    """The trial as it stood at the end of the hold (what its result reports), the state every push
    starts from, and what the pushes found so far."""

    outcome: str
    reason: str
    settled_gripper_T_object: Pose
    end_time_s: float
    object_z_m: float
    saved: np.ndarray
    """MjData integration state (without the time) at the end of the hold; each push starts from it."""
    com_m: list[float]
    """Object centre of mass in g_ref at the end of the hold (plain floats: read every tick)."""
    world_R_gripper: np.ndarray
    push_warnings: list[int] = field(default_factory=list)
    """MuJoCo's counts of each INSTABILITY_WARNINGS when the current push began: any change is a reset
    (which clears the counts before it counts its own, so a count can also fall)."""
    fail_drift_m: float = math.inf
    """A push fails when the centre of mass moves more than this in the gripper..."""
    fail_rotation_rad: float = math.inf
    """...or the object turns more than this (inf: not judged)."""
    quat: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    """Object orientation in g_ref at the end of the hold (wxyz, plain floats)."""
    failed: list[str] = field(default_factory=list)
    """The directions whose push moved the object too far, in the order they ran."""
    drift_m: list[float] = field(default_factory=lambda: [0.0] * len(DISTURB_DIRECTIONS))
    """Largest centre-of-mass displacement in the gripper during each push (inf: it blew up)."""
    rotation_rad: list[float] = field(default_factory=lambda: [0.0] * len(DISTURB_DIRECTIONS))
    """Largest rotation in the gripper during each push, where the rotation is judged (0 where it is not)."""
    push_wrench: np.ndarray | None = None
    """(6, 6) xfrc_applied row of each push direction: world force N, then torque 0 (set by the first push tick)."""
    ramp_to_g: float | None = None
    """A ramped test: each push's load rises from 0 to this many g (k·m·g) over the push; None: a step load."""
    fail_penetration_m: float = math.inf
    """Ramped: a push also ends where the pads sink deeper than this into the part (the load the contact model
    holds in that direction); the judge decides what that means below the required margin."""
    push_actuators: tuple[int, ...] = ()
    """Ramped: the scene's actuator of each push direction (scene.push_actuators)."""
    ramp_rate_n_s: float = 0.0
    """Ramped: the load's rate of rise in N/s (set by the first push tick, from the object's weight then)."""
    margin_g: list[float] = field(default_factory=lambda: [math.nan] * len(DISTURB_DIRECTIONS))
    """Ramped: the load (g) at which each push first broke its drift or rotation bound (the cap: never)."""
    broke: list[str] = field(default_factory=lambda: [""] * len(DISTURB_DIRECTIONS))
    """Ramped: which bound each push broke ("drift", "rotation"; "" for none)."""
    previous: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Ramped: (load g, drift m, rotation rad) after the push's previous tick (to place a crossing in a tick)."""
    onset_g: list[float] = field(default_factory=lambda: [math.nan, math.nan])
    """Ramped: where the current push's drift and rotation first passed ONSET_FRACTION of their bounds (the
    load at which the part began to move; nan: not yet)."""


def begin_disturbance(
    scene: Scene,
    data: mujoco.MjData,
    outcome: str,
    reason: str,
    *,
    fail_drift_m: float | None = None,
    fail_rotation_rad: float = math.inf,
    ramp_to_g: float | None = None,
    fail_penetration_m: float = math.inf,
) -> DisturbanceTest:
    """Keep the result of the hold and the state to push from; the pushes follow tick by tick.

    A push breaks above `fail_drift_m` (default: trial.fall_distance_m) or `fail_rotation_rad`. With
    `ramp_to_g` each push ramps its load from 0 to that many g through the scene's push actuators, and what is
    kept is the load it broke at (the judge decides what fails); without, a push is a step load of
    trial.disturb_force_mg that fails when it breaks."""
    saved = np.empty(mujoco.mj_stateSize(scene.model, _DISTURB_STATE))
    mujoco.mj_getState(scene.model, data, saved, _DISTURB_STATE)
    com, quat = np.empty(3), np.empty(4)
    scene.object_in_gripper(data, com, quat)
    return DisturbanceTest(
        outcome=outcome,
        reason=reason,
        settled_gripper_T_object=scene.gripper_T_object(data),
        end_time_s=float(data.time),
        object_z_m=float(data.qpos[scene.object_qpos.start + 2]),
        saved=saved,
        com_m=com.tolist(),
        world_R_gripper=data.xmat[scene.g_ref_body].reshape(3, 3).copy(),
        fail_drift_m=scene.config.trial.fall_distance_m if fail_drift_m is None else fail_drift_m,
        fail_rotation_rad=fail_rotation_rad,
        quat=quat.tolist(),
        ramp_to_g=ramp_to_g,
        fail_penetration_m=fail_penetration_m,
        push_actuators=scene.push_actuators if ramp_to_g is not None else (),
        margin_g=[math.nan if ramp_to_g is None else float(ramp_to_g)] * len(DISTURB_DIRECTIONS),
    )


def push_tick(
    scene: Scene, data: mujoco.MjData, schedule: Schedule, test: DisturbanceTest, tick: int, *, inner: bool
) -> int:
    """Run tick `tick` of the pushes (one tick of physics) and judge it; return the next tick to run
    (the first of the next push when this push failed)."""
    model = scene.model
    direction = schedule.disturb_direction(tick)
    counts = data.warning.number
    if schedule.push_starts(tick):
        mujoco.mj_setState(model, data, test.saved, _DISTURB_STATE)  # every push starts from the end of the hold
        test.push_warnings = _instability_counts(counts)
        # A push's controls and force stay as set here to its end (the fingers closed and the lift done:
        # the schedule's commands no longer change), and nothing else writes them: a push that MuJoCo
        # resets the data in fails at that tick (below) and the next one starts here again.
        data.ctrl[scene.finger_actuator] = schedule.finger_ctrl(tick, inner=inner)
        data.ctrl[scene.lift_actuator] = schedule.lift_target_m(tick)
        if test.ramp_to_g is not None:
            # The actuator integrates its control: MuJoCo ramps the load in every step of the push.
            test.ramp_rate_n_s = _ramp_rates(test.ramp_to_g, scene.object_weight_n, schedule)[0]
            data.ctrl[test.push_actuators[direction]] = test.ramp_rate_n_s
            test.previous = (0.0, 0.0, 0.0)
            test.onset_g = [math.nan, math.nan]
        else:
            if test.push_wrench is None:  # once per test: the world force (and no torque) of each push direction
                force_n = schedule.disturb_force_mg * scene.object_weight_n
                test.push_wrench = np.array(
                    [[*(force_n * (test.world_R_gripper @ np.asarray(axis))), 0.0, 0.0, 0.0] for axis in DISTURB_AXES]
                )
            data.xfrc_applied[scene.object_body] = test.push_wrench[direction]
    mujoco.mj_step(model, data, schedule.steps_per_tick)
    tick += 1
    if test.ramp_to_g is not None:
        return _judge_ramp_tick(scene, data, schedule, test, tick, direction, counts)

    # Plain floats from one sensordata read (scene.add_object_sensors): numpy's per-call cost dominates here.
    if _instability_counts(counts) != test.push_warnings or not math.isfinite(sum(data.qpos.tolist())):
        failed = True
        test.drift_m[direction] = math.inf
    else:
        readings = data.sensordata.tolist()
        start = scene.object_pose_adr
        drift = math.dist(readings[start : start + 3], test.com_m)
        test.drift_m[direction] = max(test.drift_m[direction], drift)
        failed = drift > test.fail_drift_m
        if not failed and test.fail_rotation_rad < math.inf:
            rotation = quat_angle_float(readings[start + 3 : start + 7], test.quat)
            test.rotation_rad[direction] = max(test.rotation_rad[direction], rotation)
            failed = rotation > test.fail_rotation_rad
    if failed:
        test.failed.append(DISTURB_DIRECTIONS[direction])
        tick = schedule.push_end(direction)  # on to the next push
    if tick >= schedule.disturb_end:
        data.xfrc_applied[scene.object_body] = 0.0
    return tick


def _judge_ramp_tick(
    scene: Scene, data: mujoco.MjData, schedule: Schedule, test: DisturbanceTest, tick: int, direction: int, counts
) -> int:
    """A ramped push's tick: the drift and rotation against their bounds. Once one breaks its bound, the
    push ends and its margin is the load at which that motion began (`_onset_g`). Returns the next tick."""
    done = tick - (schedule.push_end(direction) - schedule.disturb_ticks)  # ticks of this push run
    load_g = ramp_load_g(test.ramp_to_g, done, schedule.disturb_ticks)
    if done == _knee_tick(schedule.disturb_ticks):  # past the knee: the steeper part of the ramp
        data.ctrl[test.push_actuators[direction]] = _ramp_rates(test.ramp_to_g, scene.object_weight_n, schedule)[1]
    if _instability_counts(counts) != test.push_warnings or not math.isfinite(sum(data.qpos.tolist())):
        test.drift_m[direction] = math.inf
        test.margin_g[direction], test.broke[direction] = test.previous[0], "drift"  # it blew up
    else:
        readings = data.sensordata.tolist()
        start = scene.object_pose_adr
        drift = math.dist(readings[start : start + 3], test.com_m)
        rotation = quat_angle_float(readings[start + 3 : start + 7], test.quat)
        test.drift_m[direction] = max(test.drift_m[direction], drift)
        test.rotation_rad[direction] = max(test.rotation_rad[direction], rotation)
        before_g = test.previous[0]
        broken = []
        for index, (which, now, bound) in enumerate(
            (("drift", drift, test.fail_drift_m), ("rotation", rotation, test.fail_rotation_rad))
        ):
            before = test.previous[1 + index]
            if math.isnan(test.onset_g[index]) and now > ONSET_FRACTION * bound:
                test.onset_g[index] = _onset_g(before_g, load_g, before, now, ONSET_FRACTION * bound)
            if now > bound:
                broken.append((test.onset_g[index], which))
        depth = -readings[scene.deepest_contact_adr]
        if depth > test.fail_penetration_m:
            broken.append((load_g, "penetration"))
        if broken:
            test.margin_g[direction], test.broke[direction] = min(broken)
        test.previous = (load_g, drift, rotation)
    if test.broke[direction]:
        data.ctrl[test.push_actuators[direction]] = 0.0
        tick = schedule.push_end(direction)  # on to the next push
    if tick >= schedule.disturb_end:
        data.ctrl[list(test.push_actuators)] = 0.0
    return tick


def _knee_tick(ticks: int) -> int:
    """The tick of a ramped push at which its load reaches the knee."""
    return max(1, min(ticks - 1, round(RAMP_KNEE_FRACTION * ticks)))


def ramp_load_g(cap_g: float, done: int, ticks: int) -> float:
    """The load (g) of a ramped push of `ticks` ticks to `cap_g` after `done` of them: linear to the knee
    (RAMP_KNEE_G, or the cap when it is lower), then linear to the cap."""
    knee_g, knee = min(RAMP_KNEE_G, cap_g), _knee_tick(ticks)
    if done <= knee:
        return knee_g * done / knee
    return knee_g + (cap_g - knee_g) * (done - knee) / (ticks - knee)


def _ramp_rates(cap_g: float, weight_n: float, schedule: Schedule) -> tuple[float, float]:
    """The load's rate of rise (N/s) before and after the knee of a ramped push."""
    ticks, knee, tick_s = schedule.disturb_ticks, _knee_tick(schedule.disturb_ticks), schedule.tick_s
    knee_g = min(RAMP_KNEE_G, cap_g)
    return knee_g * weight_n / (knee * tick_s), (cap_g - knee_g) * weight_n / ((ticks - knee) * tick_s)


def _onset_g(before_g: float, now_g: float, before: float, now: float, threshold: float) -> float:
    """The load at which a motion that was `before` at `before_g` and is `now` (past `threshold`) at `now_g`
    passed `threshold` (linear in the tick): where the part began to move, a small fraction of its bound. Taken
    there, not where the motion has grown to the bound (which a part slipping under a rising load reaches only
    a while later), the margin depends little on the ramp's rate (RAMP_KNEE_FRACTION)."""
    return before_g + (now_g - before_g) * min(1.0, max(0.0, (threshold - before) / (now - before)))


def _instability_counts(warning_counts: np.ndarray) -> list[int]:
    counts = warning_counts.tolist()
    return [counts[w] for w in INSTABILITY_WARNINGS]
