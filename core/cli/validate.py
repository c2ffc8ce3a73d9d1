"""`graspstudio validate OBJECT --candidates FILE`: validate given candidates in one process (HST)."""

from __future__ import annotations

import argparse
from pathlib import Path

from core.candidates import read_candidates
from core.cli.common import (
    Progress,
    add_config_arguments,
    add_gripper_argument,
    add_object_argument,
    config_from_args,
    prepare,
    print_summary,
)
from core.executors import SceneSpec, SerialExecutor
from core.grippers import load_gripper
from core.pipeline import RunFolder, default_run_dir, validate_into_folder
from core.scene import build_scene


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `validate` command."""
    parser = subparsers.add_parser(
        "validate",
        help="validate candidates from a file in one process (HST) and write a run folder",
        description="Validate every candidate of a candidate file in MuJoCo (close, lift 10 cm, hold) in one "
        "process and write the run folder: candidates.jsonl (as each finishes), grasps.xml, summary.json.",
    )
    add_object_argument(parser)
    parser.add_argument("--candidates", required=True, metavar="FILE", help="candidate file (JSON, gripper_T_object in metres, wxyz)")
    add_gripper_argument(parser)
    add_config_arguments(parser)
    parser.add_argument("--out", metavar="DIR", help="run folder (default: out/<object>__<gripper>/)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Check every input first, then validate; the run folder appears only once the inputs are good."""
    config = config_from_args(args)
    candidates = read_candidates(args.candidates)
    gripper = load_gripper(args.gripper)
    stage_wall_s: dict[str, float] = {}
    prepared = prepare(args, config, stage_wall_s)
    scene = build_scene(prepared, gripper, config)
    folder = RunFolder(Path(args.out) if args.out else default_run_dir(prepared.name, gripper.name))
    spec = SceneSpec(object_path=str(Path(args.object).resolve()), gripper=args.gripper, config=config)
    progress = Progress(len(candidates))
    try:
        report = validate_into_folder(
            spec=spec,
            prepared=prepared,
            candidates=candidates,
            folder=folder,
            executor=SerialExecutor(scene),
            stage_wall_s=stage_wall_s,
            progress=progress,
        )
    finally:
        progress.close()
    print_summary(report.summary, folder.path)
    return 0
