"""Authoring panel (manual ground truth): a ghost gripper on a transform gizmo, snap-to-surface by a
server-side ray cast when the object is clicked (TCP on the clicked point, approach along the inward
normal), an opening slider, a live gripper/object collision indicator, "Test in simulation" (the
authored grasp played in real time), and the ground-truth list: add, select, delete, undo, save to and
load from a grasps.xml (kind manual) in the run folder."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import numpy as np
import viser
from numpy.typing import ArrayLike

from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import Pose
from graspstudio.core.render.visual import GraspProbe, PoseCheck, approach_pose, body_meshes, ray_cast
from graspstudio.core.run.claim import RUN_OUTPUTS
from graspstudio.core.vocabulary import MODES, Mode
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import DEFAULT_FILE, MANUAL, GroundTruth
from graspstudio.studio.paths import inside
from graspstudio.studio.player import TrialPlayer

GIZMO = "/author/gizmo"
MANUAL_CANDIDATE_ID = -1
"""Id of the candidate a "Test in simulation" plays (not one of the set's)."""
GHOST_OPACITY = 0.55
GHOST_COLOURS = {"free": (110, 170, 255), "touching": (60, 190, 90), "colliding": (230, 50, 50)}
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
    The app routes clicks on the object mesh to `on_object_click`.
    """

    def __init__(self, context: StudioContext, *, play: Callable[[Candidate], TrialPlayer]) -> None:
        self.context = context
        self.play = play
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
        fingers = context.session.gripper.finger_geometry
        self.depth = gui.add_slider(
            "Snap depth (mm)",
            0.0,
            round(fingers.finger_length_m * 1e3, 1),
            0.5,
            0.0,
            hint="how far the TCP goes below the clicked point along the approach",
        )
        max_mm = round(fingers.max_opening_m * 1e3, 1)
        self.opening = gui.add_slider("Opening (mm)", 0.0, max_mm, 0.5, max_mm)
        self.opening.on_update(lambda _: self.refresh())
        self.mode = gui.add_dropdown("Mode", MODES, initial_value=Mode.OUTER)
        self.mode.on_update(lambda _: self.refresh())
        self.indicator = gui.add_markdown("")
        self.pose_text = gui.add_markdown("")
        self.test_button = gui.add_button("Test in simulation", icon=viser.Icon.FLASK)
        self.test_button.on_click(lambda _: self.test_in_simulation())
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
        self.on_session()

    # ------------------------------------------------------------------ session and scene

    def on_session(self) -> None:
        """New scene: a new probe, the ghost rebuilt, the gizmo over the object, the ground truth reloaded."""
        context = self.context
        session = context.session
        with self._lock:
            self.probe = GraspProbe(session.scene)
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
        """Show or hide the gizmo and ghost (hidden while a trial plays, or when unticked)."""
        self._visible = visible
        if self.gizmo is not None:
            self.gizmo.visible = self._shown()

    # ------------------------------------------------------------------ pose

    @property
    def pose(self) -> Pose:
        """The authored `object_T_gripper` (the gizmo's pose in the object frame)."""
        assert self.gizmo is not None
        return Pose.from_arrays(np.array(self.gizmo.position, dtype=float), np.array(self.gizmo.wxyz, dtype=float))

    @property
    def opening_m(self) -> float:
        """The slider's opening in metres."""
        return bounded(self.opening) * 1e-3

    def set_pose(self, object_T_gripper: Pose) -> None:
        """Move the gizmo (and ghost) to a pose and re-check collisions."""
        assert self.gizmo is not None
        self.gizmo.position = tuple(object_T_gripper.pos)
        self.gizmo.wxyz = tuple(object_T_gripper.quat)
        self.refresh()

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
        """A click on the object mesh: snap the gripper there (while the ghost is shown and snapping is on)."""
        if not self.snap.value or not self._shown():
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
            self.pose_text.content = (
                f"TCP [{', '.join(f'{1e3 * v:.1f}' for v in pose.pos)}] mm · "
                f"quat [{', '.join(f'{v:.3f}' for v in pose.quat)}]"
            )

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
        """Play the authored grasp in real time (the Playback tab shows it)."""
        pose = self.pose
        self.show.value = True
        player = self.play(self.authored_candidate())
        self.last_test = (pose, player)
        return player

    def _tested_score(self) -> float | None:
        """The score of the last test, if it was made at the current pose and has finished."""
        if self.last_test is None:
            return None
        pose, player = self.last_test
        result = player.result
        if result is None or not np.allclose(pose.matrix, self.pose.matrix, atol=1e-9):
            return None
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
        score = "" if grasp.score is None else f", score {grasp.score:.2f}"
        return f"{index}: {grasp.mode}{opening}{score}"

    def _update_list(self, select: int | None = None) -> None:
        labels = tuple(self._label(i) for i in range(len(self.ground_truth))) or (NONE_OPTION,)
        self.list.options = labels
        if select is not None and 0 <= select < len(self.ground_truth):
            self.list.value = labels[select]
        self.undo_button.disabled = not self.ground_truth.can_undo
        n = len(self.ground_truth)
        self.list_text.content = f"{n} authored grasp{'s' if n != 1 else ''} (kind manual)"
