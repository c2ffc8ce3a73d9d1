"""Playback panel: the selected candidate's trial in real time (play, pause, step, restart, speed
0.1x-1x), MuJoCo body poses streamed to the browser, the phase, contacts as points and a live uPlot of
the object's drift in the gripper frame; the outcome and score when it ends (the batch's own, since
`core.sim.trial.step_trial` is the only stepping function).

The gripper's meshes are sent once, one node per body under `/sim`; each frame only sets the body
nodes' poses inside `server.atomic()`. `/sim` maps the simulation world into the studio's frame:
"gripper" view (default): g_ref stays at the candidate's pose (where its marker was drawn) and the
object moves only as it moves in the gripper, which is what the score measures; "world" view: as
simulated, gravity down and the gripper lifting (shifted so the object starts in frame).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser
from viser import uplot

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import invert_transform, matrix_to_quat, quat_angle
from graspstudio.core.grippers.base import WORLD_T_GRIPPER_REST
from graspstudio.core.render.visual import body_meshes, body_poses, object_contacts, world_T_body
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.sim.trial import TrialState
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.markers import OBJECT_COLOUR
from graspstudio.studio.player import MAX_SPEED, MIN_SPEED, TrialPlayer
from graspstudio.studio.selection import Selection

SIM = "/sim"
TEXT_INTERVAL_S = 0.1
VIEWS = ("gripper", "world")
CONTACT_COLOUR = (230, 30, 30)
IDLE_TEXT = "No trial loaded: select a candidate, then **Play**."


class PlaybackPanel:
    """Plays one trial at a time; `player` is the current TrialPlayer (None when nothing is loaded).

    `show_static(visible)` is the app's: it hides what inspection and authoring draw while a trial plays.
    """

    def __init__(self, context: StudioContext, selection: Selection, *, show_static: Callable[[bool], None]) -> None:
        self.context = context
        self.selection = selection
        self.show_static = show_static
        gui = context.server.gui
        self.player: TrialPlayer | None = None
        self.candidate: Candidate | None = None
        self.batch_result: TrialResult | None = None
        self.last_result: TrialResult | None = None
        self.frames_sent = 0
        self._last_text = 0.0
        self._frame_lock = threading.Lock()
        self.body_ids: np.ndarray = np.zeros(0, dtype=np.int64)
        self.body_handles: list[viser.FrameHandle] = []
        self.root: viser.FrameHandle | None = None
        self.contacts: viser.PointCloudHandle | None = None

        self.title = gui.add_markdown(IDLE_TEXT)
        self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY, color="green")
        self.play_button.on_click(lambda _: self.play())
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        self.pause_button.on_click(lambda _: self.pause())
        self.step_button = gui.add_button(
            "Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="one tick (20 ms of sim time)"
        )
        self.step_button.on_click(lambda _: self.step())
        self.restart_button = gui.add_button("Restart", icon=viser.Icon.ROTATE)
        self.restart_button.on_click(lambda _: self.restart())
        self.stop_button = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, hint="back to the candidates")
        self.stop_button.on_click(lambda _: self.unload())
        self.speed = gui.add_slider("Speed", MIN_SPEED, MAX_SPEED, 0.1, 1.0, hint="times real time")
        self.speed.on_update(lambda _: self._on_speed())
        self.view = gui.add_dropdown(
            "View",
            VIEWS,
            initial_value="gripper",
            hint="gripper: the gripper stays at the candidate's pose; world: as simulated",
        )
        self.view.on_update(lambda _: self._place_root())
        self.show_contacts = gui.add_checkbox("Show contacts", True)
        self.status = gui.add_markdown("")
        self.plot = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.zeros(1)),
            series=(
                uplot.Series(label="t (s)"),
                uplot.Series(label="translation (mm)", stroke="#d62728", width=2, scale="mm"),
                uplot.Series(label="rotation (deg)", stroke="#1f77b4", width=2, scale="deg"),
            ),
            scales={"x": uplot.Scale(time=False), "mm": uplot.Scale(auto=True), "deg": uplot.Scale(auto=True)},
            axes=(uplot.Axis(), uplot.Axis(scale="mm", label="mm"), uplot.Axis(scale="deg", label="deg", side=1)),
            title="Object drift in the gripper frame",
            aspect=1.6,
        )
        self.result = gui.add_markdown("")
        selection.subscribe(lambda _: self._update_idle_title())
        self.on_session()

    # ------------------------------------------------------------------ scene

    def on_session(self) -> None:
        """(Re)build the `/sim` tree for the session's scene: one node per body, meshes sent once."""
        scene = self.context.server.scene
        session = self.context.session
        model_scene = session.scene
        self.root = scene.add_frame(SIM, show_axes=False, visible=False)
        meshes = body_meshes(model_scene)
        ids = sorted({m.body for m in meshes} | {model_scene.object_body, model_scene.g_ref_body})
        self.body_ids = np.array(ids, dtype=np.int64)
        size = self.context.object_size()
        self.body_handles = []
        for body in ids:
            name = f"{SIM}/body_{body}"
            show_axes = body == model_scene.g_ref_body
            self.body_handles.append(
                scene.add_frame(name, show_axes=show_axes, axes_length=0.4 * size, axes_radius=0.01 * size)
            )
        for index, mesh in enumerate(meshes):
            scene.add_mesh_simple(
                f"{SIM}/body_{mesh.body}/mesh_{index}",
                vertices=mesh.vertices,
                faces=mesh.faces,
                color=mesh.rgb255,
                flat_shading=True,
            )
        obj = session.prepared.mesh
        scene.add_mesh_simple(
            f"{SIM}/body_{model_scene.object_body}/object",
            vertices=np.asarray(obj.vertices, np.float32),
            faces=np.asarray(obj.faces, np.uint32),
            color=OBJECT_COLOUR,
            side="double",
        )
        self.contacts = scene.add_point_cloud(
            f"{SIM}/contacts",
            points=np.zeros((1, 3), np.float32),
            colors=CONTACT_COLOUR,
            point_size=max(0.002, 0.05 * size),
            point_shape="circle",
            precision="float32",
            visible=False,
        )

    # ------------------------------------------------------------------ loading

    def load(
        self, candidate: Candidate, *, batch_result: TrialResult | None = None, autoplay: bool = False
    ) -> TrialPlayer:
        """Start a trial for `candidate` (paused unless `autoplay`) and switch the view to it."""
        self.close()
        with self.context.lock:
            scene = self.context.session.scene
            self.candidate = candidate
            self.batch_result = batch_result
            self.last_result = None
            self.frames_sent = 0
            self.player = TrialPlayer(
                scene, candidate, on_frame=self._on_frame, on_done=self._on_done, speed=bounded(self.speed)
            )
            self.title.content = (
                f"**Trial of candidate {candidate.id}** ({candidate.mode}"
                f"{', ' + candidate.source if candidate.source else ''})"
            )
            self.result.content = ""
            self._place_root()
            self.show_static(False)
            assert self.root is not None
            self.root.visible = True
            self._on_frame(self.player.state)
            if self.player.result is not None:  # decided before any step (collision)
                self._on_done(self.player.result)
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
        self.candidate = None
        if self.root is not None:
            self.root.visible = False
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
        """Play the loaded trial (from the start when it has ended); loads the selected candidate first
        when nothing is loaded or the selection changed."""
        if self._needs_loading():
            return self.load_selected(autoplay=True)
        assert self.player is not None
        if self.player.done:
            self.player.restart()
        self.player.play()
        return self.player

    def pause(self) -> None:
        """Pause the trial."""
        if self.player is not None:
            self.player.pause()

    def step(self) -> None:
        """Advance one tick (loading the selected candidate first if nothing is loaded)."""
        if self._needs_loading() and self.load_selected() is None:
            return
        assert self.player is not None
        self.player.step()

    def restart(self) -> None:
        """Back to the placement, paused."""
        if self.player is not None:
            self.player.restart()
            self.last_result = None
            self.result.content = ""

    def _on_speed(self) -> None:
        if self.player is not None:
            self.player.speed = bounded(self.speed)

    # ------------------------------------------------------------------ streaming

    def root_pose(self, state: TrialState) -> np.ndarray:
        """viser_T_world, the pose of `/sim` for the view at the state's time (4x4)."""
        candidate = state.candidate
        if self.view.value == "gripper":
            # object_T_gripper of the candidate times gripper_T_world now: g_ref stays put.
            return candidate.object_T_gripper.matrix @ invert_transform(
                world_T_body(state.data, state.scene.g_ref_body)
            )
        # The placement pose (Scene.place_object): world_T_gripper at rest times the candidate.
        world_T_object = (WORLD_T_GRIPPER_REST @ candidate.gripper_T_object).matrix
        bounds = self.context.object_bounds()
        centre = 0.5 * (bounds[0] + bounds[1])
        viser_T_world = np.eye(4)
        viser_T_world[:3, 3] = centre - (world_T_object[:3, :3] @ centre + world_T_object[:3, 3])
        return viser_T_world

    def _set_root(self, state: TrialState) -> None:
        assert self.root is not None
        viser_T_world = self.root_pose(state)
        self.root.position = tuple(float(v) for v in viser_T_world[:3, 3])
        self.root.wxyz = tuple(float(v) for v in matrix_to_quat(viser_T_world[:3, :3]))

    def _place_root(self) -> None:
        if self.player is not None and self.root is not None:
            self._set_root(self.player.state)

    def _on_frame(self, state: TrialState) -> None:
        """Stream one frame: every body's pose (atomically), contacts, and at most 10 Hz the text and plot."""
        server = self.context.server
        positions, quats = body_poses(state.data, self.body_ids)
        with self._frame_lock:
            with server.atomic():
                self._set_root(state)
                for handle, position, quat in zip(self.body_handles, positions, quats, strict=True):
                    handle.position = position
                    handle.wxyz = quat
                if self.contacts is not None:
                    points, _ = object_contacts(state.scene, state.data)
                    if len(points) and self.show_contacts.value:
                        self.contacts.points = points.astype(np.float32)
                        self.contacts.visible = True
                    elif self.contacts.visible:
                        self.contacts.visible = False
            self.frames_sent += 1
            now = time.monotonic()
            if state.done or now - self._last_text >= TEXT_INTERVAL_S:
                self._last_text = now
                self._update_text(state)

    def _update_text(self, state: TrialState) -> None:
        score = state.running_score()
        drift_m, drift_rad = state.drift()
        left, right = state.fingers_touching()
        self.status.content = (
            f"phase **{state.phase}** · t = {state.time_s:.2f} s · "
            f"{'both fingers' if left and right else 'one finger' if left or right else 'no finger'} touching  \n"
            f"drift {drift_m * 1e3:.1f} mm / {np.degrees(drift_rad):.1f}° · running score "
            f"{'-' if score is None else f'{score.score:.3f}'}"
        )
        n = state.num_records
        if n >= 1:
            records = state.records[:n]
            t = records[:, 0]
            mm = 1e3 * np.linalg.norm(records[:, 1:4] - records[0, 1:4], axis=1)
            deg = np.degrees(quat_angle(records[:, 4:8], records[0, 4:8]))
            self.plot.data = (t, mm, deg)
        else:
            self.plot.data = (np.zeros(1), np.zeros(1), np.zeros(1))

    def _on_done(self, result: TrialResult) -> None:
        self.last_result = result
        text = f"**Outcome: {result.outcome}** · score {result.score:.3f}  \n{result.reason}"
        batch = self.batch_result
        if batch is not None:
            same = batch.outcome == result.outcome and abs(batch.score - result.score) < 1e-9
            text += (
                f"  \nbatch result: {batch.outcome}, score {batch.score:.3f} ({'the same' if same else 'DIFFERENT'})"
            )
        self.result.content = text
