"""graspstudio.studio.player: real-time playback through core.sim.trial.step_trial gives the batch's result
(its pace is measured by `graspstudio bench`, not asserted here)."""

from __future__ import annotations

import time

import pytest
from helpers import bar_candidate

from graspstudio.core.sim.trial import run_trial
from graspstudio.studio.player import TrialPlayer


def _same(a, b) -> bool:
    strip = lambda r: {k: v for k, v in r.to_dict().items() if k != "wall_time_s"}  # noqa: E731
    return strip(a) == strip(b)


def test_real_time_playback_matches_the_batch(bar_scene):
    candidate = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0)  # discovery: the bar turns
    frames = []
    player = TrialPlayer(bar_scene, candidate, on_frame=lambda state: frames.append(state.time_s), speed=1.0)
    try:
        player.play()
        assert player.wait_done(timeout=15.0)
        time.sleep(0.05)
        assert _same(player.result, run_trial(bar_scene, candidate))
        # The whole trial: to the end of the hold (2.7 s), then the default protocol's six 0.3 s pushes.
        schedule = player.state.schedule
        end_s = schedule.disturb_end * schedule.tick_s
        assert frames == sorted(frames) and frames[-1] == pytest.approx(end_s, abs=1e-6)
        assert player.stats.frames == len(frames) and player.stats.sim_s == pytest.approx(end_s, abs=1e-6)
    finally:
        player.close()


def test_pause_step_restart_and_speed(bar_scene):
    candidate = bar_candidate([0.0, 0.0, -0.015])
    player = TrialPlayer(bar_scene, candidate, speed=5.0)
    try:
        assert player.speed == 1.0  # clamped to 0.1..1
        player.speed = 0.01
        assert player.speed == 0.1
        assert player.state.time_s == 0.0 and not player.playing
        player.step()
        player.step()
        assert player.state.tick == 2 and player.state.time_s == pytest.approx(0.04)
        player.speed = 0.5
        player.play()
        assert player.playing and player.stats.speed == 0.5
        deadline = time.monotonic() + 10.0
        while player.state.time_s <= 0.04 and time.monotonic() < deadline:
            time.sleep(0.01)
        player.pause()
        t = player.state.time_s
        assert t > 0.04 and not player.playing  # it advanced while playing
        time.sleep(0.1)
        assert player.state.time_s == t  # paused
        player.restart()
        assert player.state.time_s == 0.0 and player.state.tick == 0 and player.result is None
    finally:
        player.close()


def test_a_collision_is_decided_before_any_step(bar_scene):
    player = TrialPlayer(bar_scene, bar_candidate([0.0425, 0.0, -0.015]))
    try:
        assert player.done and player.result.outcome == "collision"
        player.play()  # nothing to play
        assert not player.playing
    finally:
        player.close()
