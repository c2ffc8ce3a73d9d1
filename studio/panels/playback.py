"""Playback panel: a trial debugger. The selected candidate's trial is computed once
(`core.sim.timeline.record_timeline`, the one stepping function, so its result is the batch's) and then
scrubbed: a tick slider over the whole trial with the phases as bands, play/pause at 0.1x-5x, step
forward and back, jump to the end. Each tick shows its stored state: body poses, contacts with force
arrows (scaled, the scale stated) and normals, plots of drift, grip force per finger, finger opening and
object speeds with a time cursor, the actuators and joints, and the verdict in words from core
(`core.sim.explain.explain`). "Seek to largest event" pauses at the moment the verdict names (viser's
plots send no clicks, so a click on a plot cannot seek).

Any robustness re-trial of the candidate (robustness.jsonl) or disturbance push opens as a playable
trial with its perturbation stated; a second trial (another candidate, a re-trial or a push) can be
compared on the same timeline: its gripper drawn as a ghost, its plots overlaid dashed, the details side
by side with the differences marked. The share panel (panels/share.py) exports the trial loaded here
(`trial_to_share`).

While playing, contact markers are hidden (they are drawn when paused), the plots and the actuator table
wait for a pause, and the status and the scrubber update at most 10 times a second; each frame only
sets body poses inside `server.atomic()`.

This module holds the panel's widgets, the loading of a trial and the transport (play, pause, step,
seek, the scrubber); the drawing of a tick is panels/playback_drawing.py, the re-trials and the
comparison panels/playback_compare.py.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import numpy as np
import viser

from graspstudio.core.sim.explain import definitions, largest_event
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.panels.playback_compare import NONE, TrialCompare
from graspstudio.studio.panels.playback_drawing import TEXT_INTERVAL_S, TrialDrawing
from graspstudio.studio.player import MAX_SPEED, MIN_SPEED, TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.selection import Selection
from graspstudio.studio.share import SharedTrial
from graspstudio.studio.trials import NOMINAL, TrialSource, trial_sources
from graspstudio.studio.trialtext import bands_html
from graspstudio.studio.trialview import VIEWS, TrialView, force_scale_m_per_n

SIM = "/sim"
GHOST = "/sim_b"
GHOST_OPACITY = 0.35
IDLE_TEXT = "No trial loaded: select a candidate, then **Play**."

__all__ = ["GHOST", "GHOST_OPACITY", "IDLE_TEXT", "NONE", "SIM", "TEXT_INTERVAL_S", "PlaybackPanel"]

CandidateList = Callable[[], list[tuple[Candidate, TrialResult | None]]]


class PlaybackPanel(TrialDrawing, TrialCompare):
    """Plays one trial at a time; `player` is the current TrialPlayer (None when nothing is loaded).

    `show_static(visible)` is the app's: it hides what inspection and authoring draw while a trial plays;
    `show_grid(visible)` shows or hides the app's floor grid (hidden while a trial plays, unless asked for);
    `candidates()` lists the session's candidates and results (what Compare offers).
    """

    def __init__(
        self,
        context: StudioContext,
        selection: Selection,
        *,
        show_static: Callable[[bool], None],
        show_grid: Callable[[bool], None] = lambda _: None,
        candidates: CandidateList | None = None,
    ) -> None:
        self.context = context
        self.selection = selection
        self.show_static = show_static
        self.show_grid = show_grid
        self._grid_shown = True
        self.list_candidates = candidates or (lambda: [])
        gui = context.server.gui
        self.player: TrialPlayer | None = None
        self.timeline: Timeline | None = None
        self.source: TrialSource | None = None
        self.candidate: Candidate | None = None
        self.batch_result: TrialResult | None = None
        self.last_result: TrialResult | None = None
        self.compare_timeline: Timeline | None = None
        self.compare_source: TrialSource | None = None
        self.sources: list[TrialSource] = []
        self.force_scale = 0.0
        self.force_reference_n = 0.0
        self.frames_sent = 0
        self._last_text = 0.0
        self._text_timer: threading.Timer | None = None
        self._slider_echo = False
        self._frame_lock = threading.Lock()
        self.view_a: TrialView | None = None
        self.view_b: TrialView | None = None

        self.title = gui.add_markdown(IDLE_TEXT)
        self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY, color="green")
        self.play_button.on_click(lambda _: self.play())
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        self.pause_button.on_click(lambda _: self.pause())
        self.back_button = gui.add_button("Step back", icon=viser.Icon.PLAYER_TRACK_PREV, hint="one tick back")
        self.back_button.on_click(lambda _: self.step(-1))
        self.step_button = gui.add_button(
            "Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="one tick (20 ms of sim time)"
        )
        self.step_button.on_click(lambda _: self.step(1))
        self.restart_button = gui.add_button("Restart", icon=viser.Icon.ROTATE)
        self.restart_button.on_click(lambda _: self.restart())
        self.end_button = gui.add_button("Jump to end", icon=viser.Icon.PLAYER_SKIP_FORWARD)
        self.end_button.on_click(lambda _: self.jump_to_end())
        self.stop_button = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, hint="back to the candidates")
        self.stop_button.on_click(lambda _: self.unload())
        self.speed = gui.add_slider(
            "Speed",
            MIN_SPEED,
            MAX_SPEED,
            0.1,
            1.0,
            hint="times real time",
            marks=((0.1, "0.1×"), (1.0, "1×"), (5.0, "5×")),
        )
        self.speed.on_update(lambda _: self._on_speed())
        self.scrubber = gui.add_slider("Tick", 0, 1, 1, 0, hint="scrub the trial: every tick is stored")
        self.scrubber.on_update(lambda _: self._on_scrub())
        self.bands = gui.add_html("")
        self.status = gui.add_markdown("")
        self.verdict = gui.add_markdown("")
        self.result = self.verdict
        """The outcome and the verdict in words (kept under this name too: what older code read)."""
        # viser 1.1.1's uPlot and Plotly elements send no clicks to the server, so a plot cannot seek;
        # this button seeks to the moment the verdict names, the plot time slider to any moment.
        self.event_button = gui.add_button(
            "Seek to largest event",
            icon=viser.Icon.TARGET,
            hint="pause at the largest change of the object's rotation in the gripper (the verdict's largest event)",
            disabled=True,
        )
        self.event_button.on_click(lambda _: self.seek_largest_event())
        self.plots = TrialPlots(gui)
        self.plot = self.plots.handles["drift"]
        # The plots' time axis as a slider under them: a click on it seeks (the plots themselves cannot).
        self.plot_time = gui.add_slider(
            "Plot time (s)", 0.0, 1.0, 0.02, 0.0, hint="the plots' time axis: click or drag to seek to that moment"
        )
        self.plot_time.on_update(lambda _: self._on_plot_time())
        with gui.add_folder("View"):
            self.view = gui.add_dropdown(
                "View",
                VIEWS,
                initial_value="gripper",
                hint="gripper: the gripper stays at the candidate's pose; world: as simulated",
            )
            self.view.on_update(lambda _: self._redraw(frame=True))
            self.follow = gui.add_checkbox(
                "Follow object", False, hint="world view: the camera keeps the object in view"
            )
            self.show_contacts = gui.add_checkbox("Show contacts", True)
            self.show_forces = gui.add_checkbox("Force arrows", True)
            self.show_normals = gui.add_checkbox("Contact normals", True)
            self.markers_while_playing = gui.add_checkbox(
                "Markers while playing", False, hint="off: contact markers are drawn only when paused (faster)"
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
            for handle in (self.show_contacts, self.show_forces, self.show_normals):
                handle.on_update(lambda _: self._redraw())
            self.force_text = gui.add_markdown("")
            self.frame_button = gui.add_button("Frame the trial", icon=viser.Icon.FOCUS_2)
            self.frame_button.on_click(lambda _: self.frame_camera())
        with gui.add_folder("Actuators and joints", expand_by_default=False):
            self.actuators = gui.add_markdown("")
        with gui.add_folder("Re-trials and compare"):
            self.trial_choice = gui.add_dropdown(
                "Trial", (NOMINAL,), hint="the candidate's own trial, a re-trial or a push"
            )
            self.trial_choice.on_update(lambda _: self._on_trial_choice())
            self.perturbation_text = gui.add_markdown("")
            self.compare_choice = gui.add_dropdown(
                "Compare with", (NONE,), hint="a second trial on the same timeline (ghost)"
            )
            self.compare_choice.on_update(lambda _: self._on_compare_choice())
            self.compare_text = gui.add_markdown("")
        with gui.add_folder("What the outcomes mean", expand_by_default=False):
            self.definitions = gui.add_markdown("")
        selection.subscribe(lambda _: self._update_idle_title())
        self.on_session()

    # ------------------------------------------------------------------ scene

    def on_session(self) -> None:
        """(Re)build the trial views for the session's scene (meshes sent once)."""
        session = self.context.session
        size = self.context.object_size()
        server = self.context.server
        self.view_a = TrialView(server, session.scene, session.prepared.mesh, name=SIM, object_size_m=size)
        self.view_b = TrialView(
            server, session.scene, session.prepared.mesh, name=GHOST, object_size_m=size, opacity=GHOST_OPACITY
        )
        self.definitions.content = "\n".join(f"- **{o}**: {d}" for o, d in definitions(session.scene.config))

    @property
    def root(self) -> viser.FrameHandle | None:
        """The `/sim` node."""
        return None if self.view_a is None else self.view_a.root

    @property
    def body_ids(self) -> np.ndarray:
        """MuJoCo ids of the bodies drawn."""
        assert self.view_a is not None
        return self.view_a.body_ids

    @property
    def body_handles(self) -> list[viser.FrameHandle]:
        """One frame node per drawn body, in `body_ids` order."""
        assert self.view_a is not None
        return self.view_a.body_handles

    @property
    def contacts(self) -> viser.PointCloudHandle | None:
        """The contact points of the trial shown."""
        return None if self.view_a is None else self.view_a.contacts

    # ------------------------------------------------------------------ loading

    def _journal(self) -> Path:
        return self.context.session.folder.robustness_jsonl

    def load(
        self,
        candidate: Candidate,
        *,
        batch_result: TrialResult | None = None,
        autoplay: bool = False,
        source: TrialSource | None = None,
    ) -> TrialPlayer:
        """Compute `candidate`'s timeline (or `source`'s: a re-trial or a push), show it and switch the view to it."""
        self.close()
        with self.context.lock:
            scene = self.context.session.scene
            source = source or TrialSource(NOMINAL, candidate)
            timeline = source.record(scene)
            self.timeline, self.source, self.candidate = timeline, source, candidate
            self.batch_result = batch_result
            self.last_result = None
            self.frames_sent = 0
            self.force_scale, self.force_reference_n = force_scale_m_per_n(timeline, self.context.object_size())
            self.player = TrialPlayer(
                timeline, on_frame=self._on_frame, on_done=self._on_done, speed=bounded(self.speed)
            )
            if source.label == NOMINAL:
                grasp = timeline.labelled_result.is_grasp
                self.sources = trial_sources(candidate, journal=self._journal(), grasp=grasp)
                self._set_options(self.trial_choice, [s.label for s in self.sources], NOMINAL)
                self._refresh_compare_options()
            extra = f" · {source.label}" if source.label != NOMINAL else ""
            self.title.content = (
                f"**Trial of candidate {candidate.id}**{extra} ({candidate.mode}"
                f"{', ' + candidate.source if candidate.source else ''})"
            )
            self.perturbation_text.content = (
                f"**{source.label}**: {source.description}" if source.description else "the candidate's own trial"
            )
            self.verdict.content = ""
            self.scrubber.max = max(1, timeline.num_ticks)
            self.plot_time.step = timeline.tick_s
            self.plot_time.max = max(float(timeline.times_s[-1]), timeline.tick_s)
            event = largest_event(timeline)
            self.event_button.disabled = event is None
            self.event_button.label = (
                "Seek to largest event"
                if event is None
                else f"Seek to largest event ({event[0]:+.1f}° at {event[1]:.2f} s, {event[2]})"
            )
            self.bands.content = bands_html(timeline)
            self.force_text.content = (
                f"force arrows: {1e3 * self.force_reference_n * self.force_scale:.0f} mm = {self.force_reference_n:g} N "
                "(orange: finger 0, blue: finger 1) · normals: green"
            )
            self.show_static(False)
            assert self.view_a is not None
            self.view_a.visible = True
            self._update_compare_text()  # a comparison stays while another trial is opened
            start = source.start_tick(timeline)
            self.player.seek(start)
            if self.player.done:  # decided before any step (collision)
                self._on_done(timeline.labelled_result)
        self.frame_camera()
        if autoplay:
            self.player.play()
        return self.player

    def load_selected(self, *, autoplay: bool = False) -> TrialPlayer | None:
        """Load the selected candidate (with its batch result, to compare)."""
        candidate, batch_result = self.selection.candidate, self.selection.result
        if candidate is None:
            self.context.notify("No candidate selected", "click a marker or use the index slider")
            return None
        return self.load(candidate, batch_result=batch_result, autoplay=autoplay)

    def close(self) -> None:
        """Stop the current player's thread (the view stays)."""
        if self.player is not None:
            self.player.close()
            self.player = None

    def unload(self) -> None:
        """Stop the trial and go back to the candidates view."""
        self.close()
        if not self._grid_shown:  # stopped while playing
            self._grid_shown = True
            self.show_grid(True)
        self.candidate = None
        self.timeline = None
        self.clear_compare()
        if self.view_a is not None:
            self.view_a.visible = False
        self.show_static(True)
        self.status.content = ""
        self._update_idle_title()

    def _update_idle_title(self) -> None:
        """With no trial loaded, the title says what Play would play."""
        if self.candidate is not None:
            return
        selected = self.selection.candidate_id
        self.title.content = (
            IDLE_TEXT if selected is None else f"Candidate {selected} selected: **Play** to watch its trial."
        )

    # ------------------------------------------------------------------ controls

    def _needs_loading(self) -> bool:
        """Nothing loaded, or the selection moved to another candidate (an authored test stays loaded)."""
        if self.player is None or self.candidate is None:
            return True
        selected = self.selection.candidate
        return selected is not None and self.candidate.source != MANUAL and selected.id != self.candidate.id

    def play(self) -> TrialPlayer | None:
        """Play the loaded trial (from the start when it is at the end); loads the selected candidate first
        when nothing is loaded or the selection changed."""
        if self._needs_loading():
            return self.load_selected(autoplay=True)
        assert self.player is not None
        self.player.play()
        return self.player

    def pause(self) -> None:
        """Pause the trial (the markers of the tick shown are drawn)."""
        if self.player is not None:
            self.player.pause()
            self._redraw()

    def step(self, ticks: int = 1) -> None:
        """Move `ticks` ticks (negative: back), loading the selected candidate first if nothing is loaded."""
        if self._needs_loading() and self.load_selected() is None:
            return
        assert self.player is not None
        self.player.step(ticks)

    def seek(self, tick: int) -> None:
        """Show tick `tick` of the loaded trial."""
        if self.player is not None:
            self.player.seek(tick)

    def seek_largest_event(self) -> int | None:
        """Pause at the loaded trial's largest event (core.sim.explain.largest_event); its tick (None: none)."""
        if self.timeline is None or self.player is None:
            return None
        event = largest_event(self.timeline)
        if event is None:
            self.context.notify("No event", "the object never touched both fingers")
            return None
        tick = self.timeline.tick_at(event[1])
        self.pause()
        self.player.seek(tick)
        return tick

    def restart(self) -> None:
        """Back to the placement, paused."""
        if self.player is not None:
            self.player.restart()
            self.last_result = None

    def jump_to_end(self) -> None:
        """To the last tick, paused."""
        if self.player is not None:
            self.player.jump_to_end()

    def _on_speed(self) -> None:
        if self.player is not None:
            self.player.speed = bounded(self.speed)

    def _on_scrub(self) -> None:
        if self._slider_echo:  # the panel moving the slider to the tick shown, not the user
            return
        if self.player is not None and int(self.scrubber.value) != self.player.tick:
            self.player.seek(int(self.scrubber.value))

    def _on_plot_time(self) -> None:
        if self._slider_echo or self.player is None or self.timeline is None:
            return
        tick = self.timeline.nearest_tick(float(self.plot_time.value))
        if tick != self.player.tick:
            self.player.seek(tick)

    # ------------------------------------------------------------------ share

    def trial_to_share(self) -> SharedTrial | None:
        """The trial loaded now, for the share panel (None when nothing is loaded)."""
        if self.timeline is None or self.source is None:
            return None
        return SharedTrial(self.timeline, self.source.label, str(self.view.value))
