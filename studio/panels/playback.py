"""Playback panel: a trial debugger. The selected candidate's trial is computed once
(`core.sim.timeline.record_timeline`, the one stepping function, so its result is the batch's) and then
scrubbed, as in MuJoCo's `simulate`: one transport row (to the start, one tick back, a play/pause toggle
that shows its state, one tick on, to the end) with keys (Space, ←/→, Home/End), the speed, a tick
slider with the phases as clickable bands laid under its track. Each tick shows its stored state: body
poses, contacts with force arrows (scaled, the scale stated), the push while one acts, optionally the
normals and the pad region, seen through the bodies (X-ray); plots of drift, grip force per finger,
finger opening and object speeds with the rules' bounds and a cursor that follows the tick (a click on a
plot seeks); the actuators and joints; and the verdict in words from core (`core.sim.explain.explain`).

"Seek to the deciding moment" goes to the time and phase the verdict names (`Verdict.time_s`, `.phase`)
and shows what decided: the pad region for pad engagement, the plots' bound lines for slip and rotation
(the deciding one red), the failed push alone for a push. viser 1.1.1's GUI has no keys, sends nothing
from its HTML or plots and cannot place a strip under a slider: the page script (studio/page_script.py)
does those through the GUI's own controls.

Any robustness re-trial of the candidate (robustness.jsonl) or disturbance push opens as a playable
trial with its perturbation stated (a push alone, over its own ticks); a second trial (another candidate,
a re-trial or a push) can be compared on the same timeline: its gripper drawn as a ghost, its plots
overlaid dashed, the details and every rule's value side by side with the differences marked. The share
panel (panels/share.py) exports the trial loaded here (`trial_to_share`).

Frames go through the frame pacer (studio/pacing.py); the status and the tick slider update at most 10
times a second.

This module composes the panel: it holds the loaded trial, its controls, the loading of a trial, the
transport (play, pause, step, seek, the tick slider) and the verdict; its parts, each owning its state and
controls and given what it needs, are the drawing of a tick (panels/playback_drawing.py) and the
re-trials and the comparison (panels/playback_compare.py).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.core.sim.explain import definitions, explain
from graspstudio.core.sim.rules import Rule, rule_named, show
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Candidate, TrialResult
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.panels.playback_compare import NONE, CandidateList, TrialCompare
from graspstudio.studio.panels.playback_drawing import GHOST, GHOST_OPACITY, SIM, TEXT_INTERVAL_S, TrialDrawing
from graspstudio.studio.player import MAX_SPEED, MIN_SPEED, TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.selection import Selection
from graspstudio.studio.share import SharedTrial
from graspstudio.studio.trials import NOMINAL, TrialSource, deciding_moment
from graspstudio.studio.trialtext import bands_html, verdict_markdown

IDLE_TEXT = "No trial loaded: select a candidate, then **Play**."
TO_START, BACK, PLAY, PAUSE, STEP, TO_END = "|◀", "−1", "▶ Play", "‖ Pause", "+1", "▶|"
"""The transport row's buttons: to the start, one tick back, the play/pause toggle (showing what a click
does), one tick on, to the end."""
KEYS = {
    "Space": (PLAY, PAUSE),
    "ArrowLeft": (BACK,),
    "ArrowRight": (STEP,),
    "Home": (TO_START,),
    "End": (TO_END,),
}
"""The keys the page script binds to the transport's buttons."""
KEYS_HELP = "Keys: **Space** play/pause · **←/→** one tick · **Home/End** start/end"
SEEK_CAUSE = "Seek to the deciding moment"

__all__ = [
    "GHOST",
    "GHOST_OPACITY",
    "IDLE_TEXT",
    "KEYS",
    "NONE",
    "SEEK_CAUSE",
    "SIM",
    "TEXT_INTERVAL_S",
    "PlaybackPanel",
]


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
        self.transport = gui.add_button_group(
            "Transport",
            (TO_START, BACK, PLAY, STEP, TO_END),
            hint="to the start · one tick back · play/pause · one tick on · to the end",
        )
        self.transport.on_click(lambda event: self.on_transport(str(event.target.value)))
        self.keys_help = gui.add_markdown(KEYS_HELP)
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
        self.cause_button = gui.add_button(
            SEEK_CAUSE,
            icon=viser.Icon.TARGET,
            hint="pause at the time and phase the verdict names, showing the rule that decided",
            disabled=True,
        )
        self.cause_button.on_click(lambda _: self.seek_deciding_moment())
        self.stop_button = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, hint="back to the candidates")
        self.stop_button.on_click(lambda _: self.unload())
        self.plots = TrialPlots(gui)
        self.plot = self.plots.handles["drift"]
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
            show_grid=show_grid,
            on_text=self._sync_transport,
        )
        self.compare = TrialCompare(
            context=context,
            candidates=candidates or (lambda: []),
            loaded_timeline=lambda: self.timeline,
            loaded_source=lambda: self.source,
            reopen=self._reopen,
            redraw=self._redraw_compared,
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
            span = source.span(timeline)
            self.player = TrialPlayer(
                timeline, on_frame=self.drawing.on_frame, on_done=self._on_done, speed=bounded(self.speed), span=span
            )
            if source.label == NOMINAL:
                self.compare.list_trials(candidate, grasp=timeline.labelled_result.is_grasp)
            extra = f" · {source.label}" if source.label != NOMINAL else ""
            self.title.content = (
                f"**Trial of candidate {candidate.id}**{extra} ({candidate.mode}"
                f"{', ' + candidate.source if candidate.source else ''})"
            )
            self.compare.describe(source)
            self.scrubber.min = self.player.first_tick
            self.scrubber.max = max(self.player.first_tick + 1, self.player.last_tick)
            self._show_verdict(timeline)
            self.drawing.describe_forces()
            self._refresh_plots()
            self.show_static(False)
            self.drawing.show_trial(True)
            self.compare.update_table()  # a comparison stays while another trial is opened
            self.player.seek(self.player.first_tick)
            if self.player.done:  # decided before any step (collision)
                self._on_done(timeline.labelled_result)
        self.drawing.frame_camera()
        if autoplay:
            self.player.play()
        self._sync_transport()
        return self.player

    def _refresh_plots(self) -> None:
        """The plots, the bands and the plot cursor's time axis for the trial(s) shown."""
        timeline, player = self.timeline, self.player
        if timeline is None or player is None:
            return
        other = self.compare.timeline
        timelines = [timeline] if other is None else [timeline, other]
        verdict = timeline.labelled_result.verdict
        duration = max(float(t.times_s[-1]) for t in timelines)
        with self.context.server.atomic():
            self.plots.update(
                timelines, self.context.session.scene.config, deciding=None if verdict is None else verdict.rule
            )
            self.bands.content = bands_html(
                timeline, span=(player.first_tick, player.last_tick) if player.is_span else None, duration_s=duration
            )

    def _redraw_compared(self, *, frame: bool = False) -> None:
        """The comparison changed: the plots overlay it (or not) and the tick is drawn again."""
        self._refresh_plots()
        self.drawing.redraw(frame=frame)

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

    def shutdown(self) -> None:
        """The studio stops: the player and the frame pacer."""
        self.close()
        self.drawing.close()

    def unload(self) -> None:
        """Stop the trial and go back to the candidates view."""
        self.close()
        self.drawing.restore_grid()  # stopped while playing
        self.candidate = None
        self.timeline = None
        self.compare.clear_compare()
        if self.drawing.view_a is not None:
            self.drawing.show_trial(False)
        self.plots.reset()
        self.show_static(True)
        self.status.content = ""
        self.cause_button.disabled = True
        self._update_idle_title()
        self._sync_transport()

    def _update_idle_title(self) -> None:
        """With no trial loaded, the title says what Play would play."""
        if self.candidate is not None:
            return
        selected = self.selection.candidate_id
        self.title.content = (
            IDLE_TEXT if selected is None else f"Candidate {selected} selected: **Play** to watch its trial."
        )

    # ------------------------------------------------------------------ the verdict

    def _show_verdict(self, timeline: Timeline) -> None:
        """The label's verdict in words (known once the trial is computed), the deciding moment's button, and
        what the pad view says."""
        result = timeline.labelled_result
        config = self.context.session.scene.config
        words = explain(result, config, timeline)
        self.verdict.content = verdict_markdown(result, words, self.batch_result, played=timeline.result)
        moment = self.deciding_moment()
        self.cause_button.disabled = moment is None
        if moment is not None:
            tick, rule, phase = moment
            self.cause_button.label = f"{SEEK_CAUSE}: {timeline.times_s[tick]:.2f} s"
            self.cause_button.hint = (
                f"pause at {timeline.times_s[tick]:.2f} s ({phase}), where {rule or 'the end of the trial'} decided, "
                "and show that rule"
            )
        margin = result.pad_margin_m
        if margin is not None and np.isfinite(margin):
            self.drawing.pad_text = (
                f"pad margin {show(Rule.PAD_ENGAGEMENT, margin)} at the end of the hold "
                f"(bound {show(Rule.PAD_ENGAGEMENT, config.rules.min_pad_margin_m)})"
            )

    def _on_done(self, result: TrialResult) -> None:
        """The trial reached its end (of its span): its label is the result."""
        self.last_result = result
        self._sync_transport()

    def deciding_moment(self) -> tuple[int, str | None, str] | None:
        """(tick, the rule, phase) the loaded trial's verdict names (Verdict.time_s and .phase); a trial
        without a verdict (the paper protocol) was decided at its end. None when nothing is loaded."""
        timeline, player = self.timeline, self.player
        if timeline is None or player is None:
            return None
        return deciding_moment(timeline, (player.first_tick, player.end_tick))

    def seek_deciding_moment(self) -> int | None:
        """Pause at the verdict's moment and show the rule that decided: the pad region (framed) for pad
        engagement, the failed push alone for a push; the plots draw every bound (the deciding one red).
        Returns the tick shown (None: nothing loaded)."""
        moment = self.deciding_moment()
        if moment is None or self.timeline is None or self.player is None:
            return None
        tick, name, _ = moment
        rule = rule_named(name) if name is not None else None
        result = self.timeline.labelled_result
        if rule in (Rule.PUSH, Rule.PUSH_ROTATION) and self.source is not None and self.source.push is None:
            failed = self._worst_push(result)
            if failed is not None:
                source = next((s for s in self.compare.sources if s.push == failed), None)
                if source is not None:
                    player = self._reopen(source)
                    if player is not None:
                        player.jump_to_end()  # where the push failed (it stops there)
                        return player.tick
        self.pause()
        self.player.seek(tick)
        if rule is Rule.PAD_ENGAGEMENT:
            self.drawing.show_pads.value = True  # redraws
            self.drawing.xray.value = True
            pads = self.drawing.view_a.pad_points(self.timeline, self.player.tick) if self.drawing.view_a else None
            if pads is not None and len(pads):
                self.drawing.frame_camera(on=pads, distance=2.0)
        return self.player.tick

    @staticmethod
    def _worst_push(result: TrialResult) -> str | None:
        """The failed push with the largest drift (the one the verdict's value comes from)."""
        failed = list(result.disturbance_failed or ())
        if not failed:
            return None
        drifts = result.disturbance_drift_m or ()
        by_direction = dict(zip(DISTURB_DIRECTIONS, drifts, strict=False))
        return max(failed, key=lambda d: by_direction.get(d, 0.0))

    # ------------------------------------------------------------------ controls

    def _needs_loading(self) -> bool:
        """Nothing loaded, or the selection moved to another candidate (an authored test stays loaded)."""
        if self.player is None or self.candidate is None:
            return True
        selected = self.selection.candidate
        return selected is not None and self.candidate.source != MANUAL and selected.id != self.candidate.id

    def on_transport(self, button: str) -> None:
        """A click on the transport row (or its key)."""
        if button == TO_START:
            self.restart()
        elif button == BACK:
            self.step(-1)
        elif button == PLAY:
            self.play()
        elif button == PAUSE:
            self.pause()
        elif button == STEP:
            self.step(1)
        elif button == TO_END:
            self.jump_to_end()
        self._sync_transport()

    def _sync_transport(self) -> None:
        """The toggle shows what a click does: Pause while playing, Play otherwise."""
        playing = self.player is not None and self.player.playing and not self.player.done
        options = (TO_START, BACK, PAUSE if playing else PLAY, STEP, TO_END)
        if tuple(self.transport.options) != options:
            self.transport.options = options

    def play(self) -> TrialPlayer | None:
        """Play the loaded trial (from the start when it is at the end); loads the selected candidate first
        when nothing is loaded or the selection changed."""
        if self._needs_loading():
            return self.load_selected(autoplay=True)
        assert self.player is not None
        self.player.play()
        self._sync_transport()
        return self.player

    def pause(self) -> None:
        """Pause the trial (the markers of the tick shown are drawn)."""
        if self.player is not None:
            self.player.pause()
            self.drawing.redraw()
        self._sync_transport()

    def step(self, ticks: int = 1) -> None:
        """Move `ticks` ticks (negative: back), loading the selected candidate first if nothing is loaded."""
        if self._needs_loading() and self.load_selected() is None:
            return
        assert self.player is not None
        self.player.step(ticks)
        self._sync_transport()

    def seek(self, tick: int) -> None:
        """Show tick `tick` of the loaded trial."""
        if self.player is not None:
            self.player.seek(tick)

    def restart(self) -> None:
        """Back to the placement (or the span's start), paused."""
        if self.player is not None:
            self.player.restart()
            self.last_result = None
        self._sync_transport()

    def jump_to_end(self) -> None:
        """To the last tick, paused."""
        if self.player is not None:
            self.player.jump_to_end()
        self._sync_transport()

    def _on_speed(self) -> None:
        if self.player is not None:
            self.player.speed = bounded(self.speed)

    def _on_scrub(self) -> None:
        if self.drawing.echoing:  # the drawing moving the slider to the tick shown, not the user
            return
        if self.player is not None and int(self.scrubber.value) != self.player.tick:
            self.player.seek(int(self.scrubber.value))

    # ------------------------------------------------------------------ share

    def trial_to_share(self) -> SharedTrial | None:
        """The trial loaded now, for the share panel (None when nothing is loaded)."""
        if self.timeline is None or self.source is None:
            return None
        return SharedTrial(self.timeline, self.source.label, str(self.drawing.view.value))
