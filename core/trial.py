"""The trial: the ONE stepping function that validates a candidate (DESIGN §5).

`start_trial` places the object and runs the pre-checks; `step_trial` advances the trial by one tick
(`record_every_steps` physics steps: controls are set once per tick, the pose recorded once per tick).
A batch calls `run_trial` (step to the end); the studio calls `step_trial` at wall-clock pace; the
recorder renders between ticks. All of them therefore compute the same result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from core.candidates import Candidate
from core.grippers.base import CTRL_CLOSED
from core.scene import Scene
from core.score import (
    BAD,
    COLLISION,
    DISCOVERY,
    FALL,
    GOOD,
    NO_CONTACT,
    UNSTABLE,
    MotionScore,
    classify,
    score_motion,
)
from core.transforms import Pose, quat_angle

PLACE, CLOSE, SETTLE, LIFT, HOLD, DONE = "place", "close", "settle", "lift", "hold", "done"
PHASES = (PLACE, CLOSE, SETTLE, LIFT, HOLD, DONE)


@dataclass(frozen=True)
class Schedule:
    """Phase boundaries in ticks (a tick = `record_every_steps` physics steps)."""

    steps_per_tick: int
    tick_s: float
    close_end: int
    settle_end: int
    lift_end: int
    hold_end: int
    lift_height_m: float

    @staticmethod
    def from_scene(scene: Scene) -> "Schedule":
        """Ticks of each phase boundary for the scene's timestep and trial config."""
        trial = scene.config.trial
        steps = trial.record_every_steps
        tick_s = scene.model.opt.timestep * steps

        def ticks(t_s: float) -> int:
            return max(1, int(round(t_s / tick_s)))

        return Schedule(
            steps_per_tick=steps,
            tick_s=tick_s,
            close_end=ticks(trial.close_end_s),
            settle_end=ticks(trial.settle_end_s),
            lift_end=ticks(trial.lift_end_s),
            hold_end=ticks(trial.hold_end_s),
            lift_height_m=trial.lift_height_m,
        )

    def phase(self, tick: int) -> str:
        """Phase that tick `tick` (0-based, the tick about to run) belongs to."""
        if tick < self.close_end:
            return CLOSE
        if tick < self.settle_end:
            return SETTLE
        if tick < self.lift_end:
            return LIFT
        if tick < self.hold_end:
            return HOLD
        return DONE

    def finger_ctrl(self, tick: int, *, inner: bool) -> float:
        """Finger command during tick `tick`: a linear ramp to closed (outer) or to open (inner)."""
        closing = min(1.0, (tick + 1) / self.close_end)
        return CTRL_CLOSED * ((1.0 - closing) if inner else closing)

    def lift_target_m(self, tick: int) -> float:
        """Lift command during tick `tick`: a smooth (smoothstep) ramp over the lift phase."""
        if tick < self.settle_end:
            return 0.0
        s = min(1.0, (tick + 1 - self.settle_end) / (self.lift_end - self.settle_end))
        return self.lift_height_m * s * s * (3.0 - 2.0 * s)

    def gravity_compensated(self, tick: int) -> bool:
        """The object floats (it can be pushed, it cannot fall) until the lift starts."""
        return tick < self.settle_end


@dataclass(frozen=True)
class TrialResult:
    """Everything a trial decided about one candidate."""

    candidate_id: int
    mode: str
    outcome: str
    reason: str
    score: float = 0.0
    translation_score: float = 0.0
    rotation_score: float = 0.0
    score_second_half: float = 0.0
    speed_m_s: float | None = None
    angular_speed_rad_s: float | None = None
    settled_gripper_T_object: Pose | None = None
    contact_time_s: float | None = None
    end_time_s: float = 0.0
    lift_m: float = 0.0
    """Rise of the object in the world frame from placement to the end of the trial."""
    max_drift_m: float = 0.0
    steps: int = 0
    wall_time_s: float = 0.0

    @property
    def is_grasp(self) -> bool:
        """True for the outcomes that make grasps.xml (good and discovery)."""
        return self.outcome in (GOOD, DISCOVERY)

    def to_dict(self) -> dict[str, Any]:
        """JSON form for candidates.jsonl (floats rounded only where it hides nothing)."""
        out: dict[str, Any] = {
            "id": self.candidate_id,
            "mode": self.mode,
            "outcome": self.outcome,
            "reason": self.reason,
            "score": self.score,
            "translation_score": self.translation_score,
            "rotation_score": self.rotation_score,
            "score_second_half": self.score_second_half,
            "speed_m_s": self.speed_m_s,
            "angular_speed_rad_s": self.angular_speed_rad_s,
            "contact_time_s": self.contact_time_s,
            "end_time_s": self.end_time_s,
            "lift_m": self.lift_m,
            "max_drift_m": self.max_drift_m,
            "steps": self.steps,
            "wall_time_s": self.wall_time_s,
        }
        if self.settled_gripper_T_object is not None:
            out["settled_gripper_T_object"] = self.settled_gripper_T_object.to_dict()
        return out

    @staticmethod
    def from_dict(record: dict[str, Any]) -> "TrialResult":
        """Inverse of `to_dict` (for resumed runs and loaded run folders)."""
        settled = record.get("settled_gripper_T_object")
        fields = {k: record[k] for k in _RESULT_FIELDS if k in record}
        return TrialResult(
            candidate_id=int(record["id"]),
            mode=record["mode"],
            outcome=record["outcome"],
            reason=record.get("reason", ""),
            # Exactly as written (no re-normalisation), so a resumed run equals an uninterrupted one.
            settled_gripper_T_object=None
            if settled is None
            else Pose(tuple(map(float, settled["pos"])), tuple(map(float, settled["quat"]))),
            **fields,
        )


_RESULT_FIELDS = (
    "score",
    "translation_score",
    "rotation_score",
    "score_second_half",
    "speed_m_s",
    "angular_speed_rad_s",
    "contact_time_s",
    "end_time_s",
    "lift_m",
    "max_drift_m",
    "steps",
    "wall_time_s",
)


@dataclass(eq=False)
class TrialState:
    """A trial in progress; `step_trial` advances it. Viewers may read it between ticks."""

    scene: Scene
    candidate: Candidate
    data: mujoco.MjData
    schedule: Schedule
    tick: int = 0
    phase: str = PLACE
    outcome: str | None = None
    reason: str = ""
    record_start_tick: int | None = None
    records: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    """One row per record: time, object centre of mass in g_ref (3), object orientation in g_ref (wxyz)."""
    num_records: int = 0
    start_object_z_m: float = 0.0
    max_drift_m: float = 0.0
    full_score: MotionScore | None = None
    second_half_score: MotionScore | None = None
    steps: int = 0
    wall_time_s: float = 0.0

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
        return self.candidate.mode == "inner"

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


def start_trial(scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None) -> TrialState:
    """Place the object at the candidate pose and run the penetration pre-check (no stepping)."""
    begin = time.perf_counter()
    data = data if data is not None else scene.new_data()
    inner = candidate.mode == "inner"
    scene.place_object(data, candidate.gripper_T_object, closed=inner)
    schedule = Schedule.from_scene(scene)
    state = TrialState(scene=scene, candidate=candidate, data=data, schedule=schedule)
    state.records = np.zeros((schedule.hold_end + 2, 8))
    state.start_object_z_m = float(data.qpos[scene.object_qpos.start + 2])
    depth = max_penetration_m(scene, data)
    if depth > scene.config.trial.max_penetration_m:
        _finish(state, COLLISION, f"initial penetration {depth * 1e3:.1f} mm > {scene.config.trial.max_penetration_m * 1e3:.1f} mm")
    state.wall_time_s += time.perf_counter() - begin
    return state


def max_penetration_m(scene: Scene, data: mujoco.MjData) -> float:
    """Deepest gripper/object penetration in the current contacts (0 if none)."""
    if data.ncon == 0:
        return 0.0
    geoms = data.contact.geom
    between = scene.geom_is_object[geoms[:, 0]] ^ scene.geom_is_object[geoms[:, 1]]
    if not between.any():
        return 0.0
    return float(max(0.0, -data.contact.dist[between].min()))


def touching_fingers(scene: Scene, data: mujoco.MjData) -> tuple[bool, bool]:
    """Whether each finger's geoms touch the object now."""
    if data.ncon == 0:
        return False, False
    geoms = data.contact.geom
    sides = np.where(scene.geom_is_object[geoms[:, 0]], scene.geom_finger[geoms[:, 1]], scene.geom_finger[geoms[:, 0]])
    with_object = scene.geom_is_object[geoms[:, 0]] | scene.geom_is_object[geoms[:, 1]]
    sides = sides[with_object]
    return bool((sides == 0).any()), bool((sides == 1).any())


def step_trial(state: TrialState) -> TrialState:
    """Advance the trial by one tick (controls, physics, recording, checks). No-op once done."""
    if state.done:
        return state
    begin = time.perf_counter()
    scene, data, schedule, tick = state.scene, state.data, state.schedule, state.tick
    model = scene.model
    state.phase = schedule.phase(tick)
    data.ctrl[scene.finger_actuator] = schedule.finger_ctrl(tick, inner=state.inner)
    data.ctrl[scene.lift_actuator] = schedule.lift_target_m(tick)
    data.xfrc_applied[scene.object_body, 2] = scene.object_weight_n if schedule.gravity_compensated(tick) else 0.0
    if state.record_start_tick is None:
        # Step singly until both fingers touch: a light part can turn within one tick, and motion after
        # first two-finger contact counts against the grasp.
        for done_steps in range(1, schedule.steps_per_tick + 1):
            mujoco.mj_step(model, data)
            if data.ncon and all(touching_fingers(scene, data)):
                mujoco.mj_kinematics(model, data)
                state.record_start_tick = tick
                _record(state)
                break
        if done_steps < schedule.steps_per_tick:
            mujoco.mj_step(model, data, nstep=schedule.steps_per_tick - done_steps)
    else:
        mujoco.mj_step(model, data, nstep=schedule.steps_per_tick)
    state.steps += schedule.steps_per_tick
    state.tick = tick = tick + 1
    state.wall_time_s += time.perf_counter() - begin

    if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.isfinite(data.qpos).all():
        return _finish(state, UNSTABLE, f"numerical instability at t={data.time:.3f} s ({state.phase})")
    if state.record_start_tick is None:
        if tick >= schedule.close_end:
            return _finish(state, NO_CONTACT, _no_contact_reason(touching_fingers(scene, data)))
    else:
        drift = _record(state)
        if drift > scene.config.trial.fall_distance_m:
            return _finish(state, FALL, f"object moved {drift * 1e3:.0f} mm in the gripper at t={data.time:.2f} s ({state.phase})")
    if tick >= schedule.hold_end:
        _score(state)
    return state


def _record(state: TrialState) -> float:
    """Append one record (time, centre of mass and orientation in g_ref); return the drift since the first."""
    row = state.records[state.num_records]
    state.num_records += 1
    row[0] = state.data.time
    state.scene.object_in_gripper(state.data, row[1:4], row[4:8])
    drift = mujoco.mju_dist3(row[1:4], state.records[0, 1:4])
    if drift > state.max_drift_m:
        state.max_drift_m = drift
    return drift


def _no_contact_reason(touching: tuple[bool, bool]) -> str:
    if any(touching):
        return "only one finger touched the object by the end of closing"
    return "no finger touched the object by the end of closing"


def _score(state: TrialState) -> None:
    config = state.scene.config.score
    times, positions, quats = state.times_s, state.positions_m, state.quats
    full = score_motion(times, positions, quats, config)
    half = len(positions) // 2
    second = score_motion(times[half:], positions[half:], quats[half:], config)
    outcome = classify(full, second, config)
    state.full_score, state.second_half_score = full, second
    reason = (
        f"score {full.score:.3f} (v {full.speed_m_s * 1e3:.2f} mm/s, ω {full.angular_speed_rad_s:.3f} rad/s); "
        f"second half {second.score:.3f}"
    )
    _finish(state, outcome, reason)


def _finish(state: TrialState, outcome: str, reason: str) -> TrialState:
    state.outcome = outcome
    state.reason = reason
    state.phase = DONE
    return state


def trial_result(state: TrialState) -> TrialResult:
    """The result of a finished trial."""
    if not state.done:
        raise RuntimeError("trial_result() needs a finished trial; call step_trial until state.done")
    full, second = state.full_score, state.second_half_score
    scored = full is not None and state.outcome in (GOOD, DISCOVERY, BAD)
    contact_time = float(state.records[0, 0]) if state.num_records else None
    return TrialResult(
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
            state.gripper_T_object() if state.outcome not in (COLLISION, UNSTABLE) else None
        ),
        contact_time_s=contact_time,
        end_time_s=float(state.data.time),
        lift_m=float(state.data.qpos[state.scene.object_qpos.start + 2]) - state.start_object_z_m,
        max_drift_m=state.max_drift_m,
        steps=state.steps,
        wall_time_s=state.wall_time_s,
    )


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def run_trial(scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None) -> TrialResult:
    """Validate one candidate: start, step to the end (or the early exit), return the result."""
    state = start_trial(scene, candidate, data=data)
    while not state.done:
        step_trial(state)
    return trial_result(state)
