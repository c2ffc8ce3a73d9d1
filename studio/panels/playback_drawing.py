"""The playback panel's drawing of a trial: the trial views (the trial, and the compared one as a ghost),
each tick's body poses and markers (studio/trialview.py draws them: contacts, force arrows with the scale
stated, normals, the push while one acts, the pad view), X-ray, the camera framing and following, the
floor grid while playing, and at most 10 times a second the status and the tick slider; the plots once
per trial; light rendering while playing.

Frames go through the frame pacer (studio/pacing.py): a frame is sent when every open tab has drawn the
last one, and frames that would pile up meanwhile are dropped for the newest.

`TrialDrawing` is a part of `PlaybackPanel` (panels/playback.py): it owns the views, the pacer and the View
and "Actuators and joints" folders, reads the loaded trial (and the compared one) from the panel, and is
handed the status line, the tick slider and the plots, which sit among the panel's controls."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser

from graspstudio.core.sim.timeline import Timeline, force_scale_m_per_n
from graspstudio.studio.context import StudioContext
from graspstudio.studio.pacing import FramePacer
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.trialtext import actuator_table, status_text
from graspstudio.studio.trialview import VIEWS, TrialView, camera_framing, root_pose

SIM = "/sim"
GHOST = "/sim_b"
GHOST_OPACITY = 0.35
TEXT_INTERVAL_S = 0.1
"""The status and the tick slider follow a playing or scrubbed trial at most this often."""


class TrialDrawing:
    """Draws the loaded trial (`view_a`) and the compared one as a ghost (`view_b`) at a tick.

    `timeline()` and `player()` are the panel's loaded trial and its player, `compared()` the trial
    compared with it (None: none); `show_grid(visible)` shows or hides the app's floor grid;
    `on_text()` runs with every text update (the panel's transport follows the player's state).
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        timeline: Callable[[], Timeline | None],
        player: Callable[[], TrialPlayer | None],
        compared: Callable[[], Timeline | None],
        status: viser.GuiMarkdownHandle,
        scrubber: viser.GuiSliderHandle,
        plots: TrialPlots,
        show_grid: Callable[[bool], None],
        on_text: Callable[[], None] = lambda: None,
    ) -> None:
        self.context = context
        self.timeline = timeline
        self.player = player
        self.compared = compared
        self.status = status
        self.scrubber = scrubber
        self.plots = plots
        self.show_grid = show_grid
        self.on_text = on_text
        self.view_a: TrialView | None = None
        self.view_b: TrialView | None = None
        self.force_scale = 0.0
        self.force_reference_n = 0.0
        self.frames_sent = 0
        self.pad_text = ""
        """What the pad view's label says (the pad engagement margin and its bound, from the result)."""
        self.pacer = FramePacer(context.server)
        self._grid_shown = True
        self._last_text = 0.0
        self._text_timer: threading.Timer | None = None
        self._slider_echo = False
        self._frame_lock = threading.Lock()
        gui = context.server.gui
        with gui.add_folder("View"):
            self.view = gui.add_dropdown(
                "View",
                VIEWS,
                initial_value="gripper",
                hint="gripper: the gripper stays at the candidate's pose; world: as simulated",
            )
            self.view.on_update(lambda _: self.redraw(frame=True))
            self.follow = gui.add_checkbox(
                "Follow object", False, hint="world view: the camera keeps the object in view"
            )
            self.xray = gui.add_checkbox(
                "X-ray",
                True,
                hint="the fingers and the part translucent, so the contacts and forces show through them",
            )
            self.show_contacts = gui.add_checkbox("Show contacts", True, hint="red: where the fingers touch the part")
            self.show_forces = gui.add_checkbox("Force arrows", True)
            self.show_normals = gui.add_checkbox(
                "Contact normals", False, hint="green; off by default: a contact's force arrow lies along its normal"
            )
            self.show_pads = gui.add_checkbox(
                "Pad region",
                False,
                hint="each pad face (yellow), the pad engagement bound inside it (red), the finger's contact "
                "centre and its distance to the nearest edge",
            )
            self.markers_while_playing = gui.add_checkbox(
                "Markers while playing",
                True,
                hint="off: contacts, forces and the push are drawn only when paused (fewer bytes per frame)",
            )
            self.grid_while_playing = gui.add_checkbox(
                "Grid while playing",
                False,
                hint="off: the floor grid is hidden while a trial plays (its shader costs software WebGL a third "
                "of its frames)",
            )
            self.full_lighting = gui.add_checkbox(
                "Shadows and environment light",
                False,
                hint="off: one shadowless light (software WebGL draws several times more frames); a change takes "
                "seconds there",
            )
            self.full_lighting.on_update(lambda _: self.context.configure_lighting(full=self.full_lighting.value))
            for handle in (self.xray, self.show_contacts, self.show_forces, self.show_normals, self.show_pads):
                handle.on_update(lambda _: self.redraw())
            self.force_text = gui.add_markdown("")
            self.frame_button = gui.add_button("Frame the trial", icon=viser.Icon.FOCUS_2)
            self.frame_button.on_click(lambda _: self.frame_camera())
        with gui.add_folder("Actuators and joints", expand_by_default=False):
            self.actuators = gui.add_markdown("")

    # ------------------------------------------------------------------ scene

    def on_session(self) -> None:
        """(Re)build the trial views for the session's scene (meshes sent once)."""
        session = self.context.session
        size = self.context.object_size()
        server = self.context.server
        margin = float(session.scene.config.rules.min_pad_margin_m)
        self.view_a = TrialView(
            server, session.scene, session.prepared.mesh, name=SIM, object_size_m=size, min_pad_margin_m=margin
        )
        self.view_b = TrialView(
            server, session.scene, session.prepared.mesh, name=GHOST, object_size_m=size, opacity=GHOST_OPACITY
        )

    def start(self, timeline: Timeline) -> None:
        """A new trial is loaded: frames are counted from 0, its forces scaled to the object, a frame still
        waiting for the old trial dropped."""
        self.pacer.flush()
        self.frames_sent = 0
        self.pad_text = ""
        self.force_scale, self.force_reference_n = force_scale_m_per_n(timeline, self.context.object_size())

    def close(self) -> None:
        """Stop the frame pacer (the studio stops)."""
        self.pacer.close()

    def describe_forces(self) -> None:
        """State the force arrows' scale (and the colours) under the View controls."""
        self.force_text.content = (
            f"force arrows: {1e3 * self.force_reference_n * self.force_scale:.0f} mm = {self.force_reference_n:g} N "
            "(orange: finger 0, blue: finger 1) · contacts: red · push: magenta"
        )

    def show_trial(self, visible: bool) -> None:
        """Show or hide the trial's view (it replaces the static one while a trial is loaded)."""
        assert self.view_a is not None
        if not visible:
            self.pacer.flush()
        self.view_a.visible = visible

    def show_ghost(self, visible: bool) -> None:
        """Show or hide the compared trial's ghost."""
        if self.view_b is not None:
            self.view_b.visible = visible

    def restore_grid(self) -> None:
        """The trial stopped: the floor grid comes back if playing had hidden it."""
        if not self._grid_shown:
            self._grid_shown = True
            self.show_grid(True)

    @property
    def echoing(self) -> bool:
        """Whether the tick slider is being moved to the tick shown (by the drawing, not the user: no seek)."""
        return self._slider_echo

    # ------------------------------------------------------------------ camera

    def root_pose(self, timeline: Timeline, tick: int) -> np.ndarray:
        """viser_T_world, the pose of a trial's root node for the view at `tick` (4x4)."""
        scene = self.context.session.scene
        return root_pose(timeline, tick, str(self.view.value), self.context.object_bounds(), scene.g_ref_body)

    def frame_camera(self, *, on: np.ndarray | None = None, distance: float = 2.6) -> None:
        """Point every tab's camera at the trial (the gripper and the object at the tick shown), or at the
        points `on` (world frame of the simulation) from `distance` times their extent."""
        timeline, player = self.timeline(), self.player()
        if timeline is None or player is None:
            return
        assert self.view_a is not None
        tick = player.tick
        viser_T_world = self.root_pose(timeline, tick)
        points = timeline.xpos[tick, self.view_a.body_ids] if on is None else np.asarray(on, float).reshape(-1, 3)
        points = points @ viser_T_world[:3, :3].T + viser_T_world[:3, 3]
        size = self.context.object_size() if on is None else 0.5 * self.context.object_size()
        camera = camera_framing(points, size, distance=distance)
        for client in self.context.server.get_clients().values():
            with client.atomic():
                client.camera.position = camera["position"]
                client.camera.look_at = camera["look_at"]
                client.camera.up_direction = camera["up"]

    # ------------------------------------------------------------------ drawing

    def redraw(self, *, frame: bool = False) -> None:
        """Show the tick shown again, with its text (and with `frame`, the camera framed on it)."""
        player = self.player()
        if player is not None:
            self.on_frame(player.tick, force_text=True)
            if frame:
                self.frame_camera()

    def xray_on(self) -> bool:
        """X-ray applies while contacts or forces are drawn (with nothing to see through to, bodies stay opaque)."""
        return bool(self.xray.value) and (bool(self.show_contacts.value) or bool(self.show_forces.value))

    def on_frame(self, tick: int, *, force_text: bool = False) -> None:
        """Show one stored tick (through the pacer): every body's pose, the markers (unless playing
        without them), and at most 10 Hz the text and the tick slider."""
        timeline, player = self.timeline(), self.player()
        if timeline is None or self.view_a is None:
            return
        playing = player is not None and player.playing and not player.done
        markers = not playing or bool(self.markers_while_playing.value)
        grid = not playing or bool(self.grid_while_playing.value)
        if grid != self._grid_shown:  # a visibility change: no shader is recompiled
            self._grid_shown = grid
            self.show_grid(grid)
        self.pacer.submit(lambda: self._draw(timeline, tick, markers), label=str(tick))
        with self._frame_lock:
            now = time.monotonic()
            if force_text or tick in (0, timeline.num_ticks) or now - self._last_text >= TEXT_INTERVAL_S:
                self._last_text = now
                self._update_text(timeline, tick)
            elif self._text_timer is None:
                # Rapid seeks (scrubbing, playing): the text follows at most 10 times a second, and the
                # last tick shown always gets it.
                delay = TEXT_INTERVAL_S - (now - self._last_text)
                self._text_timer = threading.Timer(delay, self._trailing_text)
                self._text_timer.daemon = True
                self._text_timer.start()

    def _draw(self, timeline: Timeline, tick: int, markers: bool) -> None:
        """One frame (the pacer sends it in one batch)."""
        view_a = self.view_a
        if view_a is None or self.timeline() is not timeline:
            return  # another trial was loaded while this frame waited
        view_a.set_xray(self.xray_on())
        view_a.show(
            timeline,
            tick,
            self.root_pose(timeline, tick),
            contacts=markers and bool(self.show_contacts.value),
            forces=markers and bool(self.show_forces.value),
            normals=markers and bool(self.show_normals.value),
            force_scale=self.force_scale,
            push=markers,
            pads=markers and bool(self.show_pads.value),
            pad_text=self.pad_text,
        )
        other = self.compared()
        if other is not None and self.view_b is not None:
            k = min(tick, other.num_ticks)
            self.view_b.show(other, k, self.root_pose(other, k))
        self.frames_sent += 1

    def _trailing_text(self) -> None:
        with self._frame_lock:
            self._text_timer = None
            timeline, player = self.timeline(), self.player()
            if timeline is None or player is None or player.timeline is not timeline:
                return
            self._last_text = time.monotonic()
            self._update_text(timeline, player.tick)

    def _set_slider(self, slider: viser.GuiSliderHandle, value: float) -> None:
        """Move a slider to the tick shown (the drawing moving it, not the user: no seek)."""
        self._slider_echo = True
        try:
            slider.value = value
        finally:
            self._slider_echo = False

    def _update_text(self, timeline: Timeline, tick: int) -> None:
        self.status.content = status_text(timeline, tick)
        if int(self.scrubber.value) != tick:
            self._set_slider(self.scrubber, tick)
        player = self.player()
        if player is None or not player.playing or player.done:
            self.actuators.content = actuator_table(timeline, self.context.session.scene.model, tick)
        if self.follow.value and self.view.value == "world":
            self._follow(timeline, tick)
        self.on_text()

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
