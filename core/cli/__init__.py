"""The `graspstudio` command line: a thin face over `core` (one module per command).

Commands from other packages (the browser studio) register through the entry-point group
`graspstudio.commands`, so that `core` never imports them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import sys
import traceback
from importlib import metadata

from graspstudio.core.errors import GraspStudioError, one_line
from graspstudio.core.render.backend import command_renders, select_gl_backend

DEBUG_ENV = "GRASPSTUDIO_DEBUG"
"""Set to 1 for what `--debug` does: debug logging and full tracebacks (also in the studio's threads)."""

logger = logging.getLogger("graspstudio")
"""The package logger: `graspstudio.core...` and `graspstudio.studio...` module loggers report through it."""


def debug_enabled(argv: list[str] | None = None) -> bool:
    """True when GRASPSTUDIO_DEBUG=1 is set (the CLI sets it for `--debug`) or `--debug` is in `argv`."""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0") or "--debug" in (argv or ())


def configure_logging(*, debug: bool) -> None:
    """One handler on the package logger: warnings and up by default, everything with --debug."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("graspstudio: %(levelname)s: %(name)s: %(message)s"))
    logger.handlers[:] = [handler]
    logger.setLevel(logging.DEBUG if debug else logging.WARNING)
    logger.propagate = False


_HELPER_MODULES = ("common", "inputs")
"""Modules of core.cli that hold shared options and helpers, not commands."""


def _core_command_modules() -> list[str]:
    """Modules of core.cli that define a command (each has `register(subparsers)`), sorted by name."""
    names = [m.name for m in pkgutil.iter_modules(__path__) if m.name not in _HELPER_MODULES]
    return sorted(names)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="graspstudio",
        description="Physically validated parallel-jaw grasps from CAD meshes, on CPU (MuJoCo).",
    )
    parser.add_argument("--version", action="version", version=f"graspstudio {_version()}")
    parser.add_argument(
        "--debug", action="store_true", help=f"debug logging and full tracebacks on errors (or set {DEBUG_ENV}=1)"
    )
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
    args_list = sys.argv[1:] if argv is None else list(argv)
    debug = debug_enabled(args_list)
    args_list = [a for a in args_list if a != "--debug"]  # accepted before or after the command
    if debug:
        os.environ[DEBUG_ENV] = "1"  # worker processes and the studio's threads follow the flag
    configure_logging(debug=debug)
    # Before the command modules import mujoco: probe the GL backend only when this command renders.
    select_gl_backend(probe=command_renders(args_list))
    parser = build_parser()
    args = parser.parse_args(args_list)
    try:
        return int(args.handler(args) or 0)
    except GraspStudioError as exc:
        if debug:
            traceback.print_exc()
        print(f"graspstudio: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("graspstudio: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: one line unless --debug asks for the traceback
        if debug:
            traceback.print_exc()
            print(f"graspstudio: internal error: {type(exc).__name__}: {one_line(exc)}", file=sys.stderr)
        else:
            print(
                f"graspstudio: internal error: {type(exc).__name__}: {one_line(exc)} (rerun with --debug for the traceback)",
                file=sys.stderr,
            )
        return 1


if __name__ == "__main__":
    sys.exit(main())
