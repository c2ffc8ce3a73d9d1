"""Options and output shared by the commands."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from graspstudio import assets
from graspstudio.core.cli.config_options import add_field_options, apply_field_options, flagged_keys
from graspstudio.core.config import SECTIONS, Config
from graspstudio.core.errors import ConfigError
from graspstudio.core.formats.tables import config_builder
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers import DEFAULT_GRIPPER, known_grippers
from graspstudio.core.run.executors import Executor, available_cores, make_executor
from graspstudio.core.run.mesh_input import MeshInput
from graspstudio.core.run.ray_executor import RayExecutor
from graspstudio.core.run.summary import RunSummary
from graspstudio.core.vocabulary import OUTCOMES, RANKINGS, SAMPLING_MODES, SamplingMode, TrialResult

DEFAULT_OBJECT = assets.object_path()


def add_object_argument(parser: argparse.ArgumentParser, *, optional: bool = False) -> None:
    """OBJECT (a mesh file) and --units."""
    if optional:
        parser.add_argument(
            "object",
            nargs="?",
            default=None,
            metavar="OBJECT",
            help=f"mesh file (STL, OBJ, PLY, GLB/GLTF, OFF; STEP with cascadio); default: the bundled {DEFAULT_OBJECT.name}",
        )
    else:
        parser.add_argument(
            "object", metavar="OBJECT", help="mesh file (STL, OBJ, PLY, GLB/GLTF, OFF; STEP with cascadio)"
        )
    add_field_options(parser, ["object.units"])


def add_gripper_argument(parser: argparse.ArgumentParser) -> None:
    """--gripper NAME|FILE.toml."""
    parser.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        metavar="G",
        help=f"gripper name ({', '.join(known_grippers())}) or a gripper .toml file (default: {DEFAULT_GRIPPER})",
    )


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE, repeatable --set section.key=value, and --protocol."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        help=f"TOML configuration file (sections {', '.join(SECTIONS)}; unknown keys refused)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one configuration value, e.g. --set trial.fall_distance_m=0.02 (repeatable)",
    )
    add_field_options(parser, ["trial.protocol"])


def config_from_args(
    args: argparse.Namespace, *, base: Config | None = None, default_trials: int | None = None
) -> Config:
    """`base` (default: the defaults), then --config, then --set, then the options of config fields (--units,
    --protocol, --num, --robustness, ...); the rules across fields are checked once, on the result.
    `default_trials`: robustness.trials when none of them gives any (`graspstudio robustness`)."""
    builder = config_builder(getattr(args, "config", None), getattr(args, "overrides", None), base=base)
    apply_field_options(builder, args, default_trials=default_trials)
    return builder.build()


def object_path(args: argparse.Namespace) -> Path:
    """OBJECT, or the bundled default object when it was left out."""
    return Path(args.object) if args.object else DEFAULT_OBJECT


def prepare(args: argparse.Namespace, config: Config, stage_wall_s: dict[str, float]) -> PreparedObject:
    """Prepare the object (timed as stage `prepare`) and print what preparation reported."""
    return read_and_prepare(args, config, stage_wall_s)[1]


def read_and_prepare(
    args: argparse.Namespace, config: Config, stage_wall_s: dict[str, float]
) -> tuple[MeshInput, PreparedObject]:
    """The mesh's bytes, read once, and the object prepared from them (timed as stage `prepare`; what
    preparation reported is printed)."""
    begin = time.perf_counter()
    mesh = MeshInput.read(object_path(args))
    prepared = mesh.prepare(config.object)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    for line in prepared.report:
        print(f"  {line}")
    return mesh, prepared


class Progress:
    """A progress bar on a terminal, plain progress lines in logs (the total comes with the first call)."""

    def __init__(
        self, *, label: str = "validate", unit: str = "cand", noun: str = "candidates", stream: Any = None
    ) -> None:
        self.stream = stream or sys.stderr
        self.label = label
        self.unit = unit
        self.noun = noun
        self._bar = None
        self._last_line = 0.0

    def __call__(self, done: int, total: int, result: TrialResult) -> None:
        """Show `done` of `total` (a ProgressCallback)."""
        if self._bar is None and self.stream.isatty():
            self._bar = tqdm(total=total, desc=self.label, unit=self.unit, file=self.stream)
        if self._bar is not None:
            self._bar.n = done
            self._bar.refresh()
            return
        now = time.monotonic()
        if done == total or now - self._last_line >= 2.0:
            self._last_line = now
            print(f"{self.label}: {done}/{total} {self.noun}", file=self.stream, flush=True)

    def close(self) -> None:
        """Close the bar (a no-op in logs)."""
        if self._bar is not None:
            self._bar.close()


def print_summary(summary: RunSummary, folder: Path) -> None:
    """The summary table of a run."""
    rows: list[tuple[str, str]] = [("candidates", str(summary.candidates))]
    for outcome in OUTCOMES:
        rows.append((f"  {outcome}", str(summary.outcomes.get(outcome, 0))))
    rows.append(("validated (good)", str(summary.validated)))
    rows.append(("discovered", str(summary.discovered)))
    if summary.sampler is not None:
        radius_mm = summary.sampler["coverage_radius_m"] * 1e3
        rows.append(("surface coverage", f"{summary.sampler['coverage']:.0%} (a contact within {radius_mm:g} mm)"))
    for stage, seconds in summary.stage_wall_s.items():
        rows.append((f"wall {stage}", f"{seconds:.2f} s"))
    per_candidate = summary.time_per_candidate_s
    per_grasp = summary.time_per_validated_grasp_s
    rows.append(("time per candidate", "-" if per_candidate is None else f"{per_candidate:.4f} s"))
    rows.append(("time per validated grasp", "-" if per_grasp is None else f"{per_grasp:.4f} s"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    print(f"run folder: {folder}")


def add_sampler_arguments(parser: argparse.ArgumentParser) -> None:
    """--mode and the sampler fields' options (--num, --seed, --samples, ...; all also settable as sampler.*
    in --config)."""
    parser.add_argument(
        "--mode", choices=SAMPLING_MODES, default=SamplingMode.OUTER.value, help="grasp mode (default: outer)"
    )
    add_field_options(parser, flagged_keys("sampler"))


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers, --executor process|ray, --ray-address, --resume."""
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=None,
        help=f"worker processes (default: all cores, {available_cores()} here; 1 = this process only, HST)",
    )
    parser.add_argument(
        "--executor",
        choices=("process", "ray"),
        default="process",
        help="where trials run: worker processes on this machine, or a Ray cluster (pip install 'graspstudio[ray]')",
    )
    parser.add_argument(
        "--ray-address",
        metavar="ADDR",
        help="Ray cluster to join, e.g. 'auto' or 'ray://head:10001' (default: start a local one)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue a killed run in the same --out folder: finished candidates are not run again",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run an existing --out folder holds (without it, an existing run is refused)",
    )


MAX_WORKERS_PER_CORE = 4
"""--workers above this many per core only adds processes that wait (trials are CPU-bound)."""


def check_workers(workers: int | None, *, cluster: bool = False) -> None:
    """--workers must be in [1, 4 x cores] (on a Ray cluster, [1, 4096]): one line otherwise."""
    if workers is None:
        return
    limit = 4096 if cluster else MAX_WORKERS_PER_CORE * available_cores()
    if not 1 <= workers <= limit:
        where = "on a cluster" if cluster else f"{MAX_WORKERS_PER_CORE} per core, {available_cores()} cores here"
        raise ConfigError(f"--workers = {workers} is out of range: must be in [1, {limit}] ({where})")


def executor_from_args(args: argparse.Namespace, *, job_size: int | None = None) -> tuple[Executor, int]:
    """(executor, worker count) for --workers / --executor / --ray-address; never more workers than
    `job_size` trials (when known) could keep busy."""
    check_workers(args.workers, cluster=args.executor == "ray")
    if args.executor == "ray":
        executor = RayExecutor(args.ray_address, num_cpus=args.workers)
        return executor, args.workers or available_cores()
    workers = args.workers or available_cores()
    if job_size is not None:
        workers = max(1, min(workers, job_size))
    return make_executor(workers), workers


def add_selection_arguments(parser: argparse.ArgumentParser) -> None:
    """--min-load-margin, --min-robustness and --rank-by: which of a run's grasps count, best first (shared with
    `evaluate`)."""
    parser.add_argument(
        "--min-load-margin",
        type=float,
        default=None,
        metavar="G",
        help="only grasps whose load margin (the smallest load, in g, at which a push broke the grasp; "
        "grasps.xml load_margin_g) is at least G: size them against your robot's accelerations",
    )
    add_field_options(parser, ["robustness.min_robustness"])
    parser.add_argument(
        "--rank-by",
        choices=RANKINGS,
        default="id",
        help="order of the grasps: load margin, robustness or score, best first; or id (default: id)",
    )
