"""`graspstudio validate OBJECT --candidates FILE [--workers N]`: validate given candidates, in one process (HST)
by default or in N worker processes."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.common import (
    Progress,
    add_config_arguments,
    add_gripper_argument,
    add_object_argument,
    check_workers,
    config_from_args,
    print_summary,
    read_and_prepare,
)
from graspstudio.core.cli.inputs import add_import_arguments, candidates_from_args
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import check_input_file
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.claim import check_output_folder, precheck_run_folder
from graspstudio.core.run.executors import ProcessExecutor, SerialExecutor, available_cores
from graspstudio.core.run.folder import RunFolder, default_run_dir
from graspstudio.core.run.job import Job, stage_job, validate_job
from graspstudio.core.sim.scene import build_scene


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `validate` command."""
    parser = subparsers.add_parser(
        "validate",
        help="validate candidates from a file (one process, or --workers N) and write a run folder",
        description="Validate every candidate of a candidate file in MuJoCo (close, lift 10 cm, hold), in one "
        "process (HST) or in --workers N processes, and write the run folder: candidates.jsonl (as each "
        "finishes), grasps.xml, summary.json.",
    )
    add_object_argument(parser)
    parser.add_argument(
        "--candidates",
        required=True,
        metavar="FILE",
        help="candidate file: graspstudio JSON (gripper_T_object in metres, wxyz), grasps.xml, isaac_grasp YAML "
        "or MultiGripperGrasp JSON (format detected)",
    )
    add_import_arguments(parser)
    add_gripper_argument(parser)
    add_config_arguments(parser)
    parser.add_argument("--out", metavar="DIR", help="run folder (default: out/<object>__<gripper>/)")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run an existing --out folder holds (without it, an existing run is refused)",
    )
    parser.add_argument(
        "--record",
        choices=("all", "failures"),
        default=None,
        help="also write an MP4 of every trial (all) or of every trial that is not good (failures)",
    )
    parser.add_argument("--record-dir", metavar="DIR", default=None, help="folder for the MP4s (default: recordings/)")
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=1,
        help=f"worker processes (default 1: this process only, HST; {available_cores()} cores here); the same "
        "results whatever N (candidates.jsonl lists them as they finish)",
    )
    parser.set_defaults(
        handler=run,
        run_folders=RunFolders(reads=("object", "candidates"), outputs=("out", "record_dir")),
    )


def run(args: argparse.Namespace) -> int:
    """Check every input first, then validate; the run folder appears only once the inputs are good."""
    config = config_from_args(args)
    check_workers(args.workers)
    if args.workers > 1 and (args.record or args.record_dir):
        raise InputError("--record renders in this process: leave out --workers (or give --workers 1)")
    if args.record_dir and not args.record:
        raise InputError("--record-dir needs --record all|failures")
    check_input_file(args.object, expected="a mesh file")
    candidates = candidates_from_args(args.candidates, args)
    gripper = load_gripper(args.gripper)
    folder = RunFolder(Path(args.out) if args.out else default_run_dir(Path(args.object).stem, gripper.name))
    precheck_run_folder(folder.path, resume=False, overwrite=args.overwrite)
    if args.record_dir:
        check_output_folder(args.record_dir)
    stage_wall_s: dict[str, float] = {}
    mesh, prepared = read_and_prepare(args, config, stage_wall_s)
    scene = build_scene(prepared, gripper, config)
    executor = SerialExecutor(scene) if args.workers == 1 else ProcessExecutor(min(args.workers, len(candidates) or 1))
    if args.record:
        # lazy: the renderer (OpenCV, imageio) loads only when recording is asked for
        from graspstudio.core.run.recording import DEFAULT_RECORDINGS_DIR, RecordingExecutor

        executor = RecordingExecutor(scene, which=args.record, out_dir=args.record_dir or DEFAULT_RECORDINGS_DIR)
        executor.start_renderer()  # a machine that cannot render says so before the run folder appears
    job = Job(object_path=Path(args.object), gripper=args.gripper, config=config, candidates=tuple(candidates))
    progress = Progress()
    try:
        # The same staging as `run` (the run folder claimed, the mesh kept, candidates.json written), with the
        # candidates given instead of sampled; no audit (validate re-labels what it is given).
        staged = stage_job(
            job, folder=folder, overwrite=args.overwrite, executor=executor, prepared=prepared, mesh=mesh
        )
        staged.stage_wall_s.update(stage_wall_s)
        report = validate_job(staged, executor=executor, workers=args.workers, progress=progress, audit=False)
    finally:
        progress.close()
        executor.close()
    print_summary(report.summary, folder.path)
    recordings = getattr(executor, "recordings", None)
    if recordings is not None:
        where = args.record_dir or "recordings"
        print(f"recordings: {len(recordings)} MP4s ({args.record}) in {where}/")
        if executor.mismatches:
            print(f"warning: recorded trials differed from their unrendered runs: candidates {executor.mismatches}")
    return 0
