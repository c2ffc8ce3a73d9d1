"""The parametric gripper meets the standard form (docs/design.md §3), checked in simulation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspstudio.core.config import Config
from graspstudio.core.errors import GripperError
from graspstudio.core.grippers import ParallelJawGripper, ParallelJawParams, load_gripper
from graspstudio.core.grippers.base import FINGER_ACTUATOR, G_REF, LIFT_ACTUATOR, LIFT_JOINT
from graspstudio.core.sim.scene import apply_physics_options


def _settled(gripper, ctrl: float):
    spec = gripper.build_spec()
    apply_physics_options(spec, Config().physics)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.ctrl[model.actuator(FINGER_ACTUATOR).id] = ctrl
    mujoco.mj_step(model, data, nstep=500)
    return model, data


def test_standard_parts_are_present():
    model = ParallelJawGripper().build_spec().compile()
    assert model.body(G_REF).id > 0
    assert np.allclose(model.actuator(FINGER_ACTUATOR).ctrlrange, [0.0, 255.0])
    assert np.allclose(model.joint(LIFT_JOINT).range, [0.0, 0.10])
    assert model.actuator(LIFT_ACTUATOR).trnid[0] == model.joint(LIFT_JOINT).id


def test_closed_fingertips_meet_at_the_origin():
    model, data = _settled(ParallelJawGripper(), 255.0)
    midpoint = 0.5 * (data.site("right_fingertip").xpos + data.site("left_fingertip").xpos)
    assert np.linalg.norm(midpoint) < 1e-3
    assert np.linalg.norm(data.site("right_fingertip").xpos - data.site("left_fingertip").xpos) < 1e-3


@pytest.mark.parametrize("opening_m", [0.085, 0.05])
def test_ctrl_zero_gives_the_maximum_opening(opening_m):
    model, data = _settled(ParallelJawGripper(ParallelJawParams(max_opening_m=opening_m)), 0.0)
    opening = np.linalg.norm(data.site("right_fingertip").xpos - data.site("left_fingertip").xpos)
    assert abs(opening - opening_m) < 1e-3


def test_approach_points_down_at_rest():
    model, data = _settled(ParallelJawGripper(), 0.0)
    world_R_gripper = data.body(G_REF).xmat.reshape(3, 3)
    assert np.allclose(world_R_gripper[:, 2], [0, 0, -1], atol=1e-9)  # approach = world -z
    assert np.allclose(world_R_gripper[:, 0], [1, 0, 0], atol=1e-9)  # closing axis = world x
    assert np.allclose(data.body(G_REF).xpos, 0.0, atol=1e-9)


def test_lift_actuator_raises_the_gripper_10_cm():
    spec = ParallelJawGripper().build_spec()
    apply_physics_options(spec, Config().physics)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.ctrl[model.actuator(LIFT_ACTUATOR).id] = 0.10
    mujoco.mj_step(model, data, nstep=1000)
    assert abs(data.body(G_REF).xpos[2] - 0.10) < 1e-3


def test_gripper_from_toml(tmp_path):
    path = tmp_path / "narrow.toml"
    path.write_text('type = "parallel_jaw"\nname = "narrow"\nmax_opening_m = 0.04\ngrip_force_n = 10\n')
    gripper = load_gripper(str(path))
    assert gripper.name == "narrow"
    assert gripper.finger_geometry.max_opening_m == 0.04


def test_unknown_gripper_lists_the_known_ones():
    with pytest.raises(GripperError, match="parallel_jaw"):
        load_gripper("no_such_gripper")


def test_bad_gripper_parameter_is_named(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('type = "parallel_jaw"\nfinger_lenght_m = 0.04\n')
    with pytest.raises(GripperError, match="finger_lenght_m"):
        load_gripper(str(path))
