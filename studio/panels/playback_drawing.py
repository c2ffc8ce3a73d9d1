"""The playback panel's drawing of a trial: each tick's body poses (atomically, inside `server.atomic()`),
the contact markers and force arrows when paused (studio/trialview.py draws them), the camera framing and
following, and at most 10 times a second the status, the scrubber, the plots, the actuator table; the
verdict in words (core's `explain`) when the trial ends; light rendering while playing.

`TrialDrawing` is a part of `PlaybackPanel` (panels/playback.py), which owns the widgets and the state
it reads."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser

from graspstudio.core.sim.explain import explain
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.trialtext import actuator_table, status_text, verdict_markdown
from graspstudio.studio.trialview import TrialView, camera_framing, root_pose

TEXT_INTERVAL_S = 0.1
"""The status, scrubber and plots follow a playing or scrubbed trial at most this often."""


class TrialDrawing:
    """Draws the loaded trial (and the compared one as a ghost) at a tick."""

    context: StudioContext
    player: TrialPlayer | None
    timeline: Timeline | None
    compare_timeline: Timeline | None
    batch_result: TrialResult | None
    last_result: TrialResult | None
    view_a: TrialView | None
    view_b: TrialView | None
    force_scale: float
    frames_sent: int
    plots: TrialPlots
    status: viser.GuiMarkdownHandle
    verdict: viser.GuiMarkdownHandle
    actuators: viser.GuiMarkdownHandle
    scrubber: viser.GuiSliderHandle
    plot_time: viser.GuiSliderHandle
    view: viser.GuiDropdownHandle
    follow: viser.GuiCheckboxHandle
    show_contacts: viser.GuiCheckboxHandle
    show_forces: viser.GuiCheckboxHandle
    show_normals: viser.GuiCheckboxHandle
    markers_while_playing: viser.GuiCheckboxHandle
    grid_while_playing: viser.GuiCheckboxHandle
    show_grid: Callable[[bool], None]
    _grid_shown: bool
    _last_text: float
    _text_timer: threading.Timer | None
    _slider_echo: bool
    _frame_lock: threading.Lock
    body_ids: np.ndarray
    """PlaybackPanel.body_ids."""

    def root_pose(self, timeline: Timeline, tick: int) -> np.ndarray:
        """viser_T_world, the pose of a trial's root node for the view at `tick` (4x4)."""
        scene = self.context.session.scene
        return root_pose(timeline, tick, str(self.view.value), self.context.object_bounds(), scene.g_ref_body)

    def frame_camera(self) -> None:
        """Point every tab's camera at the trial (the gripper and the object at the tick shown)."""
        if self.timeline is None or self.player is None:
            return
        tick = self.player.tick
        viser_T_world = self.root_pose(self.timeline, tick)
        points = self.timeline.xpos[tick, self.body_ids] @ viser_T_world[:3, :3].T + viser_T_world[:3, 3]
        camera = camera_framing(points, self.context.object_size())
        for client in self.context.server.get_clients().values():
            with client.atomic():
                client.camera.position = camera["position"]
                client.camera.look_at = camera["look_at"]
                client.camera.up_direction = camera["up"]

    def _redraw(self, *, frame: bool = False) -> None:
        if self.player is not None:
            self._on_frame(self.player.tick, force_text=True)
            if frame:
                self.frame_camera()

    def _on_frame(self, tick: int, *, force_text: bool = False) -> None:
        """Show one stored tick: every body's pose (atomically), the markers when paused, and at most 10 Hz
        the text, the scrubber and the plots."""
        timeline, player = self.timeline, self.player
        if timeline is None or self.view_a is None:
            return
        playing = player is not None and player.playing and not player.done
        markers = not playing or bool(self.markers_while_playing.value)
        grid = not playing or bool(self.grid_while_playing.value)
        if grid != self._grid_shown:  # a visibility change: no shader is recompiled
            self._grid_shown = grid
            self.show_grid(grid)
        with self._frame_lock:
            server = self.context.server
            with server.atomic():
                self.view_a.show(
                    timeline,
                    tick,
                    self.root_pose(timeline, tick),
                    contacts=markers and bool(self.show_contacts.value),
                    forces=markers and bool(self.show_forces.value),
                    normals=markers and bool(self.show_normals.value),
                    force_scale=self.force_scale,
                )
                other = self.compare_timeline
                if other is not None and self.view_b is not None:
                    k = min(tick, other.num_ticks)
                    self.view_b.show(other, k, self.root_pose(other, k), contacts=False, forces=False, normals=False)
            self.frames_sent += 1
            now = time.monotonic()
            if force_text or tick in (0, timeline.num_ticks) or now - self._last_text >= TEXT_INTERVAL_S:
                self._last_text = now
                self._update_text(timeline, tick)
            elif self._text_timer is None:
                # Rapid seeks (scrubbing, playing): the text and plots follow at most 10 times a second,
                # and the last tick shown always gets them.
                delay = TEXT_INTERVAL_S - (now - self._last_text)
                self._text_timer = threading.Timer(delay, self._trailing_text)
                self._text_timer.daemon = True
                self._text_timer.start()

    def _trailing_text(self) -> None:
        with self._frame_lock:
            self._text_timer = None
            timeline, player = self.timeline, self.player
            if timeline is None or player is None or player.timeline is not timeline:
                return
            self._last_text = time.monotonic()
            self._update_text(timeline, player.tick)

    def _set_slider(self, slider: viser.GuiSliderHandle, value: float) -> None:
        """Move a slider to the tick shown (the panel moving it, not the user: no seek)."""
        self._slider_echo = True
        try:
            slider.value = value
        finally:
            self._slider_echo = False

    def _update_text(self, timeline: Timeline, tick: int) -> None:
        self.status.content = status_text(timeline, tick)
        if int(self.scrubber.value) != tick:
            self._set_slider(self.scrubber, tick)
        player = self.player
        if player is None or not player.playing or player.done:
            # Plots and the actuator table follow the tick when paused or scrubbing; while playing, redrawing
            # three plots ten times a second costs a software-rendered tab most of its frames.
            timelines = [timeline] if self.compare_timeline is None else [timeline, self.compare_timeline]
            self.plots.update(timelines, tick)
            time_s = float(timeline.times_s[tick])
            if abs(float(self.plot_time.value) - time_s) > 0.5 * timeline.tick_s:  # the plots' time slider too
                self._set_slider(self.plot_time, time_s)
            self.actuators.content = actuator_table(timeline, self.context.session.scene.model, tick)
        if self.follow.value and self.view.value == "world":
            self._follow(timeline, tick)

    def _follow(self, timeline: Timeline, tick: int) -> None:
        viser_T_world = self.root_pose(timeline, tick)
        target = (
            viser_T_world[:3, :3] @ timeline.xpos[tick, self.context.session.scene.object_body] + viser_T_world[:3, 3]
        )
        for client in self.context.server.get_clients().values():
            offset = np.asarray(client.camera.position) - np.asarray(client.camera.look_at)
            with client.atomic():
                client.camera.look_at = tuple(map(float, target))
                client.camera.position = tuple(map(float, target + offset))

    def _on_done(self, result: TrialResult) -> None:
        self.last_result = result
        timeline = self.timeline
        verdict = explain(result, self.context.session.scene.config, timeline)
        played = timeline.result if timeline is not None else None
        text = verdict_markdown(result, verdict, self.batch_result, played=played)
        self.verdict.content = text
