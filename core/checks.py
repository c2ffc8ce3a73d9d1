"""Declarative checks of configuration values, and the one loader of TOML tables into frozen dataclasses.

A config dataclass declares `x: float = bounded(0.002, gt=0.0, le=0.01)` and derives from `Checked`;
its `__post_init__` then checks every field (finiteness, range, choices), raising one ConfigError line that
names the key, the value and what is allowed. A field added later gets checked by giving it metadata;
floats are always required to be finite. Rules across fields are not here: a Config's are in
config.CONFIG_RULES.

`dataclass_from_table` is the one "TOML table -> frozen dataclass" of graspstudio (config files, gripper
descriptions, batch manifests): unknown keys refused, required keys asked for, values coerced to the
fields' types, every field checked, each failure one line naming the file and the key.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import math
import reprlib
import sys
import textwrap
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from graspstudio.core.errors import ConfigError, GraspStudioError

ID_LIMIT = 2**63
"""Ids and seeds are integers in [0, 2**63) (int64, what npz, MuJoCo and numpy's generators hold)."""

T = TypeVar("T")


def bounded(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: tuple[str, ...] | None = None,
    flag: str | None = None,
    metavar: str | None = None,
) -> Any:
    """A dataclass field with a default and its allowed range (ge/gt/le/lt) or choices; `flag` is the
    command-line option that sets it too (named in messages; core/cli makes the option), `metavar` the
    option's value name in --help."""
    meta = {
        k: v
        for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, choices=choices, flag=flag, metavar=metavar).items()
        if v is not None
    }
    return dataclasses.field(default=default, metadata=meta)


def code_only(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field that `dataclass_from_table` never reads from a file: the loader or the code sets it
    (where a description came from, its name when the file gives it elsewhere)."""
    return dataclasses.field(default=default, default_factory=default_factory, metadata={"code_only": True})


def allowed_text(meta: Mapping[str, Any]) -> str:
    """'in (0, 0.01]', 'one of a, b', '>= 1' for a field's metadata."""
    if "choices" in meta:
        return "one of " + ", ".join(meta["choices"])
    low = ("[", meta["ge"]) if "ge" in meta else ("(", meta["gt"]) if "gt" in meta else None
    high = ("]", meta["le"]) if "le" in meta else (")", meta["lt"]) if "lt" in meta else None
    if low and high:
        return f"in {low[0]}{number_text(low[1])}, {number_text(high[1])}{high[0]}"
    if low:
        return f"{'>=' if low[0] == '[' else '>'} {number_text(low[1])}"
    if high:
        return f"{'<=' if high[0] == ']' else '<'} {number_text(high[1])}"
    return "finite"


def number_text(value: float) -> str:
    """A bound or a default as people write it: 2**63, 1000, 0.002."""
    if value == ID_LIMIT:
        return "2**63"
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:g}"


_VALUE_REPR = reprlib.Repr()
_VALUE_REPR.maxlevel, _VALUE_REPR.maxstring, _VALUE_REPR.maxother, _VALUE_REPR.maxlist = 3, 40, 40, 6


def value_text(value: Any) -> str:
    """A value as a message shows it: its repr, cut short (a 400-digit number, a 10,000-deep list, a
    megabyte of text stay one short line)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else None
        sign = "-" if value < 0 else ""
        return f"{sign}{str(abs(value))[:6]}...({digits} digits)" if digits else f"{sign}a number of over 4000 digits"
    try:
        return _VALUE_REPR.repr(value)
    except RecursionError:
        return f"a {type(value).__name__} nested too deep to show"


def is_finite_number(value: Any) -> bool:
    """An int or float (not a bool) that a double holds as a finite number (an integer of 400 digits is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return abs(value) <= sys.float_info.max if isinstance(value, int) else math.isfinite(value)


def value_problem(value: Any, meta: Mapping[str, Any]) -> bool:
    """True when `value` breaks the field's metadata (None is left to the type check)."""
    if value is None or isinstance(value, bool):
        return False
    if "choices" in meta:
        return value not in meta["choices"]
    if isinstance(value, float) and not math.isfinite(value):
        return True
    if isinstance(value, int) and abs(value) > sys.float_info.max:
        return True  # beyond any double: no field of graspstudio takes it
    if not isinstance(value, (int, float)):
        return False
    return (
        ("ge" in meta and not value >= meta["ge"])
        or ("gt" in meta and not value > meta["gt"])
        or ("le" in meta and not value <= meta["le"])
        or ("lt" in meta and not value < meta["lt"])
    )


def field_problem(obj: Any, *, prefix: str = "") -> str | None:
    """The first field of dataclass `obj` that breaks its metadata, as one line (`prefix` + the field name,
    its flag, the value, what is allowed); None when every field is fine."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value_problem(value, f.metadata):
            kind = "is not allowed" if "choices" in f.metadata else "is out of range"
            flag = f" ({f.metadata['flag']})" if "flag" in f.metadata else ""
            return f"{prefix}{f.name}{flag} = {value_text(value)} {kind}: must be {allowed_text(f.metadata)}"
    return None


class Checked:
    """Mixin of config dataclasses: every field checked against its metadata when the object is made."""

    SECTION: ClassVar[str] = ""
    """The TOML section name (used in messages)."""

    def __post_init__(self) -> None:
        problem = field_problem(self, prefix=f"{self.SECTION}." if self.SECTION else "")
        if problem:
            raise ConfigError(problem)


def check_id(value: Any, *, what: str = "id") -> int:
    """`value` as an id: an integer in [0, 2**63), else a one-line ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < ID_LIMIT:
        raise ConfigError(f"{what} = {value_text(value)} is out of range: must be an integer in [0, 2**63)")
    return value


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring of each field of dataclass `cls` (the string literal right after it), whitespace folded;
    fields without one are left out. Read once per class from its source (none where the source is not shipped)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, following in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = " ".join(following.value.value.split())
    field_names = {f.name for f in dataclasses.fields(cls)}
    return {name: doc for name, doc in docs.items() if name in field_names}


# ------------------------------------------------------------------------------------ TOML tables


class _WrongType(Exception):
    """A table value that does not fit its field's type; `expected` says what would."""

    def __init__(self, expected: str) -> None:
        super().__init__(expected)
        self.expected = expected


def dataclass_from_table(
    cls: type[T],
    table: Any,
    *,
    base: T | None = None,
    prefix: str = "",
    path: str | Path | None = None,
    where: str = "",
    error: type[GraspStudioError] = ConfigError,
    unknown: str = "unknown key(s)",
    passthrough: tuple[str, ...] = (),
    renamed: Mapping[str, str] | None = None,
) -> T:
    """An instance of the frozen dataclass `cls` from a TOML table (a dict), or one `error` line.

    Unknown keys are refused (`unknown` words the message; `passthrough` keys are the caller's to read),
    keys without a default are required unless `base` gives them, values are coerced to the fields' types
    (ints for floats, a name for a list of names, sub-tables for dataclass fields, recursively), and every
    field is checked against its metadata (`bounded`). `base`: start from this instance instead of the
    defaults. `prefix` goes before key names ("trial."), `where` before the whole message ("[[objects]] #2"),
    `path` is the file the error names. `renamed` maps old key names to their fields.
    """

    def fail(problem: str) -> typing.NoReturn:
        raise error(f"{where}: {problem}" if where else problem, path=path)

    if not isinstance(table, dict):
        fail(f"[{prefix.rstrip('.')}] must be a table" if prefix else "must be a table")
    renamed = renamed or {}
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("code_only")}  # type: ignore[arg-type]
    values = {renamed.get(k, k): v for k, v in table.items() if k not in passthrough}
    strangers = [k for k in values if k not in fields]
    if strangers:
        known = ", ".join([*fields, *passthrough])
        fail(f"{unknown} {', '.join(prefix + k for k in strangers)} (known: {known})")
    if base is None:
        required = [name for name, f in fields.items() if _no_default(f)]
        missing = [name for name in required if name not in values]
        if missing:
            fail(f"missing key(s) {', '.join(prefix + k for k in missing)} (required: {', '.join(required)})")
    hints = typing.get_type_hints(cls)
    coerced: dict[str, Any] = {}
    for key, value in values.items():
        hint = hints[key]
        nested = _dataclass_of(hint)
        if nested is not None and value is not None:
            if not isinstance(value, dict):
                fail(f"[{prefix}{key}] must be a table")
            start = getattr(base, key) if base is not None else _default(fields[key])
            coerced[key] = dataclass_from_table(
                nested, value, base=start, prefix=f"{prefix}{key}.", path=path, where=where, error=error
            )
            continue
        try:
            coerced[key] = _coerce(value, hint)
        except _WrongType as wrong:
            fail(f"{prefix}{key} = {value_text(value)} is the wrong type: must be {wrong.expected}")
    try:
        made = dataclasses.replace(base, **coerced) if base is not None else cls(**coerced)  # type: ignore[type-var]
    except ConfigError as exc:  # a Checked class's own field checks
        fail(exc.problem)
    if not isinstance(made, Checked):
        problem = field_problem(made, prefix=prefix)
        if problem:
            fail(problem)
    return made


def _no_default(f: dataclasses.Field) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _dataclass_of(hint: Any) -> type | None:
    """The dataclass a field holds (`X` or `X | None`), else None."""
    options = [a for a in typing.get_args(hint) if a is not type(None)] if _is_union(hint) else [hint]
    if len(options) == 1 and dataclasses.is_dataclass(options[0]) and isinstance(options[0], type):
        return options[0]
    return None


def _is_union(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _coerce(value: Any, hint: Any) -> Any:
    """`value` as a `hint` (float, int, bool, str, Path, tuples and dicts of them, X | None)."""
    if _is_union(hint):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None and len(options) < len(typing.get_args(hint)):
            return None
        for option in options:
            try:
                return _coerce(value, option)
            except _WrongType:
                pass
        raise _WrongType(" or ".join(_type_text(o) for o in options))
    origin = typing.get_origin(hint)
    if origin is tuple:
        return _coerce_tuple(value, typing.get_args(hint))
    if origin is dict:
        _, value_hint = typing.get_args(hint)
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise _WrongType(_type_text(hint))
        return {k: _coerce(v, value_hint) for k, v in value.items()}
    if hint is float and _is_number(value):
        # An integer beyond any double stays as it is, for the range check to name it (float() would raise).
        return float(value) if abs(value) <= sys.float_info.max else value
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint in (bool, str) and isinstance(value, hint):
        return value
    if hint is Path and isinstance(value, str) and value:
        return Path(value)
    raise _WrongType(_type_text(hint))


def _coerce_tuple(value: Any, args: tuple[Any, ...]) -> tuple[Any, ...]:
    variadic = len(args) == 2 and args[1] is Ellipsis
    element = args[0]
    if variadic and element is str and isinstance(value, str):
        value = [value]  # one name for a list of one
    expected = _type_text(tuple[args])  # type: ignore[valid-type]
    if not isinstance(value, list) or not value or (not variadic and len(value) != len(args)):
        raise _WrongType(expected)
    items = []
    for item, hint in zip(value, [element] * len(value) if variadic else args, strict=True):
        try:
            coerced = _coerce(item, hint)
        except _WrongType:
            raise _WrongType(expected) from None
        if (isinstance(coerced, float) and not math.isfinite(coerced)) or coerced == "":
            raise _WrongType(expected)
        items.append(coerced)
    return tuple(items)


_PLURALS = {float: "numbers", int: "integers", str: "names"}


def _type_text(hint: Any) -> str:
    """How a message names a type: float, str, a list of 2 numbers, a name or a list of names, ..."""
    if _is_union(hint):
        return " or ".join(_type_text(a) for a in typing.get_args(hint) if a is not type(None))
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is tuple:
        plural = _PLURALS.get(args[0], _type_text(args[0]))
        if len(args) == 2 and args[1] is Ellipsis:
            return "a name or a list of names" if args[0] is str else f"a list of {plural}"
        return f"a list of {len(args)} {plural}"
    if origin is dict:
        return f"a table of {_PLURALS.get(args[1], _type_text(args[1]))}"
    if hint is Path:
        return "str (a path)"
    if dataclasses.is_dataclass(hint):
        return "a table"
    return getattr(hint, "__name__", str(hint))
