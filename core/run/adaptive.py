"""Adaptive robustness (`--robustness auto`): a grasp's re-trials stop as soon as the Wilson score interval
of its robustness lies wholly above or wholly below `min_robustness`.

Determinism: re-trial k of a grasp is seeded by (seed, candidate id, k) (retrials.py), and a grasp's
re-trials are run and judged in fixed batches (`batch_trials`): after each whole batch the interval of
the trials so far is computed and the grasp either stops or gets its next batch. Which re-trials a grasp
gets therefore depends on their outcomes only, never on the number of workers or the order they finish.
A grasp whose interval still straddles the threshold after `trials` re-trials (the cap) is `undecided`.
What the settings must satisfy (a threshold in (0, 1), a cap of at least one batch) is in config.CONFIG_RULES.
"""

from __future__ import annotations

import math
from statistics import NormalDist

from graspstudio.core.config import RobustnessConfig

ABOVE = "above"
"""The interval lies wholly above min_robustness: the grasp is certified robust."""
BELOW = "below"
"""The interval lies wholly below min_robustness."""
UNDECIDED = "undecided"
"""The cap was reached with the interval still containing min_robustness."""
VERDICTS = (ABOVE, BELOW, UNDECIDED)
AUTO_MAX_TRIALS = 32
"""The cap `--robustness auto` sets: a 95 % Wilson bound above 0.8 needs 16 clean re-trials, twice that
leaves room for a failure or two."""


def z_value(confidence: float) -> float:
    """The two-sided normal quantile of a confidence level (0.95 -> 1.96)."""
    return NormalDist().inv_cdf(0.5 + 0.5 * confidence)


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion; (0, 1) with no trials."""
    if trials <= 0:
        return 0.0, 1.0
    z = z_value(confidence)
    p = successes / trials
    z2n = z * z / trials
    centre = (p + 0.5 * z2n) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / trials + z2n / (4.0 * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


def verdict(successes: int, trials: int, config: RobustnessConfig) -> str | None:
    """ABOVE / BELOW once the interval clears `min_robustness`; UNDECIDED at the cap; None: go on."""
    low, high = wilson_interval(successes, trials, config.confidence)
    if low > config.min_robustness:
        return ABOVE
    if high < config.min_robustness:
        return BELOW
    return UNDECIDED if trials >= config.trials else None


def next_batch(trials_so_far: int, config: RobustnessConfig) -> range:
    """The re-trial indices of a grasp's next batch (never past the cap)."""
    return range(trials_so_far, min(config.trials, trials_so_far + config.batch_trials))
