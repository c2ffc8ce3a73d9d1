"""`graspstudio run --robustness K --disturb` and `graspstudio robustness RUN_DIR` (the real console script)."""

from __future__ import annotations

import json

from cli_helpers import assert_one_line_error, graspstudio
from helpers import bundled

from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import read_grasps


def test_run_with_robustness_and_disturbance_then_more_retrials(tmp_path):
    out = tmp_path / "run"
    proc = graspstudio(
        "run",
        bundled("cylinder"),
        "--num",
        "10",
        "--workers",
        "1",
        "--robustness",
        "3",
        "--pose-noise",
        "3mm,4deg",
        "--disturb",
        "--min-robustness",
        "0.6",
        "--out",
        out,
    )
    assert proc.returncode == 0, proc.stderr
    assert "robustness:" in proc.stdout and "disturbance:" in proc.stdout
    records = {r["id"]: r for r in read_jsonl(out / "candidates.jsonl")}
    assert len(records) == 10  # still one line per candidate
    grasps_records = [r for r in records.values() if r["outcome"] in ("good", "discovery")]
    assert grasps_records
    for record in records.values():
        is_grasp = record["outcome"] in ("good", "discovery")
        assert ("robustness" in record) == is_grasp and ("disturbance_passed" in record) == is_grasp
        if is_grasp:
            assert record["robustness_trials"] == 3 and len(record["robustness_outcomes"]) == 3
            ok = sum(o in ("good", "discovery") for o in record["robustness_outcomes"])
            assert record["robustness"] == ok / 3
    journal = read_jsonl(out / "robustness.jsonl")
    assert len(journal) == 3 * len(grasps_records)

    grasp_set = read_grasps(out / "grasps.xml")  # validates against the XSD
    kept = sorted(r["id"] for r in grasps_records if r["robustness"] >= 0.6)
    assert sorted(g.candidate_id for g in grasp_set.grasps) == kept
    for grasp in grasp_set.grasps:
        record = records[grasp.candidate_id]
        assert float(grasp.extra["robustness"]) == record["robustness"] and grasp.extra["robustness_trials"] == "3"
        assert grasp.extra["disturbance_passed"] == ("true" if record["disturbance_passed"] else "false")
        assert grasp.extra["disturbance_failed"].split() == record["disturbance_failed"]
    assert grasp_set.config["robustness"]["pose_noise_m"] == 0.003 and grasp_set.config["trial"]["disturb"] is True

    summary = json.loads((out / "summary.json").read_text())
    block = summary["robustness"]
    assert block["grasps"] == len(grasps_records) and block["trials_per_grasp"] == 3
    assert sum(block["histogram"]["counts"]) == len(grasps_records) and block["grasps_written"] == len(kept)
    assert block["at_least_min_robustness"] == len(kept) and 0.0 <= block["mean"] <= 1.0
    assert summary["disturbance"]["tested"] == len(grasps_records)
    assert "robustness" in summary["stage_wall_s"]

    # Two more re-trials per grasp on two workers: the first three are reused, not run again.
    proc = graspstudio("robustness", out, "--robustness", "5", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    block = json.loads((out / "summary.json").read_text())["robustness"]
    assert block["retrials_reused"] == 3 * len(grasps_records) and block["retrials_run"] == 2 * len(grasps_records)
    again = {r["id"]: r for r in read_jsonl(out / "candidates.jsonl")}
    for cid, record in again.items():
        if "robustness" in record:
            assert record["robustness_trials"] == 5
            assert record["robustness_outcomes"][:3] == records[cid]["robustness_outcomes"]
            assert record["disturbance_failed"] == records[cid]["disturbance_failed"]
    assert json.loads((out / "run.json").read_text())["config"]["robustness"]["trials"] == 5
    assert len(read_jsonl(out / "robustness.jsonl")) == 5 * len(grasps_records)


def test_robustness_adds_the_disturbance_test_to_a_plain_run(tmp_path):
    out = tmp_path / "run"
    assert graspstudio("run", "--num", "6", "--workers", "1", "--out", out).returncode == 0
    before = {r["id"]: r for r in read_jsonl(out / "candidates.jsonl")}
    proc = graspstudio("robustness", out, "--robustness", "2", "--disturb", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stdout
    after = {r["id"]: r for r in read_jsonl(out / "candidates.jsonl")}
    for cid, record in before.items():
        assert {k: after[cid][k] for k in record} == record  # nothing the run wrote changes
        assert ("disturbance_passed" in after[cid]) == (record["outcome"] in ("good", "discovery"))
    assert all("disturbance_passed" in g.extra for g in read_grasps(out / "grasps.xml").grasps)


def test_bad_robustness_arguments_are_one_line_errors(tmp_path):
    assert_one_line_error(
        graspstudio("run", "--num", "4", "--robustness", "2", "--pose-noise", "2cm,3deg", "--out", tmp_path / "a"),
        "--pose-noise",
    )
    assert not (tmp_path / "a").exists()
    assert_one_line_error(
        graspstudio("run", "--num", "4", "--min-robustness", "0.5", "--out", tmp_path / "b"), "--robustness K"
    )
    assert_one_line_error(
        graspstudio("run", "--num", "4", "--robustness", "2", "--param-noise", "1.5", "--out", tmp_path / "c"),
        "param-noise",
    )
    assert_one_line_error(graspstudio("robustness", tmp_path), "not a run folder")


def test_run_with_robustness_auto_records_interval_verdict_and_trials_used(tmp_path):
    from lxml import etree

    from graspstudio.core.formats.grasp_file import schema_path

    out = tmp_path / "auto"
    proc = graspstudio(
        "run", bundled("cylinder"), "--num", "8", "--workers", "1", "--robustness", "auto", "--min-robustness", "0.5",
        "--out", out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "adaptive:" in proc.stdout
    records = [r for r in read_jsonl(out / "candidates.jsonl") if r["outcome"] in ("good", "discovery")]
    assert records
    for record in records:
        trials = record["robustness_trials"]
        assert trials % 4 == 0 and 4 <= trials <= 32 and len(record["robustness_outcomes"]) == trials
        assert record["robustness_low"] <= record["robustness"] <= record["robustness_high"]
        assert record["robustness_verdict"] in ("above", "below", "undecided")
    grasps = read_grasps(out / "grasps.xml").grasps
    assert grasps and all("robustness_verdict" in g.extra and "robustness_low" in g.extra for g in grasps)
    assert etree.XMLSchema(etree.parse(str(schema_path()))).validate(etree.parse(str(out / "grasps.xml")))
    summary = json.loads((out / "summary.json").read_text())["robustness"]
    assert summary["adaptive"] and summary["trials_used"] == sum(r["robustness_trials"] for r in records)


def test_robustness_auto_without_a_threshold_is_one_line(tmp_path):
    proc = graspstudio("run", bundled("cylinder"), "--num", "4", "--robustness", "auto", "--out", tmp_path / "x")
    assert_one_line_error(proc, "--min-robustness")
