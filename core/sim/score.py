"""Score of a trial from the recorded object poses in the gripper frame, and the outcome (docs/design.md §6).

This is the `paper` protocol's rule: the score decides good / discovery / bad (`classify`). Its outcomes
are defined once, in `OUTCOME_RULES` (what `verdict.explain` shows under `paper`); the pre-checks shared
with the `default` protocol (no contact, collision) are rules.OUTCOME_RULES'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspstudio.core.config import ScoreConfig, TrialConfig
from graspstudio.core.sim import rules
from graspstudio.core.transforms import quat_angle
from graspstudio.core.vocabulary import SCORED_OUTCOMES, Outcome, TrialResult

OUTCOME_RULES: dict[str, str] = {
    Outcome.GOOD: "score ≥ τ_good {tau_good:.2f} over the record (two-finger contact to the end of the hold)",
    Outcome.DISCOVERY: (
        "score < τ_good {tau_good:.2f}, but the second half alone scores ≥ τ_discovery {tau_discovery:.2f}: "
        "the object moved, then settled (its settled pose is the grasp)"
    ),
    Outcome.BAD: "score < τ_good {tau_good:.2f} and second half < τ_discovery {tau_discovery:.2f}: it kept moving",
    Outcome.FALL: (
        "the object moved more than {trial_fall_distance_mm:.0f} mm in the gripper (trial.fall_distance_m, "
        "checked every tick by trial.step_trial)"
    ),
    Outcome.NO_CONTACT: rules.OUTCOME_RULES[Outcome.NO_CONTACT],
    Outcome.COLLISION: rules.OUTCOME_RULES[Outcome.COLLISION],
    Outcome.UNSTABLE: "MuJoCo flagged a bad qpos/qvel/qacc (numerical instability)",
    Outcome.SQUEEZED_OUT: "never under `paper`: a part the closing fingers push out ends no_contact or fall there",
}
"""The `paper` protocol's outcomes, one line each, against ScoreConfig fields (trial fields prefixed
`trial_`, metres also in mm; rules.display_values)."""
SCORE_RULE = (
    "score = w_t·max(0, 1 − v/v_max) + (1 − w_t)·max(0, 1 − ω/ω_max), "
    "w_t {weight_translation:.2f}, v_max {v_max_mm_s:.1f} mm/s, ω_max {omega_max_rad_s:.3f} rad/s"
)
"""What `score_motion` computes, with the config's weights and limits."""


def score_values(score: ScoreConfig, trial: TrialConfig) -> dict[str, Any]:
    """What OUTCOME_RULES, SCORE_RULE and disturbance.PAPER_PUSH_RULE are written against."""
    return {**rules.display_values(trial, prefix="trial_"), **rules.display_values(score)}


def definitions(score: ScoreConfig, trial: TrialConfig) -> tuple[tuple[str, str], ...]:
    """(outcome, one line defining it with the config's thresholds) for every outcome under `paper`."""
    values = score_values(score, trial)
    return tuple((str(o), OUTCOME_RULES[o].format_map(values)) for o in Outcome)


@dataclass(frozen=True)
class MotionScore:
    """Mean object speeds in the gripper frame and the resulting scores."""

    score: float
    translation_score: float
    rotation_score: float
    speed_m_s: float
    angular_speed_rad_s: float


def score_motion(times_s: np.ndarray, positions_m: np.ndarray, quats: np.ndarray, config: ScoreConfig) -> MotionScore:
    """S = w_t·max(0, 1 − v/v_max) + w_r·max(0, 1 − ω/ω_max) from records of the object in the gripper frame.

    v = Σ‖p_{i+1} − p_i‖ / (t_n − t_0) and ω = Σ angle(q_i, q_{i+1}) / (t_n − t_0): the mean of the
    per-record speeds when records are evenly spaced, and exact when the first interval is shorter.
    """
    times_s = np.asarray(times_s, dtype=float)
    positions_m = np.asarray(positions_m, dtype=float)
    quats = np.asarray(quats, dtype=float)
    duration = float(times_s[-1] - times_s[0]) if len(times_s) >= 2 else 0.0
    if duration <= 0.0:
        return MotionScore(0.0, 0.0, 0.0, float("nan"), float("nan"))
    speed = float(np.sum(np.linalg.norm(np.diff(positions_m, axis=0), axis=1)) / duration)
    angular_speed = float(np.sum(quat_angle(quats[:-1], quats[1:])) / duration)
    s_t = max(0.0, 1.0 - speed / config.v_max_m_s)
    s_r = max(0.0, 1.0 - angular_speed / config.omega_max_rad_s)
    w_t = config.weight_translation
    return MotionScore(w_t * s_t + (1.0 - w_t) * s_r, s_t, s_r, speed, angular_speed)


def classify(full: MotionScore, second_half: MotionScore, config: ScoreConfig) -> str:
    """`good` at score ≥ τ_good; else `discovery` if the second half alone settled (≥ τ_discovery); else `bad`."""
    if full.score >= config.tau_good:
        return Outcome.GOOD
    if second_half.score >= config.tau_discovery:
        return Outcome.DISCOVERY
    return Outcome.BAD


def explain_outcome(result: TrialResult, values: dict[str, Any]) -> tuple[str, list[str]]:
    """(headline, detail lines) of a `paper` result: the score against τ_good / τ_discovery and its parts
    against their limits, or the drift or placement that ended the trial (`values`: score_values)."""
    outcome = result.outcome
    lines: list[str] = []
    if outcome in SCORED_OUTCOMES:
        why, lines = _decisive(result, values)
    elif outcome == Outcome.FALL:
        why = f"{result.reason}; allowed {values['trial_fall_distance_mm']:.0f} mm (trial.fall_distance_m)"
    elif outcome == Outcome.COLLISION:
        why = f"{result.reason} (trial.max_initial_penetration_m)"
    else:
        why = result.reason
    return f"{outcome}: {why}", lines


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
