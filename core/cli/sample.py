"""`graspstudio sample OBJECT --out candidates.json`: GPD-style candidates on the CAD mesh."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from graspstudio.core.cli.common import (
    add_config_arguments,
    add_gripper_argument,
    add_object_argument,
    add_sampler_arguments,
    config_from_args,
    prepare,
)
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.grippers import load_gripper
from graspstudio.core.sampling.explain import explain_lines, rules_line
from graspstudio.core.sampling.sampler import sample_candidates


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `sample` command."""
    parser = subparsers.add_parser(
        "sample",
        help="sample GPD-style grasp candidates on a mesh and write a candidate file",
        description="Sample grasp candidates on the object's surface (GPD's method on the CAD mesh: local "
        "frames, hand orientations about the curvature axis, finger placements, deepening, collision checks) "
        "for the gripper's finger geometry, and write them as a candidate file.",
    )
    add_object_argument(parser)
    add_gripper_argument(parser)
    add_sampler_arguments(parser)
    add_config_arguments(parser)
    parser.add_argument("--out", required=True, metavar="FILE", help="candidate file to write (JSON)")
    parser.set_defaults(handler=run, run_folders=RunFolders(reads=("object",), outputs=("out",)))


def run(args: argparse.Namespace) -> int:
    """Sample and write the candidate file (an empty one, with the reason, when nothing fits)."""
    config = config_from_args(args)
    gripper = load_gripper(args.gripper)
    prepared = prepare(args, config, {})
    begin = time.perf_counter()
    result = sample_candidates(prepared, gripper.finger_geometry, config.sampler, mode=args.mode)
    elapsed = time.perf_counter() - begin
    write_candidates(Path(args.out), result.candidates)
    modes = {m: sum(c.mode == m for c in result.candidates) for m in ("outer", "inner")}
    print(
        f"{len(result.candidates)} candidates ({modes['outer']} outer, {modes['inner']} inner) from "
        f"{result.num_points} surface points in {elapsed:.2f} s -> {args.out}"
    )
    # One block: coverage, rejections by rule and, for an empty or thin result, why and what to change.
    for line in explain_lines(result.report) if result.report is not None else [rules_line(result.stats)]:
        print(f"  {line}")
    return 0
