"""graspstudio.studio.rule_values: every rule a result was judged by, its value beside its bound (read
from core's Rule table and the config), for the compare table and the plots' bound lines."""

from __future__ import annotations

import math

import pytest
from helpers import bar_candidate

from graspstudio.core.config import Config
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.trial import run_trial
from graspstudio.studio.rule_values import JUDGED, rule_bound, rule_values


def test_a_bound_is_read_from_the_config_field_its_rule_names_in_the_unit_verdicts_store():
    config = Config()
    assert rule_bound(Rule.PAD_ENGAGEMENT, config) == (config.rules.min_pad_margin_m, True)  # at least
    bound, lower = rule_bound(Rule.ROTATION, config)
    assert bound == pytest.approx(math.radians(config.rules.max_rotation_deg)) and not lower  # at most, in rad
    bound, lower = rule_bound(Rule.LIFT, config)  # a fraction of the lift height
    assert bound == pytest.approx(config.rules.min_lift_fraction * config.trial.lift_height_m) and lower
    assert rule_bound(Rule.GOOD, config) == (None, False)


def test_a_pad_engagement_failure_shows_its_margin_broken_and_deciding_beside_the_other_rules(bar_scene):
    config = bar_scene.config
    result = run_trial(bar_scene, bar_candidate([0.0, 0.0395, -0.015]))  # the pads on the bar's end
    values = {v.rule: v for v in rule_values(result, config)}
    assert list(values) == list(JUDGED)
    pad = values[Rule.PAD_ENGAGEMENT]
    assert pad.decided and pad.broken and pad.value == pytest.approx(result.pad_margin_m)
    assert pad.shown("bound") == "1.50 mm"
    assert [rule for rule, v in values.items() if v.decided] == [Rule.PAD_ENGAGEMENT]
    # The numbers that split it from a good grasp are there, judged against their bounds.
    for rule in (Rule.ROTATION, Rule.SLIP):
        assert values[rule].value is not None and values[rule].broken is False
