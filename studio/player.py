"""Real-time playback of one trial: `core.sim.trial.step_trial` at wall-clock pace on a background thread.

There is no second physics loop: the player only decides *when* to call the trial's own stepping
function (one tick = `record_every_steps` physics steps), so the outcome is the batch's. After each
batch of ticks that became due it calls `on_frame(state)`, which streams the body poses.

If the machine falls behind (a slow frame), the player steps every tick that is due before the next
frame, so simulated time keeps pace with the wall clock (times `speed`) instead of drifting.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.trial import TrialState, start_trial, step_trial, trial_result

MIN_SPEED = 0.1
MAX_SPEED = 1.0

FrameCallback = Callable[[TrialState], None]


@dataclass
class PlaybackStats:
    """What one uninterrupted stretch of playing measured (for the benchmark)."""

    sim_s: float = 0.0
    """Simulated time advanced while playing."""
    wall_s: float = 0.0
    """Wall time it took."""
    frames: int = 0
    """Pose updates sent (calls of on_frame)."""
    ticks: int = 0
    speed: float = 1.0

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time, divided by the requested speed (1.0 = exactly on pace)."""
        return self.sim_s / self.wall_s / self.speed if self.wall_s > 0 else 0.0

    @property
    def updates_per_s(self) -> float:
        """Pose updates per second of wall time."""
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


class TrialPlayer:
    """Plays one candidate's trial; `play`, `pause`, `step`, `restart`, `speed` are thread-safe."""

    def __init__(
        self,
        scene: Scene,
        candidate: Candidate,
        *,
        on_frame: FrameCallback | None = None,
        on_done: Callable[[TrialResult], None] | None = None,
        speed: float = 1.0,
    ) -> None:
        self.scene = scene
        self.candidate = candidate
        self.on_frame = on_frame
        self.on_done = on_done
        self._speed = _clamp_speed(speed)
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._playing = False
        self._closed = False
        self._anchor_wall = 0.0
        self._anchor_sim = 0.0
        self.stats = PlaybackStats(speed=self._speed)
        """Stats of the current (or last) uninterrupted stretch of playing."""
        self.result: TrialResult | None = None
        self.state: TrialState = start_trial(scene, candidate)
        if self.state.done:  # decided by the pre-check (collision), before any step
            self.result = trial_result(self.state)
        self._thread = threading.Thread(target=self._run, name=f"trial-player-{candidate.id}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ controls

    @property
    def playing(self) -> bool:
        """Whether the trial is advancing by itself."""
        return self._playing

    @property
    def done(self) -> bool:
        """The trial has its outcome."""
        return self.state.done

    @property
    def speed(self) -> float:
        """Playback speed (0.1 to 1.0 times real time)."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        with self._lock:
            self._speed = _clamp_speed(value)
            self._reanchor()
            self.stats = PlaybackStats(speed=self._speed)

    def play(self) -> None:
        """Advance at wall-clock pace (times `speed`) until done or paused."""
        with self._lock:
            if self.state.done or self._playing:
                return
            self._playing = True
            self._reanchor()
            self.stats = PlaybackStats(speed=self._speed)
            self._wake.notify_all()

    def pause(self) -> None:
        """Stop advancing (the state is kept)."""
        with self._lock:
            self._playing = False
            self._wake.notify_all()

    def step(self) -> None:
        """Pause, then advance exactly one tick."""
        with self._lock:
            self._playing = False
            if self.state.done:
                return
            step_trial(self.state)
            self._after_ticks(1)

    def restart(self) -> None:
        """Back to the placement (paused)."""
        with self._lock:
            self._playing = False
            self.result = None
            self.state = start_trial(self.scene, self.candidate, data=self.state.data)
            if self.state.done:
                self.result = trial_result(self.state)
            self._emit_frame()
            self._wake.notify_all()

    def close(self) -> None:
        """Stop the background thread."""
        with self._lock:
            self._closed = True
            self._playing = False
            self._wake.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def wait_done(self, timeout: float | None = None) -> bool:
        """Block until the trial has its outcome (True) or the timeout passes (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.state.done:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    # ------------------------------------------------------------------ loop

    def _reanchor(self) -> None:
        self._anchor_wall = time.perf_counter()
        self._anchor_sim = self.state.time_s

    def _emit_frame(self) -> None:
        if self.on_frame is not None:
            self.on_frame(self.state)

    def _after_ticks(self, ticks: int) -> None:
        self._emit_frame()
        if self.state.done and self.result is None:
            self.result = trial_result(self.state)
            self._playing = False
            if self.on_done is not None:
                self.on_done(self.result)

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._closed and not self._playing:
                    self._wake.wait()
                if self._closed:
                    return
                now = time.perf_counter()
                state = self.state
                tick_s = state.schedule.tick_s
                due_sim = self._anchor_sim + (now - self._anchor_wall) * self._speed
                ticks = 0
                # Every tick whose end time has come (a tiny tolerance avoids a 1-tick stutter).
                while not state.done and state.time_s + tick_s <= due_sim + 1e-9:
                    step_trial(state)
                    ticks += 1
                if ticks:
                    self.stats.ticks += ticks
                    self.stats.frames += 1
                    self._after_ticks(ticks)
                    self.stats.sim_s = state.time_s - self._anchor_sim
                    self.stats.wall_s = time.perf_counter() - self._anchor_wall
                if not self._playing:
                    continue
                next_due = self._anchor_wall + (state.time_s + tick_s - self._anchor_sim) / self._speed
                delay = next_due - time.perf_counter()
                if delay > 0:
                    self._wake.wait(timeout=delay)


def _clamp_speed(value: float) -> float:
    return float(min(MAX_SPEED, max(MIN_SPEED, value)))
