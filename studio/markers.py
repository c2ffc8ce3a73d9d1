"""The candidate set as the studio shows it: arrays for one batched marker set, outcome colours, filters.

Everything here is plain numpy (no viser), vectorised, so that 10,000 candidates load and re-filter in
milliseconds; the candidates panel turns the filtered rows into one batched mesh.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from graspstudio.core.geometry.similarity import GraspPoses
from graspstudio.core.render.visual import object_T_gripper_arrays
from graspstudio.core.vocabulary import GRASP_OUTCOMES, MODES, OUTCOMES, Candidate, Mode, Outcome, TrialResult

OBJECT_COLOUR = (120, 170, 215)
"""The object mesh, in the static view and in a played trial."""
NOT_VALIDATED = "not_validated"
CATEGORIES: tuple[str, ...] = (NOT_VALIDATED, *OUTCOMES)
"""Marker categories, in the order the filters list them: not validated, then core's outcomes."""
LABELS: dict[str, str] = {name: name.replace("_", " ") for name in CATEGORIES}
"""What the GUI calls each category."""
COLOURS: dict[str, tuple[int, int, int]] = {
    # Saturated: the viewer's lighting washes colours out.
    NOT_VALIDATED: (120, 120, 120),  # grey
    Outcome.GOOD: (0, 150, 40),  # green
    Outcome.DISCOVERY: (20, 80, 225),  # blue
    Outcome.BAD: (240, 110, 0),  # orange
    Outcome.FALL: (210, 20, 20),  # red
    Outcome.NO_CONTACT: (125, 40, 190),  # purple
    Outcome.COLLISION: (125, 40, 190),  # purple
    Outcome.UNSTABLE: (30, 30, 30),  # near black
    Outcome.SQUEEZED_OUT: (125, 60, 20),  # brown: pushed out by the closing fingers
}
assert set(COLOURS) == set(CATEGORIES), "every outcome needs a marker colour"
_CODE = {name: code for code, name in enumerate(CATEGORIES)}
FAILURES: tuple[str, ...] = tuple(outcome for outcome in OUTCOMES if outcome not in GRASP_OUTCOMES)
"""The outcomes of a validated candidate that does not hold: drawn apart (their own opacity), as they are rare."""
_FAILURE_CODES = np.array([_CODE[name] for name in FAILURES], dtype=np.int8)
_PALETTE = np.array([COLOURS[name] for name in CATEGORIES], dtype=np.uint8)
MODE_FILTERS: tuple[str, ...] = ("all", *MODES)
COLOUR_BY = ("outcome", "robustness", "similarity")
"""Marker colouring: by outcome, by robustness or by similarity S to the ground truth (red 0 → green 1 in
steps of 1/RAMP_STEPS; grey where not measured or when there is no ground truth)."""
SELECTED_COLOUR = (0, 200, 230)
"""The selection highlight: a cyan that no outcome uses (nor the object's light blue, nor the ghost),
within what the viewer's tone mapping can show exactly (studio/unlit.py)."""
assert SELECTED_COLOUR not in COLOURS.values()
RAMP_STEPS = 20
"""The robustness/similarity ramp in steps of 1/20: markers are drawn one batch per colour."""
_ROBUST_LOW, _ROBUST_HIGH = np.array(COLOURS[Outcome.FALL], dtype=float), np.array(COLOURS[Outcome.GOOD], dtype=float)


def swatch(category: str) -> str:
    """A square in the category's marker colour, as inline HTML for the GUI's markdown."""
    r, g, b = COLOURS[category]
    return f'<span style="color:rgb({r},{g},{b})">&#9632;</span>'


def category_code(outcome: str | None) -> int:
    """Integer code of an outcome (None or an unknown outcome: not validated)."""
    return _CODE.get(outcome or NOT_VALIDATED, 0)


@dataclass(frozen=True)
class Filter:
    """Which candidates are shown: outcome categories, mode, minimum score.

    A minimum score above 0 hides candidates that have no score yet (not validated).
    """

    outcomes: frozenset[str] = frozenset(CATEGORIES)
    mode: str = "all"
    min_score: float = 0.0

    def __post_init__(self) -> None:
        unknown = set(self.outcomes) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown outcome categories {sorted(unknown)} (known: {', '.join(CATEGORIES)})")
        if self.mode not in MODE_FILTERS:
            raise ValueError(f"mode filter must be one of {MODE_FILTERS}, got {self.mode!r}")


@dataclass(eq=False)
class CandidateSet:
    """Candidates and what is known about them, as arrays (row = position in `candidates`)."""

    candidates: list[Candidate] = field(default_factory=list)
    results: list[TrialResult | None] = field(default_factory=list)
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """object_T_gripper positions (the gripper in the object frame = the studio's world frame)."""
    wxyzs: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    openings_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Opening at contact (NaN when the sampler gave none)."""
    inner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    codes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Score of each validated candidate (NaN when not validated)."""
    robustness: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Robustness (fraction of perturbed re-trials that held) of each grasp (NaN when not measured)."""
    similarity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Best similarity S of each candidate to the ground truth (NaN when there is none)."""
    row_of_id: dict[int, int] = field(default_factory=dict)

    @staticmethod
    def build(
        candidates: Sequence[Candidate], results: Iterable[TrialResult] = (), robustness: dict[int, float] | None = None
    ) -> "CandidateSet":
        """Arrays for `candidates`, with any results and robustness figures already known (by candidate id)."""
        candidates = list(candidates)
        positions, wxyzs = object_T_gripper_arrays([c.gripper_T_object for c in candidates])
        n = len(candidates)
        out = CandidateSet(
            candidates=candidates,
            results=[None] * n,
            positions=positions,
            wxyzs=wxyzs,
            openings_m=np.array([np.nan if c.opening_m is None else c.opening_m for c in candidates], dtype=float),
            inner=np.array([c.mode == Mode.INNER for c in candidates], dtype=bool),
            codes=np.zeros(n, dtype=np.int8),
            scores=np.full(n, np.nan),
            robustness=np.full(n, np.nan),
            similarity=np.full(n, np.nan),
            row_of_id={c.id: row for row, c in enumerate(candidates)},
        )
        for result in results:
            out.set_result(result)
        for candidate_id, value in (robustness or {}).items():
            if candidate_id in out.row_of_id:
                out.robustness[out.row_of_id[candidate_id]] = value
        return out

    def __len__(self) -> int:
        return len(self.candidates)

    def set_result(self, result: TrialResult) -> int | None:
        """Record a trial result; returns its row (None when the candidate is not in the set)."""
        row = self.row_of_id.get(result.candidate_id)
        if row is None:
            return None
        self.results[row] = result
        self.codes[row] = category_code(result.outcome)
        self.scores[row] = result.score
        return row

    def clear_results(self) -> None:
        """Forget every result (before validating again)."""
        self.results = [None] * len(self)
        self.codes[:] = 0
        self.scores[:] = np.nan

    def mask(self, flt: Filter) -> np.ndarray:
        """Boolean mask of the candidates the filter shows."""
        allowed = np.zeros(len(CATEGORIES), dtype=bool)
        allowed[[_CODE[name] for name in flt.outcomes]] = True
        keep = allowed[self.codes] if len(self) else np.zeros(0, dtype=bool)
        if flt.mode == Mode.OUTER:
            keep &= ~self.inner
        elif flt.mode == Mode.INNER:
            keep &= self.inner
        if flt.min_score > 0.0:
            with np.errstate(invalid="ignore"):
                keep &= self.scores >= flt.min_score
        return keep

    def rows(self, flt: Filter) -> np.ndarray:
        """Rows the filter shows, in candidate order."""
        return np.flatnonzero(self.mask(flt))

    def colours(self, rows: np.ndarray | None = None, *, by: str = "outcome") -> np.ndarray:
        """(k, 3) uint8 colours of `rows` (default: all), by outcome, robustness or similarity."""
        if by in ("robustness", "similarity"):
            values = getattr(self, by)
            values = values if rows is None else values[rows]
            known = np.isfinite(values)
            t = np.round(RAMP_STEPS * np.clip(np.nan_to_num(values), 0.0, 1.0))[:, None] / RAMP_STEPS
            blend = (_ROBUST_LOW + t * (_ROBUST_HIGH - _ROBUST_LOW)).astype(np.uint8)
            return np.where(known[:, None], blend, _PALETTE[category_code(NOT_VALIDATED)])
        codes = self.codes if rows is None else self.codes[rows]
        return _PALETTE[codes]

    def failed(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Whether each of `rows` (default: all) was validated and does not hold (one of FAILURES)."""
        codes = self.codes if rows is None else self.codes[rows]
        return np.isin(codes, _FAILURE_CODES)

    def grasp_poses(self, rows: np.ndarray | None = None) -> GraspPoses:
        """The candidates (of `rows`, default all) as core's similarity input (object_T_gripper)."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows, dtype=np.int64)
        ids = np.array([self.candidates[r].id for r in rows], dtype=int)
        return GraspPoses(self.positions[rows], self.wxyzs[rows], ids)

    def counts(self, rows: np.ndarray | None = None) -> dict[str, int]:
        """Number of candidates per category (of `rows`, default all)."""
        codes = self.codes if rows is None else self.codes[rows]
        tally = np.bincount(codes.astype(np.int64), minlength=len(CATEGORIES))
        return {name: int(tally[code]) for code, name in enumerate(CATEGORIES)}

    def outcome_counts(self) -> dict[str, int]:
        """Counts per trial outcome of the validated candidates (the keys of summary.json's outcomes)."""
        counts = self.counts()
        counts.pop(NOT_VALIDATED)
        return counts

    def instance_scales(self, rows: np.ndarray, reference_opening_m: float) -> np.ndarray:
        """(k, 3) per-instance scales: x stretches the marker (drawn at `reference_opening_m`) to each
        candidate's opening; candidates without one keep the reference."""
        openings = self.openings_m[rows]
        factor = np.where(np.isfinite(openings), np.maximum(openings, 0.004) / reference_opening_m, 1.0)
        scales = np.ones((len(rows), 3), dtype=np.float32)
        scales[:, 0] = factor
        return scales


def _mm(values: Iterable[float]) -> str:
    return ", ".join(f"{1e3 * v:.1f}" for v in values)


def describe_candidate(candidate: Candidate, result: TrialResult | None, robustness: float = float("nan")) -> str:
    """The details view of one candidate as markdown (pose, opening, outcome, scores, reason, robustness)."""
    pose = candidate.object_T_gripper
    lines = [
        f"**Candidate {candidate.id}** ({candidate.mode}{', ' + candidate.source if candidate.source else ''})",
        f"- object_T_gripper: pos [{_mm(pose.pos)}] mm, quat [{', '.join(f'{q:.4f}' for q in pose.quat)}]",
        f"- opening: {'-' if candidate.opening_m is None else f'{candidate.opening_m * 1e3:.1f} mm'}"
        + ("" if candidate.antipodal is None else f", antipodal {'yes' if candidate.antipodal else 'no'}"),
    ]
    if result is None:
        lines.append(f"- outcome: {swatch(NOT_VALIDATED)} {LABELS[NOT_VALIDATED]}")
    else:
        lines.append(
            f"- outcome: {swatch(result.outcome)} **{result.outcome}**, score {result.score:.3f} "
            f"(translation {result.translation_score:.3f}, rotation {result.rotation_score:.3f}; "
            f"second half {result.score_second_half:.3f})"
        )
        lines.append(
            f"- max drift {result.max_drift_m * 1e3:.1f} mm, lift {result.lift_m * 1e3:.1f} mm, "
            f"ended at {result.end_time_s:.2f} s"
        )
        lines.append(f"- reason: {result.reason}")
    if np.isfinite(robustness):
        lines.append(f"- robustness: {robustness:.2f} (fraction of perturbed re-trials that held)")
    return "\n".join(lines)
