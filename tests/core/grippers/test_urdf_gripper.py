"""`type = "urdf"` grippers: a URDF copy of the parametric gripper behaves as the built-in one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import bar_candidate, bundled

from graspstudio.core.config import Config, ObjectConfig
from graspstudio.core.errors import GripperError
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper, load_gripper
from graspstudio.core.grippers.base import FINGER_ACTUATOR
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial

DATA = Path(__file__).parent / "data"
URDF_TOML = DATA / "parallel_jaw_urdf.toml"

# The bundled bar (60 x 20 x 20 mm, length along g_ref y) in the cases of tests/core/test_trial.py.
CASES = {
    "centred": bar_candidate([0.0, 0.0, -0.015]),
    "edge_2mm": bar_candidate([0.0, 0.038, 0.008]),
    "tilted_25": bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0),
    "through_finger": bar_candidate([0.0425, 0.0, -0.015]),
    "nothing_between": bar_candidate([0.0, 0.0, 0.05]),
    "offset_10mm": bar_candidate([0.0, 0.02, -0.01]),
}


@pytest.fixture(scope="module")
def urdf_gripper():
    return load_gripper(str(URDF_TOML))


def test_the_urdf_copy_has_the_builtin_geometry_and_actuator(urdf_gripper):
    builtin = ParallelJawGripper()
    for key, value in vars(builtin.finger_geometry).items():
        if key.startswith("palm"):
            continue  # the URDF palm is one box; the built-in's breadth differs by design of its builder
        assert getattr(urdf_gripper.finger_geometry, key) == pytest.approx(value, abs=1e-9), key
    ours = urdf_gripper.build_spec().compile().actuator(FINGER_ACTUATOR)
    theirs = builtin.build_spec().compile().actuator(FINGER_ACTUATOR)
    assert ours.gainprm[0] == pytest.approx(theirs.gainprm[0])
    assert np.allclose(ours.biasprm[:3], theirs.biasprm[:3]) and np.allclose(ours.forcerange, theirs.forcerange)
    assert urdf_gripper.description.source == "urdf"


def test_the_urdf_copy_gives_the_builtin_outcomes_on_the_bundled_bar(urdf_gripper):
    bar = prepare_object(bundled("bar"), ObjectConfig())
    scenes = {
        "builtin": build_scene(bar, ParallelJawGripper(), Config()),
        "urdf": build_scene(bar, urdf_gripper, Config()),
    }
    outcomes = {
        name: {case: run_trial(scene, candidate).outcome for case, candidate in CASES.items()}
        for name, scene in scenes.items()
    }
    assert outcomes["urdf"] == outcomes["builtin"]
    assert len(set(outcomes["builtin"].values())) >= 3  # the cases do tell outcomes apart


def test_package_paths_and_relative_meshes_resolve_against_the_urdf(tmp_path):
    pkg = tmp_path / "my_gripper"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    import trimesh

    trimesh.creation.box(extents=[0.101, 0.03, 0.02]).export(pkg / "meshes" / "palm.stl")
    text = (DATA / "parallel_jaw.urdf").read_text()
    text = text.replace(
        '<geometry><box size="0.101 0.03 0.02"/></geometry>',
        '<geometry><mesh filename="package://my_gripper/meshes/palm.stl"/></geometry>',
        1,
    )
    (pkg / "urdf" / "pj.urdf").write_text(text)
    toml = URDF_TOML.read_text().replace('urdf = "parallel_jaw.urdf"', 'urdf = "urdf/pj.urdf"')
    (pkg / "pj.toml").write_text(toml)
    gripper = load_gripper(str(pkg / "pj.toml"))
    assert gripper.finger_geometry.max_opening_m == pytest.approx(0.085, abs=1e-6)
    model = gripper.build_spec().compile()
    assert model.nmesh == 1


def test_a_wrong_joint_name_is_one_line_naming_the_description(tmp_path):
    urdf = tmp_path / "parallel_jaw.urdf"
    urdf.write_text((DATA / "parallel_jaw.urdf").read_text())
    toml = tmp_path / "bad.toml"
    toml.write_text(URDF_TOML.read_text().replace('"right_finger_joint", "left', '"right_joint", "left'))
    with pytest.raises(GripperError) as info:
        load_gripper(str(toml))
    assert "right_joint" in str(info.value) and str(toml) in str(info.value) and "\n" not in str(info.value)
