"""Reading the JSON and YAML documents of grasp files: text, parsing with one-line errors, typed values."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import read_input_text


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
    """Parsed JSON (InputError with the line and column of a syntax error)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path=path) from None


def load_yaml(text: str, path: Path) -> Any:
    """Parsed YAML, safely (InputError with the line and column of a syntax error)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or type(exc).__name__
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"not valid YAML: {' '.join(str(problem).split())}{where}", path=path) from None
