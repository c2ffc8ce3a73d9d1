"""Engine floors and paths of the stages after validation: robustness re-trials and disturbance pushes.

Each stage's floor is its trials' physics with no Python per step: `mujoco.rollout` (one thread) from the
same initial states (under the same perturbation) with the same per-step controls, each trial for as
many steps as it took. `overhead = stage wall × workers / floor`.

Each stage is also timed as a `mujoco.rollout` batch with as many threads as workers, every trial full
length (an open-loop rollout cannot stop a trial whose object fell), against the process workers (what
the pipeline runs, early exits included): the cost a batched path would have.
"""

from __future__ import annotations

import copy
import statistics
import time
from typing import Any, Callable, Sequence

import mujoco
import numpy as np
from mujoco import rollout

from graspstudio.core.bench.floor import trial_controls
from graspstudio.core.config import RobustnessConfig
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor
from graspstudio.core.run.retrials import draw_retrial, retrial_base
from graspstudio.core.sim.perturbation import TrialRequest, perturbed
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.schedule import Schedule
from graspstudio.core.sim.trial import trial_schedule
from graspstudio.core.vocabulary import DISTURB_AXES, Candidate, TrialResult

Log = Callable[[str], None]
PATH = "process"
"""The path both stages take in the pipeline: the process workers through `run_trial`. The only path that
gives the stepping function's results: a rollout batch steps open loop, so it cannot stop a trial at its
outcome, detect contact onset within a tick or reset a push at a failure. `rollout_over_process` says
what a batch would cost against it (> 1: the workers are faster even before those differences)."""
_ROLLOUT_CHUNK = 100
"""Requests per rollout batch in `rollout_requests_s` (it returns every step's state: about 50 MB per 100)."""
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED


def _initial_state(scene: Scene, data: mujoco.MjData, candidate: Candidate) -> np.ndarray:
    scene.place_object(data, candidate.gripper_T_object, closed=candidate.mode == "inner")
    state = np.zeros(mujoco.mj_stateSize(scene.model, _STATE))
    mujoco.mj_getState(scene.model, data, state, _STATE)
    return state


def push_controls(scene: Scene, steps: int, *, force_world_n: np.ndarray, inner: bool) -> np.ndarray:
    """Per-step controls of one push as `push_tick` applies them: fingers closed, lifted, the push force on."""
    schedule = Schedule.from_scene(scene, disturb=True)
    controls = np.zeros((steps, mujoco.mj_stateSize(scene.model, _CONTROL)))
    controls[:, scene.finger_actuator] = schedule.finger_ctrl(schedule.hold_end, inner=inner)
    controls[:, scene.lift_actuator] = schedule.lift_target_m(schedule.hold_end)
    xfrc = scene.model.nu + 6 * scene.object_body
    controls[:, xfrc : xfrc + 3] = force_world_n
    return controls


def push_forces_n(scene: Scene, model: mujoco.MjModel, data: mujoco.MjData, held: np.ndarray) -> list[np.ndarray]:
    """World force of each push direction from a held state (the gripper's orientation there, the
    perturbed object's weight: call it under the request's perturbation)."""
    mujoco.mj_setState(model, data, held, _STATE)
    mujoco.mj_kinematics(model, data)
    world_R_gripper = data.xmat[scene.g_ref_body].reshape(3, 3).copy()
    force_n = scene.object_weight_n * Schedule.from_scene(scene, disturb=True).disturb_force_mg
    return [force_n * (world_R_gripper @ np.asarray(axis)) for axis in DISTURB_AXES]


def request_floor_s(
    scene: Scene,
    requests: Sequence[TrialRequest],
    results: Sequence[TrialResult],
    *,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Seconds one rollout thread takes for these requests' steps (each under its perturbation; pushes
    replayed as six pushes from the end of the hold sharing the push steps the trial took). With
    `clock=time.thread_time`, CPU seconds."""
    data = scene.new_data()
    schedule = Schedule.from_scene(scene, disturb=True)
    hold_steps = schedule.hold_end * schedule.steps_per_tick
    total = 0.0
    for request, result in zip(requests, results, strict=True):
        if result.steps == 0:
            continue
        with perturbed(scene, request.perturbation):
            model = scene.model
            initial = _initial_state(scene, data, request.candidate)
            trial_steps = min(result.steps, hold_steps)
            controls = trial_controls(scene, request.candidate, trial_steps)
            begin = clock()
            states, _ = rollout.rollout(model, data, initial[None], controls[None], control_spec=_CONTROL)
            total += clock() - begin
            push_steps = result.steps - trial_steps
            if push_steps <= 0:
                continue
            held = states[0, -1]
            forces = push_forces_n(scene, model, data, held)
            inner = request.candidate.mode == "inner"
            for force, steps in zip(forces, np.array_split(np.arange(push_steps), len(forces)), strict=True):
                if not len(steps):
                    continue
                controls = push_controls(scene, len(steps), force_world_n=force, inner=inner)
                begin = clock()
                rollout.rollout(model, data, held[None], controls[None], control_spec=_CONTROL)
                total += clock() - begin
    return total


def rollout_requests_s(scene: Scene, requests: Sequence[TrialRequest], *, threads: int, disturb: bool) -> float:
    """Seconds a `mujoco.rollout` batch with `threads` threads takes for these requests at full length (one
    perturbed model copy per request): every trial to the end of the hold, then, where the trial has
    pushes (`disturb`, or the default protocol), its six pushes at full length, each from its held state
    with the fingers closed and the push force on, as `push_tick` runs them."""
    schedule = trial_schedule(scene, disturb=disturb)
    hold_steps = schedule.hold_end * schedule.steps_per_tick
    push_steps = schedule.disturb_ticks * schedule.steps_per_tick
    datas = [mujoco.MjData(scene.model) for _ in range(threads)]
    data = scene.new_data()
    total = 0.0
    for first in range(0, len(requests), _ROLLOUT_CHUNK):  # chunks: rollout keeps every step's state
        chunk = requests[first : first + _ROLLOUT_CHUNK]
        models, initial, controls = [], [], []
        for request in chunk:
            with perturbed(scene, request.perturbation):  # the controls' weight compensation is the perturbed one
                models.append(copy.copy(scene.model))
                initial.append(_initial_state(scene, data, request.candidate))
                controls.append(trial_controls(scene, request.candidate, hold_steps))
        begin = time.perf_counter()
        states, _ = rollout.rollout(models, datas, np.array(initial), np.array(controls), control_spec=_CONTROL)
        total += time.perf_counter() - begin
        if not push_steps:
            continue
        push_models, held, pushes = [], [], []
        for request, model, trajectory in zip(chunk, models, states, strict=True):
            with perturbed(scene, request.perturbation):
                forces = push_forces_n(scene, model, data, trajectory[-1])
            inner = request.candidate.mode == "inner"
            for force in forces:
                push_models.append(model)
                held.append(trajectory[-1])
                pushes.append(push_controls(scene, push_steps, force_world_n=force, inner=inner))
        begin = time.perf_counter()
        rollout.rollout(push_models, datas, np.array(held), np.array(pushes), control_spec=_CONTROL)
        total += time.perf_counter() - begin
    return total


def _timed(executor_factory: Callable[[], Any], spec: SceneSpec, requests: Sequence[TrialRequest], workers: int):
    """(wall s, results in request order) through the pipeline's executor, its pool warm."""
    with executor_factory() as executor:
        if workers > 1:
            list(executor.run_requests(spec, requests[: 2 * workers]))  # spawn, import, compile
        begin = time.perf_counter()
        by_key = dict(executor.run_requests(spec, requests))
        wall = time.perf_counter() - begin
    return wall, [by_key[r.key] for r in requests]


def bench_stages(
    spec: SceneSpec,
    scene: Scene,
    candidates: Sequence[Candidate],
    results: Sequence[TrialResult],
    *,
    workers: int,
    repeats: int,
    trials: int,
    log: Log,
) -> dict[str, Any]:
    """Re-trials (K = `trials` per grasp) and disturbance pushes of the validated grasps: wall through the
    process workers and through a rollout batch, the engine floor, overhead and the path kept."""
    noise = RobustnessConfig(trials=trials)
    bases = [b for c, r in zip(candidates, results, strict=True) if (b := retrial_base(c, r)) is not None]
    stages = {
        "retrials": [draw_retrial(b, k, noise).request() for b in bases for k in range(trials)],
        "pushes": [
            TrialRequest(key=(c.id, "disturb"), candidate=c, disturb=True)
            for c, r in zip(candidates, results, strict=True)
            if r.is_grasp
        ],
    }
    nominal = [(TrialRequest(key=c.id, candidate=c), r) for c, r in zip(candidates, results, strict=True) if r.is_grasp]
    out: dict[str, Any] = {"grasps": len(bases), "trials_per_grasp": trials}
    for name, requests in stages.items():
        if not requests:
            continue
        disturb = name == "pushes"
        factory = SerialExecutor if workers == 1 else (lambda: ProcessExecutor(workers))
        walls, stage_results = [], []
        for _ in range(repeats):
            wall, stage_results = _timed(factory, spec, requests, workers)
            walls.append(wall)
        wall = statistics.median(walls)
        floor = request_floor_s(scene, requests, stage_results)
        # CPU seconds of the stepping function in this process against the floor's: the Python per tick,
        # without the scheduling noise of a shared machine (wall × workers / floor has it all).
        floor_cpu = request_floor_s(scene, requests, stage_results, clock=time.thread_time)
        begin = time.thread_time()
        list(SerialExecutor(scene).run_requests(spec, requests))
        serial_cpu = time.thread_time() - begin
        plain_floor = 0.0
        if disturb:  # the pushes' own floor: the re-run's floor less that of the trial up to the hold
            plain_floor = request_floor_s(scene, [q for q, _ in nominal], [r for _, r in nominal])
        batch = statistics.median(
            rollout_requests_s(scene, requests, threads=workers, disturb=disturb) for _ in range(repeats)
        )
        steps = sum(r.steps for r in stage_results)
        full = len(requests) * trial_schedule(scene, disturb=disturb).disturb_end * scene_steps_per_tick(scene)
        entry = {
            "requests": len(requests),
            "process_wall_s": wall,
            "rollout_threads_wall_s": batch,
            "engine_floor_s": floor,
            "push_floor_s": floor - plain_floor if disturb else None,
            "overhead": wall * workers / floor if floor else None,
            "cpu_overhead": serial_cpu / floor_cpu if floor_cpu else None,
            "steps": steps,
            "full_length_fraction": steps / full if full else None,
            "rollout_over_process": batch / wall if wall else None,
            "path": PATH,
        }
        out[name] = entry
        log(
            f"    {name:>8}: {len(requests)} trials, process {wall:.2f} s, rollout x{workers} full length {batch:.2f} s, "
            f"floor {floor:.2f} s, overhead {entry['overhead'] or float('nan'):.2f} (CPU {entry['cpu_overhead'] or float('nan'):.2f}), "
            f"{100 * (entry['full_length_fraction'] or 0):.0f}% of full length; path {PATH}"
        )
    return out


def scene_steps_per_tick(scene: Scene) -> int:
    """Physics steps per control tick of the scene's schedule."""
    return Schedule.from_scene(scene).steps_per_tick
