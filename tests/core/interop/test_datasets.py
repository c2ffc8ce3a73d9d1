"""ACRONYM (HDF5) and GraspGen (JSON) grasp files: written, read back, and re-labelled."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from helpers import random_pose

from graspstudio.core.errors import InputError
from graspstudio.core.interop.acronym import LABEL_KEY, read_acronym, write_acronym
from graspstudio.core.interop.dataset_frames import G_REF, acronym_frame, base_frame
from graspstudio.core.interop.graspgen import write_graspgen
from graspstudio.core.interop.readers import detect_format, read_grasp_source
from graspstudio.core.transforms import Pose

OUTCOMES = ["good", "discovery", "bad", "fall", "no_contact", "collision", "good"]


def _records(n=40, seed=3):
    rng = np.random.default_rng(seed)
    return [
        {
            "id": 5 * i + 2,
            "mode": "outer",
            "gripper_T_object": random_pose(rng).to_dict(),
            "outcome": OUTCOMES[i % len(OUTCOMES)],
            "score": float(rng.uniform()),
        }
        for i in range(n)
    ]


def _max_pose_error(records, imported) -> float:
    by_id = {c.id: c for c in imported.candidates}
    errors = []
    for r in records:
        ours = Pose.from_arrays(r["gripper_T_object"]["pos"], r["gripper_T_object"]["quat"]).matrix
        errors.append(np.max(np.abs(by_id[r["id"]].gripper_T_object.matrix - ours)))
    return float(max(errors))


@pytest.mark.parametrize("gripper", ["parallel_jaw", "panda_hand"])
def test_acronym_written_and_read_back_gives_the_same_poses_and_labels(tmp_path, gripper):
    records = _records()
    path = tmp_path / "bar.h5"
    frame = write_acronym(path, records, gripper=gripper, object_file="bar.stl", object_scale=0.001)
    assert detect_format(path) == "acronym"
    imported = read_grasp_source(path)
    assert [c.id for c in imported.candidates] == [r["id"] for r in records]
    assert _max_pose_error(records, imported) < 1e-9
    assert list(imported.succeeded) == [r["outcome"] in ("good", "discovery") for r in records]
    assert imported.object_name == "bar.stl"
    with h5py.File(path) as f:
        assert f["grasps/transforms"].shape == (len(records), 4, 4) and f["grasps/transforms"].dtype == np.float64
        assert f[LABEL_KEY].dtype == np.int64
        assert f["object/scale"][()] == 0.001
        assert f["grasps"].attrs["frame"] == frame.name
        gripper_type = f["gripper/type"][()].decode()
    if gripper == "panda_hand":
        assert frame.name == "acronym_franka" and gripper_type == "panda"
    else:
        assert frame is G_REF and gripper_type == "parallel_jaw"


def test_the_panda_hand_in_acronyms_franka_frame(tmp_path):
    """ACRONYM's Franka frame: the hand flange, +z approach, fingers along x: g_ref 111.4 mm ahead, turned 180°."""
    frame = acronym_frame("panda_hand")
    acronym_T_gref = np.linalg.inv(frame.gref_T_frame)
    assert np.allclose(acronym_T_gref[:3, 3], [0.0, 0.0, 0.1114], atol=2e-4)
    assert np.allclose(acronym_T_gref[:3, 2], [0.0, 0.0, 1.0], atol=1e-9)  # the same approach
    assert abs(abs(acronym_T_gref[0, 0]) - 1.0) < 1e-9  # closing axis along ACRONYM's x
    # A genuine ACRONYM file states no frame: its transforms (gripper/type panda) are read in that frame.
    records = _records(8)
    path = tmp_path / "genuine.h5"
    write_acronym(path, records, gripper="panda_hand", object_file="mug.obj", object_scale=1.0)
    with h5py.File(path, "a") as f:
        del f["grasps"].attrs["gref_T_frame"]
        del f["grasps/ids"]
    imported = read_acronym(path)
    assert [c.id for c in imported.candidates] == list(range(8))
    ours = [Pose.from_arrays(r["gripper_T_object"]["pos"], r["gripper_T_object"]["quat"]).matrix for r in records]
    assert (
        max(np.max(np.abs(c.gripper_T_object.matrix - m)) for c, m in zip(imported.candidates, ours, strict=True))
        < 1e-9
    )


def test_an_acronym_file_of_another_gripper_without_a_frame_needs_base_to_tcp(tmp_path):
    path = tmp_path / "x.h5"
    write_acronym(path, _records(3), gripper="parallel_jaw", object_file="bar.stl", object_scale=1.0)
    with h5py.File(path, "a") as f:
        del f["grasps"].attrs["gref_T_frame"]
    with pytest.raises(InputError, match="--base-to-tcp"):
        read_acronym(path)
    assert len(read_acronym(path, base_to_tcp=Pose()).candidates) == 3
    (tmp_path / "not.h5").write_text("hello")
    with pytest.raises(InputError, match="not an HDF5 file"):
        read_grasp_source(tmp_path / "not.h5")


@pytest.mark.parametrize("gripper", ["parallel_jaw", "panda_hand"])
def test_graspgen_written_and_read_back(tmp_path, gripper):
    records = _records()
    path = tmp_path / "bar.json"
    frame = write_graspgen(path, records, gripper=gripper, object_file="bar.stl", object_scale=1.0)
    assert detect_format(path) == "graspgen"
    assert frame.name == ("base:hand" if gripper == "panda_hand" else "g_ref")
    if gripper == "panda_hand":  # the base link is Menagerie's `hand`: g_ref is 111.4 mm along its +z
        assert np.allclose(np.linalg.inv(base_frame(gripper).gref_T_frame)[:3, 3], [0, 0, 0.1114], atol=2e-4)
    imported = read_grasp_source(path)
    assert [c.id for c in imported.candidates] == [r["id"] for r in records]
    assert _max_pose_error(records, imported) < 1e-9
    assert list(imported.succeeded) == [r["outcome"] in ("good", "discovery") for r in records]
