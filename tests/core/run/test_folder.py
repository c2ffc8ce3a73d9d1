"""A run folder is one run: locked for its life, refused when it holds another run, resumed only when
every result line is one of its own candidates, ordered by candidate id, and self-contained."""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from cli_helpers import GRASPSTUDIO, assert_one_line_error, graspstudio
from helpers import bundled

from graspstudio.core.formats.candidates import read_candidates
from graspstudio.core.formats.fileio import read_jsonl

TIMING_KEYS = {
    "wall_time_s",
    "wall_s",
    "stage_wall_s",
    "time_per_grasp_s",
    "time_per_retrial_s",
    "cost_vs_validation",
    "time_per_candidate_s",
    "time_per_validated_grasp_s",
    "steps_per_s_per_worker",
}
"""Wall-clock figures: the only things two identical runs may differ in."""


def tree(root: Path) -> dict[str, str]:
    """Every file under `root` with its content hash."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_a_second_process_on_a_running_folder_is_refused_and_the_first_finishes_intact(tmp_path):
    out = tmp_path / "run"
    first = subprocess.Popen(
        [GRASPSTUDIO, "run", bundled("bar"), "--num", "60", "--workers", "1", "--out", out],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not ((out / "candidates.jsonl").exists() and (out / "candidates.jsonl").stat().st_size > 0):
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.05)
        # Stopped mid-run, the first process keeps the folder (and its lock) for as long as the second takes,
        # however loaded the machine; it goes on from where it was once continued.
        first.send_signal(signal.SIGSTOP)
        written = len((out / "candidates.jsonl").read_bytes().splitlines())
        try:
            for flag in ("--overwrite", "--resume"):  # even the flags that allow an existing run are refused
                second = graspstudio("run", bundled("bar"), "--num", "60", "--workers", "1", "--out", out, flag)
                assert_one_line_error(second, "another graspstudio process is using this run folder")
                assert first.poll() is None
        finally:
            first.send_signal(signal.SIGCONT)
        stdout, stderr = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, stderr
    ids = [r["id"] for r in read_jsonl(out / "candidates.jsonl", strict=True)]
    expected = [c.id for c in read_candidates(out / "candidates.json")]
    assert sorted(ids) == expected and len(set(ids)) == len(ids) == len(expected) > written  # written after, too
    assert json.loads((out / "summary.json").read_text())["candidates"] == len(expected)


def test_an_existing_run_is_refused_without_resume_or_overwrite(tmp_path):
    out = tmp_path / "run"
    assert graspstudio("run", bundled("bar"), "--num", "4", "--workers", "1", "--out", out).returncode == 0
    before = tree(out)
    proc = graspstudio("run", bundled("cylinder"), "--num", "4", "--workers", "1", "--out", out)
    assert_one_line_error(proc, "already holds a run", "--resume", "--overwrite")
    assert tree(out) == before
    proc = graspstudio("run", bundled("cylinder"), "--num", "4", "--workers", "1", "--out", out, "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "summary.json").read_text())["object"] == "cylinder"
    assert not (out / "object" / "bar.stl").exists()


def test_validate_then_run_resume_is_refused_and_the_folder_is_byte_identical(tmp_path):
    out = tmp_path / "run"
    sampled = tmp_path / "c.json"
    assert graspstudio("sample", bundled("bar"), "--num", "5", "--seed", "7", "--out", sampled).returncode == 0
    assert graspstudio("validate", bundled("bar"), "--candidates", sampled, "--out", out).returncode == 0
    before = tree(out)
    proc = graspstudio("run", bundled("bar"), "--num", "5", "--workers", "1", "--resume", "--out", out)
    assert_one_line_error(proc, "cannot resume")
    assert tree(out) == before


@pytest.fixture(scope="module")
def half_run(tmp_path_factory) -> Path:
    """A finished run of 12 candidates with its last 6 results cut off, as a killed run leaves it (made once;
    each test takes a copy)."""
    out = tmp_path_factory.mktemp("half") / "run"
    assert graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--out", out).returncode == 0
    lines = (out / "candidates.jsonl").read_text().splitlines(keepends=True)
    (out / "candidates.jsonl").write_text("".join(lines[:6]))
    (out / "summary.json").unlink()
    (out / "grasps.xml").unlink()
    return out


def _copy(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / "run"))


@pytest.mark.parametrize("damage", ["pose", "mode", "duplicate"])
def test_resume_refuses_a_result_line_that_is_not_this_runs_candidate(tmp_path, half_run, damage):
    out = _copy(half_run, tmp_path)
    lines = [json.loads(line) for line in (out / "candidates.jsonl").read_text().splitlines()]
    if damage == "pose":
        lines[1]["gripper_T_object"]["pos"][0] += 0.001
    elif damage == "mode":
        lines[1]["mode"] = "inner" if lines[1]["mode"] == "outer" else "outer"
    else:
        lines.append(lines[0])
    (out / "candidates.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    before = tree(out)
    proc = graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--resume", "--out", out)
    assert_one_line_error(proc, "cannot resume: candidates.jsonl line")
    assert tree(out) == before


def test_resume_finishes_a_killed_run_and_removes_stale_temp_files(tmp_path, half_run):
    out = _copy(half_run, tmp_path)
    stale = out / ".summary.json.deadbeef.tmp"
    stale.write_text("{half")
    proc = graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--resume", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert not stale.exists()
    ids = [r["id"] for r in read_jsonl(out / "candidates.jsonl", strict=True)]
    assert sorted(ids) == list(range(12)) and len(ids) == 12


def test_a_run_folder_outlives_its_input_mesh(tmp_path):
    mesh = tmp_path / "part.stl"
    shutil.copy(bundled("bar"), mesh)
    out = tmp_path / "run"
    assert graspstudio("run", mesh, "--num", "8", "--workers", "1", "--out", out).returncode == 0
    mesh.unlink()
    moved = tmp_path / "moved"
    out.rename(moved)
    info = json.loads((moved / "run.json").read_text())
    assert info["object_path"] == "object/part.stl"
    proc = graspstudio("robustness", moved, "--robustness", "1", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    proc = graspstudio("evaluate", moved, "--no-render", "--out", tmp_path / "eval")
    assert proc.returncode == 0, proc.stderr


def _without_timings(value):
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def test_robustness_twice_on_identical_runs_gives_identical_files(tmp_path):
    folders = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert graspstudio("run", bundled("bar"), "--num", "10", "--workers", "2", "--out", out).returncode == 0
        proc = graspstudio("robustness", out, "--robustness", "3", "--workers", "2")
        assert proc.returncode == 0, proc.stderr
        folders.append(out)
    for name in ("candidates.jsonl", "robustness.jsonl"):
        a, b = ([_without_timings(r) for r in read_jsonl(f / name, strict=True)] for f in folders)
        assert a == b and len(a) > 0, name
        keys = [(r["id"], str(r.get("trial", ""))) for r in a]
        assert keys == sorted(keys, key=lambda k: (k[0], k[1])) or name == "candidates.jsonl"
    summaries = [_without_timings(json.loads((f / "summary.json").read_text())) for f in folders]
    assert summaries[0] == summaries[1]
    grasps = [[line for line in (f / "grasps.xml").read_text().splitlines() if "created" not in line] for f in folders]
    assert grasps[0] == grasps[1]


def _batch_folder(tmp_path: Path) -> Path:
    """A good part and one that loads but cannot be prepared (zero volume): it fails at run time."""
    parts = tmp_path / "parts"
    parts.mkdir()
    shutil.copy(bundled("bar"), parts / "a_bar.stl")
    (parts / "b_plane.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\nf 1 2 3\nf 1 3 4\n")
    return parts


def test_batch_keep_going_runs_the_rest_and_lists_each_failure(tmp_path):
    parts = _batch_folder(tmp_path)
    root = tmp_path / "out"
    proc = graspstudio("batch", parts, "--num", "4", "--workers", "1", "--out", root, "--keep-going")
    assert proc.returncode == 1, proc.stderr
    combined = json.loads((root / "summary.json").read_text())
    assert combined["total"]["runs"] == 1 and combined["total"]["failed"] == 1
    (failure,) = combined["failures"]
    assert failure["object"].endswith("b_plane.obj") and "zero volume" in failure["error"]
    assert "failed: b_plane__parallel_jaw" in proc.stdout


def test_batch_without_keep_going_stops_with_one_line_and_a_summary_of_what_ran(tmp_path):
    parts = _batch_folder(tmp_path)
    root = tmp_path / "out"
    proc = graspstudio("batch", parts, "--num", "4", "--workers", "1", "--out", root)
    # a_bar ran (its progress is on stderr too); the batch stops at b_plane with one error line, no traceback
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("graspstudio: error: ") and "zero volume" in proc.stderr
    combined = json.loads((root / "summary.json").read_text())
    assert combined["total"]["runs"] == 1 and combined["failures"][0]["object"].endswith("b_plane.obj")


def test_workers_build_their_scene_from_the_parents_prepared_object(tmp_path):
    """The mesh is prepared once: workers get the prepared object, so they never read the mesh file
    (here it is gone before they start)."""
    from helpers import bar_candidate

    from graspstudio.core.geometry.objects import prepare_object
    from graspstudio.core.run.executors import ProcessExecutor, SceneSpec

    mesh = tmp_path / "bar.stl"
    shutil.copy(bundled("bar"), mesh)
    prepared = prepare_object(mesh)
    spec = SceneSpec(object_path=str(mesh), gripper="parallel_jaw")
    mesh.unlink()
    candidates = [bar_candidate((0.0, 0.0, -0.015), id=i) for i in range(4)]
    with ProcessExecutor(2) as executor:
        executor.start(spec, prepared=prepared)
        results = sorted(executor.run(spec, candidates), key=lambda r: r.candidate_id)
    assert [r.candidate_id for r in results] == [0, 1, 2, 3]
    assert all(r.outcome == "good" for r in results)
