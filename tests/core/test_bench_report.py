"""BENCHMARKS.md lists every target with its measured value."""

from __future__ import annotations

from graspstudio.core.bench.report import markdown
from graspstudio.core.bench.runner import BenchSize, totals


def test_report_lists_every_target():
    pair = {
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
    results["totals"] = totals(results)
    assert results["totals"]["met"]["speedup"] and not results["totals"]["met"]["time_per_validated_grasp_s"]
    text = markdown(results)
    for label in ("time per validated grasp", "overhead", "speed-up", "peak RSS", "recording"):
        assert label in text
