"""Candidate dataclass and the JSON candidate file (core/candidates.py)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import read_candidates, write_candidates
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate


def _candidates() -> list[Candidate]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(5):
        pose = Pose.from_arrays(rng.normal(size=3) * 0.05, rng.normal(size=4))
        out.append(
            Candidate(
                id=i * 3,
                mode="outer" if i % 2 == 0 else "inner",
                gripper_T_object=pose,
                opening_m=None if i == 0 else 0.01 * i,
                antipodal=None if i == 1 else bool(i % 2),
                source="" if i == 2 else "sampler",
            )
        )
    return out


def _entry(**overrides):
    entry = {"id": 7, "mode": "outer", "gripper_T_object": {"pos": [0.0, 0.0, 0.01], "quat": [1.0, 0.0, 0.0, 0.0]}}
    entry.update(overrides)
    return entry


def _write(tmp_path, data, name="cands.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def _error(tmp_path, data) -> str:
    path = _write(tmp_path, data)
    with pytest.raises(InputError) as exc:
        read_candidates(path)
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ")
    return text


def test_round_trip(tmp_path):
    cands = _candidates()
    path = tmp_path / "c.json"
    write_candidates(path, cands)
    back = read_candidates(path)
    assert back == cands
    for a, b in zip(cands, back, strict=True):
        assert np.allclose(a.gripper_T_object.pos, b.gripper_T_object.pos, atol=1e-12, rtol=0)
        assert np.allclose(a.gripper_T_object.quat, b.gripper_T_object.quat, atol=1e-12, rtol=0)
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]


def test_to_dict_leaves_out_unset_fields():
    c = Candidate(id=1, mode="inner", gripper_T_object=Pose())
    assert c.to_dict() == {
        "id": 1,
        "mode": "inner",
        "gripper_T_object": {"pos": [0.0, 0.0, 0.0], "quat": [1.0, 0.0, 0.0, 0.0]},
    }
    assert Candidate.from_dict(c.to_dict(), where="x") == c


def test_minimal_file_without_metadata(tmp_path):
    path = _write(tmp_path, {"candidates": [_entry(), _entry(id=8, mode="inner")]})
    cands = read_candidates(path)
    assert [c.id for c in cands] == [7, 8]
    assert cands[1].mode == "inner" and cands[0].opening_m is None and cands[0].source == ""


def test_slightly_off_quaternion_is_normalised(tmp_path):
    q = [1.0004, 0.0, 0.0, 0.0]
    path = _write(tmp_path, {"candidates": [_entry(gripper_T_object={"pos": [0, 0, 0], "quat": q})]})
    (c,) = read_candidates(path)
    assert np.linalg.norm(c.gripper_T_object.quat) == pytest.approx(1.0, abs=1e-15)


def test_empty_candidate_list(tmp_path):
    assert read_candidates(_write(tmp_path, {"candidates": []})) == []


@pytest.mark.parametrize(
    "data, needle",
    [
        ("{not json", "not valid JSON"),
        ([1, 2], "top level must be an object"),
        ({"grasps": []}, 'no "candidates" list'),
        ({"candidates": {"0": {}}}, '"candidates" must be a list'),
        ({"units": "mm", "candidates": []}, "units is 'mm'"),
        ({"candidates": ["x"]}, "candidate 0: must be a JSON object"),
        ({"candidates": [{"id": 0, "mode": "outer"}]}, "candidate 0 (id 0): missing field 'gripper_T_object'"),
        ({"candidates": [_entry(mode="side")]}, "candidate 0 (id 7): 'mode' must be 'outer' or 'inner'"),
        ({"candidates": [_entry(mode=3)]}, "'mode' must be a string"),
        ({"candidates": [_entry(id="7")]}, "'id' must be an integer"),
        ({"candidates": [_entry(id=True)]}, "'id' must be an integer"),
        ({"candidates": [_entry(id=1.5)]}, "'id' must be an integer"),
        ({"candidates": [_entry(gripper_T_object=[0, 0, 0])]}, "'gripper_T_object' must be an object"),
        ({"candidates": [_entry(gripper_T_object={"pos": [0, 0, 0]})]}, "missing 'quat'"),
        ({"candidates": [_entry(gripper_T_object={"pos": [0, 0], "quat": [1, 0, 0, 0]})]}, "pos must be 3 finite"),
        ({"candidates": [_entry(gripper_T_object={"pos": [0, 0, "a"], "quat": [1, 0, 0, 0]})]}, "pos must be 3 finite"),
        (
            {"candidates": [_entry(gripper_T_object={"pos": [0, 0, float("nan")], "quat": [1, 0, 0, 0]})]},
            "pos must be 3 finite",
        ),
        ({"candidates": [_entry(gripper_T_object={"pos": [0, 0, 0], "quat": [1, 0, 0]})]}, "quat must be 4 finite"),
        (
            {"candidates": [_entry(gripper_T_object={"pos": [0, 0, 0], "quat": [1, 0, 0, None]})]},
            "quat must be 4 finite",
        ),
        ({"candidates": [_entry(gripper_T_object={"pos": [0, 0, 0], "quat": [1, 1, 0, 0]})]}, "norm 1.41421"),
        ({"candidates": [_entry(opening_m=-0.01)]}, "'opening_m' must be a finite number >= 0"),
        ({"candidates": [_entry(antipodal="yes")]}, "'antipodal' must be true, false or null"),
        ({"candidates": [_entry(source=5)]}, "'source' must be a string"),
        ({"candidates": [_entry(openng_m=0.1)]}, "unknown field(s) 'openng_m'"),
        ({"candidates": [_entry(), _entry(id=1), _entry()]}, "candidate 2 (id 7): duplicate id 7 (also candidate 0)"),
    ],
)
def test_malformed_files(tmp_path, data, needle):
    assert needle in _error(tmp_path, data)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.json"
    with pytest.raises(InputError) as exc:
        read_candidates(path)
    assert str(exc.value) == f"{path}: candidate file not found"


def test_write_refuses_duplicate_ids(tmp_path):
    c = _candidates()[0]
    with pytest.raises(ValueError):
        write_candidates(tmp_path / "c.json", [c, copy.copy(c)])
    assert list(tmp_path.iterdir()) == []


def test_bad_mode_in_constructor():
    with pytest.raises(ValueError):
        Candidate(id=0, mode="both", gripper_T_object=Pose())
