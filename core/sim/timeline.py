"""A trial's timeline: the trial computed once through the one stepping function, its state kept per tick.

`record_timeline` runs `start_trial` / `step_trial` (the same calls as `run_trial`, so the same result)
and after the placement and after every tick copies what a viewer or a debugger needs, in plain numpy:
every body's pose (exactly `MjData.xpos` / `xquat` as the trial left them), `qpos`, the actuators'
controls and forces, the finger opening, the gripper/object contacts with their forces
(`mj_contactForce`, in world axes, on the object) and normals, the grip force of each finger, the
object's drift, speed and angular speed in the gripper, the running score and the phase.

Row k is the state after k ticks (row 0: placed, before any step). A viewer seeks by showing a row;
nothing is simulated again.

With `label=True` the timeline also holds the candidate's label as a batch gives it: `label.revalidate`
(the same code the executors run) re-runs a `default`-protocol discovery from its settled pose; the
re-run itself is not kept. `Timeline.result` stays the result of the trial played.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from graspstudio.core.sim.label import revalidate
from graspstudio.core.sim.perturbation import IDENTITY, Perturbation, perturbed
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.schedule import Schedule
from graspstudio.core.sim.score import score_motion
from graspstudio.core.sim.trial import start_trial, step_trial, trial_result
from graspstudio.core.transforms import quat_angle
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Candidate, Phase, TrialResult


@dataclass(frozen=True, eq=False)
class Timeline:
    """Per-tick states of one trial (n rows: the placement, then one per tick) and its result."""

    candidate: Candidate
    result: TrialResult
    perturbation: Perturbation
    schedule: Schedule
    times_s: np.ndarray
    """(n,) simulated time of each row."""
    phases: tuple[str, ...]
    """(n,) the phase of the tick that led to each row (row 0: place)."""
    push: np.ndarray
    """(n,) index into DISTURB_DIRECTIONS of the push a row belongs to (-1: not a push)."""
    xpos: np.ndarray
    """(n, nbody, 3) world positions of every body."""
    xquat: np.ndarray
    """(n, nbody, 4) world orientations (wxyz) of every body."""
    qpos: np.ndarray
    """(n, nq)."""
    ctrl: np.ndarray
    """(n, nu) actuator controls."""
    actuator_force: np.ndarray
    """(n, nu) actuator forces (N or N·m)."""
    finger_opening_m: np.ndarray
    """(n,) finger opening, mapped linearly between the settled open and closed gripper joint values."""
    contact_start: np.ndarray
    """(n + 1,) row k's contacts are contact_*[contact_start[k]:contact_start[k + 1]]."""
    contact_pos: np.ndarray
    """(m, 3) world position of each gripper/object contact."""
    contact_normal: np.ndarray
    """(m, 3) unit contact normal, pointing into the object."""
    contact_force_n: np.ndarray
    """(m, 3) contact force on the object, world axes (normal and friction)."""
    contact_finger: np.ndarray
    """(m,) which finger the contact belongs to (0, 1; -1: another gripper body)."""
    grip_force_n: np.ndarray
    """(n, 2) sum of the normal contact forces of each finger on the object."""
    drift_m: np.ndarray
    """(n,) object centre of mass displacement in the gripper since two-finger contact (nan before)."""
    drift_rad: np.ndarray
    """(n,) object rotation in the gripper since two-finger contact (nan before)."""
    speed_m_s: np.ndarray
    """(n,) object speed in the gripper over the last tick (nan before contact)."""
    angular_speed_rad_s: np.ndarray
    """(n,) object angular speed in the gripper over the last tick (nan before contact)."""
    running_score: np.ndarray
    """(n,) the trial's score of the records so far (nan until there are two)."""
    actuator_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    label: TrialResult | None = None
    """The candidate's label (record_timeline(label=True)): `result` re-validated as a batch labels it."""

    @property
    def labelled_result(self) -> TrialResult:
        """The label when it was asked for, else the result of the trial played."""
        return self.result if self.label is None else self.label

    @property
    def num_ticks(self) -> int:
        """Rows minus one: the ticks the trial ran."""
        return len(self.times_s) - 1

    @property
    def tick_s(self) -> float:
        """Simulated seconds per tick."""
        return self.schedule.tick_s

    def contacts(self, tick: int) -> slice:
        """The contact rows of tick `tick`."""
        return slice(int(self.contact_start[tick]), int(self.contact_start[tick + 1]))

    def phase_bands(self) -> list[tuple[str, int, int]]:
        """(phase, first row, last row) of each run of equal phases; pushes are named by direction."""
        labels = [
            f"{Phase.DISTURB} {DISTURB_DIRECTIONS[p]}" if p >= 0 else str(phase)
            for phase, p in zip(self.phases, self.push, strict=True)
        ]
        bands: list[tuple[str, int, int]] = []
        start = 0
        for k in range(1, len(labels) + 1):
            if k == len(labels) or labels[k] != labels[start]:
                bands.append((labels[start], start, k - 1))
                start = k
        return bands

    def nearest_tick(self, time_s: float) -> int:
        """The row whose time is nearest `time_s` (a time read off a slider, rounded by the page)."""
        return int(np.abs(self.times_s - time_s).argmin())

    def tick_at(self, time_s: float) -> int:
        """The last row at or before `time_s`."""
        return int(np.clip(np.searchsorted(self.times_s, time_s + 1e-9, side="right") - 1, 0, self.num_ticks))


def finger_of_body(scene: Scene) -> np.ndarray:
    """(nbody,) the finger (0, 1) whose subtree each body is in, -1 for the others."""
    model = scene.model
    out = np.full(model.nbody, -1, dtype=np.int64)
    finger_ids = [model.body(name).id for name in scene.gripper.finger_bodies]
    for body in range(model.nbody):
        b = body
        while b > 0:
            if b in finger_ids:
                out[body] = finger_ids.index(b)
                break
            b = int(model.body_parentid[b])
    return out


def finger_opening_m(scene: Scene, qpos: np.ndarray) -> np.ndarray:
    """Finger opening of each qpos row: the gripper joints' position between the settled closed (0) and
    open (max opening) values, averaged over the joints that move (exact for slide joints)."""
    closed, opened = np.asarray(scene.qpos_closed, float), np.asarray(scene.qpos_open, float)
    span = opened - closed
    moving = np.abs(span) > 1e-9
    if not moving.any():
        return np.zeros(len(qpos))
    q = np.asarray(qpos, float)[:, scene.gripper_qpos][:, moving]
    fraction = np.mean((q - closed[moving]) / span[moving], axis=1)
    return float(scene.gripper.finger_geometry.max_opening_m) * fraction


def record_timeline(
    scene: Scene,
    candidate: Candidate,
    *,
    disturb: bool | None = None,
    perturbation: Perturbation = IDENTITY,
    label: bool = False,
) -> Timeline:
    """Run the trial once (start_trial / step_trial, under `perturbation`) and keep every tick's state;
    with `label`, also the candidate's label (label.revalidate, as a batch labels it)."""
    with perturbed(scene, perturbation):
        timeline = _record(scene, candidate, disturb=disturb, perturbation=perturbation)
        if label:
            timeline = dataclasses.replace(timeline, label=revalidate(scene, candidate, timeline.result))
    return timeline


def _record(scene: Scene, candidate: Candidate, *, disturb: bool | None, perturbation: Perturbation) -> Timeline:
    model = scene.model
    state = start_trial(scene, candidate, disturb=disturb)
    data = state.data
    finger_body = finger_of_body(scene)
    geom_finger = finger_body[model.geom_bodyid]
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("xpos", "xquat", "qpos", "ctrl", "force", "com", "quat")}
    times, phases, pushes, counts = [], [], [], []
    c_pos, c_normal, c_force, c_finger, grip = [], [], [], [], []
    record_counts = []
    wrench = np.zeros(6)

    def keep(phase: str, push: int) -> None:
        rows["xpos"].append(np.array(data.xpos))
        rows["xquat"].append(np.array(data.xquat))
        rows["qpos"].append(np.array(data.qpos))
        rows["ctrl"].append(np.array(data.ctrl))
        rows["force"].append(np.array(data.actuator_force))
        com, quat = np.empty(3), np.empty(4)
        scene.object_in_gripper(data, com, quat)
        rows["com"].append(com)
        rows["quat"].append(quat)
        times.append(float(data.time))
        phases.append(str(phase))
        pushes.append(push)
        record_counts.append(state.num_records)
        grip_row = np.zeros(2)
        n = 0
        for i in range(data.ncon):
            contact = data.contact[i]
            g1, g2 = int(contact.geom[0]), int(contact.geom[1])
            obj1, obj2 = bool(scene.geom_is_object[g1]), bool(scene.geom_is_object[g2])
            if obj1 == obj2:
                continue
            mujoco.mj_contactForce(model, data, i, wrench)
            frame = np.asarray(contact.frame).reshape(3, 3)
            # The force geom1 exerts on geom2 in world axes; on the object it is that, or its opposite.
            sign = 1.0 if obj2 else -1.0
            c_force.append(sign * (frame.T @ wrench[:3]))
            c_normal.append(sign * frame[0])
            c_pos.append(np.array(contact.pos))
            finger = int(geom_finger[g1 if obj2 else g2])
            c_finger.append(finger)
            if finger >= 0:
                grip_row[finger] += wrench[0]
            n += 1
        counts.append(n)
        grip.append(grip_row)

    keep(Phase.PLACE, -1)
    schedule = state.schedule
    while not state.done:
        tick = state.tick
        pushing = state.disturbance is not None
        push = schedule.disturb_direction(tick) if pushing else -1
        step_trial(state)
        keep(Phase.DISTURB if pushing else schedule.phase(tick), push)
    result = trial_result(state)
    times_s = np.array(times)
    com, quat = np.array(rows["com"]), np.array(rows["quat"])
    n = len(times_s)
    drift_m, drift_rad = np.full(n, np.nan), np.full(n, np.nan)
    speed, angular, running = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    if state.num_records:
        first_com, first_quat = state.records[0, 1:4], state.records[0, 4:8]
        started = np.array(record_counts) > 0
        drift_m[started] = np.linalg.norm(com[started] - first_com, axis=1)
        drift_rad[started] = quat_angle(quat[started], np.broadcast_to(first_quat, quat[started].shape))
        for k in np.flatnonzero(started)[1:]:
            dt = times_s[k] - times_s[k - 1]
            previous = (first_com, first_quat) if record_counts[k - 1] == 0 else (com[k - 1], quat[k - 1])
            speed[k] = np.linalg.norm(com[k] - previous[0]) / dt
            angular[k] = float(quat_angle(quat[k], previous[1])) / dt
        records = state.records
        config = scene.config.score
        for k in np.flatnonzero(np.array(record_counts) >= 2):
            r = records[: record_counts[k]]
            running[k] = score_motion(r[:, 0], r[:, 1:4], r[:, 4:8], config).score
    return Timeline(
        candidate=candidate,
        result=result,
        perturbation=perturbation,
        schedule=state.schedule,
        times_s=times_s,
        phases=tuple(phases),
        push=np.array(pushes, dtype=np.int64),
        xpos=np.array(rows["xpos"]),
        xquat=np.array(rows["xquat"]),
        qpos=np.array(rows["qpos"]),
        ctrl=np.array(rows["ctrl"]),
        actuator_force=np.array(rows["force"]),
        finger_opening_m=finger_opening_m(scene, np.array(rows["qpos"])),
        contact_start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        contact_pos=np.array(c_pos).reshape(-1, 3),
        contact_normal=np.array(c_normal).reshape(-1, 3),
        contact_force_n=np.array(c_force).reshape(-1, 3),
        contact_finger=np.array(c_finger, dtype=np.int64),
        grip_force_n=np.array(grip).reshape(-1, 2),
        drift_m=drift_m,
        drift_rad=drift_rad,
        speed_m_s=speed,
        angular_speed_rad_s=angular,
        running_score=running,
        actuator_names=tuple(model.actuator(i).name or f"actuator_{i}" for i in range(model.nu)),
        joint_names=tuple(model.joint(i).name or f"joint_{i}" for i in range(model.njnt)),
    )


def nice_number(value: float) -> float:
    """1, 2 or 5 times a power of ten, at least `value`."""
    if not np.isfinite(value) or value <= 0:
        return 1.0
    power = 10.0 ** np.floor(np.log10(value))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if factor * power >= value * (1 - 1e-12):
            return float(factor * power)
    return float(10.0 * power)


def force_scale_m_per_n(timeline: Timeline, object_size_m: float) -> tuple[float, float]:
    """(metres of arrow per newton, newtons a reference arrow of about half the object's size stands
    for): the largest contact force of the trial is drawn about as long as the object is wide."""
    forces = np.linalg.norm(timeline.contact_force_n, axis=1) if len(timeline.contact_force_n) else np.zeros(1)
    largest = float(np.max(forces)) if forces.size else 0.0
    reference_n = nice_number(max(largest, 1e-3) / 2.0)
    return 0.5 * object_size_m / reference_n, reference_n
