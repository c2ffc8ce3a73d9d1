"""The outcome rules of the `default` protocol: one record per rule (`Rule`), the functions that apply them,
and the outcomes they define (docs/design.md §6).

Each rule is one member of `Rule`: its name (what `Verdict.rule` stores), the outcome it gives, the unit its
value and bound are shown in, the config fields that bound it, what it measures, and how its verdict
reads. A verdict names the rule that decided, the measured value, the bound it was held against, and
when (simulated time, phase), so that a viewer can explain a label from core's data without restating
rules. The outcomes are defined once, in `OUTCOME_RULES` (one line each, written against the config's
field names; `definitions` fills in the values). Why a few rules are as they are:

- `unstable`: a 1 mm corner impact while a part turns is not a failure of the physics; a part sinking
  into a pad is (hence the sustained bound beside the instantaneous one).
- `fall`: motion before or while the lift starts (a part drawn into the palm by an adaptive linkage,
  losing one finger for a moment, then held) is never `fall`.
- `good`: inner grasps measure the pad engagement along the finger only (contact.pad_margins_m).
  Rotation and slip count over lift and hold: a part that seats itself while the jaws close and
  squeeze, then holds still, is `good`, its achieved pose stored beside the commanded one (that
  seating is where a halved timestep changed labels).
- `discovery`: it stays `discovery` only if its settled pose, re-run as a candidate, is `good` (label.py).
- a push fails on drift or on rotation: the two are two rules, so a verdict reports the bound it broke.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from graspstudio.core.config import RulesConfig, TrialConfig
from graspstudio.core.transforms import quat_angle
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Outcome, TrialResult, Verdict


class Rule(StrEnum):
    """The rules a verdict can name, each one record: (name, outcome, unit, bounding config fields, measure,
    words). A member equals its name (`Rule.PUSH == "push"`), which is what files store."""

    outcome: Outcome
    unit: str
    """How its value and bound are shown: mm, mm/s, rad/s, deg (stored in rad), s, or '' (a plain number)."""
    fields: tuple[str, ...]
    """The config fields (section.key) that bound it."""
    measure: str
    """What it measures."""
    words: str
    """How its verdict reads, before the value and the bound."""

    def __new__(cls, name: str, outcome: Outcome, unit: str, fields: tuple[str, ...], measure: str, words: str) -> Rule:
        member = str.__new__(cls, name)
        member._value_ = name
        member.outcome, member.unit, member.fields, member.measure, member.words = outcome, unit, fields, measure, words
        return member

    GOOD = (
        "all_rules_passed",
        Outcome.GOOD,
        "",
        (),
        "every rule below",
        "held at rest through lift, hold and pushes",
    )
    PENETRATION = (
        "penetration",
        Outcome.UNSTABLE,
        "mm",
        ("rules.max_penetration_m",),
        "gripper/object penetration at any tick",
        "penetration",
    )
    SUSTAINED_PENETRATION = (
        "sustained_penetration",
        Outcome.UNSTABLE,
        "mm",
        ("rules.sustained_penetration_m", "rules.sustained_penetration_s"),
        "gripper/object penetration held for rules.sustained_penetration_s in a row",
        "sustained penetration",
    )
    RUNAWAY = (
        "runaway_drift",
        Outcome.FALL,
        "mm",
        ("rules.runaway_drift_m",),
        "centre-of-mass drift in the gripper since two-finger contact, from the lift on (any tick; early exit)",
        "object moved",
    )
    CONTACT_LOSS = (
        "contact_loss",
        Outcome.FALL,
        "s",
        ("rules.fall_contact_loss_s",),
        "time in a row with at most one finger on the object, at the end of the lift or in the hold",
        "object left a finger for",
    )
    LIFT = (
        "lift",
        Outcome.FALL,
        "mm",
        ("rules.min_lift_fraction", "trial.lift_height_m"),
        "rise of the object by the end of the lift",
        "object rose only",
    )
    PAD_ENGAGEMENT = (
        "pad_engagement",
        Outcome.BAD,
        "mm",
        ("rules.min_pad_margin_m",),
        "how far inside its edges the part engages each pad at the end of the hold (the smaller pad)",
        "contact too close to the pad edge:",
    )
    AT_REST = (
        "at_rest",
        Outcome.BAD,
        "mm/s",
        ("rules.rest_speed_m_s", "rules.rest_window_s"),
        "mean speed in the gripper over the last rules.rest_window_s of the hold",
        "still moving at the end of the hold:",
    )
    AT_REST_ANGULAR = (
        "at_rest_angular",
        Outcome.BAD,
        "rad/s",
        ("rules.rest_angular_speed_rad_s", "rules.rest_window_s"),
        "mean angular speed in the gripper over the last rules.rest_window_s of the hold",
        "still turning at the end of the hold:",
    )
    SEATING = (
        "seating",
        Outcome.DISCOVERY,
        "mm",
        ("rules.max_seating_m",),
        "centre-of-mass displacement in the gripper from the commanded pose to the start of the lift (closing "
        "and settling)",
        "seated away from the commanded pose: moved",
    )
    SEATING_ROTATION = (
        "seating_rotation",
        Outcome.DISCOVERY,
        "deg",
        ("rules.max_seating_deg",),
        "rotation in the gripper from the commanded pose to the start of the lift (closing and settling)",
        "seated away from the commanded pose: turned",
    )
    ROTATION = (
        "rotation",
        Outcome.DISCOVERY,
        "deg",
        ("rules.max_rotation_deg",),
        "rotation in the gripper from the start of the lift to the end of the hold",
        "moved then settled: rotation",
    )
    SLIP = (
        "slip",
        Outcome.DISCOVERY,
        "mm",
        ("rules.max_slip_m",),
        "centre-of-mass displacement in the gripper from the start of the lift to the end of the hold",
        "moved then settled: slip",
    )
    PUSH = (
        "push",
        Outcome.BAD,
        "g",
        ("rules.min_load_margin_g", "rules.push_max_drift_m"),
        "the load margin: the smallest load over the six ramped pushes at which the object first moved more than "
        "rules.push_max_drift_m in the gripper",
        "a push moved it past the drift bound at a load of",
    )
    PUSH_ROTATION = (
        "push_rotation",
        Outcome.BAD,
        "g",
        ("rules.min_load_margin_g", "rules.push_max_rotation_deg"),
        "the load margin: the smallest load over the six ramped pushes at which the object first turned more than "
        "rules.push_max_rotation_deg in the gripper",
        "a push turned it past the rotation bound at a load of",
    )
    SETTLED_POSE = (
        "settled_pose",
        Outcome.BAD,
        "",
        (),
        "the outcome of a discovery's settled pose re-run as a candidate",
        "did not settle into a stable grasp",
    )
    KNOCKED_OUT = (
        "knocked_out",
        Outcome.SQUEEZED_OUT,
        "mm",
        ("rules.max_seating_m",),
        "centre-of-mass displacement from the commanded pose by the end of closing, of a part the two fingers "
        "never held at once (only the gripper moves the floating part: it was touched)",
        "knocked out of the hand while the jaws closed: moved",
    )
    SQUEEZED_OUT = (
        "squeezed_out",
        Outcome.SQUEEZED_OUT,
        "mm",
        ("rules.runaway_drift_m",),
        "centre-of-mass drift in the gripper since two-finger contact, before the lift (early exit)",
        "squeezed out of the hand before the lift: moved",
    )
    NO_CONTACT = (
        "no_contact",
        Outcome.NO_CONTACT,
        "",
        ("trial.close_end_s",),
        "fingers touching the object by the end of closing",
        "no_contact",
    )
    COLLISION = (
        "initial_penetration",
        Outcome.COLLISION,
        "mm",
        ("trial.max_initial_penetration_m",),
        "gripper/object penetration at placement",
        "initial penetration",
    )
    NUMERICS = (
        "numerical_instability",
        Outcome.UNSTABLE,
        "",
        (),
        "MuJoCo's bad qpos/qvel/qacc warnings",
        "numerical_instability",
    )


def verdict(
    rule: Rule,
    value: float | None = None,
    bound: float | None = None,
    time_s: float | None = None,
    phase: str | None = None,
    *,
    detail: str = "",
) -> Verdict:
    """The verdict of `rule` (its outcome) with the measured value against its bound."""
    return Verdict(rule.outcome, rule.value, value, bound, time_s, phase, detail)


def rule_named(name: str) -> Rule | None:
    """The rule a verdict names (None for a name this version does not know)."""
    return Rule._value2member_map_.get(name)  # type: ignore[return-value]


def describe(v: Verdict) -> str:
    """One line for people (a trial result's `reason`): the rule's words, value against bound, detail, when."""
    rule = rule_named(v.rule)
    text = rule.words if rule is not None else v.rule
    if v.value is not None and v.bound is not None:
        text += f" {show(v.rule, v.value)} (bound {show(v.rule, v.bound)})"
    if v.detail:
        text += f": {v.detail}"
    if v.time_s is not None:
        text += f" at t={v.time_s:.2f} s" + (f" ({v.phase})" if v.phase else "")
    return text


def show(rule: str, value: float) -> str:
    """`value` of `rule` in the unit people read (mm, mm/s, rad/s, °, s)."""
    known = rule_named(rule)
    unit = known.unit if known is not None else ""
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
    if unit == "g":
        return f"{value:.2f} g"
    return f"{value:.3g}"


OUTCOME_RULES: dict[str, str] = {
    Outcome.GOOD: (
        "held at the end of the hold with both pads engaged ≥ {min_pad_margin_mm:.1f} mm inside each pad's edges "
        "(by the contact centroid or the part's surface within {pad_engagement_depth_mm:g} mm of the pad), at rest "
        "over its last {rest_window_s:g} s (≤ {rest_speed_mm_s:g} mm/s, ≤ {rest_angular_speed_rad_s:g} rad/s), "
        "seated ≤ {max_seating_mm:g} mm and ≤ {max_seating_deg:g}° from its commanded pose while the jaws closed, "
        "turned ≤ {max_rotation_deg:g}° and slipped ≤ {max_slip_mm:g} mm in the gripper over lift and hold, and "
        "a load margin of at least {min_load_margin_g:g} g in all six pushes"
    ),
    Outcome.DISCOVERY: (
        "as good, but it seated more than {max_seating_mm:g} mm or {max_seating_deg:g}° away from its commanded "
        "pose while the jaws closed, or turned more than {max_rotation_deg:g}° or slipped more than "
        "{max_slip_mm:g} mm in lift and hold before it came to rest; kept only if its settled pose, re-run as a "
        "candidate, is good (else bad)"
    ),
    Outcome.BAD: (
        "held, but a pad not engaged, still moving at the end of the hold, a push that broke its drift or rotation "
        "bound below {min_load_margin_g:g} g, or a discovery whose "
        "settled pose did not re-run as good"
    ),
    Outcome.FALL: (
        "no longer held: at most one finger on the object for {fall_contact_loss_s:g} s at the end of the lift or "
        "in the hold, risen less than {min_lift_fraction:.0%} of the {trial_lift_height_mm:.0f} mm lift, or moved "
        "more than max({runaway_drift_mm:.0f} mm, the object's size) in the gripper from the lift on"
    ),
    Outcome.NO_CONTACT: "both fingers were not touching the object by the end of closing ({trial_close_end_s:g} s)",
    Outcome.COLLISION: (
        "the gripper penetrates the object by more than {trial_max_initial_penetration_mm:.1f} mm at placement "
        "(trial.max_initial_penetration_m)"
    ),
    Outcome.UNSTABLE: (
        "gripper/object penetration above {max_penetration_mm:.1f} mm at any tick, or above "
        "{sustained_penetration_mm:.1f} mm for {sustained_penetration_s:g} s in a row, or a bad qpos/qvel/qacc "
        "flagged by MuJoCo (numerical instability)"
    ),
    Outcome.SQUEEZED_OUT: (
        "the closing fingers pushed the part out of the hand: never held by both, it had moved more than "
        "{max_seating_mm:g} mm from its commanded pose by the end of closing "
        "({trial_close_end_s:g} s); or once both held it, it moved more than max({runaway_drift_mm:.0f} mm, the "
        "object's size) in the gripper before the lift"
    ),
}
"""The `default` protocol's outcomes, one line each, against RulesConfig fields (trial fields prefixed
`trial_`; a field in metres is also offered in mm, `..._mm`, and in m/s as `..._mm_s`)."""

PUSH_RULE = (
    "each of the six pushes ramps from 0 to {trial_load_ramp_max_g:g} × m·g over {trial_disturb_duration_s:g} s; "
    "its load margin is the load at which the object first moves more than {push_max_drift_mm:g} mm or turns "
    "more than {push_max_rotation_deg:g}° in the gripper (the cap if never), and a push fails below "
    "{min_load_margin_g:g} g"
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
    seating_m: float = 0.0
    """Centre-of-mass displacement from the commanded pose to the start of the lift (0: no commanded pose given)."""
    seating_rad: float = 0.0
    """Rotation over the same span."""


def hold_motion(
    times_s: np.ndarray,
    positions_m: np.ndarray,
    quats: np.ndarray,
    rules: RulesConfig,
    *,
    lift_start_s: float = 0.0,
    commanded: tuple[Sequence[float], Sequence[float]] | None = None,
) -> HoldMotion:
    """Rotation and slip over lift and hold (from the last record at or before `lift_start_s`) and the
    end-of-hold speeds, from the trial's records (object in g_ref); with the `commanded` (centre of mass,
    orientation) in g_ref, how far the part seated from it by the start of the lift."""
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
        seating_m=0.0 if commanded is None else float(np.linalg.norm(positions_m[first] - np.asarray(commanded[0]))),
        seating_rad=0.0 if commanded is None else float(quat_angle(quats[first], commanded[1])),
    )


def judge_hold(
    motion: HoldMotion, pad_margins_m: tuple[float, float], rules: RulesConfig, *, time_s: float, phase: str
) -> Verdict:
    """The verdict at the end of the hold (before the pushes): good, discovery (moved, then settled) or bad."""
    margin = min(pad_margins_m)
    if margin < rules.min_pad_margin_m:
        return verdict(Rule.PAD_ENGAGEMENT, margin, rules.min_pad_margin_m, time_s, phase)
    if motion.rest_speed_m_s > rules.rest_speed_m_s:
        return verdict(Rule.AT_REST, motion.rest_speed_m_s, rules.rest_speed_m_s, time_s, phase)
    if motion.rest_angular_speed_rad_s > rules.rest_angular_speed_rad_s:
        return verdict(
            Rule.AT_REST_ANGULAR, motion.rest_angular_speed_rad_s, rules.rest_angular_speed_rad_s, time_s, phase
        )
    # The trial meets the seating first (closing and settling), then the lift and hold.
    if motion.seating_m > rules.max_seating_m:
        return verdict(Rule.SEATING, motion.seating_m, rules.max_seating_m, time_s, phase)
    max_seating = math.radians(rules.max_seating_deg)
    if motion.seating_rad > max_seating:
        return verdict(Rule.SEATING_ROTATION, motion.seating_rad, max_seating, time_s, phase)
    max_rotation = math.radians(rules.max_rotation_deg)
    if motion.rotation_rad > max_rotation:
        return verdict(Rule.ROTATION, motion.rotation_rad, max_rotation, time_s, phase)
    if motion.slip_m > rules.max_slip_m:
        return verdict(Rule.SLIP, motion.slip_m, rules.max_slip_m, time_s, phase)
    return verdict(Rule.GOOD, time_s=time_s, phase=phase)


def judge_pushes(
    hold: Verdict,
    margin_g: list[float],
    broke: list[str],
    rules: RulesConfig,
    *,
    penetration_m: float,
    time_s: float,
    phase: str,
) -> Verdict:
    """The hold's verdict if every push's load margin reaches rules.min_load_margin_g; else the weakest push's:
    `bad` by the bound it broke (drift or rotation), its margin against the required one, the failed directions
    named; `unstable` where the pads sank past rules.max_penetration_m (`penetration_m`, the deepest) below it."""
    failed = [i for i, margin in enumerate(margin_g) if margin < rules.min_load_margin_g]
    if not failed:
        return hold
    weakest = min(failed, key=lambda i: margin_g[i])
    detail = ", ".join(f"{DISTURB_DIRECTIONS[i]} {margin_g[i]:.2f} g ({broke[i]})" for i in failed)
    if broke[weakest] == "penetration":
        return verdict(Rule.PENETRATION, penetration_m, rules.max_penetration_m, time_s, phase, detail=detail)
    rule = Rule.PUSH_ROTATION if broke[weakest] == "rotation" else Rule.PUSH
    return verdict(rule, margin_g[weakest], rules.min_load_margin_g, time_s, phase, detail=detail)


def judge_revalidation(hold: Verdict, rerun_outcome: str, rerun_reason: str) -> Verdict:
    """A discovery stays one only if its settled pose re-ran as `good`."""
    if rerun_outcome == Outcome.GOOD:
        return hold
    return verdict(
        Rule.SETTLED_POSE,
        time_s=hold.time_s,
        phase=hold.phase,
        detail=f"its settled pose re-ran as {rerun_outcome} ({rerun_reason})",
    )


def explain_outcome(result: TrialResult, bounds: RulesConfig) -> tuple[str, list[str]]:
    """(headline, detail lines) of a `default` result: its reason and the rule with the config fields that
    bound it, then every measure the rules judge beside its bound (a result stored without a verdict, from
    before verdicts were stored, gives its reason alone)."""
    decided = result.verdict
    if decided is None:
        return f"{result.outcome}: {result.reason}", []
    rule = rule_named(decided.rule)
    fields = rule.fields if rule is not None else ()
    headline = f"{result.outcome}: {result.reason} [rule {decided.rule}{''.join(', ' + f for f in fields)}]"
    lines = []
    if result.seating_m is not None and result.seating_rad is not None:
        lines.append(
            f"seated from the commanded pose {show(Rule.SEATING, result.seating_m)}, "
            f"{show(Rule.SEATING_ROTATION, result.seating_rad)} (rules.max_seating_m "
            f"{show(Rule.SEATING, bounds.max_seating_m)}, rules.max_seating_deg "
            f"{show(Rule.SEATING_ROTATION, math.radians(bounds.max_seating_deg))})"
        )
    if result.rotation_rad is not None:
        lines.append(
            f"rotation in the gripper {show(Rule.ROTATION, result.rotation_rad)} "
            f"(rules.max_rotation_deg {show(Rule.ROTATION, math.radians(bounds.max_rotation_deg))})"
        )
    if result.slip_m is not None:
        lines.append(
            f"slip in the gripper {show(Rule.SLIP, result.slip_m)} (rules.max_slip_m {show(Rule.SLIP, bounds.max_slip_m)})"
        )
    if result.pad_margin_m is not None:
        lines.append(
            f"pad engagement margin {show(Rule.PAD_ENGAGEMENT, result.pad_margin_m)} "
            f"(rules.min_pad_margin_m {show(Rule.PAD_ENGAGEMENT, bounds.min_pad_margin_m)})"
        )
    if result.revalidation_outcome is not None:
        lines.append(f"its settled pose, re-run as a candidate: {result.revalidation_outcome}")
    if result.speed_m_s is not None:
        lines.append(
            f"score {result.score:.3f}, second half {result.score_second_half:.3f} "
            "(reported; the default protocol's rules decide)"
        )
    return headline, lines
