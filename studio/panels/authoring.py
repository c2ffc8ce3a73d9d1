"""Authoring panel (manual ground truth): a ghost gripper on a transform gizmo, snap-to-surface by a
server-side ray cast when the object is clicked (TCP on the clicked point, approach along the inward
normal), an opening slider, a live gripper/object collision indicator, "Test in simulation" (the
authored grasp played in real time), and the ground-truth list: add, select, delete, undo, save to and
load from a grasps.xml (kind manual) in the run folder.

This module holds the panel's widgets, the ghost's scene nodes and "Test in simulation"; its parts are
the pose, ghost and numeric fields (panels/authoring_pose.py), the snap to the surface
(panels/authoring_snap.py) and the ground-truth list (panels/authoring_truth.py)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import viser

from graspstudio.core.render.visual import (
    GraspProbe,
    PoseCheck,
    approach_pose,
    body_meshes,
    gripper_marker_mesh,
    ray_cast,
)
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import MODES, Candidate, Mode, Outcome, TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import DEFAULT_FILE, MANUAL, GroundTruth
from graspstudio.studio.panels.authoring_pose import GHOST_COLOURS, INDICATOR_COLOURS, ROTATIONS, GhostPose
from graspstudio.studio.panels.authoring_snap import SurfaceSnap
from graspstudio.studio.panels.authoring_truth import NONE_OPTION, TRUTH, TRUTH_COLOUR, GroundTruthList
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.selection import Selection

GIZMO = "/author/gizmo"
MANUAL_CANDIDATE_ID = -1
"""Id of the candidate a "Test in simulation" plays (not one of the set's)."""
GHOST_OPACITY = 0.55

__all__ = [
    "GHOST_COLOURS",
    "GHOST_OPACITY",
    "GIZMO",
    "INDICATOR_COLOURS",
    "MANUAL_CANDIDATE_ID",
    "NONE_OPTION",
    "ROTATIONS",
    "TRUTH",
    "TRUTH_COLOUR",
    "AuthoringPanel",
]


class AuthoringPanel(GhostPose, SurfaceSnap, GroundTruthList):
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

    # ------------------------------------------------------------------ simulate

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
