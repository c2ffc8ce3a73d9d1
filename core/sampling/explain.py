"""Why a sampling came out empty or thin, said once: the rejections by rule, the nearest misses and what to
change (mode, gripper, samples, rounds). The sampler makes a `SamplerReport`; `graspstudio sample` and
`run` print its `explain_lines`, summary.json keeps its `to_dict()` as the `sampler` block, and the studio
shows the same structure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import parse_pose

THIN_RESULT = 50
"""Fewer candidates than this (or than max_candidates, if lower) is a thin result that explains itself."""
GRASP_RULES = ("min_bite", "steep_contact", "corner_pinch")
"""The grasp-quality rules of the sampler, in the order they are judged (core/sampling/outer.py, inner.py)."""
STOPPED = ("enough_candidates", "surface_covered", "budget", "too_wide")
"""Why the rounds stopped: max_candidates reached, coverage_target reached, max_rounds spent, or no candidate
yet and the object wider than the opening at every sample so far."""


@dataclass(frozen=True)
class NearMiss:
    """A hand pose that failed few rules (collision-free, material between the fingers, centred)."""

    rule: str
    mode: str
    gripper_T_object: Pose
    """The pose it would have had, in the candidate convention (object pose in g_ref)."""
    width_m: float
    """Extent of the material between the fingers along the closing axis."""
    shortfall_m: float | None = None
    """By how much it missed (too_wide: width over the usable opening; min_bite: bite short of min_bite_m)."""
    failed: int = 1
    """How many rules it failed; `rule` is the first of them."""

    def describe(self) -> str:
        """One phrase: the rule, the width and the shortfall."""
        text = f"{self.rule} ({self.mode}, material {self.width_m * 1e3:.1f} mm between the fingers"
        if self.shortfall_m is not None:
            text += f", {self.shortfall_m * 1e3:.1f} mm {'too wide' if self.rule == 'too_wide' else 'short'}"
        if self.failed > 1:
            text += f", {self.failed - 1} more rule(s) failed"
        return text + ")"

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return {
            "rule": self.rule,
            "mode": self.mode,
            "gripper_T_object": self.gripper_T_object.to_dict(),
            "width_m": self.width_m,
            "shortfall_m": self.shortfall_m,
            "rules_failed": self.failed,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> NearMiss:
        """From its JSON form (ValueError, TypeError or KeyError when it is not one)."""
        shortfall = data["shortfall_m"]
        return NearMiss(
            rule=str(data["rule"]),
            mode=str(data["mode"]),
            gripper_T_object=parse_pose(data["gripper_T_object"], fail=ValueError, name="gripper_T_object"),
            width_m=float(data["width_m"]),
            shortfall_m=None if shortfall is None else float(shortfall),
            failed=int(data["rules_failed"]),
        )


@dataclass(frozen=True)
class SamplerReport:
    """What the sampler did and, when the result is empty or thin, why: for the CLI, summary.json and the studio."""

    candidates: int
    rounds: int
    surface_samples: int
    stopped: str
    """One of STOPPED."""
    coverage: float
    """Fraction of the surface (area weighted) with a candidate's contact within coverage_radius_m."""
    coverage_radius_m: float
    rejections: dict[str, int] = field(default_factory=dict)
    """Rejections per reason (SampleResult.stats)."""
    headline: str = ""
    """Empty for a result that is neither empty nor thin; else one line that says what happened."""
    near_misses: tuple[NearMiss, ...] = ()
    """The closest hands to passing (a few per rule), filled only for an empty or thin result."""
    advice: tuple[str, ...] = ()
    """What to change, one suggestion per entry, filled only for an empty or thin result."""
    two_sided_faces: int = 0
    """Faces of open components whose normals counted both ways (an open or non-watertight mesh)."""

    @property
    def thin(self) -> bool:
        """Whether the result is empty or thin (then headline, near misses and advice say why)."""
        return bool(self.headline)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (summary.json `sampler`)."""
        return {
            "candidates": self.candidates,
            "rounds": self.rounds,
            "surface_samples": self.surface_samples,
            "stopped": self.stopped,
            "coverage": self.coverage,
            "coverage_radius_m": self.coverage_radius_m,
            "rejections": dict(self.rejections),
            "headline": self.headline,
            "near_misses": [miss.to_dict() for miss in self.near_misses],
            "advice": list(self.advice),
            "two_sided_faces": self.two_sided_faces,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> SamplerReport:
        """From its JSON form, as run.json and summary.json keep it (ValueError, TypeError or KeyError when it
        is not one)."""
        stopped = str(data["stopped"])
        if stopped not in STOPPED:
            raise ValueError(f"stopped must be one of {', '.join(STOPPED)}, got {stopped!r}")
        return SamplerReport(
            candidates=int(data["candidates"]),
            rounds=int(data["rounds"]),
            surface_samples=int(data["surface_samples"]),
            stopped=stopped,
            coverage=float(data["coverage"]),
            coverage_radius_m=float(data["coverage_radius_m"]),
            rejections={str(rule): int(count) for rule, count in data["rejections"].items()},
            headline=str(data["headline"]),
            near_misses=tuple(NearMiss.from_dict(miss) for miss in data["near_misses"]),
            advice=tuple(str(advice) for advice in data["advice"]),
            two_sided_faces=int(data["two_sided_faces"]),
        )


def rules_line(stats: dict[str, int]) -> str:
    """One line: how many hand poses each grasp-quality rule removed (and every other rejection)."""
    rules = ", ".join(f"{rule} {stats.get(rule, 0)}" for rule in GRASP_RULES)
    others = ", ".join(f"{k} {v}" for k, v in sorted(stats.items()) if k not in GRASP_RULES)
    return f"rejected hand poses by rule: {rules} (other: {others or 'none'})"


def coverage_line(report: SamplerReport) -> str:
    """One line: rounds, samples, coverage and why the rounds stopped."""
    why = {
        "enough_candidates": "enough candidates",
        "surface_covered": "surface covered",
        "budget": "round budget spent",
        "too_wide": "wider than the gripper at every sample",
    }[report.stopped]
    return (
        f"{report.rounds} round(s), {report.surface_samples} surface samples; coverage {report.coverage:.0%} of the "
        f"surface within {report.coverage_radius_m * 1e3:g} mm of a contact; stopped: {why}"
    )


def explain_lines(report: SamplerReport) -> list[str]:
    """What the CLI prints about a sampling: the coverage line, the rules line, and for an empty or thin result
    the headline, the nearest misses and what to change."""
    lines = [coverage_line(report), rules_line(report.rejections)]
    if not report.thin:
        return lines
    lines.insert(0, report.headline)
    if report.near_misses:
        lines.append("nearest misses: " + "; ".join(miss.describe() for miss in report.near_misses[:4]))
    lines.extend(f"to try: {advice}" for advice in report.advice)
    return lines


def advise(
    *,
    mode: str,
    stats: dict[str, int],
    opening_m: float,
    too_wide_fraction: float,
    num_samples: int,
    stopped: str,
    near_misses: tuple[NearMiss, ...],
) -> tuple[str, ...]:
    """What to change for more candidates, from the rejection counts, the share of samples too wide for the
    opening, the near misses and why the rounds stopped (the most telling first)."""
    advice: list[str] = []
    opening_mm = f"{opening_m * 1e3:g}"
    if too_wide_fraction >= 0.5:
        advice.append(
            f"a gripper with a wider opening: the object is wider than {opening_mm} mm at "
            f"{too_wide_fraction:.0%} of the sampled points"
        )
    if mode == "outer" and (too_wide_fraction >= 0.5 or stats.get("too_wide", 0) > stats.get("collision", 0)):
        advice.append("--mode both: inner grasps open the fingers inside holes and cavities")
    if mode == "inner" and (stats.get("no_hole", 0) or stats.get("hole_too_narrow", 0)):
        advice.append("--mode outer or both: few holes or cavities fit the closed fingers")
    rules = {miss.rule for miss in near_misses if miss.failed == 1}
    if "min_bite" in rules or stats.get("min_bite", 0) > stats.get("collision", 0):
        advice.append("a lower sampler.min_bite_m (the pads find little material behind their tips)")
    if stats.get("collision", 0) >= max(stats.values(), default=0):
        advice.append(
            "a gripper with thinner or shorter fingers (most hands collide), or more --placements and --orientations"
        )
    if stopped == "budget":
        advice.append(f"more surface samples or rounds: --samples {2 * num_samples} or --rounds more than now")
    return tuple(dict.fromkeys(advice))
