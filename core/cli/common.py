"""Options and output shared by the commands."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from core.config import Config, load_config
from core.grippers import DEFAULT_GRIPPER, known_grippers
from core.objects import PreparedObject, prepare_object
from core.score import OUTCOMES
from core.trial import TrialResult

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
DEFAULT_OBJECT = ASSETS_DIR / "objects" / "bar.stl"


def add_object_argument(parser: argparse.ArgumentParser, *, optional: bool = False) -> None:
    """OBJECT (a mesh file) and --units."""
    if optional:
        parser.add_argument(
            "object", nargs="?", default=None, metavar="OBJECT",
            help=f"mesh file (STL, OBJ, PLY, GLB/GLTF, OFF; STEP with cascadio); default: the bundled {DEFAULT_OBJECT.name}",
        )
    else:
        parser.add_argument("object", metavar="OBJECT", help="mesh file (STL, OBJ, PLY, GLB/GLTF, OFF; STEP with cascadio)")
    parser.add_argument(
        "--units", choices=("auto", "m", "mm", "cm"), default=None,
        help="units of the mesh file; auto decides from the size and says what it chose (default: auto)",
    )


def add_gripper_argument(parser: argparse.ArgumentParser) -> None:
    """--gripper NAME|FILE.toml."""
    parser.add_argument(
        "--gripper", default=DEFAULT_GRIPPER, metavar="G",
        help=f"gripper name ({', '.join(known_grippers())}) or a gripper .toml file (default: {DEFAULT_GRIPPER})",
    )


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE and repeatable --set section.key=value."""
    parser.add_argument("--config", metavar="FILE", help="TOML configuration file (sections physics, trial, score, object, sampler)")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override one configuration value, e.g. --set trial.fall_distance_m=0.02 (repeatable)",
    )


def config_from_args(args: argparse.Namespace) -> Config:
    """Defaults, then --config, then --set, then the dedicated flags (--units)."""
    overrides = list(args.overrides)
    if getattr(args, "units", None):
        overrides.append(f'object.units="{args.units}"')
    return load_config(args.config, overrides)


def object_path(args: argparse.Namespace) -> Path:
    """OBJECT, or the bundled default object when it was left out."""
    return Path(args.object) if args.object else DEFAULT_OBJECT


def prepare(args: argparse.Namespace, config: Config, stage_wall_s: dict[str, float]) -> PreparedObject:
    """Prepare the object (timed as stage `prepare`) and print what preparation reported."""
    begin = time.perf_counter()
    prepared = prepare_object(object_path(args), config.object)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    for line in prepared.report:
        print(f"  {line}")
    return prepared


class Progress:
    """A progress bar on a terminal, plain progress lines in logs."""

    def __init__(self, total: int, *, label: str = "validate", stream: Any = None) -> None:
        self.stream = stream or sys.stderr
        self.total = total
        self.label = label
        self._bar = None
        self._last_line = 0.0
        if self.stream.isatty() and total:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit="cand", file=self.stream)

    def __call__(self, done: int, total: int, result: TrialResult) -> None:
        if self._bar is not None:
            self._bar.n = done
            self._bar.refresh()
            return
        now = time.monotonic()
        if done == total or now - self._last_line >= 2.0:
            self._last_line = now
            print(f"{self.label}: {done}/{total} candidates", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def print_summary(summary: dict[str, Any], folder: Path) -> None:
    """The summary table of a run."""
    rows: list[tuple[str, str]] = [("candidates", str(summary["candidates"]))]
    for outcome in OUTCOMES:
        rows.append((f"  {outcome}", str(summary["outcomes"].get(outcome, 0))))
    rows.append(("validated (good)", str(summary["validated"])))
    rows.append(("discovered", str(summary["discovered"])))
    for stage, seconds in summary["stage_wall_s"].items():
        rows.append((f"wall {stage}", f"{seconds:.2f} s"))
    per_candidate = summary.get("time_per_candidate_s")
    per_grasp = summary.get("time_per_validated_grasp_s")
    rows.append(("time per candidate", "-" if per_candidate is None else f"{per_candidate:.4f} s"))
    rows.append(("time per validated grasp", "-" if per_grasp is None else f"{per_grasp:.4f} s"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    print(f"run folder: {folder}")
