"""The `graspstudio` command line: a thin face over `core` (one module per command): it parses, checks inputs,
calls core and prints.

The top of `core`: it may import every layer below. Commands from other packages (the browser studio)
register through the entry-point group `graspstudio.commands`, so that `core` never imports them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import sys
import traceback
import typing
from importlib import metadata
from typing import Sequence

from graspstudio.core.errors import GraspStudioError, one_line
from graspstudio.core.render.backend import command_renders, select_gl_backend
from graspstudio.core.run.forkserver import available_cores, start_worker_server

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


WORKER_COMMANDS = ("audit", "batch", "robustness", "run", "validate")
"""The commands with `--workers`: they run trials on a pool of worker processes unless told otherwise."""


def command_uses_workers(argv: Sequence[str]) -> bool:
    """Whether a command line will make a process pool: a worker command without `--workers 1` or
    `--executor ray` (and, without `--workers`, on more than one core). Read before the parser, which
    imports the engine."""
    args = list(argv)
    if not args or args[0] not in WORKER_COMMANDS:
        return False
    values = {}
    for arg, following in zip(args, [*args[1:], ""], strict=True):
        for option in ("--workers", "--executor"):
            if arg == option:
                values[option] = following
            elif arg.startswith(f"{option}="):
                values[option] = arg.partition("=")[2]
    if values.get("--executor", "process") != "process":
        return False
    return available_cores() > 1 if "--workers" not in values else values["--workers"] != "1"


_HELPER_MODULES = ("common", "config_options", "inputs", "run_folders")
"""Modules of core.cli that hold shared options and helpers, not commands."""


def _core_command_modules() -> list[str]:
    """Modules of core.cli that define a command (each has `register(subparsers)`), sorted by name."""
    names = [m.name for m in pkgutil.iter_modules(__path__) if m.name not in _HELPER_MODULES]
    return sorted(names)


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors as one line (`graspstudio: error: ...`, exit 2) instead of usage + error."""

    def error(self, message: str) -> typing.NoReturn:
        print(f"graspstudio: error: {self.prog}: {' '.join(message.split())} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = OneLineParser(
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
    if command_uses_workers(args_list):
        # The pool's forkserver imports the engine on the other core while this process imports it to
        # build the parser, prepares and samples: the workers are ready when the candidates are.
        start_worker_server()
    parser = build_parser()
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:  # a one-line usage error is returned; --help and --version exit as argparse does
        if not exc.code:
            raise
        return exc.code if isinstance(exc.code, int) else 2
    try:
        from graspstudio.core.cli.run_folders import run_folder_locks  # the engine is imported by now (the parser)
        from graspstudio.core.run.mujoco_log import route_mujoco_warnings

        route_mujoco_warnings()
        with run_folder_locks(args):
            return int(args.handler(args) or 0)
    except GraspStudioError as exc:
        if debug:
            traceback.print_exc()
        print(f"graspstudio: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output path that cannot be written (read-only, full disk, a file in the way)
        if debug:
            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"graspstudio: error: {where}{exc.strerror or one_line(exc)}", file=sys.stderr)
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
