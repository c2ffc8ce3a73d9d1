"""A trial's verdict in words (`Explanation`): the outcome, the rule that decided it and the numbers against
their bounds.

Nothing here restates a rule: the trial's protocol words its own outcomes (protocols.py asks rules.py under
`default`, score.py under `paper`), and the texts live next to the code that applies them. This module adds
what every protocol shares (the largest drift, the largest event of a timeline, the pushes, the outcome's
definition). The studio and the share export only print what `explain` returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspstudio.core.config import Config
from graspstudio.core.sim.protocols import protocol_of, protocol_of_result
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, TrialResult

if TYPE_CHECKING:
    from graspstudio.core.sim.timeline import Timeline

EVENT_WINDOW_S = 0.1
"""The largest event is the largest change of the object's rotation in the gripper over this long."""


@dataclass(frozen=True)
class Explanation:
    """The verdict of one trial, in words."""

    outcome: str
    headline: str
    """The outcome and why, with the number and the threshold that decided it."""
    lines: tuple[str, ...]
    """Details: the measures against their bounds (or the score's parts), the largest event, the pushes, the rule."""
    definitions: tuple[tuple[str, str], ...]
    """(outcome, one line defining it) for every outcome."""

    def text(self) -> str:
        """Headline and details, one per line."""
        return "\n".join((self.headline, *self.lines))


def definitions(config: Config) -> tuple[tuple[str, str], ...]:
    """One line defining each outcome under the config's protocol, with its thresholds."""
    return protocol_of(config).definitions(config)


def largest_event(timeline: Timeline) -> tuple[float, float, str] | None:
    """(change of rotation in degrees, time s, phase) of the largest change of the object's rotation in
    the gripper over EVENT_WINDOW_S, up to the end of the hold (None before contact)."""
    rotation = np.degrees(timeline.drift_rad)
    hold = np.array([p != "disturb" for p in timeline.phases])
    window = max(1, int(round(EVENT_WINDOW_S / timeline.tick_s)))
    valid = np.flatnonzero(np.isfinite(rotation) & hold)
    if len(valid) < 2:
        return None
    best: tuple[float, int] | None = None
    for k in valid[1:]:
        j = max(int(valid[0]), k - window)
        change = float(rotation[k] - rotation[j])
        if best is None or abs(change) > abs(best[0]):
            best = (change, int(k))
    assert best is not None
    change, k = best
    centre = max(int(valid[0]), k - window // 2)
    return change, float(timeline.times_s[centre]), timeline.phases[centre]


def _pushes(result: TrialResult, values: dict[str, Any], rule: str) -> list[str]:
    drifts = result.disturbance_drift_m or ()
    margins = result.load_margin_by_direction_g
    if margins is not None:  # ramped pushes: every direction's margin
        shown = ", ".join(f"{d} {margin:.2f} g" for d, margin in zip(DISTURB_DIRECTIONS, margins, strict=True))
        verdict = "passed" if result.disturbance_passed else f"failed ({', '.join(result.disturbance_failed or ())})"
        lines = [f"load test {verdict}: load margin {result.load_margin_g:.2f} g; by direction {shown}"]
    elif result.disturbance_passed:
        lines = [f"load test passed: all {len(DISTURB_DIRECTIONS)} pushes held"]
    else:
        failed = ", ".join(
            f"{d} ({'blew up' if not math.isfinite(drifts[i]) else f'{1e3 * drifts[i]:.0f} mm'})"
            for i, d in enumerate(DISTURB_DIRECTIONS)
            if d in (result.disturbance_failed or ()) and i < len(drifts)
        )
        lines = [f"load test failed: pushes {failed}"]
    return [*lines, "load test: " + rule.format_map(values)]


def explain(result: TrialResult, config: Config, timeline: Timeline | None = None) -> Explanation:
    """The verdict of `result` (trial config `config`) in words; with its timeline, also the largest event."""
    protocol = protocol_of_result(result, config)
    values, push_rule, outcome_rules = protocol.words(config)
    headline, lines = protocol.explain_outcome(result, config)
    if result.max_drift_m:
        lines.append(f"largest drift in the gripper {1e3 * result.max_drift_m:.1f} mm")
    if timeline is not None:
        event = largest_event(timeline)
        if event is not None:
            change, time_s, phase = event
            headline += f"; largest event {change:+.1f}° at {time_s:.2f} s ({phase})"
            lines.append(
                f"largest event: rotation {change:+.1f}° within {EVENT_WINDOW_S:g} s at {time_s:.2f} s ({phase})"
            )
    if result.disturbance_passed is not None:
        lines.extend(_pushes(result, values, push_rule))
    if result.outcome in outcome_rules:
        lines.append(f"rule: {outcome_rules[result.outcome].format_map(values)}")
    return Explanation(outcome=result.outcome, headline=headline, lines=tuple(lines), definitions=definitions(config))
