"""`graspstudio export-scene`: an MJCF that MuJoCo opens, meshes beside it."""

from __future__ import annotations

import mujoco
from cli_helpers import assert_one_line_error, graspstudio
from helpers import bundled


def test_export_scene_writes_loadable_mjcf(tmp_path):
    out = tmp_path / "scene" / "scene.xml"
    proc = graspstudio("export-scene", bundled("ring"), "--out", out)
    assert proc.returncode == 0, proc.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.body("g_ref").id > 0 and model.actuator("finger_actuator").id >= 0
    assert any((out.parent / "meshes").glob("object_part_*.stl"))


def test_unknown_gripper_is_one_line(tmp_path):
    proc = graspstudio("export-scene", bundled("bar"), "--gripper", "nope", "--out", tmp_path / "s.xml")
    assert_one_line_error(proc, "unknown gripper", "parallel_jaw")
