"""A grasp's robustness figure (the fraction of its perturbed re-trials that held) and what is made from the
robustness stage's figures (core/run/robustness.py): the keys of a grasp's candidates.jsonl line, its grasps.xml
attributes, and summary.json's `robustness` and `disturbance` blocks.
"""

from __future__ import annotations

import dataclasses
import statistics
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Mapping

from graspstudio.core.config import RobustnessConfig
from graspstudio.core.run import adaptive
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, GRASP_OUTCOMES, TrialResult

if TYPE_CHECKING:
    from graspstudio.core.run.robustness import RobustnessStage

RECORD_KEYS = (
    "robustness",
    "robustness_trials",
    "robustness_outcomes",
    "robustness_low",
    "robustness_high",
    "robustness_verdict",
)
"""The keys a grasp's candidates.jsonl line gets."""
HISTOGRAM_BINS = 10


@dataclass(frozen=True)
class RobustnessFigure:
    """A grasp's robustness: the fraction of its K re-trials that were good or discovery."""

    robustness: float
    trials: int
    outcomes: tuple[str, ...]
    """Each re-trial's outcome, in trial order."""
    interval: tuple[float, float] | None = None
    """Adaptive only: the Wilson interval of the robustness, at the configured confidence."""
    verdict: str | None = None
    """Adaptive only: adaptive.ABOVE, BELOW or UNDECIDED against min_robustness."""

    @staticmethod
    def from_outcomes(outcomes: Iterable[str], config: RobustnessConfig | None = None) -> "RobustnessFigure":
        """The figure of these re-trial outcomes (with interval and verdict when `config` is adaptive)."""
        outcomes = tuple(outcomes)
        survived = sum(outcome in GRASP_OUTCOMES for outcome in outcomes)
        figure = RobustnessFigure(survived / len(outcomes) if outcomes else 0.0, len(outcomes), outcomes)
        if config is None or not config.adaptive:
            return figure
        return dataclasses.replace(
            figure,
            interval=adaptive.wilson_interval(survived, len(outcomes), config.confidence),
            verdict=adaptive.verdict(survived, len(outcomes), config) or adaptive.UNDECIDED,
        )

    def to_dict(self) -> dict[str, Any]:
        """The keys added to the grasp's candidates.jsonl line."""
        record: dict[str, Any] = {
            "robustness": self.robustness,
            "robustness_trials": self.trials,
            "robustness_outcomes": list(self.outcomes),
        }
        if self.interval is not None:
            record.update(robustness_low=self.interval[0], robustness_high=self.interval[1])
        if self.verdict is not None:
            record["robustness_verdict"] = self.verdict
        return record


def update_candidate_records(records: Iterable[dict[str, Any]], stage: RobustnessStage) -> list[dict[str, Any]]:
    """candidates.jsonl lines with the stage's figures put in (old robustness keys replaced), same order."""
    out = []
    for record in records:
        cid = record.get("id")
        if cid in stage.updated_ids:
            record = {k: v for k, v in record.items() if k not in RECORD_KEYS}
            record.update(stage.results[cid].to_dict())
            figure = stage.figures.get(cid)
            if figure is not None:
                record.update(figure.to_dict())
        out.append(record)
    return out


def grasp_attributes(result: TrialResult, figure: RobustnessFigure | None) -> dict[str, str]:
    """The extra grasps.xml attributes of a grasp (declared in grasps.xsd)."""
    extra: dict[str, str] = {}
    if figure is not None:
        extra["robustness"] = repr(float(figure.robustness))
        extra["robustness_trials"] = str(figure.trials)
        if figure.interval is not None:
            extra["robustness_low"] = repr(float(figure.interval[0]))
            extra["robustness_high"] = repr(float(figure.interval[1]))
        if figure.verdict is not None:
            extra["robustness_verdict"] = figure.verdict
    if result.disturbance_passed is not None:
        extra["disturbance_passed"] = "true" if result.disturbance_passed else "false"
        extra["disturbance_failed"] = " ".join(result.disturbance_failed or ())
    if result.load_margin_g is not None:
        extra["load_margin_g"] = repr(float(result.load_margin_g))
        extra["load_margin_by_direction_g"] = " ".join(
            f"{d}:{margin!r}"
            for d, margin in zip(DISTURB_DIRECTIONS, result.load_margin_by_direction_g or (), strict=True)
        )
    return extra


def robustness_summary(
    figures: Mapping[int, RobustnessFigure],
    config: RobustnessConfig,
    *,
    stage: RobustnessStage | None = None,
    grasps_written: int | None = None,
    validate_wall_s: float | None = None,
) -> dict[str, Any]:
    """summary.json's `robustness` block: settings, distribution over grasps, cost."""
    values = sorted(f.robustness for f in figures.values())
    counts = [0] * HISTOGRAM_BINS
    for value in values:
        counts[min(HISTOGRAM_BINS - 1, int(value * HISTOGRAM_BINS))] += 1
    block: dict[str, Any] = {
        "trials_per_grasp": config.trials,
        "pose_noise_m": config.pose_noise_m,
        "pose_noise_deg": config.pose_noise_deg,
        "param_noise_fraction": config.param_noise_fraction,
        "seed": config.seed,
        "grasps": len(values),
        "mean": statistics.fmean(values) if values else None,
        "median": statistics.median(values) if values else None,
        "min": values[0] if values else None,
        "histogram": {"bin_edges": [i / HISTOGRAM_BINS for i in range(HISTOGRAM_BINS + 1)], "counts": counts},
        "min_robustness": config.min_robustness,
        "at_least_min_robustness": sum(v >= config.min_robustness for v in values),
    }
    used = sum(f.trials for f in figures.values())
    if config.adaptive:
        block.update(
            adaptive=True,
            batch_trials=config.batch_trials,
            confidence=config.confidence,
            trials_used=used,
            mean_trials_used=used / len(values) if values else None,
            verdicts={v: sum(f.verdict == v for f in figures.values()) for v in adaptive.VERDICTS},
        )
    if grasps_written is not None:
        block["grasps_written"] = grasps_written
    if stage is not None:
        block["retrials_run"] = stage.retrials_run
        block["retrials_reused"] = stage.retrials_reused
        block["disturbance_reruns"] = stage.disturbance_run
        block["wall_s"] = stage.wall_s
        fresh = stage.retrials_run == used and stage.retrials_run > 0
        # Wall-time costs only mean something when this stage ran every re-trial itself (not resumed).
        block["time_per_grasp_s"] = stage.wall_s / len(values) if fresh else None
        block["cost_vs_validation"] = stage.wall_s / validate_wall_s if fresh and validate_wall_s else None
        block["time_per_retrial_s"] = stage.retrial_wall_s / used if used else None
        if config.adaptive:
            certified = block["verdicts"][adaptive.ABOVE]
            block["time_per_certified_grasp_s"] = stage.wall_s / certified if fresh and certified else None
    return block


def disturbance_summary(results: Iterable[TrialResult]) -> dict[str, Any] | None:
    """summary.json's `disturbance` block, or None when no trial ran the test."""
    tested = [r for r in results if r.disturbance_passed is not None]
    if not tested:
        return None
    return {
        "tested": len(tested),
        "passed": sum(r.disturbance_passed for r in tested),
        "failed_by_direction": {d: sum(d in (r.disturbance_failed or ()) for r in tested) for d in DISTURB_DIRECTIONS},
    }
