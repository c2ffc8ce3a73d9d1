"""Number inputs read on the server within their own bounds: a tab (or a script speaking viser's protocol)
can send any value for a number field or slider, so the server never trusts it."""

from __future__ import annotations

import math
from typing import Any


def bounded(handle: Any) -> float:
    """A number/slider handle's value clamped to its [min, max]; NaN or a non-number reads as its minimum."""
    low = handle.min if handle.min is not None else -math.inf
    high = handle.max if handle.max is not None else math.inf
    try:
        value = float(handle.value)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        return float(low) if math.isfinite(low) else 0.0
    return float(min(max(value, low), high))


def bounded_int(handle: Any) -> int:
    """`bounded` rounded to an integer (counts, seeds)."""
    return int(round(bounded(handle)))
