"""`graspstudio evaluate RUN_DIR [--ground-truth GT.xml]`: outcomes, time per grasp, centering, similarity."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.common import add_selection_arguments
from graspstudio.core.cli.config_options import add_field_options
from graspstudio.core.cli.inputs import add_import_arguments
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.evaluation.evaluate import evaluate
from graspstudio.core.evaluation.report import DEFAULT_EVALUATION_DIR, summary_rows, write_report


def add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    """--ground-truth, --object, --units, --asymmetric, --base-to-tcp (shared with `compare`)."""
    parser.add_argument(
        "--ground-truth",
        metavar="GT",
        default=None,
        help="ground-truth grasps (a grasps.xml with kind manual, or isaac_grasp YAML / MGG JSON): adds "
        "similarity, coverage and precision",
    )
    parser.add_argument(
        "--object",
        metavar="MESH",
        default=None,
        help="the object mesh, for its centre of mass (default: object_path in the run folder's run.json)",
    )
    add_field_options(parser, ["object.units"], inherited="the run's")
    parser.add_argument(
        "--asymmetric",
        action="store_true",
        help="do not treat a grasp and its 180° twin about the approach axis as the same (default: symmetric "
        "two-finger gripper)",
    )
    add_import_arguments(parser, format_option=None)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `evaluate` command."""
    parser = subparsers.add_parser(
        "evaluate",
        help="evaluate a run: outcomes, time per grasp, centering, similarity to ground truth (report.md + plots)",
        description="Evaluate a run folder (or another system's grasp file): outcome counts, time per candidate "
        "and per validated grasp, centering (distance from the centre of mass to each grasp's closing line) and, "
        "with --ground-truth, the similarity S of each ground-truth grasp to the best of ours (coverage) and of "
        "ours to the best ground-truth grasp (precision). Writes report.md, evaluation.json and PNG plots.",
    )
    parser.add_argument(
        "run", metavar="RUN_DIR", help="run folder (grasps.xml, candidates.jsonl, summary.json) or a grasp file"
    )
    add_evaluation_arguments(parser)
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help=f"where to write the report (default: RUN_DIR/{DEFAULT_EVALUATION_DIR}/)",
    )
    parser.add_argument("--no-render", action="store_true", help="skip the 3D picture of the object with its grasps")
    add_selection_arguments(parser)
    parser.set_defaults(
        handler=run, run_folders=RunFolders(reads=("run", "ground_truth", "object"), outputs=(report_folder,))
    )


def report_folder(args: argparse.Namespace) -> Path:
    """--out, or RUN_DIR/evaluation/ (beside a grasp file: FILE_evaluation/)."""
    if args.out:
        return Path(args.out)
    run_path = Path(args.run)
    if run_path.is_dir():
        return run_path / DEFAULT_EVALUATION_DIR
    return run_path.with_name(run_path.stem + "_evaluation")


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the headline numbers and write the report."""
    evaluation = evaluate(
        args.run,
        ground_truth=args.ground_truth,
        object_path=args.object,
        units=args.units,
        symmetric=not args.asymmetric,
        base_to_tcp=args.base_to_tcp,
        min_load_margin_g=args.min_load_margin,
        min_robustness=args.min_robustness,
    )
    report = write_report(evaluation, report_folder(args), render=not args.no_render)
    for warning in evaluation.warnings:
        print(f"warning: {warning}")
    rows = summary_rows(evaluation)
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    print(f"report: {report}")
    return 0
