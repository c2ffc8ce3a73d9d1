"""`graspstudio validate`: the run folder, and one-line errors for bad input (the real console script)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from cli_helpers import assert_one_line_error, graspstudio
from helpers import bar_candidate, bundled

from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import read_grasps, schema_path


@pytest.fixture()
def bar_candidates(tmp_path):
    path = tmp_path / "candidates.json"
    write_candidates(
        path,
        [
            bar_candidate([0.0, 0.0, -0.015], id=0),
            bar_candidate([0.0, 0.0395, -0.015], id=1),  # 0.5 mm of the bar's end between the pads: bad
            bar_candidate([0.0425, 0.0, -0.015], id=2),
        ],
    )
    return path


def test_validate_writes_the_run_folder(tmp_path, bar_candidates):
    out = tmp_path / "run"
    proc = graspstudio("validate", bundled("bar"), "--candidates", bar_candidates, "--out", out)
    assert proc.returncode == 0, proc.stderr
    records = read_jsonl(out / "candidates.jsonl")
    assert [r["outcome"] for r in records] == ["good", "bad", "collision"]
    grasps = read_grasps(out / "grasps.xml")
    assert [g.kind for g in grasps.grasps] == ["validated"]
    assert grasps.object_file == "bar.stl" and grasps.frame == "g_ref"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["candidates"] == 3 and summary["validated"] == 1 and summary["discovered"] == 0
    assert "time per validated grasp" in proc.stdout
    from lxml import etree

    assert etree.XMLSchema(etree.parse(str(schema_path()))).validate(etree.parse(str(out / "grasps.xml")))


def _nan_obj(path):
    path.write_text("v 0 0 0\nv 0.01 0 0\nv 0 nan 0\nv 0 0 0.01\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")


def _random_bytes(path):
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())


def _huge_box(path):
    trimesh.creation.box(extents=[2.0, 0.1, 0.1]).export(path)


@pytest.mark.parametrize(
    "name, make, fragment",
    [
        ("missing.stl", None, "not found"),
        ("empty.stl", lambda p: p.write_bytes(b""), "empty"),
        ("noise.stl", _random_bytes, "noise.stl"),
        ("nan.obj", _nan_obj, "NaN"),
        ("huge.stl", _huge_box, "larger than the 1 m limit"),
    ],
)
def test_bad_meshes_give_one_line_errors_and_no_run_folder(tmp_path, bar_candidates, name, make, fragment):
    mesh = tmp_path / name
    if make is not None:
        make(mesh)
    out = tmp_path / "run"
    proc = graspstudio("validate", mesh, "--candidates", bar_candidates, "--out", out, "--units", "m")
    assert_one_line_error(proc, name, fragment)
    assert not out.exists()


@pytest.mark.parametrize(
    "candidate, fragment",
    [
        ({"id": 0, "mode": "outer", "gripper_T_object": {"pos": [0, 0, 0], "quat": [1, 1, 0, 0]}}, "unit"),
        ({"id": 0, "mode": "outer", "gripper_T_object": {"pos": [0, 0, 0]}}, "quat"),
        ({"id": 0, "gripper_T_object": {"pos": [0, 0, 0], "quat": [1, 0, 0, 0]}}, "mode"),
    ],
)
def test_bad_candidate_files_give_one_line_errors_and_no_run_folder(tmp_path, candidate, fragment):
    path = tmp_path / "bad_candidates.json"
    path.write_text(json.dumps({"candidates": [candidate]}))
    out = tmp_path / "run"
    proc = graspstudio("validate", bundled("bar"), "--candidates", path, "--out", out)
    assert_one_line_error(proc, "bad_candidates.json", fragment)
    assert not out.exists()


def test_help_explains_every_option():
    proc = graspstudio("validate", "--help")
    assert proc.returncode == 0
    for option in ("--candidates", "--gripper", "--config", "--set", "--out", "--units"):
        assert option in proc.stdout


def test_validate_with_two_workers_gives_the_one_process_results(tmp_path, bar_candidates):
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"run{workers}"
        proc = graspstudio(
            "validate", bundled("bar"), "--candidates", bar_candidates, "--out", out, "--workers", workers
        )
        assert proc.returncode == 0, proc.stderr
        runs[workers] = sorted((r["id"], r["outcome"], r["score"]) for r in read_jsonl(out / "candidates.jsonl"))
    assert runs["2"] == runs["1"]
    proc = graspstudio(
        "validate", bundled("bar"), "--candidates", bar_candidates, "--out", tmp_path / "x", "--workers", "0"
    )
    assert_one_line_error(proc, "--workers = 0 is out of range")
