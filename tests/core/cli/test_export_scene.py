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


def _in_gref(model, data, point):
    g_ref = model.body("g_ref").id
    rotation = data.xmat[g_ref].reshape(3, 3)
    return rotation.T @ (point - data.xpos[g_ref])


def test_export_scene_with_a_candidate_starts_the_object_between_the_open_fingers(tmp_path):
    import numpy as np
    from helpers import bar_candidate

    from graspstudio.core.formats.candidates import write_candidates

    candidates = tmp_path / "candidates.json"
    write_candidates(candidates, [bar_candidate([0.0, 0.0, 0.05], id=4), bar_candidate([0.0, 0.005, -0.015], id=9)])
    out = tmp_path / "scene" / "scene.xml"
    proc = graspstudio("export-scene", bundled("bar"), "--candidates", candidates, "--candidate", "9", "--out", out)
    assert proc.returncode == 0, proc.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    for key in (None, "trial_start"):  # as loaded (qpos0), and the keyframe of the trial's start
        data = mujoco.MjData(model)
        if key is not None:
            mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
        mujoco.mj_forward(model, data)
        centre = _in_gref(model, data, data.xpos[model.body("object").id])
        assert np.allclose(centre, [0.0, 0.005, -0.015], atol=1e-6), centre
        right = _in_gref(model, data, data.geom_xpos[model.geom("right_pad").id])
        left = _in_gref(model, data, data.geom_xpos[model.geom("left_pad").id])
        assert left[0] < -0.04 and right[0] > 0.04  # open: the 85 mm opening around the 20 mm bar
        assert left[0] < centre[0] < right[0]
        touching = [
            c for c in data.contact[: data.ncon] if model.geom_bodyid[c.geom[0]] != model.geom_bodyid[c.geom[1]]
        ]
        assert not touching  # it starts free, between the fingers
    assert data.ctrl[model.actuator("finger_actuator").id] == 0.0


def test_export_scene_with_an_unknown_candidate_is_one_line(tmp_path):
    from helpers import REPO

    proc = graspstudio(
        "export-scene",
        bundled("bar"),
        "--candidates",
        REPO / "assets" / "candidates" / "bar_examples.json",
        "--candidate",
        "99",
        "--out",
        tmp_path / "s.xml",
    )
    assert_one_line_error(proc, "no candidate 99")
    assert not (tmp_path / "s.xml").exists()
