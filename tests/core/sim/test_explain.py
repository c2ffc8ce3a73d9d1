"""The verdict in words: under the default protocol core's structured verdict (the v2 rule, its value and
bound), under `paper` the score rule; thresholds and outcome definitions from the config."""

from __future__ import annotations

import dataclasses

import pytest
from helpers import UNSETTLED_DISCOVERY, bar_candidate

from graspstudio.core.config import Config
from graspstudio.core.formats.tables import load_config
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
    assert (
        dict(verdict.definitions)["bad"]
        == dict(rules.definitions(bar_scene.config.rules, bar_scene.config.trial))["bad"]
    )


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


def test_a_failed_load_test_names_the_push_directions_and_their_margins(bar_object):
    # The 24 g bar holds about 120 g (2 · 20 N · 0.71 of friction): asked to hold 200 g, it fails every push.
    config = load_config(None, ["trial.load_ramp_max_g=300", "rules.min_load_margin_g=200"])
    scene = build_scene(bar_object, ParallelJawGripper(), config)
    result = label_candidate(scene, CENTRED)
    assert result.verdict.rule in (Rule.PUSH, Rule.PUSH_ROTATION) and result.disturbance_failed
    assert result.verdict.value == pytest.approx(result.load_margin_g) and result.verdict.bound == 200.0
    verdict = explain(result, config)
    assert verdict.headline.startswith("bad: a push ")
    assert f"{result.load_margin_g:.2f} g (bound 200.00 g)" in verdict.headline
    assert result.verdict.detail in verdict.headline and "rules.min_load_margin_g" in verdict.headline
    text = verdict.text()
    for direction in result.disturbance_failed:
        assert direction in result.verdict.detail
    assert (
        f"load test failed ({', '.join(result.disturbance_failed)}): load margin {result.load_margin_g:.2f} g" in text
    )
    assert "each of the six pushes ramps from 0 to 300 × m·g over 0.3 s" in text and "fails below 200 g" in text


def test_a_discovery_whose_settled_pose_fails_names_the_rerun(unsettled_scene):
    first = run_trial(unsettled_scene, UNSETTLED_DISCOVERY)
    assert first.outcome == "discovery"
    result = label_candidate(unsettled_scene, UNSETTLED_DISCOVERY)
    assert result.outcome == "bad" and result.verdict.rule == Rule.SETTLED_POSE
    verdict = explain(result, unsettled_scene.config)
    assert verdict.headline.startswith("bad: did not settle into a stable grasp: its settled pose re-ran as ")
    assert f"re-ran as {result.revalidation_outcome} (" in verdict.headline
    assert f"its settled pose, re-run as a candidate: {result.revalidation_outcome}" in verdict.text()
