"""`graspstudio robustness RUN_DIR`: add robustness (perturbed re-trials) and disturbance figures to a run
folder; also the robustness flags that `graspstudio run` shares."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from graspstudio.core.cli.common import Progress, executor_from_args
from graspstudio.core.config import Config
from graspstudio.core.errors import ConfigError
from graspstudio.core.run.adaptive import AUTO_MAX_TRIALS
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.run.pipeline import add_robustness
from graspstudio.core.run.retrials import parse_pose_noise
from graspstudio.core.run.robustness import DEFAULT_TRIALS, check_robustness_config
from graspstudio.core.run.summary import RunSummary

AUTO = "auto"


def robustness_trials(text: str) -> int | str:
    """--robustness: a whole number K, or `auto` (adaptive: stop once the Wilson interval is decided)."""
    if text.strip().lower() == AUTO:
        return AUTO
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number K or 'auto', got {text!r}") from None


def add_robustness_arguments(parser: argparse.ArgumentParser, *, trials_default: str) -> None:
    """--robustness K, --pose-noise, --param-noise, --robustness-seed, --disturb, --min-robustness."""
    group = parser.add_argument_group("robustness (perturbed re-trials of each good/discovery grasp)")
    group.add_argument(
        "--robustness",
        type=robustness_trials,
        metavar="K|auto",
        default=None,
        help=f"K re-trials per grasp with the gripper pose, friction and mass perturbed; the grasp's robustness is "
        f"the fraction that stay good or discovery ({trials_default}). 'auto': re-trials in batches of "
        f"robustness.batch_trials until the 95%% Wilson interval lies wholly above or below --min-robustness "
        f"(at most robustness.trials, default {AUTO_MAX_TRIALS})",
    )
    group.add_argument(
        "--pose-noise",
        metavar="LEN,ANGLE",
        default=None,
        help="σ of the gripper pose error per axis of g_ref, units mm|m and deg|rad (default: 2mm,3deg)",
    )
    group.add_argument(
        "--param-noise",
        type=float,
        metavar="F",
        default=None,
        help="friction and object mass each scaled by a factor uniform in [1-F, 1+F] (default: 0.3)",
    )
    group.add_argument(
        "--robustness-seed", type=int, metavar="S", default=None, help="seed of the re-trials' noise (default: 0)"
    )
    group.add_argument(
        "--disturb",
        action="store_true",
        help="disturbance test after the hold: push the object with m·g along ±x, ±y, ±z of the gripper for 0.3 s each "
        "(trial.disturb_force_mg, trial.disturb_duration_s); record which directions let it move more than fall_distance_m",
    )
    group.add_argument(
        "--min-robustness",
        type=float,
        metavar="R",
        default=None,
        help="only grasps with robustness >= R go into grasps.xml (all stay in candidates.jsonl; default: 0)",
    )


def apply_robustness_arguments(
    config: Config, args: argparse.Namespace, *, default_trials: int | None = None
) -> Config:
    """The config with the robustness flags that were given put in (checked)."""
    changes: dict[str, Any] = {}
    if args.robustness == AUTO:
        changes["adaptive"] = True
        # The cap: one set for an adaptive run before (run.json, --set robustness.trials=N), else the default.
        keep = config.robustness.adaptive and config.robustness.trials > 0
        changes["trials"] = config.robustness.trials if keep else AUTO_MAX_TRIALS
    elif args.robustness is not None:
        changes["trials"] = args.robustness
        changes["adaptive"] = False
    elif default_trials is not None and config.robustness.trials == 0:
        changes["trials"] = default_trials
    if args.pose_noise is not None:
        changes["pose_noise_m"], changes["pose_noise_deg"] = parse_pose_noise(args.pose_noise)
    if args.param_noise is not None:
        changes["param_noise_fraction"] = args.param_noise
    if args.robustness_seed is not None:
        changes["seed"] = args.robustness_seed
    if args.min_robustness is not None:
        changes["min_robustness"] = args.min_robustness
    robustness = dataclasses.replace(config.robustness, **changes)
    check_robustness_config(robustness)
    trial = dataclasses.replace(config.trial, disturb=True) if args.disturb else config.trial
    return config.replace(robustness=robustness, trial=trial)


def retrial_progress() -> Progress:
    """Progress of the re-trials: a bar on a terminal, plain lines in logs."""
    return Progress(label="robustness", unit="trial", noun="re-trials")


def print_robustness(summary: RunSummary) -> None:
    """The robustness and disturbance lines of a run's summary (nothing when neither ran)."""
    block = summary.robustness
    if block:
        mean = "-" if block["mean"] is None else f"{block['mean']:.3f}"
        median = "-" if block["median"] is None else f"{block['median']:.3f}"
        print(
            f"robustness: {block['grasps']} grasps x {'up to ' if block.get('adaptive') else ''}{block['trials_per_grasp']} re-trials, mean {mean}, median {median}; "
            f"{block['at_least_min_robustness']} with robustness >= {block['min_robustness']:g}"
            + (f", {block['grasps_written']} in grasps.xml" if "grasps_written" in block else "")
        )
        print(f"robustness histogram (0-1, 10 bins): {' '.join(map(str, block['histogram']['counts']))}")
        if block.get("adaptive"):
            verdicts = ", ".join(f"{v} {n}" for v, n in block["verdicts"].items())
            print(
                f"adaptive: {block['trials_used']} re-trials ({block['mean_trials_used']:.1f} per grasp); "
                f"{int(round(100 * block['confidence']))}% Wilson interval against {block['min_robustness']:g}: {verdicts}"
            )
        if block.get("time_per_grasp_s") is not None:
            print(f"robustness wall {block['wall_s']:.2f} s, {block['time_per_grasp_s']:.4f} s per grasp")
    disturbance = summary.disturbance
    if disturbance:
        failed = ", ".join(f"{d} {n}" for d, n in disturbance["failed_by_direction"].items() if n) or "none"
        print(
            f"disturbance: {disturbance['passed']}/{disturbance['tested']} grasps passed; failures by direction: {failed}"
        )


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `robustness` command."""
    parser = subparsers.add_parser(
        "robustness",
        help="add robustness (perturbed re-trials) and disturbance figures to a run folder (resumable)",
        description="For every good/discovery grasp of a run folder, run K re-trials with the gripper pose, "
        "friction and object mass perturbed, and (--disturb) the disturbance test; add the figures to "
        "candidates.jsonl, grasps.xml and summary.json. Re-trials are appended to robustness.jsonl as they "
        "finish: running the command again (after a kill, or with a larger K) does not redo them. The object, "
        "gripper and configuration come from the folder's run.json; the noise settings default to the ones "
        "it already holds.",
    )
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (made by run or validate)")
    add_robustness_arguments(parser, trials_default=f"default: the run's own, else {DEFAULT_TRIALS}")
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=None,
        help="worker processes (default: all cores; 1 = this process only)",
    )
    parser.add_argument(
        "--executor",
        choices=("process", "ray"),
        default="process",
        help="where trials run: worker processes on this machine, or a Ray cluster (pip install 'graspstudio[ray]')",
    )
    parser.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to join (default: start a local one)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Re-trials into the run folder; then grasps.xml and summary.json are rewritten."""
    folder = RunFolder(Path(args.run_dir))
    spec = folder.read_spec()
    if isinstance(args.robustness, int) and args.robustness < 1:
        raise ConfigError(f"--robustness must be at least 1, got {args.robustness}")
    config = apply_robustness_arguments(spec.config, args, default_trials=DEFAULT_TRIALS)
    executor, _ = executor_from_args(args)
    progress = retrial_progress()
    try:
        with executor:
            report = add_robustness(folder, config=config, executor=executor, progress=progress)
    finally:
        progress.close()
    print_robustness(report.summary)
    mismatches = (report.summary.disturbance or {}).get("rerun_mismatches")
    if mismatches:
        print(f"warning: the disturbance re-runs did not reproduce the stored trials of candidates {mismatches}")
    print(f"run folder: {folder.path}")
    return 0
