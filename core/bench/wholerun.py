"""Whole-job figures: the wall time of `graspstudio run` itself (a fresh process: imports, worker start,
preparation, sampling, validation, robustness, writing), per validated and per certified grasp.

`run` is started as a subprocess (`python -m graspstudio.core run ...`) so that nothing is warm that a
user's run would not have warm; the object's decomposition comes from the cache, as in any second run.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from graspstudio import assets
from graspstudio.core.run.adaptive import ABOVE
from graspstudio.core.run.folder import RunFolder

Log = Callable[[str], None]


def timed_run(object_name: str, *, candidates: int, workers: int, extra: Sequence[str] = ()) -> dict[str, Any]:
    """One `graspstudio run` of a bundled object: wall seconds and its summary.json."""
    with tempfile.TemporaryDirectory() as out:
        command = [
            sys.executable, "-m", "graspstudio.core", "run", str(assets.object_path(object_name)),
            "--num", str(candidates), "--set", f"sampler.num_samples={max(200, candidates)}",
            "--workers", str(workers), "--out", out, *extra,
        ]  # fmt: skip
        begin = time.perf_counter()
        proc = subprocess.run(command, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - begin
        if proc.returncode != 0:
            raise RuntimeError(f"graspstudio run failed: {proc.stderr.strip()[-500:]}")
        summary = RunFolder(Path(out)).read_summary()
    return {"wall_s": wall, "summary": summary.to_dict() if summary is not None else {}}


def bench_whole_runs(
    objects: Sequence[str], *, candidates: int, workers: int, repeats: int, log: Log
) -> dict[str, Any]:
    """Whole `run` wall time with 1 and `workers` workers over `objects`, medians of `repeats`: time per
    validated grasp (sampling and everything else included) and the whole-job speed-up."""
    per_object = []
    for name in objects:
        walls: dict[int, list[float]] = {1: [], workers: []}
        validated = 0
        stages: dict[str, float] = {}
        for _ in range(repeats):
            for count in sorted(walls):
                run = timed_run(name, candidates=candidates, workers=count)
                walls[count].append(run["wall_s"])
                validated = run["summary"]["validated"]
                if count == workers:
                    stages = run["summary"]["stage_wall_s"]
        wall_1, wall_n = statistics.median(walls[1]), statistics.median(walls[workers])
        entry = {
            "object": name,
            "candidates": candidates,
            "validated": validated,
            "wall_s": {"1": wall_1, str(workers): wall_n},
            "runs_s": {str(k): v for k, v in walls.items()},
            "stage_wall_s": stages,
            "outside_stages_s": wall_n - sum(stages.values()),
            "speedup": wall_1 / wall_n,
        }
        per_object.append(entry)
        log(
            f"  run {name:>10}: {validated} validated, wall {wall_1:6.2f} s (1) {wall_n:6.2f} s ({workers}), "
            f"speed-up {entry['speedup']:.2f}, {wall_n / validated if validated else float('nan'):.4f} s/grasp"
        )
    validated = sum(e["validated"] for e in per_object)
    wall_1 = sum(e["wall_s"]["1"] for e in per_object)
    wall_n = sum(e["wall_s"][str(workers)] for e in per_object)
    return {
        "objects": per_object,
        "time_per_validated_grasp_s": wall_n / validated if validated else None,
        "time_per_validated_grasp_1_worker_s": wall_1 / validated if validated else None,
        "speedup": wall_1 / wall_n if wall_n else None,
    }


def bench_certified(
    objects: Sequence[str],
    *,
    candidates: int,
    workers: int,
    repeats: int,
    thresholds: Sequence[float] = (0.5, 0.8),
    log: Log,
) -> dict[str, Any]:
    """Whole `run --robustness auto --min-robustness R` wall time per certified grasp (its 95 % Wilson
    interval wholly above R), medians of `repeats`, over `objects`."""
    out: dict[str, Any] = {}
    for threshold in thresholds:
        walls, certified, trials_used, stage_s = [], 0, 0, []
        for name in objects:
            runs = [
                timed_run(
                    name,
                    candidates=candidates,
                    workers=workers,
                    extra=("--robustness", "auto", "--min-robustness", str(threshold)),
                )
                for _ in range(repeats)
            ]
            walls.append(statistics.median(r["wall_s"] for r in runs))
            block = runs[0]["summary"]["robustness"]
            certified += block["verdicts"][ABOVE]
            trials_used += block["trials_used"]
            stage_s.append(statistics.median(r["summary"]["robustness"]["wall_s"] for r in runs))
        entry = {
            "min_robustness": threshold,
            "candidates_per_object": candidates,
            "certified": certified,
            "retrials": trials_used,
            "wall_s": sum(walls),
            "robustness_stage_s": sum(stage_s),
            "time_per_certified_grasp_s": sum(walls) / certified if certified else None,
            "robustness_time_per_certified_grasp_s": sum(stage_s) / certified if certified else None,
        }
        out[f"{threshold:g}"] = entry
        log(
            f"  certified >= {threshold:g}: {certified} grasps, {trials_used} re-trials, whole run {sum(walls):.2f} s, "
            f"{entry['time_per_certified_grasp_s'] or float('nan'):.4f} s per certified grasp"
        )
    return out
