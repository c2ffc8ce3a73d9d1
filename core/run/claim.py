"""A run folder is one run: a lock held for the run's life, and no silent reuse of an earlier run.

`claim_run_folder` makes the folder (checking the path first, so a bad --out is one line before any
output exists), takes an exclusive `fcntl.flock` on `run.lock` inside it (a second process on the same
folder is refused, whatever its flags), refuses a folder that already holds a run unless the caller
resumes it or overwrites it, and removes temporary files that a killed atomic write left behind.
The lock is per process and re-entrant (run_job and validate_into_folder both claim the folder).

Every command that reads a run folder holds its lock shared (`lock_run_folder(path, shared=True)`: readers
together, never beside a writer), every command that writes one holds it exclusive; `check_output_target`
refuses an output (`--out`) aimed at a run folder's own files, which only `RunFolder` writes. run.lock is
opened without following a symbolic link (a dangling link would otherwise create its target).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import shutil
import threading
from dataclasses import dataclass, field
from pathlib import Path

from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import SYMLINK_PROBLEM, fsync_directory
from graspstudio.core.run.folder import LOCK_FILE, OBJECT_DIR, OWN_ENTRIES, RUN_FILES, RUN_JSON

_TEMP_NAME = re.compile(r"^\..+\.[0-9a-f]{8}\.tmp$")
"""What fileio.atomic_write_bytes names its temporary files."""


class RunFolderError(InputError):
    """A run folder cannot be used (in use, already holds a run, not a folder)."""


@dataclass
class _Held:
    fd: int
    count: int = 1
    shared: bool = False


_HELD: dict[Path, _Held] = {}
"""Folders this process holds the lock of (flock is per open file: a second open in this process would block)."""
_HELD_GUARD = threading.RLock()
"""_HELD is shared by the threads of one process (the studio's callbacks and background work)."""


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
    """True when the folder holds files of a run (a link named as one counts: it is refused, not ignored)."""
    return any(os.path.lexists(path / name) for name in RUN_FILES)


def started_whole(path: Path) -> bool:
    """The folder's run started whole: its run.json, written last of the files that start a run, is there."""
    return os.path.lexists(path / RUN_JSON)


def is_run_folder(path: Path) -> bool:
    """A folder that holds a run's run.json, or its lock (a run being started); a folder that merely holds a
    file of the same name as a run's (a grasps.xml exported beside the user's files) is none."""
    return path.is_dir() and (os.path.lexists(path / RUN_JSON) or os.path.lexists(path / LOCK_FILE))


def run_folder_of(path: str | Path) -> Path | None:
    """The run folder `path` is in or is (the nearest), else None."""
    path = Path(os.path.abspath(path))
    for candidate in (path, *path.parents):
        if is_run_folder(candidate):
            return candidate
    return None


def check_output_target(path: str | Path) -> Path | None:
    """Refuse (RunFolderError) an output aimed at a run folder's own files, which only RunFolder writes, also
    through a symbolic link; returns the run folder the output lands in (its lock is the writer's to take),
    or None."""
    for where in dict.fromkeys((Path(os.path.abspath(path)), Path(path).resolve())):
        folder = run_folder_of(where)
        if folder is None:
            continue
        parts = where.relative_to(folder).parts
        if parts and parts[0] in OWN_ENTRIES:
            raise RunFolderError(
                f"is a file of the run folder {folder} (written only by graspstudio's run, validate, robustness and "
                "audit): choose another --out",
                path=path,
            )
    folder = run_folder_of(path)
    return folder


@dataclass
class RunLock:
    """The claim on one run folder; release it with `release()` or as a context manager."""

    path: Path
    released: bool = field(default=False)

    def release(self) -> None:
        """Give the lock back (the lock file stays: removing it would race a waiting process)."""
        with _HELD_GUARD:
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


def lock_run_folder(path: str | Path, *, shared: bool = False) -> RunLock:
    """Take the folder's lock: exclusive (the default: make the folder and its parents first) for a writer,
    `shared` for a reader (nothing is made; a folder that is not there is left to the reader to report).
    RunFolderError when another process holds it in a way that excludes this one."""
    with _HELD_GUARD:
        return _lock_run_folder(path, shared=shared)


def _lock_run_folder(path: str | Path, *, shared: bool) -> RunLock:
    if shared and not Path(path).is_dir():
        return RunLock(Path(path).absolute(), released=True)
    path = check_output_folder(path)
    key = path.resolve()
    held = _HELD.get(key)
    if held is not None:
        if held.shared and not shared:
            _flock(held.fd, shared=False, path=path)  # a reader of this process becomes the writer
            held.shared = False
        held.count += 1
        return RunLock(key)
    missing = [] if shared else [p for p in (path, *path.parents) if not p.exists()]
    if not shared:
        path.mkdir(parents=True, exist_ok=True)
    try:
        fd = _open_lock_file(path, shared=shared)
    except OSError:
        for made in missing:  # leave no empty folder behind (full disk, read-only place, ...)
            with contextlib.suppress(OSError):
                made.rmdir()
        raise
    if fd is None:  # a reader in a folder it may not write: no lock file can be made, nor any run written
        return RunLock(key, released=True)
    if missing:
        fsync_directory(missing[-1].parent)
    try:
        _flock(fd, shared=shared, path=path)
    except BaseException:
        os.close(fd)
        raise
    _HELD[key] = _Held(fd, shared=shared)
    if not shared:
        remove_stale_temp_files(path)
    return RunLock(key)


def _open_lock_file(path: Path, *, shared: bool) -> int | None:
    """The descriptor of run.lock (made when missing), never through a symbolic link; None for a reader that
    may not make it."""
    lock_path = path / LOCK_FILE
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        return os.open(lock_path, flags, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RunFolderError(SYMLINK_PROBLEM, path=lock_path) from None
        if not shared or exc.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise
    try:
        return os.open(lock_path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RunFolderError(SYMLINK_PROBLEM, path=lock_path) from None
        raise


def _flock(fd: int, *, shared: bool, path: Path) -> None:
    try:
        fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            doing = "writing" if shared else "using"
            raise RunFolderError(
                f"another graspstudio process is {doing} this run folder (wait for it to finish, or use another "
                "folder)",
                path=path,
            ) from None
        raise


def claim_run_folder(path: str | Path, *, resume: bool, overwrite: bool) -> RunLock:
    """Lock the folder; refuse one that holds a run unless `resume` or `overwrite` (which clears the run's files).
    Resuming a start that was killed before its run.json was written clears it too: nothing was validated."""
    lock = lock_run_folder(path)
    try:
        if holds_run(lock.path) and not resume:
            if not overwrite:
                raise RunFolderError(_HOLDS_RUN, path=Path(path))
            clear_run_outputs(lock.path)
        elif resume and not started_whole(lock.path):
            clear_run_outputs(lock.path)
    except BaseException:
        lock.release()
        raise
    return lock


def clear_run_outputs(path: Path) -> None:
    """Remove a run's files (only those: anything else in the folder is the user's); run.json first, so a
    kill in between leaves no run that looks started."""
    for name in (RUN_JSON, *RUN_FILES):
        (path / name).unlink(missing_ok=True)  # a link is removed, never followed
    if os.path.islink(path / OBJECT_DIR):
        (path / OBJECT_DIR).unlink()
    shutil.rmtree(path / OBJECT_DIR, ignore_errors=True)
    fsync_directory(path)


def remove_stale_temp_files(path: Path) -> list[str]:
    """Delete the temporary files of atomic writes that a killed process left (only with the lock held)."""
    removed = []
    for entry in path.iterdir():
        if _TEMP_NAME.match(entry.name) and entry.is_file():
            entry.unlink(missing_ok=True)
            removed.append(entry.name)
    if (path / OBJECT_DIR).is_dir() and not os.path.islink(path / OBJECT_DIR):
        removed += remove_stale_temp_files(path / OBJECT_DIR)
    return removed
