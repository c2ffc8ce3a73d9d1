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
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS

if TYPE_CHECKING:
    from graspstudio.core.sim.scene import Scene
    from graspstudio.core.sim.schedule import Schedule

PAPER_PUSH_RULE = (
    "a push of {trial_disturb_force_mg:g} × m·g fails when the object moves more than "
    "{trial_fall_distance_mm:.0f} mm in the gripper (trial.fall_distance_m)"
)
"""The load test's rule under the `paper` protocol (`begin_disturbance`'s default bound; rules.PUSH_RULE
is the `default` protocol's), written against score.score_values."""
DISTURB_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
INSTABILITY_WARNINGS = tuple(
    int(w)
    for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
)
"""MuJoCo's warnings (indices into data.warning) for a qpos, qvel or qacc it found NaN or huge and reset
the data on: the trial is unstable from there."""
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


def begin_disturbance(
    scene: Scene,
    data: mujoco.MjData,
    outcome: str,
    reason: str,
    *,
    fail_drift_m: float | None = None,
    fail_rotation_rad: float = math.inf,
) -> DisturbanceTest:
    """Keep the result of the hold and the state to push from; the pushes follow tick by tick.

    A push fails above `fail_drift_m` (default: trial.fall_distance_m) or `fail_rotation_rad`."""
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
        if test.push_wrench is None:  # once per test: the world force (and no torque) of each push direction
            force_n = schedule.disturb_force_mg * scene.object_weight_n
            test.push_wrench = np.array(
                [[*(force_n * (test.world_R_gripper @ axis)), 0.0, 0.0, 0.0] for axis in DISTURB_AXES]
            )
        data.xfrc_applied[scene.object_body] = test.push_wrench[direction]
    mujoco.mj_step(model, data, schedule.steps_per_tick)
    tick += 1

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


def _instability_counts(warning_counts: np.ndarray) -> list[int]:
    counts = warning_counts.tolist()
    return [counts[w] for w in INSTABILITY_WARNINGS]
