"""Which run folders a command reads and writes, declared where it is registered, and the locks `main` holds
for it: every run folder a command reads is locked shared for the command's life, every one it writes
exclusive, and an output aimed at a run folder's own files is refused before the command runs."""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from graspstudio.core.run.claim import check_output_target, is_run_folder, lock_run_folder, run_folder_of

Output = str | Callable[[argparse.Namespace], "str | Path | None"]
"""An argument naming an output path, or what computes the path a command writes when it is left out."""


@dataclass(frozen=True)
class RunFolders:
    """How a command uses run folders, declared where it is registered (`parser.set_defaults(run_folders=...)`):
    the arguments naming what it reads (the run folder they are in is locked shared for the command's life),
    the run folders it writes (locked exclusive) and its outputs (refused when aimed at a run folder's own
    files; the run folder they land in is locked exclusive). `main` takes every lock before the command runs."""

    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    outputs: tuple[Output, ...] = ()

    def locks(self, args: argparse.Namespace) -> dict[Path, bool]:
        """The run folders to lock, each with whether shared (a folder read and written is locked exclusive)."""
        wanted: dict[Path, bool] = {}
        for name in self.reads:
            for value in _values(getattr(args, name, None)):
                folder = run_folder_of(value)
                if folder is not None:
                    wanted.setdefault(folder, True)
        for name in self.writes:
            for value in _values(getattr(args, name, None)):
                # A folder that holds no run is left to the command to refuse (no run.lock is made in it).
                if is_run_folder(Path(value)):
                    wanted[Path(value).absolute()] = False
        for output in self.outputs:
            values = output(args) if callable(output) else getattr(args, output, None)
            for value in _values(values):
                folder = check_output_target(value)
                if folder is not None:
                    wanted[folder] = False
        return wanted


def _values(value: Any) -> list[str | Path]:
    if value is None:
        return []
    return [v for v in value if v is not None] if isinstance(value, (list, tuple)) else [value]


@contextlib.contextmanager
def run_folder_locks(args: argparse.Namespace) -> Iterator[None]:
    """Hold the locks the command's `run_folders` declares (nothing for a command that declares none)."""
    use: RunFolders | None = getattr(args, "run_folders", None)
    with contextlib.ExitStack() as held:
        if use is not None:
            for folder, shared in use.locks(args).items():
                held.enter_context(lock_run_folder(folder, shared=shared))
        yield
