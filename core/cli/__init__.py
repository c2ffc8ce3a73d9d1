"""The `graspstudio` command line: a thin face over `core` (one module per command).

Commands from other packages (the browser studio) register through the entry-point group
`graspstudio.commands`, so that `core` never imports them.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from importlib import metadata

from graspstudio.core.errors import GraspStudioError
from graspstudio.core.render.backend import command_renders, select_gl_backend



def _core_command_modules() -> list[str]:
    """Modules of core.cli that define a command (each has `register(subparsers)`), sorted by name."""
    names = [m.name for m in pkgutil.iter_modules(__path__) if m.name != "common"]
    return sorted(names)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="graspstudio",
        description="Physically validated parallel-jaw grasps from CAD meshes, on CPU (MuJoCo).",
    )
    parser.add_argument("--version", action="version", version=f"graspstudio {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _core_command_modules():
        importlib.import_module(f"graspstudio.core.cli.{name}").register(subparsers)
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
    # Before the command modules import mujoco: probe the GL backend only when this command renders.
    select_gl_backend(probe=command_renders(sys.argv[1:] if argv is None else argv))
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
