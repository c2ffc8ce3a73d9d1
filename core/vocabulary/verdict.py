"""A verdict: why a trial got its outcome, as data (the rule that decided, its measured value and bound, when).

The rules themselves, their units and words, are core/sim/rules.py; this is what a result stores
(candidates.jsonl `verdict`) so that a viewer can explain a label without restating a rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Verdict:
    """Why a trial got its outcome: the deciding rule, the measured value and its bound (SI units:
    m, rad, m/s, s), when it was decided, and a detail (e.g. the failed push directions)."""

    outcome: str
    rule: str
    value: float | None = None
    bound: float | None = None
    time_s: float | None = None
    phase: str | None = None
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form (candidates.jsonl `verdict`)."""
        return {
            "outcome": self.outcome,
            "rule": self.rule,
            "value": _finite(self.value),
            "bound": _finite(self.bound),
            "time_s": self.time_s,
            "phase": self.phase,
            "detail": self.detail,
        }

    @staticmethod
    def from_dict(record: dict[str, Any]) -> Verdict:
        """Inverse of `to_dict`."""
        return Verdict(
            outcome=str(record["outcome"]),
            rule=str(record["rule"]),
            value=None if record.get("value") is None else float(record["value"]),
            bound=None if record.get("bound") is None else float(record["bound"]),
            time_s=None if record.get("time_s") is None else float(record["time_s"]),
            phase=record.get("phase"),
            detail=str(record.get("detail", "")),
        )


def _finite(value: float | None) -> float | None:
    return value if value is None or math.isfinite(value) else None
