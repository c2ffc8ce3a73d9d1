"""Playback of one trial's timeline: a cursor over its ticks, moved at wall-clock pace on a background thread.

The trial is computed once, by `core.sim.timeline.record_timeline` (the one stepping function, so the
result is the batch's); the player only decides *which* stored tick to show: `play` moves the cursor at
`speed` times real time, `seek`, `step(±n)`, `restart` and `jump_to_end` move it at once. After each
move it calls `on_frame(tick)`, which shows that tick's stored state. Nothing is simulated here.

A player can be limited to a span of the trial (`span=(first, last)`: one push alone): the cursor then
stays within it, playing stops at its last tick and "the start" and "the end" are the span's.

If a frame is slow, the cursor jumps to the tick that is due, so playback keeps pace with the wall
clock (times `speed`) instead of drifting.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import TrialResult

MIN_SPEED = 0.1
MAX_SPEED = 5.0

FrameCallback = Callable[[int], None]


@dataclass
class PlaybackStats:
    """What one uninterrupted stretch of playing measured (for the benchmark)."""

    sim_s: float = 0.0
    """Simulated time advanced while playing."""
    wall_s: float = 0.0
    """Wall time it took."""
    frames: int = 0
    """Frames shown (calls of on_frame)."""
    ticks: int = 0
    speed: float = 1.0

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time, divided by the requested speed (1.0 = exactly on pace)."""
        return self.sim_s / self.wall_s / self.speed if self.wall_s > 0 else 0.0

    @property
    def updates_per_s(self) -> float:
        """Frames shown per second of wall time."""
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


class TrialPlayer:
    """Plays one timeline; `play`, `pause`, `seek`, `step`, `restart`, `jump_to_end`, `speed` are thread-safe."""

    def __init__(
        self,
        timeline: Timeline,
        *,
        on_frame: FrameCallback | None = None,
        on_done: Callable[[TrialResult], None] | None = None,
        speed: float = 1.0,
        span: tuple[int, int] | None = None,
    ) -> None:
        self.timeline = timeline
        first, last = span if span is not None else (0, timeline.num_ticks)
        self.first_tick = int(min(max(first, 0), timeline.num_ticks))
        """The first tick the cursor may show (0 unless a span was given)."""
        self.last_tick = int(min(max(last, self.first_tick), timeline.num_ticks))
        self.candidate = timeline.candidate
        self.on_frame = on_frame
        self.on_done = on_done
        self._speed = _clamp_speed(speed)
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._playing = False
        self._closed = False
        self._tick = self.first_tick
        self._anchor_wall = 0.0
        self._anchor_tick = self.first_tick
        self.stats = PlaybackStats(speed=self._speed)
        """Stats of the current (or last) uninterrupted stretch of playing."""
        self._thread = threading.Thread(target=self._run, name=f"trial-player-{self.candidate.id}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ state

    @property
    def tick(self) -> int:
        """The tick shown now (0: placed; num_ticks: the end)."""
        return self._tick

    @property
    def end_tick(self) -> int:
        """The last tick (of the span)."""
        return self.last_tick

    @property
    def time_s(self) -> float:
        """Simulated time of the tick shown."""
        return float(self.timeline.times_s[self._tick])

    @property
    def done(self) -> bool:
        """The cursor is at the end of the trial."""
        return self._tick >= self.end_tick

    @property
    def result(self) -> TrialResult | None:
        """The trial's label once the cursor is at the end (None before): the result of the trial played, or
        when the timeline was labelled, the label a batch gives it (a v2 discovery re-validated)."""
        return self.timeline.labelled_result if self.done else None

    @property
    def is_span(self) -> bool:
        """Whether the player shows a part of the trial only."""
        return self.first_tick > 0 or self.last_tick < self.timeline.num_ticks

    @property
    def playing(self) -> bool:
        """Whether the cursor is moving by itself."""
        return self._playing

    @property
    def speed(self) -> float:
        """Playback speed (0.1 to 5 times real time)."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        with self._lock:
            self._speed = _clamp_speed(value)
            self._reanchor()
            self.stats = PlaybackStats(speed=self._speed)

    # ------------------------------------------------------------------ controls

    def play(self) -> None:
        """Move the cursor at wall-clock pace (times `speed`) until the end or a pause; from the start
        when it is at the end."""
        with self._lock:
            if self._playing or self.end_tick == self.first_tick:
                return
            if self.done:
                self._show(self.first_tick)
            self._playing = True
            self._reanchor()
            self.stats = PlaybackStats(speed=self._speed)
            self._wake.notify_all()

    def pause(self) -> None:
        """Stop moving (the cursor stays)."""
        with self._lock:
            self._playing = False
            self._wake.notify_all()

    def seek(self, tick: int) -> None:
        """Show tick `tick` (clamped to the trial); playing goes on from there."""
        with self._lock:
            self._show(int(min(max(tick, self.first_tick), self.end_tick)))
            self._reanchor()

    def step(self, ticks: int = 1) -> None:
        """Pause, then move `ticks` ticks (negative: back)."""
        with self._lock:
            self._playing = False
            self.seek(self._tick + int(ticks))

    def restart(self) -> None:
        """Back to the placement, or the span's first tick (paused)."""
        with self._lock:
            self._playing = False
            self._show(self.first_tick)
            self._wake.notify_all()

    def jump_to_end(self) -> None:
        """To the last tick (paused)."""
        with self._lock:
            self._playing = False
            self._show(self.end_tick)

    def close(self) -> None:
        """Stop the background thread."""
        with self._lock:
            self._closed = True
            self._playing = False
            self._wake.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def wait_done(self, timeout: float | None = None) -> bool:
        """Block until the cursor reaches the end (True) or the timeout passes (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.done:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    # ------------------------------------------------------------------ loop

    def _reanchor(self) -> None:
        self._anchor_wall = time.perf_counter()
        self._anchor_tick = self._tick

    def _show(self, tick: int) -> None:
        was_done = self.done
        self._tick = tick
        if self.on_frame is not None:
            self.on_frame(tick)
        if self.done and not was_done:
            self._playing = False
            if self.on_done is not None:
                self.on_done(self.timeline.labelled_result)

    def _run(self) -> None:
        times = self.timeline.times_s
        while True:
            with self._lock:
                while not self._closed and not self._playing:
                    self._wake.wait()
                if self._closed:
                    return
                now = time.perf_counter()
                due_sim = times[self._anchor_tick] + (now - self._anchor_wall) * self._speed
                due = min(self.end_tick, int(self.timeline.tick_at(due_sim)))
                if due > self._tick:
                    self.stats.ticks += due - self._tick
                    self.stats.frames += 1
                    self._show(due)
                    self.stats.sim_s = float(times[self._tick] - times[self._anchor_tick])
                    self.stats.wall_s = time.perf_counter() - self._anchor_wall
                if not self._playing:
                    continue
                if self._tick >= self.end_tick:
                    self._playing = False
                    continue
                next_due = self._anchor_wall + (times[self._tick + 1] - times[self._anchor_tick]) / self._speed
                delay = next_due - time.perf_counter()
                if delay > 0:
                    self._wake.wait(timeout=delay)


def _clamp_speed(value: float) -> float:
    return float(min(MAX_SPEED, max(MIN_SPEED, value)))
