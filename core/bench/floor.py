"""The engine floor: `mujoco.rollout` (C, no Python per step) replaying the steps of trials, the figure every
overhead in the benchmark is measured against."""

from __future__ import annotations

import time
from typing import Callable, Sequence

import mujoco
import numpy as np
from mujoco import rollout

from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.schedule import Schedule
from graspstudio.core.vocabulary import Candidate, TrialResult


def trial_controls(scene: Scene, candidate: Candidate, steps: int) -> np.ndarray:
    """Per-step controls (ctrl, then xfrc_applied) of a trial, as the stepping function applies them."""
    model = scene.model
    schedule = Schedule.from_scene(scene)
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    controls = np.zeros((steps, mujoco.mj_stateSize(model, spec)))
    xfrc_z = model.nu + 6 * scene.object_body + 2
    inner = candidate.mode == "inner"
    for tick in range(-(-steps // schedule.steps_per_tick)):
        rows = slice(tick * schedule.steps_per_tick, (tick + 1) * schedule.steps_per_tick)
        controls[rows, scene.finger_actuator] = schedule.finger_ctrl(tick, inner=inner)
        controls[rows, scene.lift_actuator] = schedule.lift_target_m(tick)
        controls[rows, xfrc_z] = scene.object_weight_n if schedule.gravity_compensated(tick) else 0.0
    return controls


def engine_floor_s(
    scene: Scene,
    candidates: Sequence[Candidate],
    results: Sequence[TrialResult],
    *,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Seconds `mujoco.rollout` (one thread, no Python per step) takes for the same trials' steps
    (`clock=time.thread_time`: CPU seconds, what a machine shared with other work still measures)."""
    model, data = scene.model, scene.new_data()
    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    control_spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    initial = np.zeros(mujoco.mj_stateSize(model, state_spec))
    by_id = {c.id: c for c in candidates}
    total = 0.0
    for result in results:
        if result.steps == 0:
            continue
        candidate = by_id[result.candidate_id]
        scene.place_object(data, candidate.gripper_T_object, closed=candidate.mode == "inner")
        mujoco.mj_getState(model, data, initial, state_spec)
        controls = trial_controls(scene, candidate, result.steps)
        begin = clock()
        rollout.rollout(model, data, initial[None], controls[None], control_spec=control_spec, nstep=result.steps)
        total += clock() - begin
    return total


def rollout_batch_s(scene: Scene, candidates: Sequence[Candidate], *, threads: int) -> float:
    """Seconds a `mujoco.rollout` batch (C threads, open loop, no early stop) takes for full-length trials."""
    model = scene.model
    data = scene.new_data()
    schedule = Schedule.from_scene(scene)
    steps = schedule.hold_end * schedule.steps_per_tick
    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    control_spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    initial = np.zeros((len(candidates), mujoco.mj_stateSize(model, state_spec)))
    controls = np.zeros((len(candidates), steps, mujoco.mj_stateSize(model, control_spec)))
    for i, candidate in enumerate(candidates):
        scene.place_object(data, candidate.gripper_T_object, closed=candidate.mode == "inner")
        mujoco.mj_getState(model, data, initial[i], state_spec)
        controls[i] = trial_controls(scene, candidate, steps)
    datas = [scene.new_data() for _ in range(threads)]
    begin = time.perf_counter()
    rollout.rollout(model, datas, initial, controls, control_spec=control_spec, nstep=steps)
    return time.perf_counter() - begin
