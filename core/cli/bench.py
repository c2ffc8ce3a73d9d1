"""`graspstudio bench [--quick] [--write]`: the fixed benchmark. It writes bench/results.json and BENCHMARKS.md
under a scratch folder (out/bench/), or over the committed ones with --write (or under --out DIR)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from graspstudio.core.bench.report import write_results
from graspstudio.core.bench.runner import WORKLOADS, merge_results, run_bench
from graspstudio.core.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `bench` command."""
    parser = subparsers.add_parser(
        "bench",
        help="run the fixed, seeded benchmark and write bench/results.json and BENCHMARKS.md (to out/bench/, or "
        "over the committed ones with --write)",
        description="Benchmark every stage on the bundled objects (default gripper; bar and cylinder with the "
        "Robotiq 2F-85 when available): object preparation cold and cached, sampling, validation with 1 and all "
        "workers against the engine floor (mujoco.rollout, no Python per step), peak RSS per worker, scaling "
        "from 1,000 to 10,000 candidates, recording, and label agreement between timestep 2 ms and 1 ms per bundled "
        "object. The default protocol (pushes and discovery re-validation in the label). Medians of repeated runs.",
    )
    parser.add_argument("--quick", action="store_true", help="a small workload (one repeat) for a smoke check")
    parser.add_argument(
        "--only",
        action="append",
        choices=WORKLOADS,
        default=[],
        metavar="W",
        help=f"run only these workloads (repeatable; {', '.join(WORKLOADS)}); their figures replace those in an "
        "existing bench/results.json, the others stay (listed under reruns)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        metavar="N",
        help="repeats per timed figure (medians; default 3, --quick 1): fewer is faster and noisier",
    )
    parser.add_argument(
        "--write",
        action="store_true",
        help="replace the committed bench/results.json and BENCHMARKS.md in the current folder (the repository)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help=f"where bench/results.json and BENCHMARKS.md go (default: {SCRATCH}/, or . with --write)",
    )
    parser.set_defaults(handler=run)


def _previous_results(path: Path) -> dict | None:
    """The results an `--only` run updates (None: none there yet)."""
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the results to update: {exc}", path=path) from None


SCRATCH = "out/bench"
"""Where a run without --write goes: never over the committed figures by accident."""


def run(args: argparse.Namespace) -> int:
    """Run and write the results."""
    if args.write and args.out is not None:
        raise InputError("--write replaces the committed files in the current folder; give --write or --out, not both")
    root = Path(args.out) if args.out is not None else Path("." if args.write else SCRATCH)
    repeats = getattr(args, "repeats", None)
    if repeats is not None and repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    only = getattr(args, "only", ())
    previous = _previous_results(root / "bench" / "results.json") if only else None
    if previous is not None and previous.get("quick") != args.quick:
        raise InputError(
            f"{root / 'bench' / 'results.json'}: cannot merge a {'quick' if args.quick else 'full'} run into "
            f"{'quick' if previous.get('quick') else 'full'} results; give --out DIR"
        )
    results = run_bench(quick=args.quick, only=only, repeats=repeats)
    if previous is not None:  # a partial run replaces its workloads' figures, the rest stays
        results = merge_results(previous, results, only=only)
    json_path, markdown_path = write_results(results, root)
    print(f"wrote {json_path} and {markdown_path}")
    return 0
