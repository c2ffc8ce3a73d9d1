"""BENCHMARKS.md lists every target with its measured value."""

from __future__ import annotations

from graspstudio.core.bench.report import markdown
from graspstudio.core.bench.runner import BenchSize, totals


def _pair():
    return {
        "object": "bar",
        "gripper": "parallel_jaw",
        "candidates": 10,
        "outcomes": {"good": 5, "bad": 5},
        "prepare_cold_s": 0.1,
        "prepare_cached_s": 0.01,
        "sample_s": 0.1,
        "sampler_s_per_1000": 1.0,
        "validate_wall_s": {"1": 1.0, "2": 0.55},
        "engine_floor_s": 0.9,
        "overhead": {"1": 1.1, "2": 1.2},
        "speedup": 1.8,
        "time_per_validated_grasp_s": {"1": 0.22, "2": 0.13},
        "peak_rss_mb": {"1": 100.0, "2": 120.0},
        "rollout_batch_full_length_s": {"candidates": 10, "threads": 2, "wall_s": 1.0},
    }


def _results(pair):
    results = {
        "machine": {
            "date": "d",
            "cpu": "c",
            "cores": 2,
            "memory_gib": 1.0,
            "python": "3",
            "mujoco": "4",
            "graspstudio": "0",
        },
        "quick": True,
        "size": BenchSize.for_mode(True).__dict__,
        "workers": 2,
        "pairs": [pair],
        "scaling": {"object": "cylinder", "counts": [1, 10], "wall_s": [1.0, 10.0], "ratio": 10.0},
        "recording_s": 1.0,
    }
    return results


def test_report_lists_every_target():
    results = _results(_pair())
    results["totals"] = totals(results)
    assert results["totals"]["met"]["speedup"] and not results["totals"]["met"]["time_per_validated_grasp_s"]
    text = markdown(results)
    for label in ("time per validated grasp", "overhead", "speed-up", "peak RSS", "recording"):
        assert label in text


def test_a_quick_report_labels_its_rows_by_the_workload_that_ran():
    from graspstudio.core.config import SamplerConfig

    results = {"quick": True, "size": BenchSize.for_mode(True).__dict__, "scaling": {"counts": [200, 1000]}}
    from graspstudio.core.bench.report import _row_labels

    labels = _row_labels(results)
    assert labels["scaling_10k_over_1k"][0] == "1,000 candidates / 200 candidates"
    samples = max(SamplerConfig().num_samples, 150)
    assert labels["sampler_s"][0].startswith(f"sampler time for up to 150 candidates ({samples:,} surface samples)")
    full = {"quick": False, "size": BenchSize.for_mode(False).__dict__, "scaling": {"counts": [1000, 10000]}}
    assert _row_labels(full)["scaling_10k_over_1k"][0] == "10,000 candidates / 1,000 candidates"


def test_bench_without_write_never_touches_the_committed_files(tmp_path, monkeypatch):
    """`bench` writes to out/bench/ unless --write (the run itself is replaced by a stub here)."""
    import argparse

    from graspstudio.core.cli import bench as bench_cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(bench_cli, "run_bench", lambda quick, **_: {"quick": quick})
    written = []
    monkeypatch.setattr(
        bench_cli, "write_results", lambda results, root: written.append(root) or (root / "a", root / "b")
    )
    bench_cli.run(argparse.Namespace(quick=True, write=False, out=None))
    bench_cli.run(argparse.Namespace(quick=True, write=True, out=None))
    bench_cli.run(argparse.Namespace(quick=True, write=False, out="elsewhere"))
    assert [str(p) for p in written] == ["out/bench", ".", "elsewhere"]


def test_report_has_the_whole_run_stage_certified_and_geometry_figures():
    stage = {
        "requests": 16, "process_wall_s": 2.0, "rollout_threads_wall_s": 2.5, "engine_floor_s": 3.8,
        "push_floor_s": None, "overhead": 1.05, "cpu_overhead": 1.1, "steps": 100, "full_length_fraction": 0.9,
        "rollout_over_process": 1.25, "path": "process",
    }  # fmt: skip
    pair = {**_pair(), "stages": {"retrials": stage, "pushes": {**stage, "process_wall_s": 2.5}}}
    results = _results(pair)
    results["whole_run"] = {
        "objects": [
            {"object": "bar", "validated": 5, "wall_s": {"1": 2.0, "2": 1.0}, "speedup": 2.0, "outside_stages_s": 0.1}
        ],
        "time_per_validated_grasp_s": 0.02,
        "speedup": 1.9,
    }
    results["certified"] = {
        "0.5": {"certified": 4, "retrials": 16, "wall_s": 0.3, "time_per_certified_grasp_s": 0.075,
                "robustness_time_per_certified_grasp_s": 0.05},
    }  # fmt: skip
    setting = {"overall_agreement": 1.0, "mean_speed_vs_finest": 1.2}
    results["geometry"] = {
        "finest": "parts16_vall", "candidates_per_object": 10, "agreement_needed": 0.99,
        "settings": {"parts16_vall": setting, "parts16_v32": setting}, "cheapest_acceptable": "parts16_v32",
    }  # fmt: skip
    results["totals"] = totals(results)
    met, measured = results["totals"]["met"], results["totals"]["measured"]
    assert met["run_speedup"] and met["run_time_per_validated_grasp_s"] and met["time_per_certified_grasp_0.5_s"]
    assert met["retrials_overhead"] and not met["pushes_overhead"]
    assert measured["retrials_rollout_over_process"] == 1.25
    text = markdown(results)
    for label in ("Whole `graspstudio run`", "against their floor", "Certified grasps", "Collision geometry"):
        assert label in text
    assert "parts16_v32" in text


def test_an_only_run_replaces_its_workloads_and_keeps_the_others(tmp_path, monkeypatch):
    """`bench --only W --out DIR` over existing results: W's figures are the new ones, the rest stay,
    the totals follow, and the re-run is listed (the benchmark run itself is a stub here)."""
    import argparse
    import json

    from graspstudio.core.bench.report import write_results
    from graspstudio.core.cli import bench as bench_cli

    previous = _results(_pair())
    previous["quick"] = False
    previous["totals"] = totals(previous)
    write_results(previous, tmp_path)
    rerun = {**_results(_pair()), "quick": False, "recording_s": 7.0, "machine": {**previous["machine"], "date": "e"}}
    del rerun["pairs"], rerun["scaling"]
    monkeypatch.setattr(bench_cli, "run_bench", lambda **_: rerun)
    args = argparse.Namespace(quick=False, write=False, out=str(tmp_path), only=["recording"], repeats=1)
    assert bench_cli.run(args) == 0
    merged = json.loads((tmp_path / "bench" / "results.json").read_text())
    assert merged["recording_s"] == 7.0 and merged["pairs"] == previous["pairs"]
    assert merged["scaling"] == previous["scaling"] and merged["machine"]["date"] == "d"
    assert merged["totals"]["measured"]["recording_s"] == 7.0
    assert merged["reruns"] == [{"date": "e", "workloads": ["recording"], "repeats": 1}]
    assert "Re-measured on e with `--only recording`" in (tmp_path / "BENCHMARKS.md").read_text()
    rerun["machine"] = {**previous["machine"], "date": "f"}  # measured again: listed once, under its latest run
    assert bench_cli.run(args) == 0
    merged = json.loads((tmp_path / "bench" / "results.json").read_text())
    assert merged["reruns"] == [{"date": "f", "workloads": ["recording"], "repeats": 1}]


def test_a_quick_only_run_is_never_merged_into_full_results(tmp_path):
    import argparse

    import pytest

    from graspstudio.core.bench.report import write_results
    from graspstudio.core.cli import bench as bench_cli
    from graspstudio.core.errors import InputError

    previous = {**_results(_pair()), "quick": False}
    previous["totals"] = totals(previous)
    write_results(previous, tmp_path)
    before = (tmp_path / "bench" / "results.json").read_text()
    args = argparse.Namespace(quick=True, write=False, out=str(tmp_path), only=["recording"], repeats=None)
    with pytest.raises(InputError, match="cannot merge a quick run into full results"):
        bench_cli.run(args)
    assert (tmp_path / "bench" / "results.json").read_text() == before
