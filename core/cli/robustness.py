"""`graspstudio robustness RUN_DIR`: add robustness (perturbed re-trials) and disturbance figures to a run
folder; also the robustness flags that `graspstudio run` shares."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.common import Progress, config_from_args, executor_from_args
from graspstudio.core.cli.config_options import add_field_options, flagged_keys
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import ConfigError
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.run.pipeline import add_robustness
from graspstudio.core.run.robustness import DEFAULT_TRIALS
from graspstudio.core.run.summary import RunSummary


def add_robustness_arguments(
    parser: argparse.ArgumentParser, *, inherited: str | None = None, default_trials: int | None = None
) -> None:
    """--robustness K|auto, --pose-noise, --param-noise, --robustness-seed, --min-robustness and --disturb
    (`inherited`, `default_trials`: what --help shows as their defaults, when not the fields')."""
    group = parser.add_argument_group("robustness (perturbed re-trials of each good/discovery grasp)")
    defaults = {"--robustness": default_trials} if default_trials is not None else None
    add_field_options(group, [*flagged_keys("robustness"), "trial.disturb"], inherited=inherited, defaults=defaults)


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
    add_robustness_arguments(parser, inherited="the run's", default_trials=DEFAULT_TRIALS)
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
    parser.set_defaults(handler=run, run_folders=RunFolders(writes=("run_dir",)))


def run(args: argparse.Namespace) -> int:
    """Re-trials into the run folder; then grasps.xml and summary.json are rewritten."""
    folder = RunFolder(Path(args.run_dir))
    spec = folder.read_spec()
    if isinstance(args.robustness, int) and args.robustness < 1:
        raise ConfigError(f"--robustness must be at least 1, got {args.robustness}")
    config = config_from_args(args, base=spec.config, default_trials=DEFAULT_TRIALS)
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
