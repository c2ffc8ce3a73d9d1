"""Contact model of the trial scene (docs/design.md §4): the friction pair rule."""

from __future__ import annotations

import math


def pair_friction(pad_mu: float, object_mu: float) -> float:
    """Sliding friction coefficient of a pad/object contact: the geometric mean √(μ_pad·μ_object).

    Both surfaces count (MuJoCo's own rule takes the larger of the two, so a 1.0 pad hid any object
    value); the geometric mean is the usual rule for a pair of materials given one coefficient each."""
    return math.sqrt(pad_mu * object_mu)
