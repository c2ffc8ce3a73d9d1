"""graspstudio.studio.trials: where a trial's label was decided (the moment "Seek to the deciding moment"
goes to), from the verdict core's rules wrote."""

from __future__ import annotations

from helpers import bar_candidate

from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.timeline import record_timeline
from graspstudio.studio.trials import deciding_moment


def test_the_deciding_moment_of_a_pad_engagement_failure_is_the_verdicts_time_and_phase(bar_scene):
    timeline = record_timeline(bar_scene, bar_candidate([0.0, 0.0395, -0.015]))  # the pads on the bar's end
    verdict = timeline.labelled_result.verdict
    assert verdict.rule == Rule.PAD_ENGAGEMENT
    tick, rule, phase = deciding_moment(timeline)
    assert rule == Rule.PAD_ENGAGEMENT and phase == verdict.phase == "hold"
    assert abs(timeline.times_s[tick] - verdict.time_s) <= 0.5 * timeline.tick_s
    # Within a span (a push alone) the moment is clamped to it.
    assert deciding_moment(timeline, (0, tick - 10))[0] == tick - 10


def test_a_good_trial_seeks_to_the_end_of_the_hold_where_its_rules_were_judged(bar_scene):
    timeline = record_timeline(bar_scene, bar_candidate([0.0, 0.0, -0.015]))
    verdict = timeline.labelled_result.verdict
    tick, rule, phase = deciding_moment(timeline)
    assert rule == Rule.GOOD and phase == "hold"
    assert tick == timeline.tick_at(verdict.time_s) == max(k for k, p in enumerate(timeline.phases) if p == "hold")
