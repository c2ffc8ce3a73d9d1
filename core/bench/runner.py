"""`graspstudio bench`: a fixed, seeded workload that measures each stage against the engine's floor.

The floor is the same trials' physics run with no Python per step: `mujoco.rollout` (one thread) from
the same initial states with the same per-step controls, each trial for as many steps as it took in
the pipeline. `overhead = validation wall × workers / floor` is then what the pipeline adds.
Other packages add benchmarks through the entry-point group `graspstudio.benchmarks` (a callable
taking `quick: bool` and returning a JSON-able dict).
"""

from __future__ import annotations

import platform
import resource
import statistics
import tempfile
import time
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Sequence

import mujoco

from graspstudio import assets
from graspstudio.core.bench.agreement import bench_timestep_agreement
from graspstudio.core.bench.floor import engine_floor_s, rollout_batch_s
from graspstudio.core.bench.geometry import bench_geometry
from graspstudio.core.bench.stages import bench_stages
from graspstudio.core.bench.wholerun import bench_certified, bench_whole_runs
from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import DEFAULT_GRIPPER, known_grippers, load_gripper
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor, available_cores
from graspstudio.core.run.recording import bench_recording
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.vocabulary import Candidate, Outcome, TrialResult

BUNDLED = assets.BUNDLED_OBJECTS
REAL_GRIPPER_OBJECTS = ("bar", "cylinder")
TARGETS = {
    "time_per_validated_grasp_s": 0.06,
    # default protocol (pushes and discovery re-validation included); the paper protocol's was 0.05.
    "timestep_agreement_min": 0.97,
    "overhead": 1.15,
    "speedup": 1.8,
    "scaling_10k_over_1k": 10.2,
    "peak_rss_mb_per_worker": 400.0,
    "sampler_s": 2.0,
    "recording_s": 3.0,
    # The whole job (a fresh `graspstudio run`), every stage against its floor, certified grasps.
    "run_time_per_validated_grasp_s": 0.03,
    "run_speedup": 1.85,
    "retrials_overhead": 1.10,
    "pushes_overhead": 1.10,
    "time_per_certified_grasp_0.5_s": 0.10,
}
HIGHER_IS_BETTER = ("speedup", "run_speedup", "timestep_agreement_min")

Log = Callable[[str], None]


@dataclass(frozen=True)
class BenchSize:
    """How big the workload is."""

    candidates: int
    repeats: int
    scaling: tuple[int, int]

    stage_grasps: int = 50
    """Grasps per pair whose re-trials (K = 8) and pushes are benchmarked against their floor."""
    certified_candidates: int = 200
    """Candidates per object of the `--robustness auto` runs (time per certified grasp)."""
    geometry_candidates: int = 200
    """Candidates per object of the collision-geometry sweep."""

    @staticmethod
    def for_mode(quick: bool) -> "BenchSize":
        """The full workload, or a quick one for a smoke check."""
        if quick:
            return BenchSize(150, 1, (200, 1000), stage_grasps=8, certified_candidates=20, geometry_candidates=20)
        return BenchSize(1000, 3, (1000, 10000))


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        memory_gib = int(Path("/proc/meminfo").read_text().split()[1]) / 2**20
    except (OSError, IndexError, ValueError):
        memory_gib = float("nan")
    return {
        "cpu": cpu,
        "cores": available_cores(),
        "memory_gib": round(memory_gib, 1),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "graspstudio": _version("graspstudio"),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def _validate(
    spec: SceneSpec, candidates: Sequence[Candidate], workers: int
) -> tuple[float, list[TrialResult], float, float]:
    """(wall s, results in candidate order, peak RSS MB of a worker, cold-pool wall s) with `workers`.

    With several workers the pool is warm, as in `run`, where the workers start and compile the scene
    while the parent samples; the cold figure (spawning, importing, compiling included) is kept too.
    """
    if workers == 1:
        scene = spec.build()
        begin = time.perf_counter()
        results = list(SerialExecutor(scene).run(spec, candidates))
        wall = time.perf_counter() - begin
        return (
            wall,
            sorted(results, key=lambda r: r.candidate_id),
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            wall,
        )
    with ProcessExecutor(workers) as executor:
        begin = time.perf_counter()
        list(executor.run(spec, candidates[: 2 * workers]))
        cold_start = time.perf_counter() - begin
        begin = time.perf_counter()
        results = list(executor.run(spec, candidates))
        wall = time.perf_counter() - begin
        rss = max(executor.worker_peak_rss_mb().values())
    results.sort(key=lambda r: r.candidate_id)
    return wall, results, rss, cold_start


def bench_pair(
    object_name: str, gripper: str, *, size: BenchSize, workers: int, log: Log, config: Config | None = None
) -> dict[str, Any]:
    """Every stage for one (bundled object, gripper) pair; validation repeated, medians reported."""
    config = config or Config()
    path = assets.object_path(object_name)
    with tempfile.TemporaryDirectory() as cache:
        cold_config = replace(config.object, cache_dir=cache)
        begin = time.perf_counter()
        prepare_object(path, cold_config)
        prepare_cold = time.perf_counter() - begin
        begin = time.perf_counter()
        prepared = prepare_object(path, cold_config)
        prepare_cached = time.perf_counter() - begin
    sampler = replace(
        config.sampler, max_candidates=size.candidates, num_samples=max(config.sampler.num_samples, size.candidates)
    )
    hand = load_gripper(gripper)
    sample_times, candidates = [], ()
    for _ in range(size.repeats):
        begin = time.perf_counter()
        candidates = sample_candidates(prepared, hand.finger_geometry, sampler).candidates
        sample_times.append(time.perf_counter() - begin)
    candidates = list(candidates)
    sample_s = statistics.median(sample_times)
    spec = SceneSpec(object_path=str(path), gripper=gripper, config=config)
    runs: dict[int, list[float]] = {1: [], workers: []}
    rss: dict[int, float] = {}
    pool_start: list[float] = []
    results: list[TrialResult] = []
    for _ in range(size.repeats):
        for count in sorted(runs):
            wall, results, peak, cold = _validate(spec, candidates, count)
            runs[count].append(wall)
            rss[count] = max(rss.get(count, 0.0), peak)
            if count > 1:
                pool_start.append(cold)
    scene = build_scene(prepared, hand, config)
    floor = statistics.median(engine_floor_s(scene, candidates, results) for _ in range(size.repeats))
    floor_cpu = engine_floor_s(scene, candidates, results, clock=time.thread_time)
    begin = time.thread_time()
    list(SerialExecutor(scene).run(spec, candidates))
    validate_cpu = time.thread_time() - begin
    rollout_2 = rollout_batch_s(scene, candidates[: min(len(candidates), 200)], threads=workers)

    grasp_ids = [r.candidate_id for r in results if r.is_grasp][: size.stage_grasps]
    chosen = [c for c in candidates if c.id in set(grasp_ids)]
    by_id = {r.candidate_id: r for r in results}
    stages = bench_stages(
        spec, scene, chosen, [by_id[c.id] for c in chosen], workers=workers, repeats=size.repeats, trials=8, log=log
    )
    outcomes = {o: sum(r.outcome == o for r in results) for o in sorted({r.outcome for r in results})}
    validated = outcomes.get(Outcome.GOOD, 0)
    wall_1, wall_n = statistics.median(runs[1]), statistics.median(runs[workers])
    entry = {
        "object": object_name,
        "gripper": gripper,
        "candidates": len(candidates),
        "outcomes": outcomes,
        "valid_fraction": (validated + outcomes.get(Outcome.DISCOVERY, 0)) / len(candidates) if candidates else None,
        "prepare_cold_s": prepare_cold,
        "prepare_cached_s": prepare_cached,
        "sample_s": sample_s,
        "sampler_s_per_1000": 1000.0 * sample_s / len(candidates) if candidates else None,
        "validate_wall_s": {"1": wall_1, str(workers): wall_n},
        "validate_runs_s": {str(k): v for k, v in runs.items()},
        "pool_start_s": statistics.median(pool_start) if pool_start else None,
        "candidates_per_s": {"1": len(candidates) / wall_1, str(workers): len(candidates) / wall_n},
        "time_per_validated_grasp_s": {
            "1": (sample_s + wall_1) / validated if validated else None,
            str(workers): (sample_s + wall_n) / validated if validated else None,
        },
        "steps": int(sum(r.steps for r in results)),
        "engine_floor_s": floor,
        "overhead": {"1": wall_1 / floor, str(workers): wall_n * workers / floor},
        "cpu_overhead": validate_cpu / floor_cpu if floor_cpu else None,
        "speedup": wall_1 / wall_n,
        "peak_rss_mb": {"1": rss[1], str(workers): rss[workers]},
        "rollout_batch_full_length_s": {
            "candidates": min(len(candidates), 200),
            "threads": workers,
            "wall_s": rollout_2,
        },
        "stages": stages,
    }
    log(
        f"  {object_name:>10} {gripper:<13} {len(candidates):5d} cand  sample {sample_s:5.2f} s  "
        f"validate {wall_1:6.2f} s (1) {wall_n:6.2f} s ({workers})  floor {floor:6.2f} s  "
        f"overhead {entry['overhead']['1']:.2f}/{entry['overhead'][str(workers)]:.2f}  "
        f"s/grasp {entry['time_per_validated_grasp_s'][str(workers)] or float('nan'):.4f}"
    )
    return entry


def bench_scaling(*, size: BenchSize, workers: int, log: Log, config: Config | None = None) -> dict[str, Any]:
    """Validation wall time of the small and the large candidate count on the cylinder, all workers.

    The large set is made of seeded sampler runs with different seeds, renumbered: a fixed workload.
    """
    config = config or Config()
    path = assets.object_path("cylinder")
    prepared = prepare_object(path, config.object)
    fingers = load_gripper(DEFAULT_GRIPPER).finger_geometry
    small, large = size.scaling
    pool: list[Candidate] = []
    seed = 0
    while len(pool) < large:
        sampler = replace(config.sampler, seed=seed, max_candidates=min(1000, large), num_samples=2000)
        pool += sample_candidates(prepared, fingers, sampler).candidates
        seed += 1
    pool = [replace(c, id=i) for i, c in enumerate(pool[:large])]
    spec = SceneSpec(object_path=str(path), gripper=DEFAULT_GRIPPER, config=config)
    with ProcessExecutor(workers) as executor:
        list(executor.run(spec, pool[: 2 * workers]))  # start the workers and compile their scenes
        times = {}
        for count in (small, large):
            begin = time.perf_counter()
            list(executor.run(spec, pool[:count]))
            times[count] = time.perf_counter() - begin
    ratio = times[large] / times[small]
    log(
        f"  scaling: {small} candidates {times[small]:.2f} s, {large} candidates {times[large]:.2f} s, ratio {ratio:.2f}"
    )
    return {"object": "cylinder", "counts": [small, large], "wall_s": [times[small], times[large]], "ratio": ratio}


WORKLOADS = ("pairs", "scaling", "whole_run", "certified", "geometry", "recording", "agreement", "plugins")


def run_bench(
    *, quick: bool = False, log: Log = print, only: Sequence[str] = (), repeats: int | None = None
) -> dict[str, Any]:
    """The whole benchmark (or the `only` workloads; `repeats` overrides the size's); returns the results
    (the CLI writes them)."""
    size = BenchSize.for_mode(quick)
    if repeats is not None:
        size = replace(size, repeats=repeats)
    workers = available_cores()
    wanted = set(only or WORKLOADS)
    results: dict[str, Any] = {"machine": machine_info(), "quick": quick, "size": size.__dict__, "workers": workers}
    results["protocol"] = Config().trial.protocol
    log(
        f"graspstudio bench ({'quick' if quick else 'full'}, protocol {results['protocol']}): {workers} cores, "
        f"{size.candidates} candidates per object, {size.repeats} repeats"
    )
    if "agreement" in wanted:
        results["timestep_agreement"] = bench_timestep_agreement(
            candidates=100 if quick else 200, workers=workers, log=log
        )
    if "pairs" in wanted:
        results["pairs"] = bench_pairs(size=size, workers=workers, log=log, results=results)
    if "scaling" in wanted:
        results["scaling"] = bench_scaling(size=size, workers=workers, log=log)

    if "whole_run" in wanted:
        results["whole_run"] = bench_whole_runs(
            BUNDLED, candidates=size.candidates, workers=workers, repeats=size.repeats, log=log
        )
    if "certified" in wanted:
        results["certified"] = bench_certified(
            BUNDLED, candidates=size.certified_candidates, workers=workers, repeats=size.repeats, log=log
        )
    if "geometry" in wanted:
        results["geometry"] = bench_geometry(BUNDLED, candidates=size.geometry_candidates, log=log)
    if "recording" in wanted:
        results["recording_s"] = bench_recording(repeats=size.repeats)
        log(f"  recording a full trial (30 fps, 640x480): {results['recording_s']:.2f} s")
    if "plugins" in wanted:
        for entry_point in metadata.entry_points(group="graspstudio.benchmarks"):
            results[entry_point.name] = entry_point.load()(quick=quick)
            log(f"  {entry_point.name}: {results[entry_point.name]}")
    if "pairs" in results:
        results["totals"] = totals(results)
    return results


_RUN_KEYS = ("machine", "quick", "size", "workers", "protocol", "totals", "reruns")
"""What describes a whole bench run rather than one workload's figures."""


def merge_results(previous: dict[str, Any], rerun: dict[str, Any], *, only: Sequence[str]) -> dict[str, Any]:
    """`previous` with the workloads of an `--only` run replaced by `rerun`'s (the re-run's date, size and
    workloads listed under "reruns"); the totals are recomputed."""
    for key in ("quick", "protocol", "workers"):
        if previous.get(key) != rerun.get(key):
            raise InputError(
                f"cannot merge: the committed results have {key} {previous.get(key)!r}, this run {rerun.get(key)!r}; "
                "run the whole benchmark"
            )
    merged = dict(previous)
    merged.update({key: value for key, value in rerun.items() if key not in _RUN_KEYS})
    entry = {"date": rerun["machine"]["date"], "workloads": sorted(set(only)), "repeats": rerun["size"]["repeats"]}
    earlier = []  # each workload is listed under the run that measured it last
    for old in previous.get("reruns", []):
        kept = [w for w in old["workloads"] if w not in entry["workloads"]]
        if kept:
            earlier.append({**old, "workloads": kept})
    merged["reruns"] = [*earlier, entry]
    if "pairs" in merged:
        merged["totals"] = totals(merged)
    return merged


def bench_pairs(*, size: BenchSize, workers: int, log: Log, results: dict[str, Any]) -> list[dict[str, Any]]:
    """Every bundled object with the default gripper, and the 2F-85 pairs when its files load (else
    `results["robotiq_2f85_skipped"]` says why)."""
    pairs = [(name, DEFAULT_GRIPPER) for name in BUNDLED]
    if "robotiq_2f85" in known_grippers():
        try:
            load_gripper("robotiq_2f85")
            pairs += [(name, "robotiq_2f85") for name in REAL_GRIPPER_OBJECTS]
        except Exception as exc:  # noqa: BLE001 - not available offline: say so, bench the rest
            results["robotiq_2f85_skipped"] = str(exc)
            log(f"  robotiq_2f85 skipped: {exc}")
    return [bench_pair(o, g, size=size, workers=workers, log=log) for o, g in pairs]


def totals(results: dict[str, Any]) -> dict[str, Any]:
    """The headline figures over the bundled objects with the default gripper, against the targets."""
    workers = str(results["workers"])
    default = [p for p in results["pairs"] if p["gripper"] == DEFAULT_GRIPPER]
    validated = sum(p["outcomes"].get(Outcome.GOOD, 0) for p in default)
    busy_n = sum(p["sample_s"] + p["validate_wall_s"][workers] for p in default)
    busy_1 = sum(p["sample_s"] + p["validate_wall_s"]["1"] for p in default)
    wall_1 = sum(p["validate_wall_s"]["1"] for p in default)
    wall_n = sum(p["validate_wall_s"][workers] for p in default)
    floor = sum(p["engine_floor_s"] for p in default)
    measured = {
        "time_per_validated_grasp_s": busy_n / validated if validated else None,
        "time_per_validated_grasp_1_worker_s": busy_1 / validated if validated else None,
        "overhead": wall_n * int(workers) / floor,
        "overhead_1_worker": wall_1 / floor,
        "speedup": wall_1 / wall_n,
        "scaling_10k_over_1k": results["scaling"]["ratio"] if "scaling" in results else None,
        "peak_rss_mb_per_worker": max(p["peak_rss_mb"][workers] for p in results["pairs"]),
        "sampler_s": max(p["sample_s"] for p in default),
        "recording_s": results.get("recording_s"),
        "timestep_agreement_min": results["timestep_agreement"]["min_agreement"]
        if "timestep_agreement" in results
        else None,
        **_cost_figures(results, default),
    }
    met = {}
    for key, target in TARGETS.items():
        value = measured.get(key)
        met[key] = value is not None and (value >= target if key in HIGHER_IS_BETTER else value <= target)
    return {"measured": measured, "targets": TARGETS, "met": met}


def _cost_figures(results: dict[str, Any], default: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Whole-run, per-stage overhead and certified-grasp headline figures (absent parts give None)."""
    workers = int(results["workers"])
    figures: dict[str, Any] = {}
    whole = results.get("whole_run") or {}
    figures["run_time_per_validated_grasp_s"] = whole.get("time_per_validated_grasp_s")
    figures["run_speedup"] = whole.get("speedup")
    for stage in ("retrials", "pushes"):
        entries = [p["stages"][stage] for p in default if stage in p.get("stages", {})]
        floor = sum(e["engine_floor_s"] for e in entries)
        wall = sum(e["process_wall_s"] for e in entries)
        figures[f"{stage}_overhead"] = wall * workers / floor if floor else None
        batch = sum(e["rollout_threads_wall_s"] for e in entries)
        figures[f"{stage}_rollout_over_process"] = batch / wall if wall else None
    for key, entry in (results.get("certified") or {}).items():
        figures[f"time_per_certified_grasp_{key}_s"] = entry["time_per_certified_grasp_s"]
    geometry = results.get("geometry")
    if geometry:
        figures["geometry_cheapest_acceptable"] = geometry["cheapest_acceptable"]
    return figures
