"""Crash-safe file output: atomic whole-file writes and append-only JSON Lines.

Whole files (grasps.xml, summary.json, candidate files) are written to a temporary file in the
target's directory and renamed over the target, so a reader sees either the old file or the new
one, never half of one. Per-candidate results go to a JSON Lines file, one line appended and flushed
as each candidate finishes; a run killed mid-write leaves at most one half-written last line, which
`read_jsonl` drops and `truncate_partial_jsonl` cuts off before a resumed run appends again.

Reads are bounded in size and kind: `read_input` opens without blocking and takes only a regular file (a
FIFO would block for ever, /dev/zero would fill the memory) of at most `max_bytes`. A run folder's files are
opened without following symbolic links (`follow_symlinks=False`, and every journal append): a link in a
run folder would have the run read or append to a file outside it.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import shutil
import stat
import time
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable

from graspstudio.core.errors import InputError
from graspstudio.core.formats.parsing import MAX_NESTING, TOO_MANY_DIGITS, json_nesting


def fsync_directory(directory: str | Path) -> None:
    """Best-effort fsync of a directory so a rename survives a power cut (not supported everywhere)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` atomically: temp file in the same directory, fsync, os.replace."""
    path = Path(path)
    try:
        _atomic_write(path, data)
    except OSError as exc:  # name the target, not the temporary file, in the one-line error
        if exc.filename is not None and exc.filename != str(path):
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        raise


def _atomic_write(path: Path, data: bytes) -> None:
    _atomic_replace(path, lambda f: f.write(data))


def _atomic_replace(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """The one atomic replacement: `write` fills a temp file beside `path`; fsync, os.replace, fsync the folder."""
    directory = path.parent
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, a file is needed", str(path))
    # Same directory as the target: os.replace is only atomic within one filesystem.
    # os.open with mode 0o666 lets the umask decide the permissions, as for an ordinary file
    # (tempfile.mkstemp would force 0o600).
    while True:
        tmp = directory / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            continue
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_directory(directory)


def atomic_copy(source: str | Path, target: str | Path) -> None:
    """Copy a file to `target` atomically (temp name in the target's folder, fsync, rename, fsync the folder)."""
    with open(source, "rb") as src:
        _atomic_replace(Path(target), lambda dst: shutil.copyfileobj(src, dst, 1 << 20))


def atomic_write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> None:
    """Write `text` to `path` atomically (see atomic_write_bytes)."""
    atomic_write_bytes(path, text.encode(encoding))


def write_json(path: str | Path, obj: Any) -> None:
    """Write `obj` as pretty JSON (indent 2, trailing newline) atomically."""
    # Serialise fully before touching the disk: a serialisation error leaves the target as it was.
    text = json.dumps(obj, indent=2, ensure_ascii=False) + "\n"
    atomic_write_text(path, text)


def _jsonl_line(record: dict[str, Any]) -> str:
    # json.dumps never emits a raw newline, so one record is always exactly one line.
    return json.dumps(record, ensure_ascii=False) + "\n"


def write_jsonl(path: str | Path, records: Iterable[dict[str, Any]]) -> None:
    """Replace a JSON Lines file with `records`, atomically (used to rewrite, never to grow, a file)."""
    atomic_write_text(path, "".join(_jsonl_line(r) for r in records))


def open_journal(path: Path) -> BinaryIO:
    """A JSON Lines journal opened to append (made when missing), never through a symbolic link."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError(SYMLINK_PROBLEM, path=path) from None
        raise
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise InputError(f"is not a regular file ({file_kind(os.fstat(fd).st_mode)})", path=path)
        return os.fdopen(fd, "a+b")
    except BaseException:
        os.close(fd)
        raise


def append_jsonl(path: str | Path, record: dict[str, Any], *, fsync: bool = False) -> None:
    """Append `record` as one JSON line and flush it (and fsync it when `fsync=True`)."""
    if not isinstance(record, dict):
        raise TypeError(f"append_jsonl needs a dict, got {type(record).__name__}")
    path = Path(path)
    # Serialise first so a bad record never leaves a fragment in the file.
    line = _jsonl_line(record).encode("utf-8")
    with open_journal(path) as f:
        end = f.seek(0, os.SEEK_END)
        if end > 0:
            f.seek(end - 1)
            if f.read(1) != b"\n":
                # Appending now would glue this record onto a half-written line and corrupt both.
                raise InputError(
                    "ends with a half-written line; call truncate_partial_jsonl before appending", path=path
                )
        f.write(line)  # one write call: the line lands whole or (on a crash) as a prefix
        f.flush()
        if fsync:
            os.fsync(f.fileno())


class JsonlAppender:
    """An open JSON Lines file that records are appended to, one write each, fsynced on a clock.

    Each line is flushed to the OS as it is written (a killed process loses nothing); it is fsynced
    (a power cut loses nothing) at most `sync_every_s` after it was written, at every `sync()` and at
    `close()`, so the cost of fsync does not grow with the number of candidates."""

    def __init__(self, path: str | Path, *, sync_every_s: float = 1.0) -> None:
        self.path = Path(path)
        self.sync_every_s = sync_every_s
        created = not self.path.exists()
        self._file = open_journal(self.path)
        end = self._file.seek(0, os.SEEK_END)
        if end > 0:
            self._file.seek(end - 1)
            if self._file.read(1) != b"\n":
                self._file.close()
                raise InputError(
                    "ends with a half-written line; call truncate_partial_jsonl before appending", path=path
                )
        if created:
            fsync_directory(self.path.parent)
        self._last_sync = time.monotonic()
        self._dirty = False

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as one line (serialised first: a bad record leaves no fragment)."""
        line = _jsonl_line(record).encode("utf-8")
        self._file.write(line)
        self._file.flush()
        self._dirty = True
        if time.monotonic() - self._last_sync >= self.sync_every_s:
            self.sync()

    def sync(self) -> None:
        """fsync what was appended so far."""
        if self._dirty:
            os.fsync(self._file.fileno())
            self._dirty = False
        self._last_sync = time.monotonic()

    def close(self) -> None:
        """fsync and close (the end of a stage)."""
        if not self._file.closed:
            try:
                self.sync()
            finally:
                self._file.close()

    def __enter__(self) -> "JsonlAppender":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class JsonlRecords(list):
    """The records of a JSON Lines file (a list of dicts); `dropped` counts half-written tail lines dropped."""

    def __init__(self, records: list[dict[str, Any]], dropped: int = 0) -> None:
        super().__init__(records)
        self.dropped = dropped


def _scan_jsonl(data: bytes, path: Path, *, strict: bool) -> tuple[list[dict[str, Any]], int, int]:
    """Parse JSONL bytes: (records, number of dropped tail lines, byte offset where the good part ends)."""
    segments = data.split(b"\n")
    # The final segment is whatever follows the last newline: b"" for a cleanly ended file.
    nonblank = [i for i, seg in enumerate(segments) if seg.strip()]
    last = nonblank[-1] if nonblank else -1
    records: list[dict[str, Any]] = []
    offset = 0
    for i, seg in enumerate(segments):
        start = offset
        offset += len(seg) + 1
        if not seg.strip():
            continue  # blank lines are harmless
        unterminated = i == len(segments) - 1
        problem = None
        parse_failed = False
        record: Any = None
        if unterminated:
            problem = "half-written last line (no trailing newline)"
        else:
            try:
                record = json.loads(seg.decode("utf-8"))
            except UnicodeDecodeError as exc:
                problem, parse_failed = f"not UTF-8 ({exc.reason})", True
            except json.JSONDecodeError as exc:
                problem, parse_failed = f"not valid JSON ({exc.msg} at column {exc.colno})", True
            except ValueError:
                problem = f"not valid JSON ({TOO_MANY_DIGITS})"
            except RecursionError:
                problem = f"nested more than {MAX_NESTING} levels deep"
            else:
                if not isinstance(record, dict):
                    problem = f"a line must be a JSON object, got {type(record).__name__}"
        if problem is None:
            records.append(record)
            continue
        # Only the very last line can be the victim of a crash mid-write; anything earlier is damage.
        if i == last and not strict and (unterminated or parse_failed):
            _check_nesting(data[:start], path)
            return records, 1, start
        raise InputError(f"line {i + 1}: {problem}", path=path)
    _check_nesting(data, path)
    return records, 0, len(data)


def _check_nesting(data: bytes, path: Path) -> None:
    """InputError naming the first line nested deeper than MAX_NESTING (the whole is checked at once: each
    line of a well-formed journal is a whole JSON value)."""
    if json_nesting(data) <= MAX_NESTING:
        return
    for number, line in enumerate(data.split(b"\n"), start=1):
        if json_nesting(line) > MAX_NESTING:
            raise InputError(f"line {number}: nested more than {MAX_NESTING} levels deep", path=path)


MAX_INPUT_BYTES = 1 << 30
"""The largest file `read_input` takes unless told otherwise (1 GiB)."""
SYMLINK_PROBLEM = "is a symbolic link: a run folder's files must be its own (remove the link)"


def file_kind(mode: int) -> str:
    """What a non-regular file is, in words (for the one-line error)."""
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a directory"
    return "not a regular file"


def size_text(size: int) -> str:
    """A byte count in MB as people read it."""
    return f"{size / 1e6:.1f} MB" if size >= 1e5 else f"{size} bytes"


def read_input(
    path: str | Path,
    *,
    expected: str,
    error: type[InputError] = InputError,
    missing: str = "file not found",
    max_bytes: int = MAX_INPUT_BYTES,
    follow_symlinks: bool = True,
) -> bytes:
    """The bytes of an input file, or a one-line `error` naming it: missing, a directory, not a regular file
    (a FIFO, a device), larger than `max_bytes`, unreadable, or (`follow_symlinks=False`) a symbolic link."""
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow_symlinks else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags)  # non-blocking: a FIFO without a writer opens at once (and is refused)
    except FileNotFoundError:
        raise error(missing, path=path) from None
    except IsADirectoryError:
        raise error(f"is a directory, expected {expected}", path=path) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP and not follow_symlinks:
            raise error(SYMLINK_PROBLEM, path=path) from None
        raise error(f"cannot read ({exc.strerror})", path=path) from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"is a directory, expected {expected}", path=path)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"is {file_kind(info.st_mode)}, not a regular file: expected {expected}", path=path)
        if info.st_size > max_bytes:
            raise error(
                f"is {size_text(info.st_size)}, more than the {size_text(max_bytes)} limit for {expected}", path=path
            )
        os.set_blocking(fd, True)
        handle = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"cannot read ({exc.strerror})", path=path) from None
    if len(data) > max_bytes:  # it grew while being read
        raise error(f"is more than the {size_text(max_bytes)} limit for {expected}", path=path)
    return data


def check_input_file(path: str | Path, *, expected: str, error: type[InputError] = InputError) -> Path:
    """One-line `error` unless `path` is a readable regular file (checked before any output is made)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise error("file not found", path=path) from None
    except OSError as exc:
        raise error(f"cannot read ({exc.strerror})", path=path) from None
    if stat.S_ISDIR(mode):
        raise error(f"is a directory, expected {expected}", path=path)
    if not stat.S_ISREG(mode):
        raise error(f"is {file_kind(mode)}, not a regular file: expected {expected}", path=path)
    if not os.access(path, os.R_OK):
        raise error("cannot read (permission denied)", path=path)
    return path


def read_input_text(
    path: str | Path,
    *,
    expected: str,
    missing: str = "file not found",
    max_bytes: int = MAX_INPUT_BYTES,
    follow_symlinks: bool = True,
) -> str:
    """The UTF-8 text of an input file, or a one-line InputError naming it (see read_input)."""
    data = read_input(path, expected=expected, missing=missing, max_bytes=max_bytes, follow_symlinks=follow_symlinks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file ({exc.reason})", path=Path(path)) from None


MAX_JOURNAL_BYTES = 1 << 33
"""The largest JSON Lines journal read (8 GiB: a million candidates with their results take about 2 GB)."""


def read_jsonl(path: str | Path, *, strict: bool = False) -> JsonlRecords:
    """Records of a JSON Lines file; a half-written last line is dropped (counted in `.dropped`) unless `strict`."""
    path = Path(path)
    data = read_input(path, expected="a .jsonl file", max_bytes=MAX_JOURNAL_BYTES, follow_symlinks=False)
    records, dropped, _ = _scan_jsonl(data, path, strict=strict)
    return JsonlRecords(records, dropped)


def truncate_partial_jsonl(path: str | Path) -> int:
    """Cut a half-written last line off a JSON Lines file (before resuming); returns the bytes removed."""
    path = Path(path)
    if not os.path.lexists(path):
        return 0  # nothing to resume from: nothing to cut
    data = read_input(path, expected="a .jsonl file", max_bytes=MAX_JOURNAL_BYTES, follow_symlinks=False)
    _, _, keep = _scan_jsonl(data, path, strict=False)
    # Also cut trailing blanks after the last newline, so the file ends with "\n" (or is empty)
    # and append_jsonl can go on.
    last_newline = data.rfind(b"\n")
    keep = min(keep, last_newline + 1)
    removed = len(data) - keep
    if removed:
        fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            os.ftruncate(fd, keep)
            os.fsync(fd)
        finally:
            os.close(fd)
    return removed
