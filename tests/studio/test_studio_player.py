"""graspstudio.studio.player: playback of a recorded timeline (the trial computed once through
core.sim.trial.step_trial) ends with the batch's result; seek, step back and forth, speeds 0.1x-5x
(its pace is measured by `graspstudio bench`, not asserted here)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers import bar_candidate, trial_fields

from graspstudio.core.sim.timeline import record_timeline
from graspstudio.core.sim.trial import run_trial
from graspstudio.studio.player import TrialPlayer


def _same(a, b) -> bool:
    return trial_fields(a.to_dict()) == trial_fields(b.to_dict())


def test_playback_matches_the_batch(bar_scene):
    candidate = bar_candidate([0.0, 0.0, -0.015])
    frames = []
    player = TrialPlayer(record_timeline(bar_scene, candidate), on_frame=frames.append, speed=5.0)
    try:
        player.play()
        assert player.wait_done(timeout=15.0)
        assert player.result is not None and _same(player.result, run_trial(bar_scene, candidate))
        # The whole trial: to the end of the hold (2.7 s), then (default protocol) the six 0.3 s pushes.
        end_s = float(player.timeline.times_s[player.end_tick])
        assert frames[-1] == player.end_tick and frames == sorted(frames) and end_s > 2.7
        assert player.stats.frames == len(frames) and player.stats.sim_s == pytest.approx(end_s, abs=1e-6)
    finally:
        player.close()


def test_pause_step_back_and_forth_seek_restart_and_speed(bar_scene):
    player = TrialPlayer(record_timeline(bar_scene, bar_candidate([0.0, 0.0, -0.015])), speed=20.0)
    try:
        assert player.speed == 5.0  # clamped to 0.1..5
        player.speed = 0.01
        assert player.speed == 0.1
        assert player.time_s == 0.0 and not player.playing
        player.step()
        player.step()
        assert player.tick == 2 and player.time_s == pytest.approx(0.04)
        player.step(-1)
        assert player.tick == 1
        player.seek(100)
        assert player.tick == 100 and player.result is None
        player.jump_to_end()
        assert player.done and player.result is not None
        while player.tick > 0:  # stepping back from the end reaches tick 0
            player.step(-1)
        player.step(-1)
        assert player.tick == 0
        player.speed = 0.5
        player.play()
        assert player.playing and player.stats.speed == 0.5
        deadline = time.monotonic() + 5.0
        while player.time_s <= 0.04 and time.monotonic() < deadline:
            time.sleep(0.01)
        player.pause()
        t = player.time_s
        assert t > 0.04 and not player.playing  # it advanced while playing
        time.sleep(0.1)
        assert player.time_s == t  # paused
        player.restart()
        assert player.tick == 0 and player.result is None
    finally:
        player.close()


def test_a_collision_is_decided_before_any_step(bar_scene):
    timeline = record_timeline(bar_scene, bar_candidate([0.0425, 0.0, -0.015]))
    player = TrialPlayer(timeline)
    try:
        assert player.done and player.result.outcome == "collision" and timeline.num_ticks == 0
        player.play()  # nothing to play
        assert not player.playing
        assert np.array_equal(timeline.xpos[0], timeline.xpos[-1])
    finally:
        player.close()


def test_a_push_played_alone_stays_within_its_ticks(bar_scene):
    from graspstudio.studio.trials import TrialSource

    candidate = bar_candidate([0.0, 0.0, -0.015])
    timeline = record_timeline(bar_scene, candidate)
    span = TrialSource(label="push +x", candidate=candidate, disturb=True, push="+x").span(timeline)
    assert span is not None and all(timeline.push[k] == 0 for k in range(span[0], span[1] + 1))
    frames = []
    player = TrialPlayer(timeline, on_frame=frames.append, speed=5.0, span=span)
    try:
        assert player.tick == span[0] and player.end_tick == span[1] and player.is_span
        player.seek(0)
        assert player.tick == span[0]  # no earlier than the push's first tick
        player.seek(timeline.num_ticks)
        assert player.tick == span[1]  # no later than its last
        player.restart()
        assert player.tick == span[0]
        player.play()
        assert player.wait_done(timeout=15.0)
        assert frames[-1] == span[1] and min(frames) >= span[0]
    finally:
        player.close()
