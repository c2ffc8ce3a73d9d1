"""`graspstudio batch DIR_OR_MANIFEST`: many objects (and grippers), one run folder each, resumable."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.common import (
    Progress,
    add_config_arguments,
    add_executor_arguments,
    add_sampler_arguments,
    config_from_args,
    executor_from_args,
)
from graspstudio.core.cli.config_options import add_field_options
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.grippers import DEFAULT_GRIPPER, known_grippers
from graspstudio.core.run.batch import check_jobs, run_batch
from graspstudio.core.run.manifest import jobs_from_source


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `batch` command."""
    parser = subparsers.add_parser(
        "batch",
        help="run many objects (and grippers), one run folder each, with a combined summary",
        description="Run the main job for every mesh in a folder (or every [[objects]] entry of a TOML "
        "manifest) and every --gripper, each into ROOT/<object>__<gripper>/, then write ROOT/summary.json. "
        "With --resume a killed batch continues: finished runs are skipped, the interrupted one continues.",
    )
    parser.add_argument("source", metavar="DIR_OR_MANIFEST", help="folder of meshes, or a TOML manifest of objects")
    parser.add_argument(
        "--gripper",
        dest="grippers",
        action="append",
        metavar="G",
        help=f"gripper name or .toml (repeatable; default: {DEFAULT_GRIPPER}; known: {', '.join(known_grippers())})",
    )
    add_field_options(parser, ["object.units"])  # of every mesh (a manifest entry's `units` wins)
    add_sampler_arguments(parser)
    add_executor_arguments(parser)
    add_config_arguments(parser)
    parser.add_argument("--out", metavar="ROOT", default="out", help="folder for the run folders (default: out)")
    parser.add_argument(
        "--keep-going",
        action="store_true",
        help="when one object fails at run time, run the rest; the combined summary lists each failure and why",
    )
    parser.set_defaults(handler=run, run_folders=RunFolders(outputs=("out",)))


def run(args: argparse.Namespace) -> int:
    """Build the job list first (so bad input fails before anything runs), then run it."""
    config = config_from_args(args)
    jobs = jobs_from_source(
        Path(args.source), grippers=args.grippers or [DEFAULT_GRIPPER], config=config, mode=args.mode
    )
    check_jobs(jobs, root=Path(args.out), resume=args.resume, overwrite=args.overwrite)  # before any work
    executor, workers = executor_from_args(args, job_size=config.sampler.max_candidates)
    with executor:
        combined = run_batch(
            jobs,
            root=Path(args.out),
            executor=executor,
            workers=workers,
            resume=args.resume,
            overwrite=args.overwrite,
            keep_going=args.keep_going,
            progress_for=lambda job: Progress(label=Path(job.object_path).stem),
        )
    rows = [("run", "candidates", "good", "discovered", "s/grasp")]
    for entry in combined["runs"]:
        per_grasp = entry.get("time_per_validated_grasp_s")
        rows.append(
            (
                Path(entry["folder"]).name,
                str(entry["candidates"]),
                str(entry["validated"]),
                str(entry["discovered"]),
                "-" if per_grasp is None else f"{per_grasp:.4f}",
            )
        )
    total = combined["total"]
    per_grasp = total["time_per_validated_grasp_s"]
    rows.append(
        (
            "total",
            str(total["candidates"]),
            str(total["validated"]),
            str(total["discovered"]),
            "-" if per_grasp is None else f"{per_grasp:.4f}",
        )
    )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=False)))
    for failure in combined["failures"]:
        print(f"failed: {Path(failure['folder']).name}: {failure['error']}")
    print(f"combined summary: {Path(args.out) / 'summary.json'}")
    return 1 if combined["failures"] else 0
