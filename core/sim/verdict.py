"""A trial's verdict in words: the outcome, the rule that decided it and the numbers against its thresholds.

Every threshold comes from the trial's config (`ScoreConfig`, `TrialConfig`); the rules are the table
`RULES` below, one line per outcome, written against those config fields (placeholders are the field
names; a field ending `_m` is also offered in mm as `..._mm`). When core's outcome rules change (see
`score.classify` and `trial.step_trial`), this table and `_decisive` are what follow them; the studio
and the share export only print what `explain` returns.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspstudio.core.config import Config
from graspstudio.core.sim.disturbance import DISTURB_DIRECTIONS
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.vocabulary import Outcome

if TYPE_CHECKING:
    from graspstudio.core.sim.timeline import Timeline

RULES: dict[str, str] = {
    Outcome.GOOD: "score ≥ τ_good {tau_good:.2f} over the record (two-finger contact to the end of the hold)",
    Outcome.DISCOVERY: (
        "score < τ_good {tau_good:.2f}, but the second half alone scores ≥ τ_discovery {tau_discovery:.2f}: "
        "the object moved, then settled (its settled pose is the grasp)"
    ),
    Outcome.BAD: "score < τ_good {tau_good:.2f} and second half < τ_discovery {tau_discovery:.2f}: it kept moving",
    Outcome.FALL: "the object moved more than {fall_distance_mm:.0f} mm in the gripper (fall_distance_m)",
    Outcome.NO_CONTACT: "both fingers were not touching the object by the end of closing ({close_end_s:.2f} s)",
    Outcome.COLLISION: "the gripper penetrates the object by more than {max_penetration_mm:.1f} mm at placement",
    Outcome.UNSTABLE: "MuJoCo flagged a bad qpos/qvel/qacc (numerical instability)",
}
"""One line per outcome: what it means, against the config's thresholds."""
SCORE_RULE = (
    "score = w_t·max(0, 1 − v/v_max) + (1 − w_t)·max(0, 1 − ω/ω_max), "
    "w_t {weight_translation:.2f}, v_max {v_max_mm_s:.1f} mm/s, ω_max {omega_max_rad_s:.3f} rad/s"
)
LOAD_RULE = (
    "load test: a push of {disturb_force_mg:g} × m·g fails when the object moves more than {fall_distance_mm:.0f} mm"
)
EVENT_WINDOW_S = 0.1
"""The largest event is the largest change of the object's rotation in the gripper over this long."""


@dataclass(frozen=True)
class Verdict:
    """The verdict of one trial, in words."""

    outcome: str
    headline: str
    """The outcome and why, with the number and the threshold that decided it."""
    lines: tuple[str, ...]
    """Details: the score's parts against their limits, the largest event, the pushes."""
    definitions: tuple[tuple[str, str], ...]
    """(outcome, one line defining it) for every outcome."""

    def text(self) -> str:
        """Headline and details, one per line."""
        return "\n".join((self.headline, *self.lines))


def thresholds(config: Config) -> dict[str, Any]:
    """The score and trial config fields by name (fields in metres also in mm, m/s also in mm/s)."""
    values: dict[str, Any] = {}
    for section in (config.score, config.trial):
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            values[f.name] = value
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                if f.name.endswith("_m"):
                    values[f.name[:-2] + "_mm"] = 1e3 * value
                if f.name.endswith("_m_s"):
                    values[f.name[:-4] + "_mm_s"] = 1e3 * value
    return values


def definitions(config: Config) -> tuple[tuple[str, str], ...]:
    """One line defining each outcome, with the config's thresholds."""
    values = thresholds(config)
    return tuple((str(o), RULES[o].format_map(values)) for o in Outcome)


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
    lines.append(SCORE_RULE.format_map(values))
    return why, lines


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


def explain(result: TrialResult, config: Config, timeline: Timeline | None = None) -> Verdict:
    """The verdict of `result` (trial config `config`); with its timeline, also the largest event."""
    values = thresholds(config)
    outcome = result.outcome
    lines: list[str] = []
    if outcome in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD):
        why, details = _decisive(result, values)
        lines.extend(details)
    elif outcome == Outcome.FALL:
        why = f"{result.reason}; allowed {values['fall_distance_mm']:.0f} mm (fall_distance_m)"
    elif outcome == Outcome.COLLISION:
        why = f"{result.reason} (max_penetration_m)"
    else:
        why = result.reason
    headline = f"{outcome}: {why}"
    if result.max_drift_m:
        lines.append(f"largest drift in the gripper {1e3 * result.max_drift_m:.1f} mm")
    if timeline is not None:
        event = largest_event(timeline)
        if event is not None:
            change, time_s, phase = event
            lines.append(
                f"largest event: rotation {change:+.1f}° within {EVENT_WINDOW_S:g} s at {time_s:.2f} s ({phase})"
            )
    if result.disturbance_passed is not None:
        drifts = result.disturbance_drift_m or ()
        if result.disturbance_passed:
            lines.append(f"load test passed: all {len(DISTURB_DIRECTIONS)} pushes held")
        else:
            failed = ", ".join(
                f"{d} ({'blew up' if not math.isfinite(drifts[i]) else f'{1e3 * drifts[i]:.0f} mm'})"
                for i, d in enumerate(DISTURB_DIRECTIONS)
                if d in (result.disturbance_failed or ()) and i < len(drifts)
            )
            lines.append(f"load test failed: pushes {failed}")
        lines.append(LOAD_RULE.format_map(values))
    lines.append(f"rule: {RULES[outcome].format_map(values)}" if outcome in RULES else f"rule: {outcome}")
    return Verdict(outcome=outcome, headline=headline, lines=tuple(lines), definitions=definitions(config))
