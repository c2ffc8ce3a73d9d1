"""Jobs: resumable runs (killed with SIGKILL and resumed) and many-object batches."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import time

import pytest
from cli_helpers import GRASPSTUDIO, graspstudio
from helpers import bundled, trial_fields

from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import read_grasps


def _comparable(folder):
    records = read_jsonl(folder / "candidates.jsonl")
    by_id = {}
    for record in records:
        by_id.setdefault(record["id"], []).append(trial_fields(record))
    grasps = read_grasps(folder / "grasps.xml")
    return by_id, grasps.grasps, grasps.config


def _kill_when(folder, lines: int, command: list[str]) -> None:
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    jsonl = folder / "candidates.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if jsonl.exists() and jsonl.read_bytes().count(b"\n") >= lines:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path):
    args = ["run", str(bundled("cylinder")), "--num", "32", "--seed", "1", "--workers", "2"]
    reference = tmp_path / "reference"
    assert graspstudio(*args, "--out", reference).returncode == 0

    killed = tmp_path / "killed"
    _kill_when(killed, random.Random().randint(4, 20), [GRASPSTUDIO, *args, "--out", str(killed)])
    with open(killed / "candidates.jsonl", "ab") as jsonl:
        jsonl.write(b'{"id": 31, "mode": "outer", "outc')  # a line cut by the kill
    proc = graspstudio(*args, "--out", killed, "--resume")
    assert proc.returncode == 0, proc.stderr

    ref_results, ref_grasps, ref_config = _comparable(reference)
    results, grasps, config = _comparable(killed)
    assert all(len(entries) == 1 for entries in results.values())  # every candidate exactly once
    assert results == ref_results
    assert grasps == ref_grasps and config == ref_config
    assert json.loads((killed / "summary.json").read_text())["resumed_candidates"] > 0


def test_resume_refuses_a_folder_of_another_run(tmp_path):
    out = tmp_path / "run"
    assert graspstudio("run", "--num", "6", "--workers", "1", "--out", out).returncode == 0
    proc = graspstudio(
        "run", "--num", "6", "--workers", "1", "--out", out, "--resume", "--set", "trial.fall_distance_m=0.02"
    )
    assert proc.returncode == 2 and "cannot resume" in proc.stderr


def test_batch_over_three_objects_interrupted_and_resumed_completes_all(tmp_path):
    objects = tmp_path / "objects"
    objects.mkdir()
    for name in ("bar", "cylinder", "l_bracket"):
        shutil.copy(bundled(name), objects / f"{name}.stl")
    root = tmp_path / "out"
    command = [GRASPSTUDIO, "batch", str(objects), "--num", "16", "--workers", "2", "--out", str(root)]
    # Kill it inside the second object's run.
    _kill_when(root / "cylinder__parallel_jaw", 3, command)
    assert not (root / "l_bracket__parallel_jaw" / "summary.json").exists()
    proc = subprocess.run([*command, "--resume"], check=False, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "already complete" in proc.stdout  # the bar was not run again
    combined = json.loads((root / "summary.json").read_text())
    assert combined["total"]["runs"] == 3 and combined["total"]["candidates"] == 48
    for name in ("bar", "cylinder", "l_bracket"):
        records = read_jsonl(root / f"{name}__parallel_jaw" / "candidates.jsonl")
        assert sorted(r["id"] for r in records) == list(range(16))


def test_batch_manifest_with_per_object_settings(tmp_path):
    manifest = tmp_path / "parts.toml"
    manifest.write_text(
        f'[[objects]]\npath = "{bundled("bar")}"\nmass_kg = 0.05\n\n[[objects]]\npath = "{bundled("ring")}"\nmode = "inner"\n'
    )
    root = tmp_path / "out"
    proc = graspstudio("batch", manifest, "--num", "8", "--workers", "1", "--out", root)
    assert proc.returncode == 0, proc.stderr
    ring = read_jsonl(root / "ring__parallel_jaw" / "candidates.jsonl")
    assert ring and {r["mode"] for r in ring} == {"inner"}
    bar_run = json.loads((root / "bar__parallel_jaw" / "run.json").read_text())
    assert bar_run["config"]["object"]["mass_kg"] == 0.05


@pytest.mark.parametrize(
    "text, fragment", [("[[objects]]\nunits = 'mm'\n", "needs a path"), ("nope = [", "not valid TOML")]
)
def test_bad_manifest_is_one_line(tmp_path, text, fragment):
    manifest = tmp_path / "bad.toml"
    manifest.write_text(text)
    proc = graspstudio("batch", manifest, "--out", tmp_path / "out")
    assert proc.returncode == 2 and fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def _trial_lines(path):
    return {json.dumps(trial_fields(r), sort_keys=True) for r in read_jsonl(path)}


def test_prefetched_batch_on_two_workers_writes_what_the_staged_serial_batch_writes(tmp_path, monkeypatch):
    from graspstudio.core.config import Config, SamplerConfig
    from graspstudio.core.run import summary
    from graspstudio.core.run.batch import run_batch
    from graspstudio.core.run.executors import ProcessExecutor, SerialExecutor
    from graspstudio.core.run.job import Job

    monkeypatch.setattr(summary, "now_iso", lambda: "2026-01-01T00:00:00+00:00")  # the one line that may differ
    config = Config().replace(sampler=SamplerConfig(max_candidates=10, num_samples=60, seed=4))
    jobs = [Job(object_path=bundled(name), gripper="parallel_jaw", config=config) for name in ("bar", "l_bracket")]
    log = lambda line: None  # noqa: E731
    staged = run_batch(jobs, root=tmp_path / "staged", executor=SerialExecutor(), workers=1, prefetch=False, log=log)
    with ProcessExecutor(2, chunk_size=1) as executor:
        streamed = run_batch(jobs, root=tmp_path / "streamed", executor=executor, workers=2, prefetch=True, log=log)
    assert staged["total"]["candidates"] == streamed["total"]["candidates"] == 20
    for name in ("bar", "l_bracket"):
        a, b = tmp_path / "staged" / f"{name}__parallel_jaw", tmp_path / "streamed" / f"{name}__parallel_jaw"
        assert _trial_lines(a / "candidates.jsonl") == _trial_lines(b / "candidates.jsonl")
        assert read_grasps(a / "grasps.xml").grasps  # something to compare
        assert (a / "grasps.xml").read_bytes() == (b / "grasps.xml").read_bytes()
        assert (a / "candidates.json").read_bytes() == (b / "candidates.json").read_bytes()


def test_a_run_whose_workers_start_while_it_samples_writes_what_a_staged_run_writes(tmp_path, monkeypatch):
    """run_job starts the pool before it prepares and samples (the workers get the prepared object later);
    the same job staged first and validated serially writes the same candidates.jsonl (as a set) and
    byte-identical grasps.xml and candidates.json."""
    from graspstudio.core.config import Config, SamplerConfig
    from graspstudio.core.run import summary
    from graspstudio.core.run.executors import ProcessExecutor, SerialExecutor
    from graspstudio.core.run.folder import RunFolder
    from graspstudio.core.run.job import Job, run_job, stage_job, validate_job

    monkeypatch.setattr(summary, "now_iso", lambda: "2026-01-01T00:00:00+00:00")
    config = Config().replace(sampler=SamplerConfig(max_candidates=12, num_samples=60, seed=5))
    job = Job(object_path=bundled("l_bracket"), gripper="parallel_jaw", config=config)
    log = lambda line: None  # noqa: E731
    staged_folder, overlapped_folder = RunFolder(tmp_path / "staged"), RunFolder(tmp_path / "overlapped")
    staged = stage_job(job, folder=staged_folder)
    validate_job(staged, executor=SerialExecutor(), workers=1, log=log)
    with ProcessExecutor(2, chunk_size=1) as executor:
        report = run_job(job, folder=overlapped_folder, executor=executor, workers=2, log=log)
    assert len(report.results) == 12
    a, b = staged_folder.path, overlapped_folder.path
    assert _trial_lines(a / "candidates.jsonl") == _trial_lines(b / "candidates.jsonl")
    assert read_grasps(a / "grasps.xml").grasps
    assert (a / "grasps.xml").read_bytes() == (b / "grasps.xml").read_bytes()
    assert (a / "candidates.json").read_bytes() == (b / "candidates.json").read_bytes()
