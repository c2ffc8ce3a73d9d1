"""What each outcome rule judged in a result, beside its bound: the studio's compare table, the verdict's
view and the plots' bound lines read them from here (no viser).

The rules, their units and the config fields that bound them are core's (`core.sim.rules.Rule`); a bound
is read from the config field the rule names (a `min_...` field is a lower bound, any other an upper
one), a value from the result field that stores that measure, or from the verdict when that rule
decided and the result keeps no field for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from graspstudio.core.config import Config
from graspstudio.core.sim.rules import Rule, rule_named, show
from graspstudio.core.vocabulary import TrialResult

RESULT_VALUE: dict[Rule, Callable[[TrialResult], float | None]] = {
    Rule.PENETRATION: lambda r: r.max_penetration_m,
    Rule.RUNAWAY: lambda r: r.max_drift_m,
    Rule.LIFT: lambda r: r.lift_m,
    Rule.PAD_ENGAGEMENT: lambda r: r.pad_margin_m,
    Rule.ROTATION: lambda r: r.rotation_rad,
    Rule.SLIP: lambda r: r.slip_m,
    Rule.PUSH: lambda r: max(r.disturbance_drift_m) if r.disturbance_drift_m else None,
}
"""The result field that stores the measure a rule judges (rules whose measure only their verdict keeps
are not here)."""

JUDGED = tuple(
    rule for rule in Rule if rule.fields and rule not in (Rule.NO_CONTACT, Rule.KNOCKED_OUT, Rule.SQUEEZED_OUT)
)
"""The rules that hold a measured value against a bound (in Rule order); not those that end a trial while
the jaws close, before any grasp there is to compare (the verdict names them)."""


@dataclass(frozen=True)
class RuleValue:
    """One rule in one result: the measured value and its bound (SI units, as verdicts store them)."""

    rule: Rule
    value: float | None
    bound: float | None
    lower: bool
    """The value must stay at or above the bound (else at or below)."""
    decided: bool
    """This rule decided the result's outcome."""

    @property
    def broken(self) -> bool | None:
        """Whether the value breaks its bound (None when either is unknown)."""
        if self.value is None or self.bound is None or not math.isfinite(self.value):
            return None if self.value is None or self.bound is None else not self.lower
        return self.value < self.bound if self.lower else self.value > self.bound

    def shown(self, which: str) -> str:
        """The value or the bound in the rule's unit ('-' when unknown)."""
        number = self.value if which == "value" else self.bound
        return "-" if number is None else show(self.rule, number)


def rule_bound(rule: Rule, config: Config) -> tuple[float | None, bool]:
    """(bound in the unit verdicts store, lower bound?) of a rule, from the first config field it names."""
    if not rule.fields:
        return None, False
    section, key = rule.fields[0].split(".", 1)
    value = getattr(getattr(config, section), key, None)
    if value is None:
        return None, False
    value = float(value)
    if rule is Rule.LIFT and len(rule.fields) > 1:  # a fraction of the lift height
        other_section, other_key = rule.fields[1].split(".", 1)
        value *= float(getattr(getattr(config, other_section), other_key))
    if key.endswith("_deg"):
        value = math.radians(value)
    return value, key.startswith("min_")


def rule_values(result: TrialResult, config: Config) -> list[RuleValue]:
    """Every judged rule of `result` with its value and bound (the deciding rule marked)."""
    decided = result.verdict
    out = []
    for rule in JUDGED:
        bound, lower = rule_bound(rule, config)
        getter = RESULT_VALUE.get(rule)
        value = getter(result) if getter is not None else None
        is_decider = decided is not None and rule_named(decided.rule) is rule
        if value is None and is_decider and decided is not None:
            value = decided.value
        if is_decider and decided is not None and decided.bound is not None:
            bound = decided.bound
        out.append(RuleValue(rule, value, bound, lower, is_decider))
    return out
