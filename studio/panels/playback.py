"""Playback panel: a trial debugger. The selected candidate's trial is computed once
(`core.sim.timeline.record_timeline`, the one stepping function, so its result is the batch's) and then
scrubbed: a tick slider over the whole trial with the phases as bands, play/pause at 0.1x-5x, step
forward and back, jump to the end. Each tick shows its stored state: body poses, contacts with force
arrows (scaled, the scale stated) and normals, plots of drift, grip force per finger, finger opening and
object speeds with a time cursor, the actuators and joints, and the verdict in words from core
(`core.sim.verdict.explain`).

Any robustness re-trial of the candidate (robustness.jsonl) or disturbance push opens as a playable
trial with its perturbation stated; a second trial (another candidate, a re-trial or a push) can be
compared on the same timeline: its gripper drawn as a ghost, its plots overlaid dashed, the details side
by side with the differences marked. The share panel (panels/share.py) exports the trial loaded here
(`trial_to_share`).

While playing, contact markers are hidden (they are drawn when paused), the plots and the actuator table
wait for a pause, and the status and the scrubber update at most 10 times a second; each frame only
sets body poses inside `server.atomic()`.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import viser

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.run.robustness import ROBUSTNESS_JSONL
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.sim.verdict import explain
from graspstudio.studio.bounds import bounded
from graspstudio.studio.compare import compare_table
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.player import MAX_SPEED, MIN_SPEED, TrialPlayer
from graspstudio.studio.plots import TrialPlots
from graspstudio.studio.selection import Selection
from graspstudio.studio.share import SharedTrial
from graspstudio.studio.trials import NOMINAL, TrialSource, trial_sources
from graspstudio.studio.trialtext import actuator_table, bands_html, status_text, verdict_markdown
from graspstudio.studio.trialview import VIEWS, TrialView, camera_framing, force_scale_m_per_n, root_pose

SIM = "/sim"
GHOST = "/sim_b"
GHOST_OPACITY = 0.35
TEXT_INTERVAL_S = 0.1
IDLE_TEXT = "No trial loaded: select a candidate, then **Play**."
NONE = "none"

CandidateList = Callable[[], list[tuple[Candidate, TrialResult | None]]]


class PlaybackPanel:
    """Plays one trial at a time; `player` is the current TrialPlayer (None when nothing is loaded).

    `show_static(visible)` is the app's: it hides what inspection and authoring draw while a trial plays;
    `candidates()` lists the session's candidates and results (what Compare offers).
    """

    def __init__(
        self,
        context: StudioContext,
        selection: Selection,
        *,
        show_static: Callable[[bool], None],
        candidates: CandidateList | None = None,
    ) -> None:
        self.context = context
        self.selection = selection
        self.show_static = show_static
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
        self._scrubber_echo = False
        self._fast = False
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
        self.plots = TrialPlots(gui)
        self.plot = self.plots.handles["drift"]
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
            self.fast_rendering = gui.add_checkbox(
                "Fast rendering while playing",
                True,
                hint="no shadows and no environment lighting while a trial plays (software WebGL draws far more frames)",
            )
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
        self.definitions.content = "\n".join(
            f"- **{o}**: {d}" for o, d in explain(TrialResult(0, "outer", "good", ""), session.scene.config).definitions
        )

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
        return self.context.session.folder.path / ROBUSTNESS_JSONL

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
                grasp = timeline.result.is_grasp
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
                self._on_done(timeline.result)
        self.frame_camera()
        if autoplay:
            self._set_fast(bool(self.fast_rendering.value))
            self.player.play()
        return self.player

    def load_selected(self, *, autoplay: bool = False) -> TrialPlayer | None:
        """Load the selected candidate (with its batch result, to compare)."""
        candidate, batch_result = self.selection.candidate, self.selection.result
        if candidate is None:
            self.context.notify("No candidate selected", "click a marker or use the index slider")
            return None
        return self.load(candidate, batch_result=batch_result, autoplay=autoplay)

    def open_trial(self, label: str, *, autoplay: bool = False) -> TrialPlayer | None:
        """Open one of the loaded candidate's trials (its own, a re-trial, a push) by label."""
        if self.candidate is None:
            return None
        source = next((s for s in self.sources if s.label == label), None)
        if source is None:
            return None
        candidate, batch = self.candidate, self.batch_result
        sources = self.sources
        player = self.load(
            candidate, batch_result=batch if label == NOMINAL else None, autoplay=autoplay, source=source
        )
        self.sources = sources
        return player

    def _on_trial_choice(self) -> None:
        label = str(self.trial_choice.value)
        if self.source is not None and label != self.source.label:
            self.open_trial(label)

    def close(self) -> None:
        """Stop the current player's thread (the view stays)."""
        if self.player is not None:
            self.player.close()
            self.player = None

    def unload(self) -> None:
        """Stop the trial and go back to the candidates view."""
        self.close()
        self._set_fast(False)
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

    @staticmethod
    def _set_options(handle: viser.GuiDropdownHandle, options: list[str], value: str) -> None:
        handle.options = tuple(options)
        handle.value = value

    # ------------------------------------------------------------------ compare

    def _refresh_compare_options(self) -> None:
        own = [f"this candidate: {s.label}" for s in self.sources if s.label != NOMINAL]
        others = [
            f"candidate {c.id}"
            for c, _ in self.list_candidates()
            if self.candidate is None or c.id != self.candidate.id
        ]
        self._set_options(self.compare_choice, [NONE, *own, *others], NONE)

    def _on_compare_choice(self) -> None:
        choice = str(self.compare_choice.value)
        if choice == NONE:
            self.clear_compare()
        elif self.compare_source is None or self.compare_source.label != choice:
            self.compare_with(choice)

    def compare_with(self, choice: str | Candidate) -> Timeline | None:
        """Show a second trial beside the loaded one: a Candidate, "candidate N", or "this candidate: <trial>"."""
        if self.timeline is None:
            return None
        if isinstance(choice, Candidate):
            source = TrialSource(f"candidate {choice.id}", choice)
        elif choice.startswith("this candidate: "):
            label = choice.removeprefix("this candidate: ")
            found = next((s for s in self.sources if s.label == label), None)
            if found is None:
                return None
            source = TrialSource(
                choice, found.candidate, found.perturbation, found.disturb, found.push, found.offset_m, found.offset_deg
            )
        else:
            wanted = int(choice.split()[-1])
            candidate = next((c for c, _ in self.list_candidates() if c.id == wanted), None)
            if candidate is None:
                return None
            source = TrialSource(choice, candidate)
        with self.context.lock:
            self.compare_timeline = source.record(self.context.session.scene)
            self.compare_source = source
        assert self.view_b is not None and self.source is not None
        self.view_b.visible = True
        self._update_compare_text()
        self._redraw(frame=True)
        return self.compare_timeline

    def _update_compare_text(self) -> None:
        a, b, source_a, source_b = self.timeline, self.compare_timeline, self.source, self.compare_source
        if a is None or b is None or source_a is None or source_b is None:
            return
        self.compare_text.content = compare_table(
            a,
            b,
            labels=(f"candidate {a.candidate.id} {source_a.label}", source_b.label),
            descriptions=(source_a.description, source_b.description),
        )

    def clear_compare(self) -> None:
        """Back to one trial."""
        self.compare_timeline = None
        self.compare_source = None
        self.compare_text.content = ""
        if self.view_b is not None:
            self.view_b.visible = False
        if self.timeline is not None:
            self._redraw(frame=True)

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
        self._set_fast(bool(self.fast_rendering.value))
        self.player.play()
        return self.player

    def _set_fast(self, fast: bool) -> None:
        """Light rendering (no shadows, no environment map) while playing; the full look when paused."""
        if fast == self._fast:
            return
        self._fast = fast
        scene = self.context.server.scene
        scene.configure_default_lights(True, cast_shadow=not fast)
        if fast:
            scene.configure_environment_map(hdri=None)
        else:
            scene.configure_environment_map()

    def pause(self) -> None:
        """Pause the trial (the markers of the tick shown are drawn)."""
        if self.player is not None:
            self.player.pause()
            self._set_fast(False)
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
        if self._scrubber_echo:  # the panel moving the slider to the tick shown, not the user
            return
        if self.player is not None and int(self.scrubber.value) != self.player.tick:
            self.player.seek(int(self.scrubber.value))

    # ------------------------------------------------------------------ drawing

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

    def _update_text(self, timeline: Timeline, tick: int) -> None:
        self.status.content = status_text(timeline, tick)
        if int(self.scrubber.value) != tick:
            self._scrubber_echo = True
            try:
                self.scrubber.value = tick
            finally:
                self._scrubber_echo = False
        player = self.player
        if player is None or not player.playing or player.done:
            # Plots and the actuator table follow the tick when paused or scrubbing; while playing, redrawing
            # three plots ten times a second costs a software-rendered tab most of its frames.
            timelines = [timeline] if self.compare_timeline is None else [timeline, self.compare_timeline]
            self.plots.update(timelines, tick)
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
        self._set_fast(False)
        timeline = self.timeline
        verdict = explain(result, self.context.session.scene.config, timeline)
        text = verdict_markdown(result, verdict, self.batch_result)
        self.verdict.content = text

    # ------------------------------------------------------------------ share

    def trial_to_share(self) -> SharedTrial | None:
        """The trial loaded now, for the share panel (None when nothing is loaded)."""
        if self.timeline is None or self.source is None:
            return None
        return SharedTrial(self.timeline, self.source.label, str(self.view.value))
