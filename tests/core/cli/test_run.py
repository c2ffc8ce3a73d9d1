"""`graspstudio run` and `graspstudio sample`: the main job end to end (the real console script)."""

from __future__ import annotations

import json
import re

import numpy as np
import trimesh
from cli_helpers import graspstudio
from helpers import bundled, trial_fields

from graspstudio.core.formats.candidates import read_candidates
from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import read_grasps


def test_run_with_no_object_uses_the_bundled_default(tmp_path):
    out = tmp_path / "run"
    proc = graspstudio("run", "--num", "24", "--workers", "2", "--out", out)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["object"] == "bar" and summary["gripper"] == "parallel_jaw" and summary["candidates"] == 24
    for stage in ("prepare", "sample", "validate", "write"):
        assert stage in summary["stage_wall_s"]
    records = read_jsonl(out / "candidates.jsonl")
    assert sorted(r["id"] for r in records) == list(range(24))
    grasps = read_grasps(out / "grasps.xml")
    assert len(grasps.grasps) == summary["validated"] + summary["discovered"] > 0
    for row in ("candidates", "good", "discovered", "wall validate", "time per candidate", "time per validated grasp"):
        assert row in proc.stdout
    sampler = summary["sampler"]
    assert sampler["stopped"] == "enough_candidates" and 0.0 < sampler["coverage"] <= 1.0
    assert sampler["rejections"] == summary["sampler_rejections"]
    assert re.search(rf"^surface coverage +{sampler['coverage']:.0%} ", proc.stdout, re.MULTILINE)


def test_workers_2_gives_the_results_of_workers_1(tmp_path):
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        proc = graspstudio("run", bundled("cylinder"), "--num", "16", "--workers", workers, "--out", out)
        assert proc.returncode == 0, proc.stderr
        records = read_jsonl(out / "candidates.jsonl")
        runs[workers] = sorted((trial_fields(r) for r in records), key=lambda r: r["id"])
        runs[workers + "xml"] = [
            (g.kind, g.candidate_id, g.gripper_T_object) for g in read_grasps(out / "grasps.xml").grasps
        ]
    assert runs["1"] == runs["2"]
    assert runs["1xml"] == runs["2xml"]


def test_object_wider_than_the_gripper_is_an_empty_result_not_a_crash(tmp_path):
    mesh = tmp_path / "crate.stl"
    trimesh.creation.box(extents=[0.15, 0.15, 0.15]).export(mesh)
    out = tmp_path / "run"
    proc = graspstudio("run", mesh, "--num", "20", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert (
        "0 candidates: the object is wider than the gripper's maximum opening (85 mm) at every sampled point"
        in proc.stdout
    )
    assert read_grasps(out / "grasps.xml").grasps == ()
    assert json.loads((out / "summary.json").read_text())["candidates"] == 0


def test_an_empty_sampling_explains_itself_once_in_one_block(tmp_path):
    mesh = tmp_path / "crate.stl"
    trimesh.creation.box(extents=[0.15, 0.15, 0.15]).export(mesh)
    proc = graspstudio("sample", mesh, "--out", tmp_path / "c.json")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    reason = "0 candidates: the object is wider than the gripper's maximum opening (85 mm) at every sampled point"
    assert proc.stdout.count(reason) == 1
    start = next(i for i, line in enumerate(lines) if line.startswith("0 candidates (0 outer, 0 inner)"))
    block = lines[start + 1 :]
    assert block and all(line.startswith("  ") for line in block)  # nothing else between or after
    assert block[0].strip() == reason
    for fragment in ("rejected hand poses by rule: min_bite", "nearest misses: ", "to try: a gripper with a wider"):
        assert sum(fragment in line for line in block) == 1, fragment


def test_users_own_non_convex_mesh_in_millimetres_runs_end_to_end(tmp_path):
    # An L of two boxes (a union, so CoACD splits it), written in millimetres.
    foot = trimesh.creation.box(extents=[50.0, 20.0, 20.0])
    post = trimesh.creation.box(extents=[20.0, 20.0, 50.0])
    post.apply_translation([15.0, 0.0, 15.0])
    mesh = tmp_path / "user_part.stl"
    trimesh.boolean.union([foot, post], engine="manifold").export(mesh)
    out = tmp_path / "run"
    proc = graspstudio("run", mesh, "--units", "mm", "--num", "20", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "units: mm as given (largest extent 50 in file units = 0.050 m)" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["candidates"] == 20
    assert summary["validated"] + summary["discovered"] > 0


def test_sample_writes_a_candidate_file_with_the_same_seed_twice(tmp_path):
    paths = []
    for name in ("a.json", "b.json"):
        path = tmp_path / name
        proc = graspstudio("sample", bundled("ring"), "--mode", "both", "--num", "40", "--seed", "3", "--out", path)
        assert proc.returncode == 0, proc.stderr
        paths.append(path)
    first, second = (read_candidates(p) for p in paths)
    assert first == second and len(first) > 0
    assert {c.mode for c in first} == {"outer", "inner"}
    np.testing.assert_allclose(np.linalg.norm([c.gripper_T_object.quat for c in first], axis=1), 1.0)
