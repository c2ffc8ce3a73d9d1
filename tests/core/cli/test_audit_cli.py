"""`graspstudio audit RUN_DIR` and the audit that every `graspstudio run` ends with (the real console script)."""

from __future__ import annotations

import json

from cli_helpers import assert_one_line_error, graspstudio
from helpers import bundled

from graspstudio.core.run.audit import audit_sample


def test_run_then_audit_writes_report_tables_ids_and_summary(tmp_path):
    out = tmp_path / "run"
    proc = graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "rejected hand poses by rule: min_bite" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    # Every run ships an audit: the analytic check on all 12, re-trials on 10 % of them (2).
    assert summary["audit"]["analytic"]["candidates"] == 12 - summary["outcomes"]["collision"]
    assert summary["audit"]["half_timestep"]["candidates"] == 2
    assert "min_bite" in summary["sampler_rejections"]
    assert summary["object_preparation"]["mass_source"] == "mesh"

    proc = graspstudio("audit", out, "--sample", "4", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "audit analytic:" in proc.stdout and "audit perturbed:" in proc.stdout
    report = (out / "audit" / "report.md").read_text()
    for title in ("(a) analytic", "(b) re-trials at half the timestep", "(c) pose / friction / mass"):
        assert title in report
    assert report.count("| run \\ check | held | not held |") == 3
    detail = json.loads((out / "audit" / "audit.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    for check in ("analytic", "half_timestep", "perturbed"):
        block = summary["audit"][check]
        confusion = block["confusion"]
        assert sum(confusion.values()) == block["candidates"]
        disagreeing = block["disagreeing_ids"]
        assert len(disagreeing) == confusion["held_not"] + confusion["not_held"]
        assert block["agreement"] == (block["candidates"] - len(disagreeing)) / block["candidates"]
        for i in disagreeing:  # each disagreeing id is listed in the report with what the check said
            assert f"- {i}: run " in report
            assert str(i) in detail["notes"][check]
    assert summary["audit"]["half_timestep"]["candidates"] == 4
    assert detail["sampled_ids"] == audit_sample(
        [
            i
            for i in range(12)
            if json.loads((out / "candidates.jsonl").read_text().splitlines()[i])["outcome"] != "collision"
        ],
        4,
        0,
    )
    # The run's labels are reproduced at half the timestep on this sample (the physics is converged).
    assert summary["audit"]["half_timestep"]["agreement"] >= 0.75


def test_audit_of_a_folder_that_is_not_a_run(tmp_path):
    (tmp_path / "notes.txt").write_text("not a run")
    assert_one_line_error(graspstudio("audit", tmp_path), str(tmp_path), "not a run folder")
    assert not (tmp_path / "audit").exists()  # nothing half-written
    assert_one_line_error(graspstudio("audit", tmp_path / "missing"), "not a run folder")
