"""Reading the JSON and YAML documents of grasp files: text, parsing with one-line errors, typed values."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from graspstudio.core.formats.fileio import read_input_text
from graspstudio.core.formats.parsing import parse_json, parse_yaml


def type_name(value: Any) -> str:
    """YAML-flavoured type name for error messages (list, mapping, ...)."""
    if value is None:
        return "null"
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "list", dict: "mapping"}.get(
        type(value), type(value).__name__
    )


def number(value: Any) -> float | None:
    """A finite float from a number (or a numeric string: YAML 1.1 reads 1e-3 as a string), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        result = float(value)
    elif isinstance(value, str):
        try:
            result = float(value)
        except ValueError:
            return None
    else:
        return None
    return result if math.isfinite(result) else None


def numbers(value: Any, n: int) -> tuple[float, ...] | None:
    """`n` finite floats from a list of numbers, else None."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        return None
    out = tuple(number(v) for v in value)
    return None if any(v is None for v in out) else out  # type: ignore[return-value]


def read_text(path: Path, what: str) -> str:
    """The text of a grasp file (InputError naming `what` when it is missing or unreadable)."""
    return read_input_text(path, expected=f"a {what}", missing=f"{what} not found")


def load_json(text: str, path: Path) -> Any:
    """Parsed JSON (InputError with the line and column of a syntax error, or nested too deep)."""
    return parse_json(text, path)


def load_yaml(text: str, path: Path) -> Any:
    """Parsed YAML, safely: safe tags only, bounded nesting and alias expansion (InputError with the line and
    column of the problem)."""
    return parse_yaml(text, path)
