"""The trial: the ONE stepping function that validates a candidate (DESIGN §5).

`start_trial` places the object and runs the pre-checks; `step_trial` advances the trial by one tick
(`record_every_steps` physics steps: controls are set once per tick, the pose recorded once per tick).
A batch calls `run_trial` (step to the end); the studio calls `step_trial` at wall-clock pace; the
recorder renders between ticks. All of them therefore compute the same result.

Optional disturbance test (`trial.disturb`, or `disturb=True`): once a trial ends the hold as `good` or
`discovery`, the same stepping function goes on with six pushes of `disturb_force_mg` × m·g on the
object's centre of mass along +x, -x, +y, -y, +z, -z of g_ref, `disturb_duration_s` each, each push
starting again from the state at the end of the hold. A push fails when the object's centre of mass
moves more than `fall_distance_m` in the gripper (the push stops there). The trial's outcome, scores,
settled pose, end time and lift stay those of the end of the hold, so turning the test on changes no
outcome; `disturbance_passed` / `disturbance_failed` / `disturbance_drift_m` are added (and `steps`,
`wall_time_s` include the pushes).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.grippers.base import CTRL_CLOSED
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.score import MotionScore, classify, score_motion
from graspstudio.core.geometry.transforms import Pose, quat_angle
from graspstudio.core.vocabulary import Outcome, Phase

_BAD_QPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_BAD_QVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
DISTURB_DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The six push directions of the disturbance test, in g_ref axes, in the order they are applied."""
_DISTURB_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
# What a push restores before it starts: everything that integrates, but not the clock (time runs on).
_DISTURB_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION) & ~int(mujoco.mjtState.mjSTATE_TIME)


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
    disturb_ticks: int = 0
    """Ticks of each of the six disturbance pushes after the hold; 0 = no disturbance test."""
    disturb_force_mg: float = 1.0

    @staticmethod
    def from_scene(scene: Scene, *, disturb: bool | None = None) -> "Schedule":
        """Ticks of each phase boundary for the scene's timestep and trial config (`disturb` overrides
        `trial.disturb`)."""
        trial = scene.config.trial
        disturb = trial.disturb if disturb is None else disturb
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
            disturb_ticks=ticks(trial.disturb_duration_s) if disturb else 0,
            disturb_force_mg=trial.disturb_force_mg,
        )

    @property
    def disturb_end(self) -> int:
        """Tick at which the disturbance pushes end (= hold_end without the test)."""
        return self.hold_end + len(DISTURB_DIRECTIONS) * self.disturb_ticks

    def disturb_direction(self, tick: int) -> int:
        """Index into DISTURB_DIRECTIONS of the push that tick `tick` (>= hold_end) belongs to."""
        return (tick - self.hold_end) // self.disturb_ticks

    def phase(self, tick: int) -> str:
        """Phase that tick `tick` (0-based, the tick about to run) belongs to."""
        if tick < self.close_end:
            return Phase.CLOSE
        if tick < self.settle_end:
            return Phase.SETTLE
        if tick < self.lift_end:
            return Phase.LIFT
        if tick < self.hold_end:
            return Phase.HOLD
        if tick < self.disturb_end:
            return Phase.DISTURB
        return Phase.DONE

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

    def ticks(self, *, inner: bool) -> tuple[tuple[str, float, float, bool], ...]:
        """(phase, finger command, lift target, object floating) of every tick up to the end of the hold."""
        return _tick_table(self, inner)


@functools.lru_cache(maxsize=64)
def _tick_table(schedule: Schedule, inner: bool) -> tuple[tuple[str, float, float, bool], ...]:
    # Computed once per schedule: the trial's hot loop only indexes it.
    return tuple(
        (schedule.phase(t), schedule.finger_ctrl(t, inner=inner), schedule.lift_target_m(t), schedule.gravity_compensated(t))
        for t in range(schedule.hold_end)
    )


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
    disturbance_passed: bool | None = None
    """Disturbance test: True when no push moved the object more than fall_distance_m; None = not run."""
    disturbance_failed: tuple[str, ...] | None = None
    """The push directions (DISTURB_DIRECTIONS) that failed, e.g. ("+x", "-z")."""
    disturbance_drift_m: tuple[float, ...] | None = None
    """Largest centre-of-mass displacement in the gripper during each push, in DISTURB_DIRECTIONS order."""

    @property
    def is_grasp(self) -> bool:
        """True for the outcomes that make grasps.xml (good and discovery)."""
        return self.outcome in (Outcome.GOOD, Outcome.DISCOVERY)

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
        if self.disturbance_passed is not None:  # only when the test ran: plain results stay as they were
            out["disturbance_passed"] = self.disturbance_passed
            out["disturbance_failed"] = list(self.disturbance_failed or ())
            if self.disturbance_drift_m is not None:
                # null for a push that blew up numerically (JSON has no inf)
                out["disturbance_drift_m"] = {
                    d: (v if math.isfinite(v) else None) for d, v in zip(DISTURB_DIRECTIONS, self.disturbance_drift_m)
                }
        return out

    @staticmethod
    def from_dict(record: dict[str, Any]) -> "TrialResult":
        """Inverse of `to_dict` (for resumed runs and loaded run folders)."""
        settled = record.get("settled_gripper_T_object")
        fields = {k: record[k] for k in _RESULT_FIELDS if k in record}
        if record.get("disturbance_passed") is not None:
            fields["disturbance_passed"] = bool(record["disturbance_passed"])
            fields["disturbance_failed"] = tuple(str(d) for d in record.get("disturbance_failed") or ())
            drift = record.get("disturbance_drift_m")
            if isinstance(drift, dict):
                fields["disturbance_drift_m"] = tuple(
                    math.inf if drift.get(d) is None else float(drift[d]) for d in DISTURB_DIRECTIONS
                )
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
    phase: str = Phase.PLACE
    tick_table: tuple[tuple[str, float, float, bool], ...] = ()
    """schedule.ticks() for this trial's mode (looked up once, indexed every tick)."""
    weight_n: float = 0.0
    """m·g of the object in this trial (follows a perturbed mass)."""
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
    held: "_HoldEnd | None" = None
    """Set when the hold ended as a grasp and the disturbance pushes follow: the result of the hold."""
    disturb_failed: list[str] = field(default_factory=list)
    disturb_drift_m: list[float] = field(default_factory=list)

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


@dataclass(eq=False)
class _HoldEnd:
    """The trial as it stood at the end of the hold (what its result reports), and the state to push from."""

    outcome: str
    reason: str
    settled_gripper_T_object: Pose
    end_time_s: float
    object_z_m: float
    saved: np.ndarray
    """MjData integration state (without the time) at the end of the hold; each push starts from it."""
    com_m: np.ndarray
    """Object centre of mass in g_ref at the end of the hold."""
    world_R_gripper: np.ndarray
    push_warnings: int = 0
    """Bad-qacc warnings counted when the current push began."""


def start_trial(
    scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None, disturb: bool | None = None
) -> TrialState:
    """Place the object at the candidate pose and run the penetration pre-check (no stepping).

    `disturb` turns the disturbance test on or off for this trial (default: `trial.disturb`)."""
    begin = time.perf_counter()
    data = data if data is not None else scene.new_data()
    inner = candidate.mode == "inner"
    scene.place_object(data, candidate.gripper_T_object, closed=inner)
    schedule = Schedule.from_scene(scene, disturb=disturb)
    state = TrialState(scene=scene, candidate=candidate, data=data, schedule=schedule)
    state.tick_table = schedule.ticks(inner=candidate.mode == "inner")
    state.weight_n = scene.object_weight_n
    state.records = np.zeros((schedule.hold_end + 2, 8))
    state.start_object_z_m = float(data.qpos[scene.object_qpos.start + 2])
    depth = max_penetration_m(scene, data)
    if depth > scene.config.trial.max_penetration_m:
        _finish(state, Outcome.COLLISION, f"initial penetration {depth * 1e3:.1f} mm > {scene.config.trial.max_penetration_m * 1e3:.1f} mm")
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
    """Whether each finger (its body subtree) touches the object, from the fingers' contact sensors."""
    sensordata = data.sensordata
    first, second = scene.finger_contact_adr
    return bool(sensordata[first] > 0), bool(sensordata[second] > 0)


def step_trial(state: TrialState) -> TrialState:
    """Advance the trial by one tick (controls, physics, recording, checks). No-op once done."""
    if state.done:
        return state
    if state.held is not None:
        return _step_disturbance(state)
    begin = time.perf_counter()
    scene, data, schedule, tick = state.scene, state.data, state.schedule, state.tick
    model = scene.model
    state.phase, finger, lift, floating = state.tick_table[tick]
    ctrl = data.ctrl
    ctrl[scene.finger_actuator] = finger
    ctrl[scene.lift_actuator] = lift
    data.xfrc_applied[scene.object_body, 2] = state.weight_n if floating else 0.0
    if state.record_start_tick is None:
        # Step singly until both fingers touch: a light part can turn within one tick, and motion after
        # first two-finger contact counts against the grasp.
        sensordata = data.sensordata
        first, second = scene.finger_contact_adr
        for done_steps in range(1, schedule.steps_per_tick + 1):
            mujoco.mj_step(model, data)
            if sensordata[first] > 0 and sensordata[second] > 0:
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

    warnings = data.warning.number  # MuJoCo flags (and resets on) NaN/huge qpos, qvel and qacc itself
    if warnings[_BAD_QPOS] or warnings[_BAD_QVEL] or warnings[_BAD_QACC]:
        return _finish(state, Outcome.UNSTABLE, f"numerical instability at t={data.time:.3f} s ({state.phase})")
    if state.record_start_tick is None:
        if tick >= schedule.close_end:
            return _finish(state, Outcome.NO_CONTACT, _no_contact_reason(touching_fingers(scene, data)))
    else:
        drift = _record(state)
        if drift > scene.config.trial.fall_distance_m:
            return _finish(state, Outcome.FALL, f"object moved {drift * 1e3:.0f} mm in the gripper at t={data.time:.2f} s ({state.phase})")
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
    if state.schedule.disturb_ticks > 0 and outcome in (Outcome.GOOD, Outcome.DISCOVERY):
        _begin_disturbance(state, outcome, reason)
        return
    _finish(state, outcome, reason)


def _begin_disturbance(state: TrialState, outcome: str, reason: str) -> None:
    """Keep the result of the hold and the state to push from; the pushes follow tick by tick."""
    scene, data = state.scene, state.data
    saved = np.empty(mujoco.mj_stateSize(scene.model, _DISTURB_STATE))
    mujoco.mj_getState(scene.model, data, saved, _DISTURB_STATE)
    com, quat = np.empty(3), np.empty(4)
    scene.object_in_gripper(data, com, quat)
    state.held = _HoldEnd(
        outcome=outcome,
        reason=reason,
        settled_gripper_T_object=state.gripper_T_object(),
        end_time_s=float(data.time),
        object_z_m=float(data.qpos[scene.object_qpos.start + 2]),
        saved=saved,
        com_m=com,
        world_R_gripper=data.xmat[scene.g_ref_body].reshape(3, 3).copy(),
    )
    state.disturb_drift_m = [0.0] * len(DISTURB_DIRECTIONS)


def _step_disturbance(state: TrialState) -> TrialState:
    """One tick of the disturbance pushes (part of `step_trial`)."""
    begin = time.perf_counter()
    scene, data, schedule, held = state.scene, state.data, state.schedule, state.held
    model, tick = scene.model, state.tick
    direction = schedule.disturb_direction(tick)
    badqacc = data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
    if (tick - schedule.hold_end) % schedule.disturb_ticks == 0:
        mujoco.mj_setState(model, data, held.saved, _DISTURB_STATE)  # every push starts from the end of the hold
        held.push_warnings = badqacc.number
    state.phase = Phase.DISTURB
    data.ctrl[scene.finger_actuator] = schedule.finger_ctrl(tick, inner=state.inner)
    data.ctrl[scene.lift_actuator] = schedule.lift_target_m(tick)
    force_n = schedule.disturb_force_mg * scene.object_weight_n
    data.xfrc_applied[scene.object_body, :3] = force_n * (held.world_R_gripper @ _DISTURB_AXES[direction])
    data.xfrc_applied[scene.object_body, 3:] = 0.0
    mujoco.mj_step(model, data, nstep=schedule.steps_per_tick)
    state.steps += schedule.steps_per_tick
    state.tick = tick = tick + 1

    failed = False
    if badqacc.number > held.push_warnings or not np.isfinite(data.qpos).all():
        failed = True
        state.disturb_drift_m[direction] = math.inf
    else:
        com, quat = np.empty(3), np.empty(4)
        scene.object_in_gripper(data, com, quat)
        drift = mujoco.mju_dist3(com, held.com_m)
        state.disturb_drift_m[direction] = max(state.disturb_drift_m[direction], drift)
        failed = drift > scene.config.trial.fall_distance_m
    if failed:
        state.disturb_failed.append(DISTURB_DIRECTIONS[direction])
        state.tick = tick = schedule.hold_end + (direction + 1) * schedule.disturb_ticks  # on to the next push
    if tick >= schedule.disturb_end:
        data.xfrc_applied[scene.object_body] = 0.0
        _finish(state, held.outcome, held.reason)  # the hold's outcome and reason, whatever the pushes did
    state.wall_time_s += time.perf_counter() - begin
    return state


def _finish(state: TrialState, outcome: str, reason: str) -> TrialState:
    state.outcome = outcome
    state.reason = reason
    state.phase = Phase.DONE
    return state


def trial_result(state: TrialState) -> TrialResult:
    """The result of a finished trial."""
    if not state.done:
        raise RuntimeError("trial_result() needs a finished trial; call step_trial until state.done")
    full, second = state.full_score, state.second_half_score
    scored = full is not None and state.outcome in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD)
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
            state.gripper_T_object() if state.outcome not in (Outcome.COLLISION, Outcome.UNSTABLE) else None
        ),
        contact_time_s=contact_time,
        end_time_s=float(state.data.time),
        lift_m=float(state.data.qpos[state.scene.object_qpos.start + 2]) - state.start_object_z_m,
        max_drift_m=state.max_drift_m,
        steps=state.steps,
        wall_time_s=state.wall_time_s,
    )
    held = state.held
    if held is None:
        return result
    # The disturbance test ran: the result is the hold's, plus what the pushes found.
    return dataclasses.replace(
        result,
        settled_gripper_T_object=held.settled_gripper_T_object,
        end_time_s=held.end_time_s,
        lift_m=held.object_z_m - state.start_object_z_m,
        disturbance_passed=not state.disturb_failed,
        disturbance_failed=tuple(d for d in DISTURB_DIRECTIONS if d in state.disturb_failed),
        disturbance_drift_m=tuple(state.disturb_drift_m),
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
