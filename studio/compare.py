"""Two trials side by side: their details in one table and every outcome rule's value against its bound
in another (studio/rule_values.py), the rows that differ marked. No viser here."""

from __future__ import annotations

import math

from graspstudio.core.config import Config
from graspstudio.core.sim.timeline import Timeline
from graspstudio.studio.rule_values import RuleValue, rule_values

DIFFERENT = "≠"


def _fmt(value: object, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value * scale:.{digits}f}{unit}"
    return f"{value}{unit}"


def detail_rows(timeline: Timeline, description: str = "") -> list[tuple[str, str]]:
    """(name, value) of the details compared."""
    r = timeline.labelled_result
    p = timeline.perturbation
    return [
        ("candidate", str(r.candidate_id)),
        ("outcome", r.outcome),
        ("score", _fmt(r.score)),
        ("second half", _fmt(r.score_second_half)),
        ("mean speed", _fmt(r.speed_m_s, " mm/s", 1e3, 2)),
        ("mean ω", _fmt(r.angular_speed_rad_s, " rad/s")),
        ("max drift", _fmt(r.max_drift_m, " mm", 1e3, 1)),
        ("contact at", _fmt(r.contact_time_s, " s", 1.0, 2)),
        ("end", _fmt(r.end_time_s, " s", 1.0, 2)),
        ("lift", _fmt(r.lift_m, " mm", 1e3, 1)),
        ("friction ×", _fmt(p.friction_scale)),
        ("mass ×", _fmt(p.mass_scale)),
        ("load test", "-" if r.disturbance_passed is None else ("passed" if r.disturbance_passed else "failed")),
        ("perturbation", description or "none"),
    ]


def _judged(value: RuleValue) -> str:
    """A rule's value, with ✗ when it breaks its bound and ◀ on the rule that decided."""
    text = value.shown("value")
    if value.broken:
        text += " ✗"
    if value.decided:
        text += " ◀"
    return text


def compare_table(
    a: Timeline,
    b: Timeline,
    *,
    labels: tuple[str, str],
    descriptions: tuple[str, str] = ("", ""),
    config: Config | None = None,
) -> str:
    """A markdown table of both trials' details, then (with the trials' `config`) one of every rule's value
    in each beside its bound (✗: broken, ◀: the rule that decided); rows that differ are marked ≠."""
    rows_a, rows_b = detail_rows(a, descriptions[0]), detail_rows(b, descriptions[1])
    lines = [f"| | A: {labels[0]} | B: {labels[1]} | |", "|---|---|---|---|"]
    for (name, va), (_, vb) in zip(rows_a, rows_b, strict=True):
        mark = DIFFERENT if va != vb else ""
        lines.append(f"| {name} | {va} | {vb} | {mark} |")
    if config is not None:
        lines += ["", "| rule | A | B | bound | |", "|---|---|---|---|---|"]
        for va, vb in zip(rule_values(a.labelled_result, config), rule_values(b.labelled_result, config), strict=True):
            shown_a, shown_b = _judged(va), _judged(vb)
            side = "≥" if va.lower else "≤"
            mark = DIFFERENT if va.shown("value") != vb.shown("value") else ""
            lines.append(f"| {va.rule.value} | {shown_a} | {shown_b} | {side} {va.shown('bound')} | {mark} |")
    return "\n".join(lines)


def differences(a: Timeline, b: Timeline) -> list[str]:
    """Names of the detail rows that differ."""
    return [n for (n, va), (_, vb) in zip(detail_rows(a), detail_rows(b), strict=True) if va != vb]
