"""The verdict in words: the rule and the number that decided the outcome, thresholds from the config."""

from __future__ import annotations

import dataclasses

from helpers import bar_candidate

from graspstudio.core.config import Config
from graspstudio.core.sim.timeline import record_timeline
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.sim.verdict import explain
from graspstudio.core.vocabulary import OUTCOMES

EDGE_2MM = bar_candidate([0.0, 0.038, 0.008])  # a corner sliver: the bar keeps turning (bad)


def test_a_bad_trial_names_the_rule_and_the_number_that_failed_it(bar_scene):
    timeline = record_timeline(bar_scene, EDGE_2MM)
    result = timeline.result
    assert result.outcome == "bad"
    verdict = explain(result, bar_scene.config, timeline)
    assert verdict.headline.startswith("bad: ")
    assert f"score {result.score:.3f} < τ_good {bar_scene.config.score.tau_good:.2f}" in verdict.headline
    assert f"second half {result.score_second_half:.3f} < τ_discovery" in verdict.headline
    text = verdict.text()
    assert f"{1e3 * result.speed_m_s:.2f} mm/s" in text and f"{result.angular_speed_rad_s:.3f} rad/s" in text
    assert "largest event: rotation" in text
    assert [o for o, _ in verdict.definitions] == list(OUTCOMES)


def test_the_thresholds_are_the_configs(bar_scene):
    result = run_trial(bar_scene, EDGE_2MM)
    config = Config()
    config = dataclasses.replace(config, score=dataclasses.replace(config.score, tau_good=0.33))
    verdict = explain(result, config)
    assert "τ_good 0.33" in verdict.headline
    assert "τ_good 0.80" not in verdict.text()


def test_a_failed_load_test_names_the_push_directions(bar_scene):
    result = run_trial(bar_scene, bar_candidate([0.0, 0.0, -0.015]))
    failed = dataclasses.replace(
        result, disturbance_passed=False, disturbance_failed=("+z",), disturbance_drift_m=(0, 0, 0, 0, 0.05, 0)
    )
    text = explain(failed, bar_scene.config).text()
    assert "load test failed: pushes +z (50 mm)" in text
    assert f"{bar_scene.config.trial.fall_distance_m * 1e3:.0f} mm" in text
