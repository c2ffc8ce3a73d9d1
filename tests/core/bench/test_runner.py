"""The benchmark's engine floor replays exactly the physics of the stepping function."""

from __future__ import annotations

import mujoco
import numpy as np
from helpers import bar_candidate
from mujoco import rollout

from graspstudio.core.bench.floor import engine_floor_s, trial_controls
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial


def test_rollout_with_the_trial_controls_reproduces_the_trial(paper_bar_scene):
    # paper protocol: the floor replays the schedule's controls; the default protocol's pushes restore
    # the end-of-hold state six times, which a rollout does not (its floor is the same number of steps).
    bar_scene = paper_bar_scene
    candidate = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0)
    state = start_trial(bar_scene, candidate)
    model, data = bar_scene.model, bar_scene.new_data()
    bar_scene.place_object(data, candidate.gripper_T_object, closed=False)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, initial, spec)
    while not state.done:
        step_trial(state)
    controls = trial_controls(bar_scene, candidate, state.steps)
    states, _ = rollout.rollout(
        model,
        data,
        initial[None],
        controls[None],
        control_spec=mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED,
        nstep=state.steps,
    )
    final = np.zeros_like(initial)
    mujoco.mj_getState(model, state.data, final, spec)
    np.testing.assert_allclose(states[0, -1], final, atol=1e-9)


def test_engine_floor_times_every_step(bar_scene):
    candidates = [bar_candidate([0.0, 0.0, -0.015], id=0), bar_candidate([0.0425, 0.0, -0.015], id=1)]
    results = [run_trial(bar_scene, c) for c in candidates]
    assert results[1].steps == 0  # collision: nothing to replay
    assert engine_floor_s(bar_scene, candidates, results) > 0.0
