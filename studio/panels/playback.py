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

This module composes the panel: it holds the loaded trial, its controls, the loading of a trial, the
transport (play, pause, step, seek, the scrubber) and the verdict; its parts, each owning its state and
controls and given what it needs, are the drawing of a tick (panels/playback_drawing.py) and the
re-trials and the comparison (panels/playback_compare.py).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.core.sim.explain import definitions, explain, largest_event
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.panels.playback_compare import NONE, CandidateList, TrialCompare
from graspstudio.studio.panels.playback_drawing import GHOST, GHOST_OPACITY, SIM, TEXT_INTERVAL_S, TrialDrawing
from graspstudio.studio.player import MAX_SPEED, MIN_SPEED, TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.selection import Selection
from graspstudio.studio.share import SharedTrial
from graspstudio.studio.trials import NOMINAL, TrialSource
from graspstudio.studio.trialtext import bands_html, verdict_markdown

IDLE_TEXT = "No trial loaded: select a candidate, then **Play**."

__all__ = ["GHOST", "GHOST_OPACITY", "IDLE_TEXT", "NONE", "SIM", "TEXT_INTERVAL_S", "PlaybackPanel"]


class PlaybackPanel:
    """Plays one trial at a time; `player` is the current TrialPlayer (None when nothing is loaded).

    Its parts are `drawing` (the views and the drawing of a tick) and `compare` (re-trials and a second
    trial on the same timeline).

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
        gui = context.server.gui
        self.player: TrialPlayer | None = None
        self.timeline: Timeline | None = None
        self.source: TrialSource | None = None
        self.candidate: Candidate | None = None
        self.batch_result: TrialResult | None = None
        self.last_result: TrialResult | None = None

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
        # The parts add their folders below, in this order; the drawing reaches the comparison, built
        # after it, through `compared`.
        self.drawing = TrialDrawing(
            context=context,
            timeline=lambda: self.timeline,
            player=lambda: self.player,
            compared=lambda: self.compare.timeline,
            status=self.status,
            scrubber=self.scrubber,
            plots=self.plots,
            plot_time=self.plot_time,
            show_grid=show_grid,
        )
        self.compare = TrialCompare(
            context=context,
            candidates=candidates or (lambda: []),
            loaded_timeline=lambda: self.timeline,
            loaded_source=lambda: self.source,
            reopen=self._reopen,
            redraw=self.drawing.redraw,
            show_ghost=self.drawing.show_ghost,
        )
        with gui.add_folder("What the outcomes mean", expand_by_default=False):
            self.definitions = gui.add_markdown("")
        selection.subscribe(lambda _: self._update_idle_title())
        self.on_session()

    # ------------------------------------------------------------------ scene

    def on_session(self) -> None:
        """(Re)build the trial views for the session's scene (meshes sent once)."""
        session = self.context.session
        self.drawing.on_session()
        self.definitions.content = "\n".join(f"- **{o}**: {d}" for o, d in definitions(session.scene.config))

    @property
    def root(self) -> viser.FrameHandle | None:
        """The `/sim` node."""
        view = self.drawing.view_a
        return None if view is None else view.root

    @property
    def body_ids(self) -> np.ndarray:
        """MuJoCo ids of the bodies drawn."""
        assert self.drawing.view_a is not None
        return self.drawing.view_a.body_ids

    @property
    def body_handles(self) -> list[viser.FrameHandle]:
        """One frame node per drawn body, in `body_ids` order."""
        assert self.drawing.view_a is not None
        return self.drawing.view_a.body_handles

    @property
    def contacts(self) -> viser.PointCloudHandle | None:
        """The contact points of the trial shown."""
        view = self.drawing.view_a
        return None if view is None else view.contacts

    def root_pose(self, timeline: Timeline, tick: int) -> np.ndarray:
        """viser_T_world, the pose of a trial's root node for the view at `tick` (4x4)."""
        return self.drawing.root_pose(timeline, tick)

    def frame_camera(self) -> None:
        """Point every tab's camera at the trial (the gripper and the object at the tick shown)."""
        self.drawing.frame_camera()

    # ------------------------------------------------------------------ loading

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
            self.drawing.start(timeline)
            self.player = TrialPlayer(
                timeline, on_frame=self.drawing.on_frame, on_done=self._on_done, speed=bounded(self.speed)
            )
            if source.label == NOMINAL:
                self.compare.list_trials(candidate, grasp=timeline.labelled_result.is_grasp)
            extra = f" · {source.label}" if source.label != NOMINAL else ""
            self.title.content = (
                f"**Trial of candidate {candidate.id}**{extra} ({candidate.mode}"
                f"{', ' + candidate.source if candidate.source else ''})"
            )
            self.compare.describe(source)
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
            self.drawing.describe_forces()
            self.show_static(False)
            self.drawing.show_trial(True)
            self.compare.update_table()  # a comparison stays while another trial is opened
            start = source.start_tick(timeline)
            self.player.seek(start)
            if self.player.done:  # decided before any step (collision)
                self._on_done(timeline.labelled_result)
        self.drawing.frame_camera()
        if autoplay:
            self.player.play()
        return self.player

    def _reopen(self, source: TrialSource, *, autoplay: bool = False) -> TrialPlayer | None:
        """Another trial of the loaded candidate (its own, a re-trial, a push) in place of the one shown;
        its own trial keeps the batch result to compare with."""
        if self.candidate is None:
            return None
        batch = self.batch_result if source.label == NOMINAL else None
        return self.load(self.candidate, batch_result=batch, autoplay=autoplay, source=source)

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
        self.drawing.restore_grid()  # stopped while playing
        self.candidate = None
        self.timeline = None
        self.compare.clear_compare()
        if self.drawing.view_a is not None:
            self.drawing.show_trial(False)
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

    def _on_done(self, result: TrialResult) -> None:
        """The trial reached its end: its result and the verdict in words (core's `explain`)."""
        self.last_result = result
        timeline = self.timeline
        verdict = explain(result, self.context.session.scene.config, timeline)
        played = timeline.result if timeline is not None else None
        self.verdict.content = verdict_markdown(result, verdict, self.batch_result, played=played)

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
            self.drawing.redraw()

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
        if self.drawing.echoing:  # the drawing moving the slider to the tick shown, not the user
            return
        if self.player is not None and int(self.scrubber.value) != self.player.tick:
            self.player.seek(int(self.scrubber.value))

    def _on_plot_time(self) -> None:
        if self.drawing.echoing or self.player is None or self.timeline is None:
            return
        tick = self.timeline.nearest_tick(float(self.plot_time.value))
        if tick != self.player.tick:
            self.player.seek(tick)

    # ------------------------------------------------------------------ share

    def trial_to_share(self) -> SharedTrial | None:
        """The trial loaded now, for the share panel (None when nothing is loaded)."""
        if self.timeline is None or self.source is None:
            return None
        return SharedTrial(self.timeline, self.source.label, str(self.drawing.view.value))
