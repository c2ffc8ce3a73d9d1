"""A run folder is one run: a lock held for the run's life, and no silent reuse of an earlier run.

`claim_run_folder` makes the folder (checking the path first, so a bad --out is one line before any
output exists), takes an exclusive `fcntl.flock` on `run.lock` inside it (a second process on the same
folder is refused, whatever its flags), refuses a folder that already holds a run unless the caller
resumes it or overwrites it, and removes temporary files that a killed atomic write left behind.
The lock is per process and re-entrant (run_job and validate_into_folder both claim the folder).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import fsync_directory
from graspstudio.core.run.folder import OBJECT_DIR, RUN_FILES

LOCK_FILE = "run.lock"
_TEMP_NAME = re.compile(r"^\..+\.[0-9a-f]{8}\.tmp$")
"""What fileio.atomic_write_bytes names its temporary files."""


class RunFolderError(InputError):
    """A run folder cannot be used (in use, already holds a run, not a folder)."""


@dataclass
class _Held:
    fd: int
    count: int = 1


_HELD: dict[Path, _Held] = {}
"""Folders this process holds the lock of (flock is per open file: a second open in this process would block)."""


def check_output_folder(path: str | Path) -> Path:
    """One-line RunFolderError when `path` cannot become a folder (an existing file, a file above it)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RunFolderError("exists and is not a folder (a run folder is needed)", path=path)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunFolderError(f"cannot make the folder: {parent} is a file", path=path)
            break
    return path


def precheck_run_folder(path: str | Path, *, resume: bool, overwrite: bool) -> Path:
    """What claim_run_folder will refuse, said before any work (no lock taken, nothing written)."""
    path = check_output_folder(path)
    if resume and overwrite:
        raise RunFolderError("--resume and --overwrite exclude each other", path=path)
    if path.is_dir() and holds_run(path) and not (resume or overwrite):
        raise RunFolderError(_HOLDS_RUN, path=path)
    return path


_HOLDS_RUN = "already holds a run: add --resume to continue it, --overwrite to replace it, or use another --out"


def holds_run(path: Path) -> bool:
    """True when the folder holds files of a run."""
    return any((path / name).exists() for name in RUN_FILES)


@dataclass
class RunLock:
    """The claim on one run folder; release it with `release()` or as a context manager."""

    path: Path
    released: bool = field(default=False)

    def release(self) -> None:
        """Give the lock back (the lock file stays: removing it would race a waiting process)."""
        if self.released:
            return
        self.released = True
        held = _HELD.get(self.path)
        if held is None:
            return
        held.count -= 1
        if held.count == 0:
            del _HELD[self.path]
            os.close(held.fd)  # closing the descriptor releases the flock

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lock_run_folder(path: str | Path) -> RunLock:
    """Make the folder (and its parents) and take its lock; RunFolderError when another process holds it."""
    path = check_output_folder(path)
    key = path.resolve()
    held = _HELD.get(key)
    if held is not None:
        held.count += 1
        return RunLock(key)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    path.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        for made in missing:  # leave no empty folder behind (full disk, read-only place, ...)
            with contextlib.suppress(OSError):
                made.rmdir()
        raise
    if missing:
        fsync_directory(missing[-1].parent)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise RunFolderError(
                "another graspstudio process is using this run folder (wait for it to finish, or use another --out)",
                path=path,
            ) from None
        raise
    _HELD[key] = _Held(fd)
    remove_stale_temp_files(path)
    return RunLock(key)


def claim_run_folder(path: str | Path, *, resume: bool, overwrite: bool) -> RunLock:
    """Lock the folder; refuse one that holds a run unless `resume` or `overwrite` (which clears the run's files)."""
    lock = lock_run_folder(path)
    try:
        if holds_run(lock.path) and not resume:
            if not overwrite:
                raise RunFolderError(_HOLDS_RUN, path=Path(path))
            clear_run_outputs(lock.path)
    except BaseException:
        lock.release()
        raise
    return lock


def clear_run_outputs(path: Path) -> None:
    """Remove a run's files (only those: anything else in the folder is the user's)."""
    for name in RUN_FILES:
        (path / name).unlink(missing_ok=True)
    shutil.rmtree(path / OBJECT_DIR, ignore_errors=True)
    fsync_directory(path)


def remove_stale_temp_files(path: Path) -> list[str]:
    """Delete the temporary files of atomic writes that a killed process left (only with the lock held)."""
    removed = []
    for entry in path.iterdir():
        if _TEMP_NAME.match(entry.name) and entry.is_file():
            entry.unlink(missing_ok=True)
            removed.append(entry.name)
    if (path / OBJECT_DIR).is_dir():
        removed += remove_stale_temp_files(path / OBJECT_DIR)
    return removed
