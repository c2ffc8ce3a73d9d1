"""`graspstudio export-scene OBJECT --out scene.xml [--candidates F --candidate ID]`: the compiled scene as MJCF,
meshes beside it; with a candidate, the object at the trial's start between the open fingers."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.cli.common import (
    add_config_arguments,
    add_gripper_argument,
    add_object_argument,
    config_from_args,
    prepare,
)
from graspstudio.core.cli.inputs import add_import_arguments, candidates_from_args
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import InputError
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.sim.export import export_scene_xml
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.vocabulary import Candidate


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `export-scene` command."""
    parser = subparsers.add_parser(
        "export-scene",
        help="write the gripper + object trial scene as MJCF (meshes as STL beside it)",
        description="Write the compiled trial scene (gripper in standard form plus the prepared object with its "
        "convex parts) as an MJCF file that MuJoCo's own tools can open; the meshes go to meshes/ beside it.",
    )
    add_object_argument(parser)
    add_gripper_argument(parser)
    add_config_arguments(parser)
    parser.add_argument("--out", required=True, metavar="FILE", help="MJCF file to write, e.g. scene.xml")
    parser.add_argument(
        "--candidate",
        type=int,
        metavar="ID",
        help="start the object at this candidate's pose between the open fingers (the trial's start; keyframe "
        "trial_start), so that `python -m mujoco.viewer --mjcf FILE` shows it; needs --candidates",
    )
    parser.add_argument(
        "--candidates",
        metavar="FILE|RUN_DIR",
        help="where the candidate comes from: a candidate or grasp file (any format validate reads) or a run "
        "folder (its candidates.jsonl)",
    )
    add_import_arguments(parser)
    parser.set_defaults(handler=run, run_folders=RunFolders(reads=("object", "candidates"), outputs=("out",)))


def _candidate(args: argparse.Namespace) -> Candidate | None:
    if args.candidate is None:
        if args.candidates:
            raise InputError("--candidates needs --candidate ID (which candidate to place)")
        return None
    if not args.candidates:
        raise InputError("--candidate needs --candidates FILE or RUN_DIR (where the candidate comes from)")
    source = Path(args.candidates)
    if source.is_dir():
        folder = RunFolder(source)
        if not folder.candidates_jsonl.exists():
            raise InputError("no candidates.jsonl (not a run folder?)", path=source)
        candidates = [r.candidate for r in folder.read_records()]
    else:
        candidates = candidates_from_args(source, args)
    found = [c for c in candidates if c.id == args.candidate]
    if not found:
        shown = ", ".join(str(c.id) for c in candidates[:12]) + (", ..." if len(candidates) > 12 else "")
        raise InputError(f"no candidate {args.candidate} (ids: {shown})", path=source)
    return found[0]


def run(args: argparse.Namespace) -> int:
    """Build the scene and write it."""
    config = config_from_args(args)
    candidate = _candidate(args)
    gripper = load_gripper(args.gripper)
    prepared = prepare(args, config, {})
    scene = build_scene(prepared, gripper, config)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    export_scene_xml(scene, out, candidate=candidate)
    print(f"wrote {out} ({scene.model.nbody} bodies, {scene.model.ngeom} geoms, meshes in {out.parent / 'meshes'})")
    if candidate is not None:
        print(
            f"the object starts at candidate {candidate.id} in the open gripper: python -m mujoco.viewer --mjcf {out}"
        )
    return 0
