"""BENCHMARKS.md, bench/results.json and the README's numbers block from the results of `core.bench.run_bench`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from graspstudio.core.config import SamplerConfig
from graspstudio.core.formats.fileio import atomic_write_text, write_json
from graspstudio.core.grippers import DEFAULT_GRIPPER
from graspstudio.core.render.options import RecordOptions

_LABELS = {
    "time_per_validated_grasp_s": ("time per validated grasp, all workers (default protocol)", "≤ {} s"),
    "timestep_agreement_min": ("label agreement timestep 2 ms vs 1 ms, worst bundled object", "≥ {}"),
    "overhead": ("overhead (validation wall × workers / engine floor)", "≤ {}"),
    "speedup": ("speed-up from 1 to all workers", "≥ {}×"),
    "scaling_10k_over_1k": ("10,000 candidates / 1,000 candidates", "≤ {}×"),
    "peak_rss_mb_per_worker": ("peak RSS per worker (MB)", "≤ {}"),
    "sampler_s": ("sampler time for up to 1,000 candidates (1,000 surface samples), one core, worst object", "≤ {} s"),
    "recording_s": ("recording a full trial (hold and pushes), 30 fps, 640×480", "≤ {} s"),
    "run_time_per_validated_grasp_s": (
        "whole `run` wall / validated grasps, all workers (sampling, start-up included)",
        "≤ {} s",
    ),
    "run_speedup": ("whole-job speed-up from 1 to all workers (`run` wall)", "≥ {}×"),
    "retrials_overhead": ("re-trials (K = 8): wall × workers / engine floor", "≤ {}"),
    "pushes_overhead": ("disturbance re-runs: wall × workers / engine floor", "≤ {}"),
    "time_per_certified_grasp_0.5_s": (
        "whole `run --robustness auto --min-robustness 0.5` wall / certified grasps",
        "≤ {} s",
    ),
}


PUBLISHED = "PBSS-GPD 0.1487 s per validated grasp on a many-core CPU; MultiGripperGrasp (Isaac Sim) 2.6372 s"
"""The papers' own time per validated grasp, which the measured figures are set against."""


def _row_labels(results: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """The target rows' labels for the workload that actually ran (a --quick run is smaller)."""
    labels = dict(_LABELS)
    counts = (results.get("scaling") or {}).get("counts")
    if counts:
        labels["scaling_10k_over_1k"] = (
            f"{counts[1]:,} candidates / {counts[0]:,} candidates",
            _LABELS["scaling_10k_over_1k"][1],
        )
    candidates = (results.get("size") or {}).get("candidates")
    if candidates:
        samples = max(SamplerConfig().num_samples, candidates)
        labels["sampler_s"] = (
            f"sampler time for up to {candidates:,} candidates ({samples:,} surface samples), one core, worst object",
            _LABELS["sampler_s"][1],
        )
    return labels


def _cost_sections(results: dict[str, Any], workers: str) -> list[str]:
    """Whole runs, the stages after validation against their floors, certified grasps, collision geometry."""
    lines: list[str] = []
    whole = results.get("whole_run")
    if whole:
        lines += [
            "",
            "## Whole `graspstudio run` (a fresh process each)",
            "",
            f"| object | validated | wall 1 / {workers} workers (s) | speed-up | outside the stages (s) |",
            "|---|---|---|---|---|",
        ]
        for e in whole["objects"]:
            lines.append(
                f"| {e['object']} | {e['validated']} | {_fmt(e['wall_s']['1'], 2)} / {_fmt(e['wall_s'][workers], 2)} | "
                f"{_fmt(e['speedup'], 2)} | {_fmt(e['outside_stages_s'], 2)} |"
            )
    staged = [p for p in results["pairs"] if p.get("stages")]
    if staged:
        lines += [
            "",
            "## Stages after validation against their floor",
            "",
            "| object | gripper | stage | trials | process wall (s) | rollout ×threads, full length (s) | floor (s) | overhead | path |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for p in staged:
            for name in ("retrials", "pushes"):
                e = p["stages"].get(name)
                if e:
                    lines.append(
                        f"| {p['object']} | {p['gripper']} | {name} | {e['requests']} | {_fmt(e['process_wall_s'], 2)} | "
                        f"{_fmt(e['rollout_threads_wall_s'], 2)} | {_fmt(e['engine_floor_s'], 2)} | {_fmt(e['overhead'], 2)} | {e['path']} |"
                    )
    certified = results.get("certified")
    if certified:
        lines += ["", "## Certified grasps (`--robustness auto`, 95% Wilson interval)", ""]
        for key, e in certified.items():
            lines.append(
                f"- min robustness {key}: {e['certified']} certified, {e['retrials']} re-trials, whole runs "
                f"{_fmt(e['wall_s'], 2)} s, {_fmt(e['time_per_certified_grasp_s'], 4)} s per certified grasp "
                f"(robustness stage alone {_fmt(e['robustness_time_per_certified_grasp_s'], 4)} s)"
            )
    geometry = results.get("geometry")
    if geometry:
        lines += [
            "",
            f"## Collision geometry (labels against {geometry['finest']}, {geometry['candidates_per_object']} candidates per object)",
            "",
            "| setting | agreement | mean speed vs finest | hulls outside the mesh, worst object | hulls short of the mesh, worst object |",
            "|---|---|---|---|---|",
        ]
        for name, e in geometry["settings"].items():
            worst = [max((e.get(key) or {}).values(), default=None) for key in ("hull_distance_m", "hull_gap_m")]
            cells = " | ".join(f"{_fmt(None if w is None else 1e3 * w, 2)} mm" for w in worst)
            lines.append(
                f"| {name} | {_fmt(100 * e['overall_agreement'], 2)}% | {_fmt(e['mean_speed_vs_finest'], 2)}× | {cells} |"
            )
        limit = geometry.get("max_hull_distance_m")
        within = f" and hulls within {1e3 * limit:g} mm of the mesh, outside and short" if limit is not None else ""
        lines.append(
            f"\nCheapest with ≥ {100 * geometry['agreement_needed']:g}% agreement{within}: "
            f"{geometry['cheapest_acceptable']}."
        )
    return lines


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown(results: dict[str, Any]) -> str:
    """The readable report."""
    machine = results["machine"]
    workers = str(results["workers"])
    size = results["size"]
    lines = [
        "# Benchmarks",
        "",
        f"Measured by `graspstudio bench{' --quick' if results['quick'] else ''}` on {machine['date']}: "
        f"{machine['cpu']}, {machine['cores']} cores, {machine['memory_gib']} GiB, Python {machine['python']}, "
        f"MuJoCo {machine['mujoco']}, graspstudio {machine['graspstudio']}.",
        f"Workload: every bundled object with the default gripper (and bar and cylinder with the Robotiq 2F-85), "
        f"{size['candidates']} sampled candidates each (seed 0), {size['repeats']} repeats; medians reported. "
        "Raw numbers: `bench/results.json`.",
        "",
    ]
    for rerun in results.get("reruns", []):
        lines[-1:-1] = [
            f"Re-measured on {rerun['date']} with `--only {' --only '.join(rerun['workloads'])}` "
            f"({rerun['repeats']} repeats): those workloads' figures below are from that run.",
        ]
    if "totals" not in results:  # `--only` without the pairs: only the workloads that ran
        return "\n".join(lines + _agreement_lines(results)) + "\n"
    lines += [
        "## Targets",
        "",
        "| figure | target | measured | met |",
        "|---|---|---|---|",
    ]
    if results["quick"]:
        at = lines.index("## Targets")
        lines[at:at] = [
            "**A quick run** (`--quick`: a small workload, one repeat): the targets are set for the full workload, "
            "so this table is a smoke check, not the committed figures.",
            "",
        ]
    totals = results["totals"]
    for key, (label, target) in _row_labels(results).items():
        value = totals["measured"].get(key)
        lines.append(
            f"| {label} | {target.format(totals['targets'][key])} | {_fmt(value)} | {'yes' if totals['met'][key] else '**no**'} |"
        )
    lines += [
        "",
        f"One worker: time per validated grasp {_fmt(totals['measured']['time_per_validated_grasp_1_worker_s'], 4)} s, "
        f"overhead {_fmt(totals['measured']['overhead_1_worker'])}. Reference figures: {PUBLISHED}.",
        "",
        "## Per object and gripper",
        "",
        f"| object | gripper | candidates | good | discovery | prepare cold / cached (s) | sample (s) | validate 1 / {workers} workers (s) "
        f"| engine floor (s) | overhead 1 / {workers} | speed-up | s per validated grasp ({workers} workers) | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in results["pairs"]:
        lines.append(
            f"| {p['object']} | {p['gripper']} | {p['candidates']} | {p['outcomes'].get('good', 0)} | "
            f"{p['outcomes'].get('discovery', 0)} | {_fmt(p['prepare_cold_s'], 2)} / {_fmt(p['prepare_cached_s'], 3)} | "
            f"{_fmt(p['sample_s'], 2)} | {_fmt(p['validate_wall_s']['1'], 2)} / {_fmt(p['validate_wall_s'][workers], 2)} | "
            f"{_fmt(p['engine_floor_s'], 2)} | {_fmt(p['overhead']['1'], 2)} / {_fmt(p['overhead'][workers], 2)} | "
            f"{_fmt(p['speedup'], 2)} | {_fmt(p['time_per_validated_grasp_s'][workers], 4)} | {_fmt(p['peak_rss_mb'][workers], 0)} |"
        )
    lines += _agreement_lines(results)
    scaling = results.get("scaling")
    if scaling is not None:
        lines += [
            "",
            "## Scaling",
            "",
            f"{scaling['counts'][0]} candidates: {_fmt(scaling['wall_s'][0], 2)} s; {scaling['counts'][1]} candidates: "
            f"{_fmt(scaling['wall_s'][1], 2)} s (ratio {_fmt(scaling['ratio'], 2)}), {scaling['object']}, {workers} workers, warm pool.",
        ]
    lines += [
        "",
        "## Process workers against `mujoco.rollout` batches",
        "",
        "| object | gripper | candidates | rollout batch, full length, no early stop (s) | process workers, same count (s, scaled) |",
        "|---|---|---|---|---|",
    ]
    for p in results["pairs"]:
        batch = p["rollout_batch_full_length_s"]
        share = p["validate_wall_s"][workers] * batch["candidates"] / p["candidates"]
        lines.append(
            f"| {p['object']} | {p['gripper']} | {batch['candidates']} | {_fmt(batch['wall_s'], 2)} | {_fmt(share, 2)} |"
        )
    lines += _cost_sections(results, workers)
    lines += [
        "",
        "## Notes",
        "",
        "- The engine floor is `mujoco.rollout` (one thread) replaying each trial's steps with the same controls from the same "
        "initial state (a test checks that it reproduces the trial's final state). Rollout copies the state out every step, so "
        "on light scenes the pipeline can come in under its floor (overhead < 1).",
        "- Validation with several workers is timed with the pool already started and the scene compiled, as in `run`, where "
        "the workers start while the parent samples; `pool_start_s` in results.json is the cold start.",
        "- Rollout batches run every trial to the end (open loop, no early stop); process workers stop a trial at its "
        "outcome, which is why they are kept.",
        "- These machines are shared virtual machines: repeated full runs of this benchmark differed by up to about 10% "
        "per figure; medians of the repeats are reported.",
    ]
    extra = [
        k
        for k in results
        if k
        not in {
            "machine",
            "quick",
            "size",
            "workers",
            "pairs",
            "scaling",
            "recording_s",
            "totals",
            "timestep_agreement",
            "protocol",
            "robotiq_2f85_skipped",
            "whole_run",
            "certified",
            "geometry",
        }
    ]
    if extra:
        lines += ["", "## Other benchmarks", ""]
        for key in extra:
            lines.append(f"- `{key}`: {results[key]}")
    if "robotiq_2f85_skipped" in results:
        lines += ["", f"Robotiq 2F-85 skipped: {results['robotiq_2f85_skipped']}"]
    return "\n".join(lines) + "\n"


def _agreement_lines(results: dict[str, Any]) -> list[str]:
    agreement = results.get("timestep_agreement")
    if agreement is None:
        return []
    lines = ["", "## Label agreement, timestep 2 ms against 1 ms", ""]
    lines.append("| object | candidates | same outcome | same grasp / not grasp | changes |")
    lines.append("|---|---|---|---|---|")
    for name, entry in agreement["objects"].items():
        lines.append(
            f"| {name} | {entry['candidates']} | {_fmt(entry['agreement'])} | {_fmt(entry.get('grasp_agreement'))} "
            f"| {', '.join(entry['changes']) or '-'} |"
        )
    return lines


README_BEGIN = "<!-- bench:begin (made by `graspstudio bench --write` from bench/results.json; do not edit) -->"
README_END = "<!-- bench:end -->"
"""The markers around the README's numbers block, which `readme_numbers` renders."""

_GRIPPER_NAMES = {"robotiq_2f85": "Robotiq 2F-85", "panda_hand": "Franka hand"}


def _seconds(value: float) -> str:
    """A duration with the digits a reader needs: ms below a second, three figures up to 10 s, then 0.1 s."""
    if value < 1:
        return f"{value:.3f} s"
    return f"{value:.3g} s" if value < 10 else f"{value:.1f} s"


def readme_numbers(results: dict[str, Any]) -> str:
    """The README's "how long things take" block from the benchmark results, markers included.

    Only figures the results hold: a workload that did not run leaves its row out."""
    machine = results["machine"]
    workers = str(results["workers"])
    dates = [machine["date"][:10], *(rerun["date"][:10] for rerun in results.get("reruns", []))]
    when = dates[0] if len(set(dates)) == 1 else f"{dates[0]}, some workloads re-measured up to {max(dates)}"
    lines = [
        README_BEGIN,
        f"Measured by `graspstudio bench{' --quick' if results['quick'] else ''}` ({when}) on a shared "
        f"{machine['cpu']}, {machine['cores']} cores, {machine['memory_gib']} GiB, with {workers} workers "
        f"(Python {machine['python']}, MuJoCo {machine['mujoco']}); every figure and the workload behind it: "
        "[BENCHMARKS.md](BENCHMARKS.md).",
    ]
    if results["quick"]:
        lines.append("\n**A quick run** (`--quick`, a small workload): a smoke check, not the committed figures.")
    lines += ["", "| what | time |", "|---|---|"]
    size = results["size"]
    measured = (results.get("totals") or {}).get("measured", {})
    if measured.get("sampler_s") is not None:
        lines.append(
            f"| sampling up to {size['candidates']:,} candidates on one object, one core (the slowest bundled object) "
            f"| {_seconds(measured['sampler_s'])} |"
        )
    if measured.get("time_per_validated_grasp_s") is not None:
        lines.append(
            f"| sampling and validation, per validated (`good`) grasp, default gripper, {workers} workers | "
            f"{_seconds(measured['time_per_validated_grasp_s'])} (one worker: "
            f"{_seconds(measured['time_per_validated_grasp_1_worker_s'])}) |"
        )
    others: dict[str, list[str]] = {}
    for pair in results.get("pairs", []):
        per_grasp = pair["time_per_validated_grasp_s"].get(workers)
        if pair["gripper"] != DEFAULT_GRIPPER and per_grasp is not None:
            others.setdefault(pair["gripper"], []).append(f"{_seconds(per_grasp)} ({pair['object']})")
    for gripper, cells in others.items():
        lines.append(f"| the same with the {_GRIPPER_NAMES.get(gripper, gripper)} | {', '.join(cells)} |")
    whole = results.get("whole_run")
    if whole:
        runs = ", ".join(
            f"{e['object']} {_seconds(e['wall_s'][workers])} ({e['validated']:,} validated)" for e in whole["objects"]
        )
        candidates = whole["objects"][0].get("candidates", size["candidates"])
        lines.append(
            f"| a whole `graspstudio run` (a fresh process, up to {candidates:,} candidates), per bundled object "
            f"| {runs} |"
        )
        if whole.get("time_per_validated_grasp_s") is not None:
            lines.append(f"| the same, per validated grasp | {_seconds(whole['time_per_validated_grasp_s'])} |")
    for key, entry in (results.get("certified") or {}).items():
        if entry.get("time_per_certified_grasp_s") is not None:
            lines.append(
                f"| a whole `run --robustness auto --min-robustness {key}` (up to {entry['candidates_per_object']:,} "
                f"candidates per bundled object), per certified grasp | {_seconds(entry['time_per_certified_grasp_s'])} |"
            )
    if results.get("recording_s") is not None:
        options = RecordOptions()
        lines.append(
            f"| recording one full trial to MP4 ({options.fps} fps, {options.width}×{options.height}) | "
            f"{_seconds(results['recording_s'])} |"
        )
    playback = (results.get("studio") or {}).get("playback")
    if playback:
        lines.append(
            f"| one full trial (a centred bar grasp, pushes included) | {playback['sim_s']:.1f} s simulated; the studio "
            f"plays it at {playback['real_time_factor']:.2f}× real time |"
        )
    lines += [
        "",
        f"For scale, the published figures: {PUBLISHED}.",
        README_END,
    ]
    return "\n".join(lines)


def update_readme(path: Path, results: dict[str, Any]) -> bool:
    """Replace the numbers block of the README at `path` (atomically); False when it has no block to replace."""
    text = path.read_text(encoding="utf-8")
    begin, end = text.find(README_BEGIN), text.find(README_END)
    if begin < 0 or end < begin:
        return False
    atomic_write_text(path, text[:begin] + readme_numbers(results) + text[end + len(README_END) :])
    return True


def write_results(results: dict[str, Any], root: Path) -> tuple[Path, Path]:
    """Write bench/results.json and BENCHMARKS.md under `root` (atomically), and the numbers block of
    `root`/README.md when it has one (so `bench --write` keeps the README's figures the committed ones)."""
    json_path = root / "bench" / "results.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, results)
    markdown_path = root / "BENCHMARKS.md"
    atomic_write_text(markdown_path, markdown(results))
    readme = root / "README.md"
    if readme.is_file():
        update_readme(readme, results)
    return json_path, markdown_path
