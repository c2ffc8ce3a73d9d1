"""Exceptions of graspstudio: every user-facing failure is one of these, printed as one line."""

from __future__ import annotations

from pathlib import Path


class GraspStudioError(Exception):
    """Base class: a problem the user can fix, reported as one line without a traceback."""

    def __init__(self, message: str, *, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.problem = message
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


class InputError(GraspStudioError):
    """An input file (mesh, candidate file, config, grasp file) cannot be used."""


class ObjectError(InputError):
    """A mesh cannot be turned into a simulatable object."""


class ConfigError(GraspStudioError):
    """A configuration file or override is invalid."""


class GripperError(GraspStudioError):
    """A gripper is unknown, unavailable or does not meet the standard form."""


class GraspFileError(InputError):
    """A grasps.xml (or other grasp file) is malformed."""


def one_line(exc: BaseException | str, *, max_chars: int = 200) -> str:
    """An exception (or text) as one short line: whitespace folded, never empty, cut at `max_chars`."""
    text = " ".join(str(exc).split())
    if not text and isinstance(exc, BaseException):
        text = type(exc).__name__
    return text if len(text) <= max_chars else text[: max_chars - 3] + "..."
