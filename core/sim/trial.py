"""The trial: the ONE stepping function that validates a candidate (docs/design.md §5).

`start_trial` places the object and runs the pre-checks; `step_trial` advances the trial by one tick
(`record_every_steps` physics steps: controls are set once per tick, the pose recorded once per tick;
see schedule.py). A batch calls `run_trial` (step to the end); the studio calls `step_trial` at
wall-clock pace; the recorder renders between ticks. All of them therefore compute the same result.

Optional disturbance test (`trial.disturb`, or `disturb=True`; disturbance.py): once a trial ends the
hold as `good` or `discovery`, the same stepping function goes on with six pushes on the object. The
trial's outcome, scores, settled pose, end time and lift stay those of the end of the hold, so turning
the test on changes no outcome; `disturbance_passed` / `disturbance_failed` / `disturbance_drift_m` are
added (and `steps`, `wall_time_s` include the pushes).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import Pose, quat_angle
from graspstudio.core.sim import rules as R
from graspstudio.core.sim.contact import check_protocol, pad_margins_m
from graspstudio.core.sim.disturbance import (
    DISTURB_DIRECTIONS,
    INSTABILITY_WARNINGS,
    DisturbanceTest,
    begin_disturbance,
    push_tick,
)
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.schedule import Schedule, TickControls
from graspstudio.core.sim.score import MotionScore, classify, score_motion
from graspstudio.core.vocabulary import Mode, Outcome, Phase, Protocol

_BAD_QPOS, _BAD_QVEL, _BAD_QACC = INSTABILITY_WARNINGS


@dataclass(eq=False)
class TrialState:
    """A trial in progress; `step_trial` advances it. Viewers may read it between ticks."""

    scene: Scene
    candidate: Candidate
    data: mujoco.MjData
    schedule: Schedule
    tick: int = 0
    phase: str = Phase.PLACE
    tick_table: tuple[TickControls, ...] = ()
    """schedule.ticks() for this trial's mode (looked up once, indexed every tick)."""
    weight_n: float = 0.0
    """m·g of the object in this trial (follows a perturbed mass)."""
    outcome: str | None = None
    reason: str = ""
    record_start_tick: int | None = None
    records: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    """One row per record: time, object centre of mass in g_ref (3), object orientation in g_ref (wxyz)."""
    num_records: int = 0
    first_com_m: list[float] = field(default_factory=list)
    """Centre of mass of the first record (plain floats): the drift of every later one is measured from it."""
    start_object_z_m: float = 0.0
    max_drift_m: float = 0.0
    full_score: MotionScore | None = None
    second_half_score: MotionScore | None = None
    steps: int = 0
    wall_time_s: float = 0.0
    disturbance: DisturbanceTest | None = None
    """Set when the hold ended as a grasp and the disturbance pushes follow: the result of the hold."""
    v2: bool = False
    """The `default` protocol: outcome rules v2 (rules.py) decide, pushes are part of the label."""
    peak_penetration_m: float = 0.0
    """Deepest gripper/object penetration seen at any tick so far."""
    penetration_ticks: int = 0
    """v2: ticks in a row with penetration above rules.sustained_penetration_m."""
    contact_loss_ticks: int = 0
    """v2: ticks in a row, after the lift started, with at most one finger on the object."""
    verdict: R.Verdict | None = None
    """v2: the structured reason of the outcome (rules.py)."""
    motion: R.HoldMotion | None = None
    pad_margins_m: tuple[float, float] | None = None
    runaway_m: float = math.inf
    """v2: drift at which the part has left the gripper (rules.runaway_drift_m, at least the part's size)."""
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


def start_trial(
    scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None, disturb: bool | None = None
) -> TrialState:
    """Place the object at the candidate pose and run the penetration pre-check (no stepping).

    `disturb` turns the disturbance test on or off for this trial (default: `trial.disturb`)."""
    begin = time.perf_counter()
    data = data if data is not None else scene.new_data()
    inner = candidate.mode == Mode.INNER
    scene.place_object(data, candidate.gripper_T_object, closed=inner)
    v2 = check_protocol(scene.config.trial.protocol) == Protocol.DEFAULT
    schedule = trial_schedule(scene, disturb=disturb)
    state = TrialState(scene=scene, candidate=candidate, data=data, schedule=schedule, v2=v2)
    state.tick_table = schedule.ticks(inner=inner)
    state.weight_n = scene.object_weight_n
    state.records = np.zeros((schedule.hold_end + 2, 8))
    state.start_object_z_m = float(data.qpos[scene.object_qpos.start + 2])
    state.runaway_m = max(scene.config.rules.runaway_drift_m, scene.object.size_m)
    state.warning_counts = data.warning.number
    depth = max_penetration_m(scene, data)
    if depth > scene.config.trial.max_penetration_m:
        _finish(
            state,
            Outcome.COLLISION,
            f"initial penetration {depth * 1e3:.1f} mm > {scene.config.trial.max_penetration_m * 1e3:.1f} mm",
            R.Verdict(Outcome.COLLISION, R.COLLISION, depth, scene.config.trial.max_penetration_m, 0.0, Phase.PLACE),
        )
    state.wall_time_s += time.perf_counter() - begin
    return state


def trial_schedule(scene: Scene, *, disturb: bool | None = None) -> Schedule:
    """The schedule a trial of this scene runs (`disturb` as in `start_trial`): under the `default`
    protocol the pushes are part of the label, always on."""
    v2 = check_protocol(scene.config.trial.protocol) == Protocol.DEFAULT
    return Schedule.from_scene(scene, disturb=True if v2 else disturb)


def max_penetration_m(scene: Scene, data: mujoco.MjData) -> float:
    """Deepest gripper/object penetration in the current contacts (0 if none), from the object's contact
    sensor (scene.add_object_sensors): valid after mj_forward or mj_step, as the contacts are."""
    return _depth_m(float(data.sensordata[scene.deepest_contact_adr]))


def _depth_m(deepest_contact_m: float) -> float:
    """Penetration depth of a contact distance (0 for none or a gap)."""
    return -deepest_contact_m if deepest_contact_m < 0.0 else 0.0


def touching_fingers(scene: Scene, data: mujoco.MjData) -> tuple[bool, bool]:
    """Whether each finger (its body subtree) touches the object, from the fingers' contact sensors."""
    first, second = _touching(scene, data.sensordata)
    return bool(first), bool(second)


def _touching(scene: Scene, readings: Sequence[float]) -> tuple[bool, bool]:
    """Each finger's contact sensor read from `readings` (sensordata, or a list of it): touching if > 0."""
    first, second = scene.finger_contact_adr
    return readings[first] > 0, readings[second] > 0


def step_trial(state: TrialState) -> TrialState:
    """Advance the trial by one tick (controls, physics, recording, checks). No-op once done."""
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
            if all(_touching(scene, sensordata)):
                mujoco.mj_kinematics(model, data)
                state.record_start_tick = tick
                onset_pose = _object_pose(scene, data)
                _record(state, onset_pose)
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
        return _finish(
            state,
            Outcome.UNSTABLE,
            f"numerical instability at t={data.time:.3f} s ({state.phase})",
            R.Verdict(Outcome.UNSTABLE, R.NUMERICS, time_s=float(data.time), phase=state.phase),
        )
    # One read of what MuJoCo's sensors computed in the last step (scene.add_object_sensors); a tick that
    # ended at contact onset has its kinematics refreshed since, so its pose is the onset record's.
    readings = data.sensordata.tolist()
    depth = _depth_m(readings[scene.deepest_contact_adr])
    state.peak_penetration_m = max(state.peak_penetration_m, depth)
    pose = onset_pose or readings[scene.object_pose_adr : scene.object_pose_adr + 7]
    if state.v2:
        return _step_checks_v2(state, depth, pose, readings)
    if state.record_start_tick is None:
        if tick >= schedule.close_end:
            return _finish(state, Outcome.NO_CONTACT, _no_contact_reason(touching_fingers(scene, data)))
    else:
        drift = _record(state, pose)
        if drift > scene.config.trial.fall_distance_m:
            return _finish(
                state,
                Outcome.FALL,
                f"object moved {drift * 1e3:.0f} mm in the gripper at t={data.time:.2f} s ({state.phase})",
            )
    if tick >= schedule.hold_end:
        _score(state)
    return state


def _step_checks_v2(state: TrialState, depth: float, pose: list[float], readings: list[float]) -> TrialState:
    """The per-tick checks of the `default` protocol (rules.py): penetration, fall, end of the hold
    (`pose`: the object's centre of mass and orientation in g_ref; `readings`: the tick's sensordata)."""
    scene, data, schedule, tick = state.scene, state.data, state.schedule, state.tick
    rules = scene.config.rules
    if depth > rules.max_penetration_m:
        now = float(data.time)
        verdict = R.Verdict(Outcome.UNSTABLE, R.PENETRATION, depth, rules.max_penetration_m, now, state.phase)
        return _finish(state, verdict.outcome, verdict.reason, verdict)
    state.penetration_ticks = state.penetration_ticks + 1 if depth > rules.sustained_penetration_m else 0
    if state.penetration_ticks * schedule.tick_s >= rules.sustained_penetration_s - 1e-9:
        verdict = R.Verdict(
            Outcome.UNSTABLE,
            R.SUSTAINED_PENETRATION,
            depth,
            rules.sustained_penetration_m,
            float(data.time),
            state.phase,
            detail=f"for {rules.sustained_penetration_s:.2f} s",
        )
        return _finish(state, verdict.outcome, verdict.reason, verdict)
    if state.record_start_tick is None:
        if tick >= schedule.close_end:
            reason = _no_contact_reason(touching_fingers(scene, data))
            verdict = R.Verdict(Outcome.NO_CONTACT, R.NO_CONTACT, time_s=float(data.time))
            return _finish(state, Outcome.NO_CONTACT, reason, verdict)
        return state
    drift = _record(state, pose)
    if drift > state.runaway_m:
        verdict = R.Verdict(Outcome.FALL, R.RUNAWAY, drift, state.runaway_m, float(data.time), state.phase)
        return _finish(state, verdict.outcome, verdict.reason, verdict)
    if tick > schedule.settle_end:
        # Contact lost while the lift starts and regained (a part drawn into the palm, re-seating) is no
        # fall; contact still lost at the end of the lift or in the hold is. A part dropped during the
        # lift is caught by the runaway drift or the lift rule.
        first, second = _touching(scene, readings)
        state.contact_loss_ticks = 0 if first and second else state.contact_loss_ticks + 1
        lost_s = state.contact_loss_ticks * schedule.tick_s
        if tick >= schedule.lift_end and lost_s >= rules.fall_contact_loss_s - 1e-9:
            verdict = R.Verdict(
                Outcome.FALL, R.CONTACT_LOSS, lost_s, rules.fall_contact_loss_s, float(data.time), state.phase
            )
            return _finish(state, verdict.outcome, verdict.reason, verdict)
    if tick == schedule.lift_end:
        rise = float(data.qpos[scene.object_qpos.start + 2]) - state.start_object_z_m
        needed = rules.min_lift_fraction * schedule.lift_height_m
        if rise < needed:
            verdict = R.Verdict(Outcome.FALL, R.LIFT, rise, needed, float(data.time), state.phase)
            return _finish(state, verdict.outcome, verdict.reason, verdict)
    if tick >= schedule.hold_end:
        _judge_hold_v2(state)
    return state


def _judge_hold_v2(state: TrialState) -> None:
    """End of the hold under v2: score (reported), motion, pad engagement, then the pushes."""
    scene, data, rules = state.scene, state.data, state.scene.config.rules
    config = scene.config.score
    times, positions, quats = state.times_s, state.positions_m, state.quats
    state.full_score = score_motion(times, positions, quats, config)
    half = len(positions) // 2
    state.second_half_score = score_motion(times[half:], positions[half:], quats[half:], config)
    state.motion = R.hold_motion(times, positions, quats, rules, lift_start_s=scene.config.trial.settle_end_s)
    approach = data.xmat[scene.g_ref_body].reshape(3, 3)[:, 2] if state.inner else None
    state.pad_margins_m = pad_margins_m(
        scene.model,
        data,
        scene.pad_geoms,
        scene.geom_is_object,
        approach_world=approach,
        surface_points_m=scene.surface_points_m,
        object_body=scene.object_body,
        engagement_depth_m=rules.pad_engagement_depth_m,
    )
    verdict = R.judge_hold(state.motion, state.pad_margins_m, rules, time_s=float(data.time), phase=Phase.HOLD)
    if verdict.outcome in (Outcome.GOOD, Outcome.DISCOVERY):
        state.verdict = verdict
        state.disturbance = begin_disturbance(
            scene,
            data,
            verdict.outcome,
            verdict.reason,
            fail_drift_m=rules.push_max_drift_m,
            fail_rotation_rad=math.radians(rules.push_max_rotation_deg),
        )
        return
    _finish(state, verdict.outcome, verdict.reason, verdict)


def _object_pose(scene: Scene, data: mujoco.MjData) -> list[float]:
    """The object's centre of mass and orientation (wxyz) in g_ref from the current kinematics."""
    com, quat = np.empty(3), np.empty(4)
    scene.object_in_gripper(data, com, quat)
    return [*com.tolist(), *quat.tolist()]


def _record(state: TrialState, pose: list[float]) -> float:
    """Append one record (time, then `pose`: centre of mass and orientation in g_ref); return the drift of
    the centre of mass since the first record."""
    count = state.num_records
    state.records[count] = (state.data.time, *pose)
    state.num_records = count + 1
    if count == 0:
        state.first_com_m = pose[:3]
    drift = math.dist(pose[:3], state.first_com_m)
    state.max_drift_m = max(state.max_drift_m, drift)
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
        state.disturbance = begin_disturbance(state.scene, state.data, outcome, reason)
        return
    _finish(state, outcome, reason)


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
        if state.v2:
            _judge_pushes_v2(state)
        else:
            _finish(state, test.outcome, test.reason)  # the hold's outcome and reason, whatever the pushes did
    state.wall_time_s += time.perf_counter() - begin
    return state


def _judge_pushes_v2(state: TrialState) -> None:
    """v2: after the six pushes, a grasp that failed any is `bad`; penetration during them counts too."""
    test, rules = state.disturbance, state.scene.config.rules
    now = float(state.data.time)
    if state.peak_penetration_m > rules.max_penetration_m:
        verdict = R.Verdict(
            Outcome.UNSTABLE, R.PENETRATION, state.peak_penetration_m, rules.max_penetration_m, now, Phase.DISTURB
        )
    else:
        failed = [d for d in DISTURB_DIRECTIONS if d in test.failed]
        verdict = R.judge_pushes(state.verdict, failed, test.drift_m, rules, time_s=now, phase=Phase.DISTURB)
    _finish(state, verdict.outcome, verdict.reason, verdict)


def _finish(state: TrialState, outcome: str, reason: str, verdict: R.Verdict | None = None) -> TrialState:
    state.outcome = outcome
    state.reason = reason
    state.phase = Phase.DONE
    if state.v2:
        state.verdict = verdict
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
