"""`graspstudio compare RUN_A RUN_B [...] --ground-truth GT.xml`: systems side by side, plots overlaid."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.evaluate import add_evaluation_arguments
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.evaluation.agreement import label_agreements
from graspstudio.core.evaluation.evaluate import compare
from graspstudio.core.evaluation.report import comparison_rows, write_comparison


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `compare` command."""
    parser = subparsers.add_parser(
        "compare",
        help="compare runs (or other systems' grasp files) side by side: grasps, time per grasp, coverage, "
        "precision, centering",
        description="Evaluate several run folders, or other systems' grasp files (MultiGripperGrasp JSON, "
        "isaac_grasp YAML, grasps.xml, ACRONYM HDF5, GraspGen JSON), on the same object against the same ground "
        "truth, and write a side-by-side table (comparison.md, comparison.json) with the plots overlaid. A "
        "labelled file (ACRONYM object_in_gripper, MGG results, ...) next to a run that re-labelled it "
        "(validate --candidates FILE) also gets the label agreement table: theirs held/not held against ours.",
    )
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run folders or grasp files (two or more)")
    add_evaluation_arguments(parser)
    parser.add_argument(
        "--names",
        metavar="A,B,...",
        default=None,
        help="comma-separated names for the systems, in order (default: folder or file names)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default="comparison",
        help="where to write comparison.md and the plots (default: ./comparison/)",
    )
    parser.set_defaults(handler=run, run_folders=RunFolders(reads=("runs", "ground_truth", "object"), outputs=("out",)))


def run(args: argparse.Namespace) -> int:
    """Compare, print the table and write the report."""
    names = None if args.names is None else [n.strip() for n in args.names.split(",")]
    evaluations = compare(
        args.runs,
        ground_truth=args.ground_truth,
        object_path=args.object,
        units=args.units,
        symmetric=not args.asymmetric,
        base_to_tcp=args.base_to_tcp,
        names=names,
    )
    header, rows = comparison_rows(evaluations)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for row in rows:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)))
    for e in evaluations:
        for warning in e.warnings:
            print(f"warning ({e.source.name}): {warning}")
    agreements = label_agreements([e.source for e in evaluations], base_to_tcp=args.base_to_tcp)
    for a in agreements:
        pct = "-" if a.agreement is None else f"{100 * a.agreement:.1f}%"
        kappa = "-" if a.kappa is None else f"{a.kappa:.3f}"
        print(
            f"agreement {a.theirs} vs {a.ours}: {a.matched} matched, agreement {pct}, kappa {kappa} "
            f"(both held {a.both_held}, ours only {a.ours_only}, theirs only {a.theirs_only}, neither {a.neither})"
        )
    report = write_comparison(evaluations, Path(args.out), agreements=agreements)
    print(f"report: {report}")
    return 0
