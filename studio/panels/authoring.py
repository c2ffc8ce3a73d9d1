"""Authoring panel (manual ground truth): a ghost gripper on a transform gizmo, snap-to-surface by a
server-side ray cast when the object is clicked (TCP on the clicked point, approach along the inward
normal), an opening slider, a live gripper/object collision indicator, "Test in simulation" (the
authored grasp played in real time), and the ground-truth list: add, select, delete, undo, save to and
load from a grasps.xml (kind manual) in the run folder."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import viser
from numpy.typing import ArrayLike

from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.formats.isaac_grasp import isaac_grasp_text
from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle, quat_from_rpy_deg, quat_to_rpy_deg
from graspstudio.core.render.visual import (
    GraspProbe,
    PoseCheck,
    approach_pose,
    body_meshes,
    gripper_marker_mesh,
    ray_cast,
)
from graspstudio.core.run.claim import RUN_OUTPUTS
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.vocabulary import MODES, Mode, Outcome
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import DEFAULT_FILE, MANUAL, GroundTruth
from graspstudio.studio.paths import inside
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.selection import Selection

GIZMO = "/author/gizmo"
MANUAL_CANDIDATE_ID = -1
"""Id of the candidate a "Test in simulation" plays (not one of the set's)."""
TRUTH = "/author/truth"
GHOST_OPACITY = 0.55
GHOST_COLOURS = {"free": (235, 90, 200), "touching": (60, 190, 90), "colliding": (230, 50, 50)}
"""The ghost: its own pink when free (no outcome, the object or the selection uses it)."""
TRUTH_COLOUR = (150, 20, 110)
"""Authored grasps: a deep magenta, the ghost's family but darker."""
ROTATIONS = ("90° approach", "180° approach", "90° closing", "180° closing")
"""Turns of the ghost about its own approach (g_ref +z) or closing (g_ref +x) axis, about the TCP."""
_ROTATION_AXES = {"approach": np.array([0.0, 0.0, 1.0]), "closing": np.array([1.0, 0.0, 0.0])}
INDICATOR_COLOURS = {"free": (40, 175, 70), "touching": (225, 170, 20), "colliding": (220, 40, 40)}


NONE_OPTION = "(none)"


def _dot(state: str) -> str:
    r, g, b = INDICATOR_COLOURS[state]
    return f'<span style="color:rgb({r},{g},{b})">&#9679;</span>'


def _state(check: PoseCheck) -> str:
    if check.colliding:
        return "colliding"
    return "touching" if check.in_contact else "free"


class AuthoringPanel:
    """Authoring state: the gizmo pose (object_T_gripper), the opening, the ground-truth list.

    `play(candidate)` is the app's: it plays a candidate in the playback panel (for "Test in simulation").
    The app hands the object mesh to `attach_object` (clicks snap; in snap mode drags too, and the
    camera stays put), hears `on_ghost_shown(shown)` (the candidates step aside while authoring) and
    `on_ground_truth(object_T_gripper poses)` after every change to the list. "Copy selected candidate"
    reads `selection`.
    """

    def __init__(
        self,
        context: StudioContext,
        *,
        play: Callable[[Candidate], TrialPlayer],
        selection: Selection | None = None,
        on_ghost_shown: Callable[[bool], None] = lambda shown: None,
        on_ground_truth: Callable[[list[Pose]], None] = lambda poses: None,
    ) -> None:
        self.context = context
        self.play = play
        self.selection = selection or Selection()
        self.on_ghost_shown = on_ghost_shown
        self.on_ground_truth = on_ground_truth
        self.object_handle: viser.MeshHandle | None = None
        self.truth_markers: viser.BatchedMeshHandle | None = None
        self.test_thread: threading.Thread | None = None
        self.last_export: str | None = None
        self._syncing = False
        self._editing_fields = False
        gui = context.server.gui
        self.ground_truth = GroundTruth()
        self.check: PoseCheck | None = None
        """Collision state at the gizmo pose and the slider's opening."""
        self.start_check: PoseCheck | None = None
        """Collision state at the gizmo pose as the trial starts (fingers open): the trial's pre-check."""
        self.last_test: tuple[Pose, TrialPlayer] | None = None
        self.updates = 0
        self._lock = threading.RLock()
        self._visible = True
        self.gizmo: viser.TransformControlsHandle | None = None
        self.ghost_frames: list[viser.FrameHandle] = []
        self.ghost_meshes: list[viser.MeshHandle] = []
        self.ghost_bodies = np.zeros(0, dtype=np.int64)
        self._ghost_state = ""

        self.show = gui.add_checkbox("Show ghost gripper", False, hint="the ghost gripper and its gizmo")
        self.show.on_update(lambda _: self.set_visible(self._visible))
        self.snap = gui.add_checkbox("Click on the object snaps the gripper", True, hint="while the ghost is shown")
        self.snap_mode = gui.add_checkbox(
            "Snap mode (camera stays)",
            False,
            hint="clicks and drags on the object always snap and never orbit the camera; the gizmo is hidden",
        )
        self.snap_mode.on_update(lambda _: self._on_snap_mode())
        fingers = context.session.gripper.finger_geometry
        finger_mm = round(fingers.finger_length_m * 1e3, 1)
        self.depth = gui.add_slider(
            "Snap depth (mm)",
            0.0,
            finger_mm,
            0.5,
            round(0.5 * finger_mm * 2) / 2,
            hint="how far the TCP goes below the clicked point along the approach (default half a finger)",
        )
        max_mm = round(fingers.max_opening_m * 1e3, 1)
        self.opening = gui.add_slider("Opening (mm)", 0.0, max_mm, 0.5, max_mm)
        self.opening.on_update(lambda _: self.refresh())
        self.mode = gui.add_dropdown("Mode", MODES, initial_value=Mode.OUTER)
        self.mode.on_update(lambda _: self.refresh())
        self.indicator = gui.add_markdown("")
        self.position_mm = gui.add_vector3(
            "TCP (mm)", (0.0, 0.0, 0.0), step=0.1, hint="object_T_gripper position: the TCP in the object frame"
        )
        self.position_mm.on_update(lambda _: self._on_fields())
        self.rpy_deg = gui.add_vector3(
            "Roll/pitch/yaw (°)",
            (0.0, 0.0, 0.0),
            step=0.1,
            hint="object_T_gripper rotation R = Rz(yaw)·Ry(pitch)·Rx(roll); g_ref +z approach, +x closing",
        )
        self.rpy_deg.on_update(lambda _: self._on_fields())
        self.copy_button = gui.add_button(
            "Copy selected candidate", icon=viser.Icon.COPY, hint="put the ghost at the selected candidate's pose"
        )
        self.copy_button.on_click(lambda event: self._copy_clicked(event.client))
        self.rotate = gui.add_button_group("Turn", ROTATIONS)
        self.rotate.on_click(lambda event: self.turn(event.target.value))
        self.test_button = gui.add_button("Test in simulation", icon=viser.Icon.FLASK)
        self.test_button.on_click(lambda _: self.test_in_simulation())
        self.test_text = gui.add_markdown("Not tested yet.")
        self.add_button = gui.add_button("Add to ground truth", icon=viser.Icon.PLUS, color="green")
        self.add_button.on_click(lambda _: self.add_current())
        with gui.add_folder("Ground truth"):
            self.list = gui.add_dropdown("Authored grasps", (NONE_OPTION,))
            self.select_button = gui.add_button("Select", hint="move the ghost to this grasp")
            self.select_button.on_click(lambda _: self.select(self.list_index()))
            self.delete_button = gui.add_button("Delete", icon=viser.Icon.TRASH, color="red")
            self.delete_button.on_click(lambda _: self.delete(self.list_index()))
            self.undo_button = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
            self.undo_button.on_click(lambda _: self.undo())
            self.file_name = gui.add_text("File (in the run folder)", DEFAULT_FILE)
            self._confirm_overwrite: Path | None = None
            self.save_button = gui.add_button("Save", icon=viser.Icon.DEVICE_FLOPPY)
            self.save_button.on_click(lambda event: self._report(self.save, event.client, "Saved"))
            self.load_button = gui.add_button("Load", icon=viser.Icon.FOLDER_OPEN)
            self.load_button.on_click(lambda event: self._report(self.load, event.client, "Loaded"))
            self.list_text = gui.add_markdown("")
            self.export_button = gui.add_button(
                "Export isaac_grasp (YAML)",
                icon=viser.Icon.DOWNLOAD,
                hint="the list as `graspstudio export --format isaac_grasp` writes it, as a download",
            )
            self.export_button.on_click(lambda event: self._export_clicked(event.client))
        self.on_session()

    # ------------------------------------------------------------------ session and scene

    def on_session(self) -> None:
        """New scene: a new probe, the ghost rebuilt, the gizmo over the object, the ground truth reloaded."""
        context = self.context
        session = context.session
        with self._lock:
            self.probe = GraspProbe(session.scene)
            self.marker_vertices, self.marker_faces = gripper_marker_mesh(session.gripper.finger_geometry)
            self.size = context.object_size()
            scene = context.server.scene
            self.gizmo = scene.add_transform_controls(
                GIZMO, scale=max(0.02, 1.2 * self.size), line_width=3.0, depth_test=False, visible=self._shown()
            )
            self.gizmo.on_update(self._on_gizmo)
            meshes = body_meshes(session.scene)
            self.ghost_bodies = np.array(sorted({m.body for m in meshes}), dtype=np.int64)
            self.ghost_frames = [
                scene.add_frame(f"{GIZMO}/ghost_{body}", show_axes=False) for body in self.ghost_bodies
            ]
            self.ghost_meshes = [
                scene.add_mesh_simple(
                    f"{GIZMO}/ghost_{m.body}/mesh_{i}",
                    vertices=m.vertices,
                    faces=m.faces,
                    color=GHOST_COLOURS["free"],
                    opacity=GHOST_OPACITY,
                    flat_shading=True,
                    cast_shadow=False,
                    receive_shadow=False,
                )
                for i, m in enumerate(meshes)
            ]
            self._ghost_state = "free"
            self.ground_truth = GroundTruth()
            saved = session.folder.path / DEFAULT_FILE
            if saved.is_file():
                try:
                    self.ground_truth.load(saved, undoable=False)
                except Exception as exc:
                    context.error(exc, title="Cannot read the saved ground truth")
            self.set_pose(self.default_pose())
            self._update_list()
            self.test_text.content = "Not tested yet."

    def default_pose(self) -> Pose:
        """From above onto the object's top, closing across its narrower side, the TCP half the object's
        height (at most half a finger) below the top surface."""
        bounds = self.context.object_bounds()
        centre = 0.5 * (bounds[0] + bounds[1])
        extent = bounds[1] - bounds[0]
        hint = np.array([1.0, 0.0, 0.0]) if extent[0] <= extent[1] else np.array([0.0, 1.0, 0.0])
        depth = min(0.5 * extent[2], 0.5 * self.context.session.gripper.finger_geometry.finger_length_m)
        hit = ray_cast(self.context.prepared.mesh, [centre[0], centre[1], bounds[1][2] + self.size], [0.0, 0.0, -1.0])
        if hit is None:
            return approach_pose(
                [centre[0], centre[1], bounds[1][2]], [0.0, 0.0, 1.0], closing_hint=hint, depth_m=depth
            )
        return approach_pose(hit.point, hit.normal, closing_hint=hint, depth_m=depth)

    def _shown(self) -> bool:
        return self._visible and bool(self.show.value)

    def set_visible(self, visible: bool) -> None:
        """Show or hide the gizmo and ghost (hidden while a trial plays, or when unticked); in snap mode
        the ghost shows without its gizmo, so that the gizmo cannot catch clicks meant for the object."""
        self._visible = visible
        if self.gizmo is not None:
            self.gizmo.visible = self._shown()
            self.gizmo.disable_axes = self.gizmo.disable_rotations = self.gizmo.disable_sliders = bool(
                self.snap_mode.value
            )
        if self.truth_markers is not None:
            self.truth_markers.visible = visible
        self.on_ghost_shown(self._shown())

    # ------------------------------------------------------------------ the object: clicks and snap mode

    def attach_object(self, handle: viser.MeshHandle) -> None:
        """The object mesh of the current scene: clicks on it snap; in snap mode, so do drags."""
        self.object_handle = handle
        handle.on_click(self.on_object_click)
        self._on_snap_mode()

    def _on_snap_mode(self) -> None:
        """Snap mode: a drag binding on the object makes the viewer lock its camera on every press there
        (viser's own rule), and the gizmo's handles are disabled; the ghost is shown."""
        handle = self.object_handle
        if handle is not None:
            handle.remove_drag_callback("all")
            if self.snap_mode.value:
                handle.on_drag(self.on_object_drag)
        if self.snap_mode.value and not self.show.value:
            self.show.value = True  # runs set_visible
        else:
            self.set_visible(self._visible)

    def on_object_drag(self, event: viser.SceneNodeDragEvent) -> None:
        """A press on the object that moved (snap mode): snap where it was pressed, when released."""
        if event.phase != "end" or not self._shown():
            return
        origin = np.asarray(event.client.camera.position, dtype=float)
        self.snap_to(origin, np.asarray(event.start_position, dtype=float) - origin)

    # ------------------------------------------------------------------ pose

    @property
    def pose(self) -> Pose:
        """The authored `object_T_gripper` (the gizmo's pose in the object frame)."""
        assert self.gizmo is not None
        with self._lock:  # position and orientation of the same update
            return Pose.from_arrays(np.array(self.gizmo.position, dtype=float), np.array(self.gizmo.wxyz, dtype=float))

    @property
    def opening_m(self) -> float:
        """The slider's opening in metres."""
        return bounded(self.opening) * 1e-3

    def set_pose(self, object_T_gripper: Pose) -> None:
        """Move the gizmo (and ghost) to a pose and re-check collisions."""
        assert self.gizmo is not None
        with self._lock:
            self.gizmo.position = tuple(float(v) for v in object_T_gripper.pos)
            self.gizmo.wxyz = tuple(float(v) for v in object_T_gripper.quat)
            self.refresh()

    def _sync_fields(self, pose: Pose) -> None:
        """Show the pose in the numeric fields (without that counting as an edit). Not after an edit of
        the fields themselves: an echo could overwrite a field the user is typing into."""
        if self._editing_fields:
            return
        self._syncing = True
        try:
            self.position_mm.value = tuple(round(1e3 * float(v), 3) for v in pose.pos)
            self.rpy_deg.value = tuple(round(float(v), 3) for v in quat_to_rpy_deg(pose.quat))
        finally:
            self._syncing = False

    def _on_fields(self) -> None:
        """The numeric fields were edited: the ghost goes to exactly that pose."""
        if self._syncing:
            return
        self._editing_fields = True
        try:
            self.set_pose(self.pose_from_fields())
        finally:
            self._editing_fields = False

    def pose_from_fields(self) -> Pose:
        """The pose the numeric fields describe (mm and degrees, in the gripper convention)."""
        # The browser may send anything: keep the TCP within a metre and the angles finite.
        position = np.clip(np.nan_to_num(np.asarray(self.position_mm.value, dtype=float)), -1e3, 1e3) * 1e-3
        rpy = np.clip(np.nan_to_num(np.asarray(self.rpy_deg.value, dtype=float)), -360.0, 360.0)
        return Pose.from_arrays(position, quat_from_rpy_deg(rpy))

    def copy_selected(self) -> Pose | None:
        """Put the ghost at the selected candidate's pose (and its mode and opening); None when nothing is
        selected."""
        candidate = self.selection.candidate
        if candidate is None:
            return None
        self.show.value = True
        self.mode.value = candidate.mode
        if candidate.opening_m is not None:
            self.opening.value = float(np.clip(round(candidate.opening_m * 1e3 * 2) / 2, 0.0, float(self.opening.max)))
        pose = candidate.object_T_gripper
        self.set_pose(pose)
        return pose

    def _copy_clicked(self, client: viser.ClientHandle | None) -> None:
        if self.copy_selected() is None:
            self.context.notify("Nothing selected", "select a candidate (Candidates tab) first", client=client)

    def turn(self, which: str) -> Pose:
        """Turn the ghost 90° or 180° about its own approach or closing axis, about the TCP."""
        degrees, axis = which.split("° ")
        turn = Pose.from_arrays(np.zeros(3), quat_from_axis_angle(_ROTATION_AXES[axis], np.radians(float(degrees))))
        pose = self.pose @ turn
        self.set_pose(pose)
        return pose

    def _on_gizmo(self, _event: viser.TransformControlsEvent) -> None:
        self.refresh()

    def snap_to(self, ray_origin: ArrayLike, ray_direction: ArrayLike) -> Pose | None:
        """Ray-cast the object (server side) and put the TCP on the hit, approach along the inward normal,
        keeping the current closing axis as well as it can. None when the ray misses."""
        hit = ray_cast(self.context.prepared.mesh, np.asarray(ray_origin), np.asarray(ray_direction))
        if hit is None:
            return None
        closing = self.pose.matrix[:3, 0]
        pose = approach_pose(hit.point, hit.normal, closing_hint=closing, depth_m=bounded(self.depth) * 1e-3)
        self.set_pose(pose)
        return pose

    def on_object_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the object mesh: snap the gripper there (while the ghost is shown and snapping is on,
        or always in snap mode)."""
        if not (self.snap.value or self.snap_mode.value) or not self._shown():
            return
        if self.snap_to(event.ray_origin, event.ray_direction) is None:
            self.context.notify("Missed", "the click ray does not meet the object mesh", client=event.client)

    def refresh(self) -> None:
        """Collision checks for the current pose and opening; ghost fingers, colour and indicator."""
        if self.gizmo is None:
            return
        with self._lock:
            self.updates += 1
            pose = self.pose
            gripper_T_object = pose.inverse()
            self.start_check = self.probe.trial_start_check(gripper_T_object, mode=self.mode.value)
            self.check = self.probe.check(gripper_T_object, self.opening_m)  # last: the ghost uses its joints
            positions, quats = self.probe.body_poses_in_gref(self.ghost_bodies)
            with self.context.server.atomic():
                for frame, position, quat in zip(self.ghost_frames, positions, quats, strict=True):
                    frame.position = position
                    frame.wxyz = quat
                state = _state(self.check)
                if state != self._ghost_state:
                    self._ghost_state = state
                    for mesh in self.ghost_meshes:
                        mesh.color = GHOST_COLOURS[state]
            self.indicator.content = self._indicator_text()
            self._sync_fields(pose)

    def _indicator_text(self) -> str:
        check, start = self.check, self.start_check
        assert check is not None and start is not None
        words = {
            "free": f"{_dot('free')} free",
            "touching": f"{_dot('touching')} touching",
            "colliding": f"{_dot('colliding')} **colliding**, {check.penetration_m * 1e3:.1f} mm deep",
        }
        first = f"at {self.opening.value:.1f} mm: {words[_state(check)]}"
        fingers = "closed" if self.mode.value == Mode.INNER else "open"
        if start.colliding:
            second = (
                f"as the trial starts (fingers {fingers}): {_dot('colliding')} **collision**, "
                f"{start.penetration_m * 1e3:.1f} mm "
                f"> {start.limit_m * 1e3:.1f} mm: the trial would stop at once"
            )
        else:
            second = f"as the trial starts (fingers {fingers}): {_dot('free')} no collision"
        return first + "  \n" + second

    # ------------------------------------------------------------------ simulate, ground truth

    def authored_candidate(self) -> Candidate:
        """The authored grasp as a candidate (id -1, source manual)."""
        return Candidate(
            id=MANUAL_CANDIDATE_ID,
            mode=self.mode.value,
            gripper_T_object=self.pose.inverse(),
            opening_m=self.opening_m,
            source=MANUAL,
        )

    def test_in_simulation(self) -> TrialPlayer:
        """Play the authored grasp in real time (drawn where the ghost is); its verdict shows here, in
        the Authoring tab, when the trial ends."""
        pose = self.pose
        self.show.value = True
        candidate = self.authored_candidate()
        player = self.play(candidate)
        self.last_test = (pose, player)
        self.test_text.content = "Testing: the trial plays in the 3D view…"
        self.test_thread = self.context.run_in_thread(self._await_test, pose, player, name="studio-author-test")
        return player

    def _await_test(self, pose: Pose, player: TrialPlayer) -> None:
        done = player.wait_done(timeout=600.0)
        deadline = time.monotonic() + 10.0
        while done and player.result is None and time.monotonic() < deadline:  # set just after `done`
            time.sleep(0.01)
        if player.result is None:
            if self.last_test is not None and self.last_test[1] is player:
                self.test_text.content = "The test was stopped before it ended."
            return
        if self.last_test is not None and self.last_test[1] is player:
            self.test_text.content = self.test_verdict(pose, player.result)

    def test_verdict(self, pose: Pose, result: TrialResult) -> str:
        """What the last test found, as markdown (core's outcome, score and reason)."""
        verdict = "holds" if Outcome(result.outcome).is_grasp else "does not hold"
        text = f"**Tested: {result.outcome}** (the grasp {verdict}), score {result.score:.3f}  \n{result.reason}"
        if not np.allclose(pose.matrix, self.pose.matrix, atol=1e-9):
            text += "  \n_The ghost has moved since: test again._"
        return text

    def _tested_score(self) -> float | None:
        """The score of the last test, if it was made at the current pose, opening and mode and has finished."""
        if self.last_test is None:
            return None
        pose, player = self.last_test
        result, tested = player.result, player.candidate
        if result is None or not np.allclose(pose.matrix, self.pose.matrix, atol=1e-9):
            return None
        if tested.mode != self.mode.value or tested.opening_m != self.opening_m:
            return None  # tested at this pose, but not with this opening and mode
        return float(result.score)

    def add_current(self) -> int:
        """Add the current pose to the ground truth; returns its index."""
        self.ground_truth.add(
            self.pose.inverse(), mode=self.mode.value, opening_m=self.opening_m, score=self._tested_score()
        )
        self._update_list(select=len(self.ground_truth) - 1)
        return len(self.ground_truth) - 1

    def list_index(self) -> int | None:
        """Index of the grasp chosen in the list."""
        value = self.list.value
        if value == NONE_OPTION:
            return None
        return int(value.split(":", 1)[0])

    def select(self, index: int | None) -> None:
        """Move the ghost to an authored grasp."""
        if index is None or not 0 <= index < len(self.ground_truth):
            return
        grasp = self.ground_truth.grasps[index]
        self.show.value = True
        self.mode.value = grasp.mode
        if grasp.opening_m is not None:
            top = float(self.opening.max)
            self.opening.value = float(np.clip(round(grasp.opening_m * 1e3 * 2) / 2, 0.0, top))
        self.set_pose(grasp.object_T_gripper)

    def delete(self, index: int | None) -> None:
        """Remove an authored grasp."""
        if index is None or not 0 <= index < len(self.ground_truth):
            return
        self.ground_truth.delete(index)
        self._update_list(select=min(index, len(self.ground_truth) - 1))

    def undo(self) -> bool:
        """Undo the last change to the list."""
        done = self.ground_truth.undo()
        self._update_list()
        return done

    def ground_truth_path(self) -> Path:
        """The file the Save and Load buttons use: the GUI's name, inside the run folder (checked)."""
        folder = self.context.session.folder.path
        path = inside(folder, self.file_name.value, suffixes=(".xml",))
        if path.name.lower() in RUN_OUTPUTS:
            raise InputError(f"{path.name!r} is one of the run's own outputs; choose another name for the ground truth")
        return path

    def save(self, *, overwrite: bool = False) -> Path:
        """Write the ground truth as grasps.xml (kind manual) in the run folder; returns the path.

        An existing file is overwritten only with `overwrite` or when Save is pressed a second time."""
        path = self.ground_truth_path()
        if path.exists() and not overwrite and self._confirm_overwrite != path:
            self._confirm_overwrite = path  # the next Save of this name overwrites it
            raise InputError(f"{path.name} exists: press Save again to overwrite it")
        self._confirm_overwrite = None
        session = self.context.session
        path.parent.mkdir(parents=True, exist_ok=True)
        self.ground_truth.save(
            path, prepared=session.prepared, gripper_name=session.spec.gripper, config=session.spec.config
        )
        return path

    def load(self) -> Path:
        """Replace the list with the grasps of the file (undoable); returns the path."""
        path = self.ground_truth_path()
        self.ground_truth.load(path)
        self._update_list(select=0 if len(self.ground_truth) else None)
        return path

    def _report(self, action: Callable[[], Path], client: viser.ClientHandle | None, title: str) -> None:
        try:
            path = action()
            self.context.notify(title, f"{len(self.ground_truth)} grasps: {path}", client=client)
        except Exception as exc:
            self.context.error(exc, client=client)

    def _label(self, index: int) -> str:
        grasp = self.ground_truth.grasps[index]
        opening = "" if grasp.opening_m is None else f", {grasp.opening_m * 1e3:.1f} mm"
        score = ", untested" if grasp.score is None else f", tested, score {grasp.score:.2f}"
        return f"{index}: {grasp.mode}{opening}{score}"

    def export_isaac_grasp(self) -> tuple[str, str]:
        """The ground truth as isaac_grasp YAML (file name, text): core's writer with the defaults of
        `graspstudio export --format isaac_grasp` on the saved grasps.xml (object frame = the object
        file's name, pregrasp opening = the gripper's full opening)."""
        session = self.context.session
        text = isaac_grasp_text(
            self.ground_truth.renumbered(),
            object_frame=session.prepared.source_path.name,
            pregrasp_opening_m=float(session.gripper.finger_geometry.max_opening_m),
        )
        self.last_export = text
        return f"{Path(self.file_name.value).stem or 'ground_truth'}.yaml", text

    def _export_clicked(self, client: viser.ClientHandle | None) -> None:
        try:
            name, text = self.export_isaac_grasp()
            target = client if client is not None else self.context.server
            target.send_file_download(name, text.encode("utf-8"), save_immediately=True)
        except Exception as exc:
            self.context.error(exc, client=client, title="Export failed")

    def _draw_truth(self) -> None:
        """Every authored grasp as a marker (click one to move the ghost there)."""
        scene = self.context.server.scene
        grasps = self.ground_truth.grasps
        if self.truth_markers is not None:
            self.truth_markers.remove()
            self.truth_markers = None
        if not grasps:
            return
        poses = [g.object_T_gripper for g in grasps]
        fingers = self.context.session.gripper.finger_geometry
        scales = np.ones((len(grasps), 3), dtype=np.float32)
        scales[:, 0] = [1.0 if g.opening_m is None else max(g.opening_m, 0.004) / fingers.max_opening_m for g in grasps]
        self.truth_markers = scene.add_batched_meshes_simple(
            TRUTH,
            vertices=self.marker_vertices,
            faces=self.marker_faces,
            batched_wxyzs=np.array([p.quat for p in poses], dtype=np.float32),
            batched_positions=np.array([p.pos for p in poses], dtype=np.float32),
            batched_scales=scales,
            batched_colors=np.tile(np.array(TRUTH_COLOUR, dtype=np.uint8), (len(grasps), 1)),
            lod="off",
            material="toon3",
            opacity=0.8,
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=False,
            visible=self._visible,
        )
        self.truth_markers.on_click(self._on_truth_click)

    def _on_truth_click(self, event: viser.SceneNodePointerEvent) -> None:
        if event.instance_index is not None and 0 <= event.instance_index < len(self.ground_truth):
            self._update_list(select=int(event.instance_index), redraw=False)
            self.select(int(event.instance_index))

    def _update_list(self, select: int | None = None, *, redraw: bool = True) -> None:
        labels = tuple(self._label(i) for i in range(len(self.ground_truth))) or (NONE_OPTION,)
        self.list.options = labels
        if select is not None and 0 <= select < len(self.ground_truth):
            self.list.value = labels[select]
        self.undo_button.disabled = not self.ground_truth.can_undo
        n = len(self.ground_truth)
        self.list_text.content = f"{n} authored grasp{'s' if n != 1 else ''} (kind manual)"
        if redraw:
            self._draw_truth()
            self.on_ground_truth([g.object_T_gripper for g in self.ground_truth.grasps])
