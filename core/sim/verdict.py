"""A trial's verdict in words: the outcome, the rule that decided it and the numbers against its thresholds.

Nothing here restates a rule; the texts live next to the code that applies them. Under the `default`
protocol every result carries core's structured `rules.Verdict` (the rule, its value and bound, when,
and a detail such as the failed push directions; a discovery's re-validation is `rules.SETTLED_POSE`):
the headline is the result's reason (the verdict's `reason`) with the config fields that bound the rule (`rules.RULE_FIELDS`),
and the outcomes are defined by `rules.OUTCOME_RULES`. Under `paper` the score decides
(`score.classify`): the headline compares the scores with τ_good / τ_discovery and the outcomes are
defined by `score.OUTCOME_RULES`. The studio and the share export only print what `explain` returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspstudio.core.config import Config
from graspstudio.core.sim import disturbance
from graspstudio.core.sim import rules as R
from graspstudio.core.sim import score as S
from graspstudio.core.sim.disturbance import DISTURB_DIRECTIONS
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.vocabulary import Outcome, Protocol

if TYPE_CHECKING:
    from graspstudio.core.sim.timeline import Timeline

EVENT_WINDOW_S = 0.1
"""The largest event is the largest change of the object's rotation in the gripper over this long."""


@dataclass(frozen=True)
class Verdict:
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


def _v2(config: Config) -> bool:
    return config.trial.protocol == Protocol.DEFAULT


def definitions(config: Config) -> tuple[tuple[str, str], ...]:
    """One line defining each outcome under the config's protocol, with its thresholds."""
    if _v2(config):
        return R.definitions(config.rules, config.trial)
    return S.definitions(config.score, config.trial)


def _decisive(result: TrialResult, values: dict[str, Any]) -> tuple[str, list[str]]:
    """The comparison that decided a scored outcome, and the score's parts against their limits."""
    tau_good, tau_discovery = values["tau_good"], values["tau_discovery"]
    score, second = result.score, result.score_second_half
    if result.outcome == Outcome.GOOD:
        why = f"score {score:.3f} ≥ τ_good {tau_good:.2f}"
    elif result.outcome == Outcome.DISCOVERY:
        why = f"score {score:.3f} < τ_good {tau_good:.2f}, second half {second:.3f} ≥ τ_discovery {tau_discovery:.2f}"
    else:
        why = (
            f"score {score:.3f} < τ_good {tau_good:.2f} and second half {second:.3f} < τ_discovery {tau_discovery:.2f}"
        )
    lines = []
    if result.speed_m_s is not None and result.angular_speed_rad_s is not None:
        v_mm, w = 1e3 * result.speed_m_s, result.angular_speed_rad_s
        parts = [
            (
                result.translation_score,
                f"translation part {result.translation_score:.2f}: mean speed {v_mm:.2f} mm/s "
                f"against v_max {values['v_max_mm_s']:.1f} mm/s",
            ),
            (
                result.rotation_score,
                f"rotation part {result.rotation_score:.2f}: mean angular speed {w:.3f} rad/s "
                f"({math.degrees(w):.1f}°/s) against ω_max {values['omega_max_rad_s']:.3f} rad/s",
            ),
        ]
        if result.outcome != Outcome.GOOD:  # the weaker part first: it is what cost the score
            parts.sort(key=lambda p: p[0])
            why += f"; mostly {'translation' if parts[0][1].startswith('translation') else 'rotation'}"
        lines.extend(text for _, text in parts)
    lines.append(S.SCORE_RULE.format_map(values))
    return why, lines


def _v2_details(result: TrialResult, config: Config) -> list[str]:
    """The measures the `default` protocol's rules judge, each beside the config field that bounds it."""
    rules = config.rules
    lines = []
    if result.rotation_rad is not None:
        lines.append(
            f"rotation in the gripper {R.show(R.ROTATION, result.rotation_rad)} "
            f"(rules.max_rotation_deg {R.show(R.ROTATION, math.radians(rules.max_rotation_deg))})"
        )
    if result.slip_m is not None:
        lines.append(
            f"slip in the gripper {R.show(R.SLIP, result.slip_m)} (rules.max_slip_m {R.show(R.SLIP, rules.max_slip_m)})"
        )
    if result.pad_margin_m is not None:
        lines.append(
            f"pad engagement margin {R.show(R.PAD_ENGAGEMENT, result.pad_margin_m)} "
            f"(rules.min_pad_margin_m {R.show(R.PAD_ENGAGEMENT, rules.min_pad_margin_m)})"
        )
    if result.revalidation_outcome is not None:
        lines.append(f"its settled pose, re-run as a candidate: {result.revalidation_outcome}")
    if result.speed_m_s is not None:
        lines.append(
            f"score {result.score:.3f}, second half {result.score_second_half:.3f} "
            "(reported; the default protocol's rules decide)"
        )
    return lines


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


def _headline_v2(result: TrialResult, verdict: R.Verdict) -> str:
    """The result's reason (the verdict's, or the pre-check's own words) and the rule with its config fields."""
    fields = R.RULE_FIELDS.get(verdict.rule, ())
    return f"{result.outcome}: {result.reason} [rule {verdict.rule}{''.join(', ' + f for f in fields)}]"


def _pushes(result: TrialResult, values: dict[str, Any], rule: str) -> list[str]:
    drifts = result.disturbance_drift_m or ()
    if result.disturbance_passed:
        lines = [f"load test passed: all {len(DISTURB_DIRECTIONS)} pushes held"]
    else:
        failed = ", ".join(
            f"{d} ({'blew up' if not math.isfinite(drifts[i]) else f'{1e3 * drifts[i]:.0f} mm'})"
            for i, d in enumerate(DISTURB_DIRECTIONS)
            if d in (result.disturbance_failed or ()) and i < len(drifts)
        )
        lines = [f"load test failed: pushes {failed}"]
    return [*lines, "load test: " + rule.format_map(values)]


def explain(result: TrialResult, config: Config, timeline: Timeline | None = None) -> Verdict:
    """The verdict of `result` (trial config `config`); with its timeline, also the largest event."""
    outcome = result.outcome
    lines: list[str] = []
    v2 = result.verdict is not None or _v2(config)
    values = R.rule_values(config.rules, config.trial) if v2 else S.score_values(config.score, config.trial)
    push_rule, rule_texts = (R.PUSH_RULE, R.OUTCOME_RULES) if v2 else (disturbance.PUSH_RULE, S.OUTCOME_RULES)
    if v2 and result.verdict is not None:  # core's structured verdict decided
        headline = _headline_v2(result, result.verdict)
        lines.extend(_v2_details(result, config))
    elif v2:  # a result without a verdict (from before verdicts were stored): its reason
        headline = f"{outcome}: {result.reason}"
    else:
        if outcome in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD):
            why, details = _decisive(result, values)
            lines.extend(details)
        elif outcome == Outcome.FALL:
            why = f"{result.reason}; allowed {values['trial_fall_distance_mm']:.0f} mm (trial.fall_distance_m)"
        elif outcome == Outcome.COLLISION:
            why = f"{result.reason} (trial.max_penetration_m)"
        else:
            why = result.reason
        headline = f"{outcome}: {why}"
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
    if outcome in rule_texts:
        lines.append(f"rule: {rule_texts[outcome].format_map(values)}")
    return Verdict(outcome=outcome, headline=headline, lines=tuple(lines), definitions=definitions(config))
