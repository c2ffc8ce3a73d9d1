"""The `graspstudio` command line: a thin face over `core` (one module per command).

Commands from other packages (the browser studio) register through the entry-point group
`graspstudio.commands`, so that `core` never imports them.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

from core.errors import GraspStudioError

# Modules of core.cli that each define `register(subparsers)`.
_CORE_COMMANDS = ("validate", "export_scene")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="graspstudio",
        description="Physically validated parallel-jaw grasps from CAD meshes, on CPU (MuJoCo).",
    )
    parser.add_argument("--version", action="version", version=f"graspstudio {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    import importlib

    for name in _CORE_COMMANDS:
        importlib.import_module(f"core.cli.{name}").register(subparsers)
    for entry_point in metadata.entry_points(group="graspstudio.commands"):
        entry_point.load()(subparsers)
    return parser


def _version() -> str:
    try:
        return metadata.version("graspstudio")
    except metadata.PackageNotFoundError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except GraspStudioError as exc:
        print(f"graspstudio: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("graspstudio: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
