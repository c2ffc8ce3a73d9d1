"""`graspstudio audit RUN_DIR`: the label audit of a run folder (audit/report.md, audit/audit.json and the
`audit` section of summary.json)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from graspstudio.core.cli.common import executor_from_args
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import ConfigError
from graspstudio.core.run.audit import CHECKS, audit_dir, audit_run
from graspstudio.core.run.folder import RunFolder


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `audit` command."""
    parser = subparsers.add_parser(
        "audit",
        help="audit a run's labels: analytic friction check, half-timestep and perturbed re-trials",
        description="Compare the labels of a run folder (held = good or discovery) with (a) an analytic flat-pad "
        "friction-cone model on every candidate, (b) re-trials at half the timestep and (c) re-trials with the "
        "gripper pose, friction and mass perturbed, both on a seeded sample (audit.sample). Writes "
        "RUN_DIR/audit/report.md (confusion tables, disagreeing candidate ids), audit/audit.json and the audit "
        "section of summary.json.",
    )
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (made by run or validate)")
    parser.add_argument(
        "--sample",
        type=int,
        metavar="N",
        default=None,
        help="candidates re-run in (b) and (c) (default: audit.sample, 50)",
    )
    parser.add_argument(
        "--workers", type=int, metavar="N", default=None, help="worker processes (default: all cores; 1 = this process)"
    )
    parser.add_argument("--executor", choices=("process", "ray"), default="process", help="where re-trials run")
    parser.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to join (default: start a local one)")
    parser.set_defaults(handler=run, run_folders=RunFolders(writes=("run_dir",)))


def print_audit(audit: dict[str, Any]) -> None:
    """One line per check: agreement and the number of disagreeing candidates."""
    for name in CHECKS:
        block = audit.get(name)
        if not block:
            continue
        agreement = "-" if block["agreement"] is None else f"{100 * block['agreement']:.1f}%"
        print(
            f"audit {name}: {agreement} agreement on {block['candidates']} candidates, "
            f"{len(block['disagreeing_ids'])} disagree"
        )


def run(args: argparse.Namespace) -> int:
    """Audit the run folder and print the agreement figures."""
    if args.sample is not None and args.sample < 0:
        raise ConfigError(f"--sample must be >= 0, got {args.sample}")
    folder = RunFolder(Path(args.run_dir))
    executor, _ = executor_from_args(args)
    with executor:
        audit = audit_run(folder, executor=executor, sample=args.sample)
    print_audit(audit)
    print(f"audit report: {audit_dir(folder) / 'report.md'}")
    return 0
