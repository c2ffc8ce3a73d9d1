"""`graspstudio run [OBJECT]`: the main job: prepare, sample, validate on all cores, write the run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.audit import print_audit
from graspstudio.core.cli.common import (
    DEFAULT_OBJECT,
    Progress,
    add_config_arguments,
    add_executor_arguments,
    add_gripper_argument,
    add_object_argument,
    add_sampler_arguments,
    config_from_args,
    executor_from_args,
    object_path,
    print_summary,
)
from graspstudio.core.cli.robustness import add_robustness_arguments, print_robustness, retrial_progress
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.formats.fileio import check_input_file
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.claim import precheck_run_folder
from graspstudio.core.run.folder import RunFolder, default_run_dir
from graspstudio.core.run.job import Job, run_job


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `run` command."""
    parser = subparsers.add_parser(
        "run",
        help="the main job: sample candidates on a mesh and validate them all on all cores",
        description="Prepare the object, sample GPD-style candidates, validate every one in MuJoCo on all "
        "cores (HMT; --workers 1 is HST), and write the run folder: candidates.jsonl (as each finishes), "
        f"grasps.xml, summary.json. With no OBJECT it runs the bundled {DEFAULT_OBJECT.name} with the default gripper. "
        "--robustness K adds K perturbed re-trials per good/discovery grasp (robustness.jsonl, and the figures in "
        "the three files); --disturb adds the disturbance test. Every run ends with a label audit (summary.json audit, "
        "audit/report.md) on audit.run_sample candidates; --audit makes it audit.sample (see graspstudio audit).",
    )
    add_object_argument(parser, optional=True)
    add_gripper_argument(parser)
    add_sampler_arguments(parser)
    add_executor_arguments(parser)
    add_config_arguments(parser)
    add_robustness_arguments(parser)
    parser.add_argument("--out", metavar="DIR", help="run folder (default: out/<object>__<gripper>/)")
    parser.add_argument(
        "--audit",
        action="store_true",
        help="full label audit: re-run audit.sample candidates (default 50) at half the timestep and perturbed, "
        "instead of the audit.run_sample (10) of every run; see `graspstudio audit`",
    )
    # The run folder itself is claimed by the job; an --out inside another run's own files is refused first.
    parser.set_defaults(handler=run, run_folders=RunFolders(reads=("object",), outputs=("out",)))


def run(args: argparse.Namespace) -> int:
    """Sample and validate; an empty candidate set is a normal outcome (exit 0, empty grasps.xml)."""
    config = config_from_args(args)
    path = object_path(args)
    check_input_file(path, expected="a mesh file")
    gripper = load_gripper(args.gripper)
    folder = RunFolder(Path(args.out) if args.out else default_run_dir(path.stem, gripper.name))
    precheck_run_folder(folder.path, resume=args.resume, overwrite=args.overwrite)
    executor, workers = executor_from_args(args, job_size=config.sampler.max_candidates)
    progress = Progress()
    retrials = retrial_progress()
    try:
        with executor:
            report = run_job(
                Job(object_path=path, gripper=args.gripper, config=config, mode=args.mode),
                folder=folder,
                executor=executor,
                workers=workers,
                resume=args.resume,
                overwrite=args.overwrite,
                progress=progress,
                robustness_progress=retrials,
                audit_sample=config.audit.sample if args.audit else None,
            )
    finally:
        progress.close()
        retrials.close()
    print_robustness(report.summary)
    if report.summary.audit is not None:
        print_audit(report.summary.audit)
    print_summary(report.summary, folder.path)
    return 0
