"""Declarative checks of configuration values: a field's allowed range or choices live in its metadata.

A config dataclass declares `x: float = bounded(0.002, gt=0.0, le=0.01)` and derives from `Checked`;
its `__post_init__` then checks every field (type, finiteness, range, choices) and the class's cross-field
rules (`RULES`: ordered fields such as the trial phases), raising one ConfigError line that names the key,
the value and what is allowed. A field added later gets checked by giving it metadata; floats are
always required to be finite.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

from graspstudio.core.errors import ConfigError

ID_LIMIT = 2**63
"""Ids and seeds are integers in [0, 2**63) (int64, what npz, MuJoCo and numpy's generators hold)."""


def bounded(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: tuple[str, ...] | None = None,
    flag: str | None = None,
) -> Any:
    """A dataclass field with a default and its allowed range (ge/gt/le/lt) or choices; `flag` is the
    command-line option that sets it too (named in messages)."""
    meta = {k: v for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, choices=choices, flag=flag).items() if v is not None}
    return dataclasses.field(default=default, metadata=meta)


def allowed_text(meta: dict[str, Any]) -> str:
    """'in (0, 0.01]', 'one of a, b', '>= 1' for a field's metadata."""
    if "choices" in meta:
        return "one of " + ", ".join(meta["choices"])
    low = ("[", meta["ge"]) if "ge" in meta else ("(", meta["gt"]) if "gt" in meta else None
    high = ("]", meta["le"]) if "le" in meta else (")", meta["lt"]) if "lt" in meta else None
    if low and high:
        return f"in {low[0]}{_num(low[1])}, {_num(high[1])}{high[0]}"
    if low:
        return f"{'>=' if low[0] == '[' else '>'} {_num(low[1])}"
    if high:
        return f"{'<=' if high[0] == ']' else '<'} {_num(high[1])}"
    return "finite"


def _num(value: float) -> str:
    if value == ID_LIMIT:
        return "2**63"
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:g}"


def value_problem(value: Any, meta: dict[str, Any]) -> bool:
    """True when `value` breaks the field's metadata (None is left to the type check)."""
    if value is None or isinstance(value, bool):
        return False
    if "choices" in meta:
        return value not in meta["choices"]
    if isinstance(value, float) and not math.isfinite(value):
        return True
    if not isinstance(value, (int, float)):
        return False
    return (
        ("ge" in meta and not value >= meta["ge"])
        or ("gt" in meta and not value > meta["gt"])
        or ("le" in meta and not value <= meta["le"])
        or ("lt" in meta and not value < meta["lt"])
    )


class Checked:
    """Mixin of config dataclasses: every field checked against its metadata when the object is made."""

    SECTION: ClassVar[str] = ""
    """The TOML section name (used in messages)."""
    RULES: ClassVar[tuple[tuple[str, ...], ...]] = ()
    """Groups of fields that must be strictly increasing, e.g. the trial's phase ends."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value_problem(value, dict(f.metadata)):
                kind = "is not allowed" if "choices" in f.metadata else "is out of range"
                flag = f" ({f.metadata['flag']})" if "flag" in f.metadata else ""
                raise ConfigError(
                    f"{self.SECTION}.{f.name}{flag} = {value!r} {kind}: must be {allowed_text(dict(f.metadata))}"
                )
        for names in self.RULES:
            values = [getattr(self, n) for n in names]
            if any(b <= a for a, b in zip(values, values[1:], strict=False)):
                shown = " < ".join(f"{self.SECTION}.{n} ({v!r})" for n, v in zip(names, values, strict=True))
                raise ConfigError(f"must hold: {shown}")
        self.check()

    def check(self) -> None:
        """Further cross-field rules of a section (override; raise ConfigError)."""


def check_id(value: Any, *, what: str = "id") -> int:
    """`value` as an id: an integer in [0, 2**63), else a one-line ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < ID_LIMIT:
        raise ConfigError(f"{what} = {value!r} is out of range: must be an integer in [0, 2**63)")
    return value
