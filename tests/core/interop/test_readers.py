"""Grasp exchange formats: isaac_grasp YAML, MultiGripperGrasp JSON, grasps.xml, npz (core.formats: interop, isaac_grasp, mgg, npz)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import random_pose

from graspstudio.core.errors import GraspFileError, InputError
from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.formats.grasp_file import write_grasps
from graspstudio.core.interop.imported import BASE_TO_TCP, parse_base_to_tcp
from graspstudio.core.interop.isaac_grasp import OPENING_JOINT, read_isaac_grasp, write_isaac_grasp
from graspstudio.core.interop.mgg import read_mgg_json
from graspstudio.core.interop.npz import candidate_arrays, export_npz
from graspstudio.core.interop.readers import detect_format, read_candidate_file, read_grasp_source
from graspstudio.core.transforms import Pose, invert_transform, quat_from_axis_angle
from graspstudio.core.vocabulary import Candidate, Grasp, GraspSet


def some_grasps(n=6, seed=0):
    rng = np.random.default_rng(seed)
    kinds = ["validated", "discovered", "manual"]
    return [
        Grasp(
            id=3 * i + 1,
            kind=kinds[i % 3],
            mode="outer",
            gripper_T_object=random_pose(rng),
            score=None if i % 3 == 2 else float(rng.uniform(0.8, 1.0)),
            opening_m=None if i == 1 else float(rng.uniform(0.01, 0.08)),
            candidate_id=None if kinds[i % 3] == "manual" else 10 * i + 7,
        )
        for i in range(n)
    ]


def mgg_document(object_T_gref: list[Pose], *, gripper="franka_panda", base_T_tcp=None, **extra):
    """An MGG JSON: poses of the gripper base in the object frame, [x, y, z, qw, qx, qy, qz]."""
    base_T_tcp = BASE_TO_TCP[gripper] if base_T_tcp is None else base_T_tcp
    rows = []
    for pose in object_T_gref:
        base = pose @ base_T_tcp.inverse()
        rows.append([*base.pos, *base.quat])
    return {"gripper": gripper, "object_id": "bar", "pose": rows, "dofs": [[0.04, 0.04]] * len(rows), **extra}


def test_isaac_grasp_export_then_import_round_trips_poses(tmp_path):
    grasps = some_grasps()
    path = tmp_path / "grasps.yaml"
    write_isaac_grasp(path, grasps, object_frame="bar.stl", pregrasp_opening_m=0.085)
    text = path.read_text()
    assert "format: isaac_grasp" in text and "format_version: 1.0" in text and "gripper_frame: g_ref" in text
    imported = read_isaac_grasp(path)
    # Named and read back by candidate id; the manual grasps (no candidate) after the largest id.
    expected_names = [f"grasp_{g.candidate_id}" if g.candidate_id is not None else f"manual_{g.id}" for g in grasps]
    assert list(imported.names) == expected_names
    numbered = [g.candidate_id for g in grasps if g.candidate_id is not None]
    following = iter(range(max(numbered) + 1, max(numbered) + 1 + len(grasps)))
    assert [c.id for c in imported.candidates] == [
        g.candidate_id if g.candidate_id is not None else next(following) for g in grasps
    ]
    for grasp, candidate in zip(grasps, imported.candidates, strict=True):
        assert np.max(np.abs(candidate.object_T_gripper.matrix - grasp.object_T_gripper.matrix)) < 1e-9
        assert np.max(np.abs(candidate.gripper_T_object.matrix - grasp.gripper_T_object.matrix)) < 1e-9
        assert candidate.opening_m == grasp.opening_m
        assert candidate.mode == "outer" and candidate.source == "isaac_grasp"
    # A hand-authored grasp never tested carries no evidence: confidence 0 (flagged), never above a tested one.
    assert imported.confidence == tuple(
        (0.0 if g.kind == "manual" else 1.0) if g.score is None else g.score for g in grasps
    )
    assert "manual" in {g.kind for g in grasps if g.score is None}
    assert imported.object_name == "bar.stl" and imported.gripper == "g_ref"


def test_isaac_grasp_document_fields(tmp_path):
    import yaml

    grasp = some_grasps(1)[0]
    path = tmp_path / "one.yaml"
    write_isaac_grasp(path, [grasp], object_frame="bar.stl", pregrasp_opening_m=0.085)
    doc = yaml.safe_load(path.read_text())
    entry = doc["grasps"][f"grasp_{grasp.candidate_id}"]
    pose = grasp.object_T_gripper
    assert entry["position"] == list(pose.pos)
    assert entry["orientation"] == {"w": pose.quat[0], "xyz": list(pose.quat[1:])}
    assert entry["confidence"] == grasp.score
    assert entry["cspace_position"] == {OPENING_JOINT: grasp.opening_m}
    assert entry["pregrasp_cspace_position"] == {OPENING_JOINT: 0.085}


def test_isaac_grasp_in_another_gripper_frame_needs_an_offset(tmp_path):
    path = tmp_path / "panda.yaml"
    path.write_text(
        "format: isaac_grasp\nformat_version: 1.0\nobject_frame: /World/mug\ngripper_frame: /World/robotiq_base_link\n"
        "grasps:\n  grasp_0:\n    confidence: 1.0\n    position: [0.0, 0.0, 0.2]\n"
        "    orientation: {w: 1.0, xyz: [0.0, 0.0, 0.0]}\n    cspace_position: {finger_joint: 0.3}\n"
    )
    with pytest.raises(InputError, match="--base-to-tcp"):
        read_isaac_grasp(path)
    c = read_isaac_grasp(path, base_to_tcp="0,0,0.15").candidates[0]
    assert np.allclose(c.object_T_gripper.pos, [0, 0, 0.35])
    # A frame graspstudio knows (the Franka hand) needs no option.
    path.write_text(path.read_text().replace("robotiq_base_link", "panda_hand"))
    c = read_isaac_grasp(path).candidates[0]
    assert np.allclose(c.object_T_gripper.pos, [0, 0, 0.2 + 0.1034])


def test_mgg_poses_land_in_g_ref_through_the_base_to_tcp_offset(tmp_path):
    # The Franka hand at the object origin: the TCP is 0.1034 m along the hand's +z, the fingers close along its y.
    path = tmp_path / "mgg.json"
    path.write_text(
        json.dumps(
            {"gripper": "franka_panda", "object_id": "x", "pose": [[0, 0, 0, 1, 0, 0, 0]], "dofs": [[0.04, 0.04]]}
        )
    )
    c = read_mgg_json(path).candidates[0]
    tcp = c.object_T_gripper.matrix
    assert np.allclose(tcp[:3, 3], [0, 0, 0.1034])
    assert np.allclose(tcp[:3, 0], [0, 1, 0])  # closing axis = hand y
    assert np.allclose(tcp[:3, 2], [0, 0, 1])  # approach = hand z

    rng = np.random.default_rng(5)
    wanted = [random_pose(rng) for _ in range(4)]
    path.write_text(json.dumps(mgg_document(wanted, result=[1, 0, 1, 1], runtime=12.5)))
    imported = read_grasp_source(path)
    assert imported.format == "mgg" and imported.gripper == "franka_panda" and imported.wall_time_s == 12.5
    assert imported.succeeded == (True, False, True, True)
    assert [c.id for c in imported.accepted()] == [0, 2, 3]
    for pose, c in zip(wanted, imported.candidates, strict=True):
        assert np.max(np.abs(c.object_T_gripper.matrix - pose.matrix)) < 1e-9
        assert c.mode == "outer" and c.source == "mgg:franka_panda"


def test_mgg_unknown_gripper_needs_an_override(tmp_path):
    offset = Pose((0.01, 0, 0.12), tuple(quat_from_axis_angle(np.array([0, 0, 1.0]), math.pi / 2)))
    wanted = [Pose((0.0, 0.01, 0.02))]
    path = tmp_path / "wsg.json"
    path.write_text(json.dumps(mgg_document(wanted, gripper="wsg_50", base_T_tcp=offset)))
    with pytest.raises(InputError, match="wsg_50.*--base-to-tcp"):
        read_candidate_file(path)
    c = read_candidate_file(path, base_to_tcp="0.01,0,0.12,0.7071067811865476,0,0,0.7071067811865476")[0]
    assert np.allclose(c.object_T_gripper.matrix, wanted[0].matrix)


def test_parse_base_to_tcp():
    assert parse_base_to_tcp("0,0,0.1") == Pose((0.0, 0.0, 0.1))
    p = parse_base_to_tcp(" 0, 0, 0.1, 0, 0, 0, 1")
    assert p.quat == (0.0, 0.0, 0.0, 1.0)
    for bad in ("0,0", "a,b,c", "0,0,0,1,1,0,0", "0,0,0,1,0,0"):
        with pytest.raises(InputError, match="base-to-tcp"):
            parse_base_to_tcp(bad)


def test_one_reader_detects_every_format(tmp_path):
    rng = np.random.default_rng(9)
    pose = random_pose(rng)
    cand = Candidate(id=7, mode="outer", gripper_T_object=pose)
    write_candidates(tmp_path / "c.json", [cand])
    write_grasps(
        tmp_path / "g.xml", GraspSet("bar.stl", "0" * 64, "parallel_jaw", (Grasp(7, "manual", "inner", pose),))
    )
    write_isaac_grasp(tmp_path / "i.yml", [Grasp(7, "manual", "outer", pose)], object_frame="bar")
    (tmp_path / "m.json").write_text(json.dumps(mgg_document([pose.inverse()])))
    (tmp_path / "noext").write_text((tmp_path / "i.yml").read_text())
    expected = {
        "c.json": "candidates",
        "g.xml": "grasps_xml",
        "i.yml": "isaac_grasp",
        "m.json": "mgg",
        "noext": "isaac_grasp",
    }
    for name, kind in expected.items():
        assert detect_format(tmp_path / name) == kind, name
        [c] = read_candidate_file(tmp_path / name)
        assert np.max(np.abs(c.gripper_T_object.matrix - pose.matrix)) < 1e-9, name
    assert read_candidate_file(tmp_path / "g.xml")[0].mode == "inner"
    assert read_candidate_file(tmp_path / "i.yml", mode="inner")[0].mode == "inner"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


ISAAC_HEAD = "format: isaac_grasp\nformat_version: 1.0\ngripper_frame: g_ref\n"


@pytest.mark.parametrize(
    "name, text, fragment",
    [
        ("bad.yaml", "format: isaac_grasp\ngrasps: [unclosed\n", "not valid YAML"),
        ("bad.yaml", "- just\n- a list\n", "top level must be a mapping"),
        ("bad.yaml", "format: something_else\ngrasps: {}\n", "expected 'isaac_grasp'"),
        ("bad.yaml", ISAAC_HEAD.replace("1.0", "2.0") + "grasps: {}\n", "format_version"),
        ("bad.yaml", ISAAC_HEAD + "grasps: {}\n", "non-empty mapping"),
        ("bad.yaml", ISAAC_HEAD + "grasps:\n  g:\n    orientation: {w: 1, xyz: [0, 0, 0]}\n", "missing 'position'"),
        (
            "bad.yaml",
            ISAAC_HEAD + "grasps:\n  g:\n    position: [0, 0]\n    orientation: {w: 1, xyz: [0, 0, 0]}\n",
            "position must be 3",
        ),
        (
            "bad.yaml",
            ISAAC_HEAD + "grasps:\n  g:\n    position: [0, 0, 0]\n    orientation: {w: 2, xyz: [0, 0, 0]}\n",
            "unit quaternion",
        ),
        (
            "bad.yaml",
            ISAAC_HEAD + "grasps:\n  g:\n    position: [0, 0, 0]\n    orientation: [1, 0, 0, 0]\n",
            "orientation must be",
        ),
        (
            "bad.yaml",
            ISAAC_HEAD + "grasps:\n  g:\n    confidence: 3\n    position: [0, 0, 0]\n"
            "    orientation: {w: 1, xyz: [0, 0, 0]}\n",
            "confidence",
        ),
        (
            "bad.yaml",
            "format: isaac_grasp\ngrasps:\n  g: {position: [0, 0, 0], orientation: {w: 1, xyz: [0, 0, 0]}}\n",
            "no gripper_frame",
        ),
        ("bad.json", '{"gripper": "franka_panda", "pose": [[0, 0, 0, 1, 0, 0]]}', "pose[0] must be 7"),
        ("bad.json", '{"gripper": "franka_panda", "pose": [[0, 0, 0, 1, 0, 0, 1]]}', "unit quaternion"),
        ("bad.json", '{"gripper": "franka_panda", "pose": []}', "non-empty list"),
        ("bad.json", '{"gripper": "franka_panda", "pose": [[0, 0, 0, 1, 0, 0, 0]], "result": [1, 0]}', "'result'"),
        ("bad.json", '{"gripper": "franka_panda", "pose": [[0, 0, 0, 1, 0, 0, 0]], "result": [7]}', "result[0]"),
        ("bad.json", '{"gripper": "franka_panda", "pose": [[0, 0, 0, 1, 0, 0, 0],', "not valid JSON"),
        ("bad.json", '{"grasps": []}', "unrecognised JSON"),
        ("bad.json", "[1, 2]", "unrecognised JSON"),
        ("bad.npz", "x", "does not read it back"),
    ],
)
def test_malformed_files_give_one_line_errors(tmp_path, name, text, fragment):
    path = write(tmp_path, name, text)
    with pytest.raises(InputError) as info:
        read_candidate_file(path)
    message = str(info.value)
    assert fragment in message and name in message and "\n" not in message


def test_malformed_xml_is_a_grasp_file_error(tmp_path):
    with pytest.raises(GraspFileError, match="not well-formed XML"):
        read_candidate_file(write(tmp_path, "bad.xml", "<grasps><grasp"))


def test_npz_export_of_every_candidate(tmp_path):
    rng = np.random.default_rng(2)
    poses = [random_pose(rng) for _ in range(3)]
    records = [
        {
            "id": 0,
            "mode": "outer",
            "gripper_T_object": poses[0].to_dict(),
            "opening_m": 0.02,
            "outcome": "good",
            "score": 0.95,
            "score_second_half": 0.97,
            "robustness": 0.8,
            "robustness_trials": 10,
            "robustness_outcomes": ["good"] * 8 + ["fall"] * 2,
            "disturbance_passed": False,
            "disturbance_failed": ["+x", "-z"],
        },
        {
            "id": 1,
            "mode": "outer",
            "gripper_T_object": poses[1].to_dict(),
            "outcome": "discovery",
            "score": 0.5,
            "score_second_half": 0.93,
            "settled_gripper_T_object": poses[2].to_dict(),
        },
        {
            "id": 5,
            "mode": "inner",
            "gripper_T_object": poses[2].to_dict(),
            "outcome": "collision",
            "score": None,
            "score_second_half": None,
        },
    ]
    arrays = candidate_arrays(records)
    assert arrays["object_T_gripper"].shape == (3, 4, 4)
    path = tmp_path / "c.npz"
    export_npz(path, records, metadata={"object_file": "bar.stl"})
    with np.load(path, allow_pickle=False) as data:
        assert list(data["ids"]) == [0, 1, 5]
        for i, pose in enumerate(poses):
            assert np.allclose(data["gripper_T_object"][i], pose.matrix)
            assert np.allclose(data["object_T_gripper"][i], invert_transform(pose.matrix))
        assert list(data["outcome"]) == ["good", "discovery", "collision"]
        assert [str(data["outcome_names"][c]) for c in data["outcome_code"]] == ["good", "discovery", "collision"]
        assert list(data["success"]) == [True, False, False]
        assert data["score"][0] == 0.95 and np.isnan(data["score"][2])
        assert data["opening_m"][0] == 0.02 and np.isnan(data["opening_m"][1])
        assert np.allclose(data["settled_object_T_gripper"][1], invert_transform(poses[2].matrix))
        assert np.isnan(data["settled_object_T_gripper"][0]).all()
        assert list(data["mode"]) == ["outer", "outer", "inner"]
        assert str(data["frame"]) == "g_ref" and str(data["object_file"]) == "bar.stl"
        # Robustness with its 95 % Wilson interval (8 of 10: 0.490 .. 0.943), and the load test.
        assert data["robustness"][0] == 0.8 and np.isnan(data["robustness"][1])
        assert list(data["robustness_trials"]) == [10, 0, 0]
        assert data["robustness_low"][0] == pytest.approx(0.4902, abs=1e-4)
        assert data["robustness_high"][0] == pytest.approx(0.9433, abs=1e-4)
        assert np.isnan(data["robustness_low"][1])
        assert list(data["load_test"]) == [0, -1, -1] and str(data["load_test_failed"][0]) == "+x -z"
