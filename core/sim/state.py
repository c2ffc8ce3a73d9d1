"""A trial in progress (`TrialState`) and the reads every protocol's checks share: the fingers' contact
sensors, the deepest contact, the record of the object's pose in the gripper, and how a trial ends.

The stepping function (trial.py) advances a state; the protocol (protocols.py) judges it. Viewers may read
a state between ticks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from graspstudio.core.sim.score import MotionScore, score_motion
from graspstudio.core.transforms import Pose, quat_angle, quat_to_matrix
from graspstudio.core.vocabulary import Candidate, Mode, Phase, Verdict

if TYPE_CHECKING:
    from graspstudio.core.sim.disturbance import DisturbanceTest
    from graspstudio.core.sim.protocols import Judge
    from graspstudio.core.sim.rules import HoldMotion
    from graspstudio.core.sim.scene import Scene
    from graspstudio.core.sim.schedule import Schedule, TickControls


@dataclass(eq=False)
class TrialState:
    """A trial in progress; `step_trial` advances it and its protocol's `judge` decides its outcome."""

    scene: Scene
    candidate: Candidate
    data: mujoco.MjData
    schedule: Schedule
    judge: Judge
    """The protocol's judge of this trial (protocols.py): asked after every tick and at the ends of the hold
    and of the pushes."""
    tick: int = 0
    phase: str = Phase.PLACE
    tick_table: tuple[TickControls, ...] = ()
    """schedule.ticks() for this trial's mode (looked up once, indexed every tick)."""
    weight_n: float = 0.0
    """m·g of the object in this trial (follows a perturbed mass)."""
    outcome: str | None = None
    reason: str = ""
    verdict: Verdict | None = None
    """The structured reason of the outcome, where the protocol records one (rules.py)."""
    record_start_tick: int | None = None
    records: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    """One row per record: time, object centre of mass in g_ref (3), object orientation in g_ref (wxyz)."""
    num_records: int = 0
    first_com_m: list[float] = field(default_factory=list)
    """Centre of mass of the first record (plain floats): the drift of every later one is measured from it."""
    start_object_z_m: float = 0.0
    max_drift_m: float = 0.0
    peak_penetration_m: float = 0.0
    """Deepest gripper/object penetration seen at any tick so far."""
    full_score: MotionScore | None = None
    second_half_score: MotionScore | None = None
    motion: HoldMotion | None = None
    """The object's motion over lift and hold, where the protocol measures it."""
    pad_margins_m: tuple[float, float] | None = None
    """Each pad's engagement margin at the end of the hold, where the protocol measures it."""
    disturbance: DisturbanceTest | None = None
    """Set when the hold ended as a grasp and the disturbance pushes follow: the result of the hold."""
    steps: int = 0
    wall_time_s: float = 0.0
    warning_counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    """data.warning.number, a live view of MuJoCo's warning counters (read every tick)."""

    @property
    def done(self) -> bool:
        """The trial has an outcome."""
        return self.outcome is not None

    @property
    def time_s(self) -> float:
        """Simulated time since placement."""
        return float(self.data.time)

    @property
    def inner(self) -> bool:
        """Inner grasp: fingers start closed inside a hole and open against its walls."""
        return self.candidate.mode == Mode.INNER

    @property
    def times_s(self) -> np.ndarray:
        """Simulated time of each record."""
        return self.records[: self.num_records, 0]

    @property
    def positions_m(self) -> np.ndarray:
        """Object centre of mass in g_ref, one row per record."""
        return self.records[: self.num_records, 1:4]

    @property
    def quats(self) -> np.ndarray:
        """Object orientation in g_ref (wxyz), one row per record."""
        return self.records[: self.num_records, 4:8]

    def fingers_touching(self) -> tuple[bool, bool]:
        """Whether each finger touches the object now."""
        return touching_fingers(self.scene, self.data)

    def gripper_T_object(self) -> Pose:
        """The object's current pose in g_ref."""
        return self.scene.gripper_T_object(self.data)

    def commanded_pose(self) -> tuple[list[float], list[float]]:
        """(centre of mass, orientation wxyz) of the object in g_ref at the candidate's commanded pose, as the
        records hold them."""
        pose = self.candidate.gripper_T_object
        com = quat_to_matrix(pose.quat) @ np.asarray(self.scene.object.com_m) + np.asarray(pose.pos)
        return com.tolist(), list(pose.quat)

    def drift(self) -> tuple[float, float]:
        """(translation m, rotation rad) of the object in the gripper since recording began."""
        if self.num_records == 0:
            return 0.0, 0.0
        first, last = self.records[0], self.records[self.num_records - 1]
        return float(np.linalg.norm(last[1:4] - first[1:4])), float(quat_angle(last[4:8], first[4:8]))

    def running_score(self) -> MotionScore | None:
        """Score of the records so far (what the studio and recorder show while it runs)."""
        if self.num_records < 2:
            return None
        return score_motion(self.times_s, self.positions_m, self.quats, self.scene.config.score)

    def score_hold(self) -> tuple[MotionScore, MotionScore]:
        """Score the records (all, and their second half) at the end of the hold; kept on the state."""
        config = self.scene.config.score
        times, positions, quats = self.times_s, self.positions_m, self.quats
        self.full_score = score_motion(times, positions, quats, config)
        half = len(positions) // 2
        self.second_half_score = score_motion(times[half:], positions[half:], quats[half:], config)
        return self.full_score, self.second_half_score


def finish(state: TrialState, outcome: str, reason: str, verdict: Verdict | None = None) -> TrialState:
    """End the trial with `outcome` (and the verdict, where the protocol records verdicts)."""
    state.outcome = outcome
    state.reason = reason
    state.phase = Phase.DONE
    if state.judge.protocol.records_verdicts:
        state.verdict = verdict
    return state


def record(state: TrialState, pose: Sequence[float]) -> float:
    """Append one record (time, then `pose`: centre of mass and orientation in g_ref); return the drift of
    the centre of mass since the first record."""
    count = state.num_records
    state.records[count] = (state.data.time, *pose)
    state.num_records = count + 1
    if count == 0:
        state.first_com_m = list(pose[:3])
    drift = math.dist(pose[:3], state.first_com_m)
    state.max_drift_m = max(state.max_drift_m, drift)
    return drift


def max_penetration_m(scene: Scene, data: mujoco.MjData) -> float:
    """Deepest gripper/object penetration in the current contacts (0 if none), from the object's contact
    sensor (scene.add_object_sensors): valid after mj_forward or mj_step, as the contacts are."""
    return depth_m(float(data.sensordata[scene.deepest_contact_adr]))


def depth_m(deepest_contact_m: float) -> float:
    """Penetration depth of a contact distance (0 for none or a gap)."""
    return -deepest_contact_m if deepest_contact_m < 0.0 else 0.0


def touching_fingers(scene: Scene, data: mujoco.MjData) -> tuple[bool, bool]:
    """Whether each finger (its body subtree) touches the object, from the fingers' contact sensors."""
    first, second = touching(scene, data.sensordata)
    return bool(first), bool(second)


def touching(scene: Scene, readings: Sequence[float] | Any) -> tuple[bool, bool]:
    """Each finger's contact sensor read from `readings` (sensordata, or a list of it): touching if > 0."""
    first, second = scene.finger_contact_adr
    return readings[first] > 0, readings[second] > 0


def no_contact_reason(touching_now: tuple[bool, bool]) -> str:
    """Why a trial ends `no_contact`: one finger touched, or none."""
    if any(touching_now):
        return "only one finger touched the object by the end of closing"
    return "no finger touched the object by the end of closing"
