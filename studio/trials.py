"""The trials the playback panel can open for a candidate: its own trial, each robustness re-trial from the
run folder's robustness.jsonl (its perturbation stated), and each disturbance push (the trial with the
load test on, opened at that push). No viser here."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from graspstudio.core.run.retrials import retrial_request
from graspstudio.core.run.robustness import journal_retrials
from graspstudio.core.sim.perturbation import IDENTITY, Perturbation
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.timeline import Timeline, record_timeline
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Candidate, Phase

NOMINAL = "nominal trial"


@dataclass(frozen=True)
class TrialSource:
    """One playable trial: what to run, and how it differs from the candidate's own trial."""

    label: str
    candidate: Candidate
    perturbation: Perturbation = IDENTITY
    disturb: bool | None = None
    push: str | None = None
    """Play this push alone (a DISTURB_DIRECTIONS entry)."""
    offset_m: float = 0.0
    offset_deg: float = 0.0
    revalidate: bool = True
    """Also label it as a batch does (a v2 discovery re-validated, core.sim.label); robustness re-trials
    are not re-validated in a batch (core/run/robustness.py), so not here either."""

    @property
    def description(self) -> str:
        """The perturbation in words (empty for the candidate's own trial)."""
        parts = []
        if self.offset_m or self.offset_deg:
            parts.append(f"pose offset {1e3 * self.offset_m:.2f} mm / {self.offset_deg:.2f}°")
        if self.perturbation != IDENTITY or parts:
            parts.append(f"friction ×{self.perturbation.friction_scale:.3f}, mass ×{self.perturbation.mass_scale:.3f}")
        if self.push is not None:
            parts.append(f"disturbance push {self.push} (load test on)")
        return "; ".join(parts)

    def record(self, scene: Scene) -> Timeline:
        """Its timeline (computed once through the one stepping function)."""
        return record_timeline(
            scene, self.candidate, disturb=self.disturb, perturbation=self.perturbation, label=self.revalidate
        )

    def span(self, timeline: Timeline) -> tuple[int, int] | None:
        """The ticks a push is played alone over: its first to its last (each push starts again from the
        end of the hold, so the row before it belongs to another push); None for a whole trial (or a push
        the trial never reached)."""
        if self.push is None:
            return None
        direction = DISTURB_DIRECTIONS.index(self.push)
        rows = [k for k, p in enumerate(timeline.push) if p == direction]
        return (rows[0], rows[-1]) if rows else None


def trial_sources(candidate: Candidate, *, journal: Path | None = None, grasp: bool = True) -> list[TrialSource]:
    """The candidate's own trial, its re-trials in `journal` (robustness.jsonl), and, for a grasp, its six
    disturbance pushes."""
    sources = [TrialSource(NOMINAL, candidate)]
    if journal is not None:
        for record in journal_retrials(journal, candidate.id):
            if "friction_scale" not in record:
                continue
            request = retrial_request(record)
            sources.append(
                TrialSource(
                    label=f"re-trial {record['trial']} ({record.get('outcome', '?')})",
                    candidate=request.candidate,
                    perturbation=request.perturbation,
                    disturb=False,
                    offset_m=float(record.get("offset_m", 0.0)),
                    offset_deg=float(record.get("offset_deg", 0.0)),
                    revalidate=False,
                )
            )
    if grasp:
        sources.extend(
            TrialSource(label=f"push {d}", candidate=candidate, disturb=True, push=d) for d in DISTURB_DIRECTIONS
        )
    return sources


def phase_at(timeline: Timeline, tick: int) -> str:
    """The phase of a row, pushes named by direction."""
    push = int(timeline.push[tick])
    return f"{Phase.DISTURB} {DISTURB_DIRECTIONS[push]}" if push >= 0 else timeline.phases[tick]


def deciding_moment(timeline: Timeline, span: tuple[int, int] | None = None) -> tuple[int, str | None, str]:
    """(tick, rule, phase) where the trial's label was decided: the tick at its verdict's time and the
    phase the verdict names (`Verdict.time_s`, `.phase`, from core's rules); a label with no time (the
    paper protocol, or a verdict without one) was decided at the end. Clamped to `span` (a push alone)."""
    first, last = span if span is not None else (0, timeline.num_ticks)
    verdict = timeline.labelled_result.verdict
    if verdict is None or verdict.time_s is None:
        return last, None if verdict is None else verdict.rule, phase_at(timeline, last)
    tick = int(min(max(timeline.tick_at(verdict.time_s), first), last))
    return tick, verdict.rule, verdict.phase or phase_at(timeline, tick)


def finite(value: float) -> bool:
    """A finite number (plots and tables show nan as '-')."""
    return value is not None and math.isfinite(value)
