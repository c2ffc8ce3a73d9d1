"""Outcome rules v2 of the `default` protocol: the thresholds ([rules], RulesConfig) and the functions
that apply them, each decision a structured `Verdict` (docs/design.md §6).

A verdict names the rule that decided, the measured value, the bound it was held against, and when
(simulated time, phase), so that a viewer can explain a label from core's data without restating rules.

The outcomes are defined once, in `OUTCOME_RULES` below (one line each, written against the config's
field names; `definitions` fills in the values): what `verdict.explain` and the studio show. Why a few
rules are as they are:

- `unstable`: a 1 mm corner impact while a part turns is not a failure of the physics; a part sinking
  into a pad is (hence the sustained bound beside the instantaneous one).
- `fall`: motion before or while the lift starts (a part drawn into the palm by an adaptive linkage,
  losing one finger for a moment, then held) is never `fall`.
- `good`: inner grasps measure the pad engagement along the finger only (contact.pad_margins_m).
  Rotation and slip count over lift and hold: a part that seats itself while the jaws close and
  squeeze, then holds still, is `good`, its achieved pose stored beside the commanded one (that
  seating is where a halved timestep changed labels).
- `discovery`: it stays `discovery` only if its settled pose, re-run as a candidate, is `good` (label.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspstudio.core.config import RulesConfig, TrialConfig
from graspstudio.core.geometry.transforms import quat_angle
from graspstudio.core.vocabulary import Outcome

# Rule names (Verdict.rule).
GOOD = "all_rules_passed"
PENETRATION = "penetration"
SUSTAINED_PENETRATION = "sustained_penetration"
CONTACT_LOSS = "contact_loss"
LIFT = "lift"
RUNAWAY = "runaway_drift"
PAD_ENGAGEMENT = "pad_engagement"
AT_REST = "at_rest"
AT_REST_ANGULAR = "at_rest_angular"
"""still turning at the end of the hold (angular speed; `at_rest` is the linear speed)."""
ROTATION = "rotation"
SLIP = "slip"
PUSH = "push"
SETTLED_POSE = "settled_pose"
"""discovery re-validation: the settled pose re-run as a candidate was not `good`."""
NO_CONTACT = "no_contact"
COLLISION = "initial_penetration"
NUMERICS = "numerical_instability"

_UNITS = {
    PENETRATION: "mm",
    SUSTAINED_PENETRATION: "mm",
    RUNAWAY: "mm",
    PAD_ENGAGEMENT: "mm",
    SLIP: "mm",
    PUSH: "mm",
    LIFT: "mm",
    ROTATION: "deg",
    AT_REST: "mm/s",
    AT_REST_ANGULAR: "rad/s",
    CONTACT_LOSS: "s",
}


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

    @property
    def reason(self) -> str:
        """One line for people (the trial result's `reason`)."""
        text = _RULE_TEXT.get(self.rule, self.rule)
        if self.value is not None and self.bound is not None:
            text += f" {show(self.rule, self.value)} (bound {show(self.rule, self.bound)})"
        if self.detail:
            text += f": {self.detail}"
        if self.time_s is not None:
            text += f" at t={self.time_s:.2f} s" + (f" ({self.phase})" if self.phase else "")
        return text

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


_RULE_TEXT = {
    GOOD: "held at rest through lift, hold and pushes",
    PENETRATION: "penetration",
    SUSTAINED_PENETRATION: "sustained penetration",
    CONTACT_LOSS: "object left a finger for",
    LIFT: "object rose only",
    RUNAWAY: "object moved",
    PAD_ENGAGEMENT: "contact too close to the pad edge:",
    AT_REST: "still moving at the end of the hold:",
    AT_REST_ANGULAR: "still turning at the end of the hold:",
    ROTATION: "moved then settled: rotation",
    SLIP: "moved then settled: slip",
    PUSH: "failed pushes, drift",
    SETTLED_POSE: "did not settle into a stable grasp",
}


RULE_FIELDS: dict[str, tuple[str, ...]] = {
    PENETRATION: ("rules.max_penetration_m",),
    SUSTAINED_PENETRATION: ("rules.sustained_penetration_m", "rules.sustained_penetration_s"),
    CONTACT_LOSS: ("rules.fall_contact_loss_s",),
    LIFT: ("rules.min_lift_fraction", "trial.lift_height_m"),
    RUNAWAY: ("rules.runaway_drift_m",),
    PAD_ENGAGEMENT: ("rules.min_pad_margin_m",),
    AT_REST: ("rules.rest_speed_m_s", "rules.rest_window_s"),
    AT_REST_ANGULAR: ("rules.rest_angular_speed_rad_s", "rules.rest_window_s"),
    ROTATION: ("rules.max_rotation_deg",),
    SLIP: ("rules.max_slip_m",),
    PUSH: ("rules.push_max_drift_m", "rules.push_max_rotation_deg"),
    SETTLED_POSE: (),
    NO_CONTACT: ("trial.close_end_s",),
    COLLISION: ("trial.max_penetration_m",),
    NUMERICS: (),
}
"""The config fields (section.key) that bound each rule."""

OUTCOME_RULES: dict[str, str] = {
    Outcome.GOOD: (
        "held at the end of the hold with both pads engaged ≥ {min_pad_margin_mm:.1f} mm inside each pad's edges "
        "(by the contact centroid or the part's surface within {pad_engagement_depth_mm:g} mm of the pad), at rest "
        "over its last {rest_window_s:g} s (≤ {rest_speed_mm_s:g} mm/s, ≤ {rest_angular_speed_rad_s:g} rad/s), "
        "turned ≤ {max_rotation_deg:g}° and slipped ≤ {max_slip_mm:g} mm in the gripper over lift and hold, and "
        "all six pushes held"
    ),
    Outcome.DISCOVERY: (
        "as good, but it turned more than {max_rotation_deg:g}° or slipped more than {max_slip_mm:g} mm in lift "
        "and hold before it came to rest; kept only if its settled pose, re-run as a candidate, is good (else bad)"
    ),
    Outcome.BAD: (
        "held, but a pad not engaged, still moving at the end of the hold, a failed push, or a discovery whose "
        "settled pose did not re-run as good"
    ),
    Outcome.FALL: (
        "no longer held: at most one finger on the object for {fall_contact_loss_s:g} s at the end of the lift or "
        "in the hold, risen less than {min_lift_fraction:.0%} of the {trial_lift_height_mm:.0f} mm lift, or moved "
        "more than max({runaway_drift_mm:.0f} mm, the object's size) in the gripper"
    ),
    Outcome.NO_CONTACT: "both fingers were not touching the object by the end of closing ({trial_close_end_s:g} s)",
    Outcome.COLLISION: (
        "the gripper penetrates the object by more than {trial_max_penetration_mm:.1f} mm at placement "
        "(trial.max_penetration_m)"
    ),
    Outcome.UNSTABLE: (
        "gripper/object penetration above {max_penetration_mm:.1f} mm at any tick, or above "
        "{sustained_penetration_mm:.1f} mm for {sustained_penetration_s:g} s in a row, or a bad qpos/qvel/qacc "
        "flagged by MuJoCo (numerical instability)"
    ),
}
"""The `default` protocol's outcomes, one line each, against RulesConfig fields (trial fields prefixed
`trial_`; a field in metres is also offered in mm, `..._mm`, and in m/s as `..._mm_s`)."""

PUSH_RULE = (
    "a push of {trial_disturb_force_mg:g} × m·g for {trial_disturb_duration_s:g} s fails above "
    "{push_max_drift_mm:g} mm of drift or {push_max_rotation_deg:g}° of rotation in the gripper"
)
"""The load test's rule under the `default` protocol (disturbance.push_tick applies the bounds)."""


def display_values(section: Any, *, prefix: str = "") -> dict[str, Any]:
    """A config section's fields by name (with `prefix`), fields in metres also in mm (`_mm`), m/s in mm/s."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(section):
        name = f.name
        value = getattr(section, name)
        values[prefix + name] = value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if name.endswith("_m"):
                values[prefix + name[:-2] + "_mm"] = 1e3 * value
            if name.endswith("_m_s"):
                values[prefix + name[:-4] + "_mm_s"] = 1e3 * value
    return values


def rule_values(rules: RulesConfig, trial: TrialConfig) -> dict[str, Any]:
    """What OUTCOME_RULES and PUSH_RULE are written against."""
    return {**display_values(trial, prefix="trial_"), **display_values(rules)}


def definitions(rules: RulesConfig, trial: TrialConfig) -> tuple[tuple[str, str], ...]:
    """(outcome, one line defining it with the config's thresholds) for every outcome."""
    values = rule_values(rules, trial)
    return tuple((str(o), OUTCOME_RULES[o].format_map(values)) for o in Outcome)


def show(rule: str, value: float) -> str:
    """`value` of `rule` in the unit people read (mm, mm/s, rad/s, °, s)."""
    unit = _UNITS.get(rule, "")
    if not math.isfinite(value):
        return "inf"
    if unit == "mm":
        return f"{value * 1e3:.2f} mm"
    if unit == "mm/s":
        return f"{value * 1e3:.2f} mm/s"
    if unit == "rad/s":
        return f"{value:.3f} rad/s"
    if unit == "deg":
        return f"{math.degrees(value):.1f}°"
    if unit == "s":
        return f"{value:.2f} s"
    return f"{value:.3g}"


def _finite(value: float | None) -> float | None:
    return value if value is None or math.isfinite(value) else None


@dataclass(frozen=True)
class HoldMotion:
    """The object's motion in the gripper over lift and hold."""

    rotation_rad: float
    """Angle between the first and the last recorded orientation."""
    slip_m: float
    """Centre-of-mass displacement between the first and the last record."""
    rest_speed_m_s: float
    """Mean speed over the last rest_window_s."""
    rest_angular_speed_rad_s: float


def hold_motion(
    times_s: np.ndarray, positions_m: np.ndarray, quats: np.ndarray, rules: RulesConfig, *, lift_start_s: float = 0.0
) -> HoldMotion:
    """Rotation and slip over lift and hold (from the last record at or before `lift_start_s`) and the
    end-of-hold speeds, from the trial's records (object in g_ref)."""
    last = len(times_s) - 1
    first = min(max(0, int(np.searchsorted(times_s, lift_start_s + 1e-9)) - 1), last)
    start = int(np.searchsorted(times_s, times_s[last] - rules.rest_window_s - 1e-9))
    start = min(start, max(0, last - 1))
    span = float(times_s[last] - times_s[start]) or math.inf
    return HoldMotion(
        rotation_rad=float(quat_angle(quats[last], quats[first])),
        slip_m=float(np.linalg.norm(positions_m[last] - positions_m[first])),
        rest_speed_m_s=float(np.linalg.norm(positions_m[last] - positions_m[start])) / span,
        rest_angular_speed_rad_s=float(quat_angle(quats[last], quats[start])) / span,
    )


def judge_hold(
    motion: HoldMotion, pad_margins_m: tuple[float, float], rules: RulesConfig, *, time_s: float, phase: str
) -> Verdict:
    """The verdict at the end of the hold (before the pushes): good, discovery (moved, then settled) or bad."""
    margin = min(pad_margins_m)
    if margin < rules.min_pad_margin_m:
        return Verdict(Outcome.BAD, PAD_ENGAGEMENT, margin, rules.min_pad_margin_m, time_s, phase)
    if motion.rest_speed_m_s > rules.rest_speed_m_s:
        return Verdict(Outcome.BAD, AT_REST, motion.rest_speed_m_s, rules.rest_speed_m_s, time_s, phase)
    if motion.rest_angular_speed_rad_s > rules.rest_angular_speed_rad_s:
        return Verdict(
            Outcome.BAD,
            AT_REST_ANGULAR,
            motion.rest_angular_speed_rad_s,
            rules.rest_angular_speed_rad_s,
            time_s,
            phase,
        )
    max_rotation = math.radians(rules.max_rotation_deg)
    if motion.rotation_rad > max_rotation:
        return Verdict(Outcome.DISCOVERY, ROTATION, motion.rotation_rad, max_rotation, time_s, phase)
    if motion.slip_m > rules.max_slip_m:
        return Verdict(Outcome.DISCOVERY, SLIP, motion.slip_m, rules.max_slip_m, time_s, phase)
    return Verdict(Outcome.GOOD, GOOD, time_s=time_s, phase=phase)


def judge_pushes(
    hold: Verdict, failed: list[str], drift_m: list[float], rules: RulesConfig, *, time_s: float, phase: str
) -> Verdict:
    """The hold's verdict if every push passed; else `bad` naming the failed directions."""
    if not failed:
        return hold
    worst = max(drift_m)
    return Verdict(Outcome.BAD, PUSH, worst, rules.push_max_drift_m, time_s, phase, detail=", ".join(failed))


def judge_revalidation(verdict: Verdict, rerun_outcome: str, rerun_reason: str) -> Verdict:
    """A discovery stays one only if its settled pose re-ran as `good`."""
    if rerun_outcome == Outcome.GOOD:
        return verdict
    return Verdict(
        Outcome.BAD,
        SETTLED_POSE,
        time_s=verdict.time_s,
        phase=verdict.phase,
        detail=f"its settled pose re-ran as {rerun_outcome} ({rerun_reason})",
    )
