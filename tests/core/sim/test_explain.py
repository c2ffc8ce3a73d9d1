"""The verdict in words: under the default protocol core's structured verdict (the v2 rule, its value and
bound), under `paper` the score rule; thresholds and outcome definitions from the config."""

from __future__ import annotations

import dataclasses
import math

from helpers import UNSETTLED_DISCOVERY, bar_candidate

from graspstudio.core.config import Config, TrialConfig
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.sim import rules
from graspstudio.core.sim.explain import explain
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.timeline import record_timeline
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import OUTCOMES

EDGE_2MM = bar_candidate([0.0, 0.038, 0.008])  # a corner sliver: bad (pads not engaged; paper: keeps turning)
CENTRED = bar_candidate([0.0, 0.0, -0.015])


def test_a_bad_trial_names_the_v2_rule_and_the_number_that_failed_it(bar_scene):
    timeline = record_timeline(bar_scene, EDGE_2MM)
    result = timeline.result
    assert result.outcome == "bad" and result.verdict.rule == Rule.PAD_ENGAGEMENT
    verdict = explain(result, bar_scene.config, timeline)
    margin_mm, bound_mm = 1e3 * result.verdict.value, 1e3 * bar_scene.config.rules.min_pad_margin_m
    assert verdict.headline.startswith("bad: contact too close to the pad edge: ")
    assert f"{margin_mm:.2f} mm (bound {bound_mm:.2f} mm)" in verdict.headline
    assert "rule pad_engagement, rules.min_pad_margin_m" in verdict.headline
    assert "τ_good" not in verdict.headline  # the score is reported, not what decided
    assert "; largest event " in verdict.headline
    text = verdict.text()
    assert f"pad engagement margin {margin_mm:.2f} mm (rules.min_pad_margin_m {bound_mm:.2f} mm)" in text
    assert "largest event: rotation" in text
    assert [o for o, _ in verdict.definitions] == list(OUTCOMES)
    assert dict(verdict.definitions)["bad"] == rules.OUTCOME_RULES["bad"]


def test_under_paper_a_bad_trial_names_the_score_rule(paper_bar_scene):
    timeline = record_timeline(paper_bar_scene, EDGE_2MM)
    result = timeline.result
    assert result.outcome == "bad" and result.verdict is None
    verdict = explain(result, paper_bar_scene.config, timeline)
    assert verdict.headline.startswith("bad: ")
    assert f"score {result.score:.3f} < τ_good {paper_bar_scene.config.score.tau_good:.2f}" in verdict.headline
    assert f"second half {result.score_second_half:.3f} < τ_discovery" in verdict.headline
    text = verdict.text()
    assert f"{1e3 * result.speed_m_s:.2f} mm/s" in text and f"{result.angular_speed_rad_s:.3f} rad/s" in text
    assert "τ_good 0.80 over the record" in dict(verdict.definitions)["good"]


def test_the_thresholds_and_definitions_are_the_configs(bar_scene, paper_bar_scene):
    result = run_trial(bar_scene, EDGE_2MM)
    config = Config()
    config = dataclasses.replace(config, rules=dataclasses.replace(config.rules, max_rotation_deg=7.5))
    verdict = explain(result, config)
    assert "turned ≤ 7.5°" in dict(verdict.definitions)["good"]
    assert "rules.max_rotation_deg 7.5°" in verdict.text() and "5.0°)" not in verdict.text()
    paper = paper_bar_scene.config
    paper = dataclasses.replace(paper, score=dataclasses.replace(paper.score, tau_good=0.33))
    verdict = explain(run_trial(paper_bar_scene, EDGE_2MM), paper)
    assert "τ_good 0.33" in verdict.headline and "τ_good 0.80" not in verdict.text()


def test_a_failed_load_test_names_the_push_directions(bar_object):
    config = Config().replace(trial=TrialConfig(disturb_force_mg=200.0))  # tears the 24 g bar out
    scene = build_scene(bar_object, ParallelJawGripper(), config)
    result = label_candidate(scene, CENTRED)
    assert result.verdict.rule == Rule.PUSH and result.disturbance_failed
    verdict = explain(result, config)
    assert verdict.headline.startswith("bad: failed pushes, drift ")
    assert result.verdict.detail in verdict.headline and "rules.push_max_drift_m" in verdict.headline
    text = verdict.text()
    for direction in result.disturbance_failed:
        assert direction in result.verdict.detail
    first = result.disturbance_failed[0]
    drift = result.disturbance_drift_m[("+x", "-x", "+y", "-y", "+z", "-z").index(first)]
    shown = "blew up" if not math.isfinite(drift) else f"{1e3 * drift:.0f} mm"
    assert f"load test failed: pushes {first} ({shown}" in text
    assert "a push of 200 × m·g for 0.3 s fails above 5 mm of drift" in text


def test_a_discovery_whose_settled_pose_fails_names_the_rerun(heavy_bar_scene):
    first = run_trial(heavy_bar_scene, UNSETTLED_DISCOVERY)
    assert first.outcome == "discovery"
    result = label_candidate(heavy_bar_scene, UNSETTLED_DISCOVERY)
    assert result.outcome == "bad" and result.verdict.rule == Rule.SETTLED_POSE
    verdict = explain(result, heavy_bar_scene.config)
    assert verdict.headline.startswith("bad: did not settle into a stable grasp: its settled pose re-ran as ")
    assert f"re-ran as {result.revalidation_outcome} (" in verdict.headline
    assert f"its settled pose, re-run as a candidate: {result.revalidation_outcome}" in verdict.text()
