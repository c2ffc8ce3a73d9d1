"""File names that come from the browser: the studio writes only inside its run folder.

A name typed in the GUI or carried by an upload is reduced to a plain file name (no directories, no
`..`, no hidden or device names) and the final path is checked to lie inside the folder it was meant
for, after resolving symlinks.
"""

from __future__ import annotations

import re
from pathlib import Path

from graspstudio.core.errors import InputError

MAX_NAME_LENGTH = 120
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._\-]*$")


def check_file_name(name: str, *, suffixes: tuple[str, ...] = ()) -> str:
    """`name` if it is a plain, safe file name (with one of `suffixes`, when given); InputError otherwise."""
    if not isinstance(name, str) or not name.strip():
        raise InputError("a file name is needed")
    name = name.strip()
    if "/" in name or "\\" in name or "\x00" in name:
        raise InputError(f"{name!r}: a file name cannot contain a folder (the studio writes only in its run folder)")
    if name in (".", "..") or not _SAFE.match(name) or len(name) > MAX_NAME_LENGTH:
        raise InputError(
            f"{name!r}: use letters, digits, '.', '_' and '-' only (not starting with '.' or '-'), "
            f"at most {MAX_NAME_LENGTH} characters"
        )
    if suffixes and not name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise InputError(f"{name!r}: the file name must end with {' or '.join(suffixes)}")
    return name


def sanitize_file_name(name: str, *, default: str = "upload") -> str:
    """A safe file name made from an uploaded file's name: the base name, unsafe characters replaced."""
    base = re.split(r"[\\/]", str(name or ""))[-1].replace("\x00", "")
    base = re.sub(r"[^A-Za-z0-9._\-]", "_", base).lstrip(".-_")[-MAX_NAME_LENGTH:]
    return base or default


def inside(folder: Path, name: str, *, suffixes: tuple[str, ...] = ()) -> Path:
    """The path of file `name` inside `folder`, refused (InputError) if it would land anywhere else."""
    name = check_file_name(name, suffixes=suffixes)
    root = Path(folder).resolve()
    path = (root / name).resolve()
    if path.parent != root:
        raise InputError(f"{name!r} would be written outside the run folder", path=folder)
    return path
