"""`graspstudio export-scene OBJECT --out scene.xml`: the compiled scene as MJCF, meshes beside it."""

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
from graspstudio.core.grippers import load_gripper
from graspstudio.core.sim.scene import build_scene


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
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Build the scene and write it."""
    config = config_from_args(args)
    gripper = load_gripper(args.gripper)
    prepared = prepare(args, config, {})
    scene = build_scene(prepared, gripper, config)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    scene.export_xml(out)
    print(f"wrote {out} ({scene.model.nbody} bodies, {scene.model.ngeom} geoms, meshes in {out.parent / 'meshes'})")
    return 0
