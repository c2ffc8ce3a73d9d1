"""The authoring panel's pose: the ghost gripper on its transform gizmo (`object_T_gripper`), the
numeric TCP and roll/pitch/yaw fields in step with it (edits move the ghost to exactly that pose), the
opening, the turns about the approach and closing axes, "Copy selected candidate", and after every
change the collision checks (core's `GraspProbe`) that colour the ghost and fill the indicator, and the
material between the open fingers (an outer grasp with none closes on nothing).

`GhostPose` is a part of `AuthoringPanel` (panels/authoring.py): it owns the gizmo, the ghost's scene
nodes, the probe and the controls from the opening to the turns, and asks the panel to show the ghost."""

from __future__ import annotations

import threading
from typing import Callable

import numpy as np
import trimesh
import viser

from graspstudio.core.render.visual import GraspProbe, PoseCheck, approach_pose, body_meshes, ray_cast
from graspstudio.core.sampling.hand import points_between_fingers
from graspstudio.core.transforms import Pose, quat_from_axis_angle, quat_from_rpy_deg, quat_to_rpy_deg
from graspstudio.core.vocabulary import MODES, Mode
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.selection import Selection

GIZMO = "/author/gizmo"
GHOST_OPACITY = 0.55
GHOST_COLOURS = {"free": (235, 90, 200), "touching": (60, 190, 90), "colliding": (230, 50, 50)}
"""The ghost: its own pink when free (no outcome, the object or the selection uses it)."""
ROTATIONS = ("90° approach", "180° approach", "90° closing", "180° closing")
"""Turns of the ghost about its own approach (g_ref +z) or closing (g_ref +x) axis, about the TCP."""
_ROTATION_AXES = {"approach": np.array([0.0, 0.0, 1.0]), "closing": np.array([1.0, 0.0, 0.0])}
INDICATOR_COLOURS = {"free": (40, 175, 70), "touching": (225, 170, 20), "colliding": (220, 40, 40)}
SURFACE_POINTS = 4000
"""Object surface samples the material check counts between the fingers (a 2 cm part: one per ~0.5 mm²)."""


def _dot(state: str) -> str:
    r, g, b = INDICATOR_COLOURS[state]
    return f'<span style="color:rgb({r},{g},{b})">&#9679;</span>'


def _state(check: PoseCheck) -> str:
    if check.colliding:
        return "colliding"
    return "touching" if check.in_contact else "free"


class GhostPose:
    """The authored pose and opening, shown by the gizmo, the ghost and the numeric fields.

    `show_ghost()` ticks the panel's "Show ghost gripper" (copying a candidate or placing a grasp shows it);
    `on_change()` hears of every change of pose, opening or mode, after the checks.
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        selection: Selection,
        show_ghost: Callable[[], None],
        on_change: Callable[[], None] = lambda: None,
    ) -> None:
        self.context = context
        self.selection = selection
        self.show_ghost = show_ghost
        self.on_change = on_change
        self.probe: GraspProbe | None = None
        """The collision probe of the session's scene."""
        self.gizmo: viser.TransformControlsHandle | None = None
        self.frames: list[viser.FrameHandle] = []
        """One frame node per ghost body, in `bodies` order."""
        self.meshes: list[viser.MeshHandle] = []
        self.bodies = np.zeros(0, dtype=np.int64)
        """MuJoCo ids of the ghost's bodies."""
        self.size = 0.0
        """The object's size (what the gizmo is scaled by)."""
        self.check: PoseCheck | None = None
        """Collision state at the gizmo pose and the slider's opening."""
        self.start_check: PoseCheck | None = None
        """Collision state at the gizmo pose as the trial starts (fingers open): the trial's pre-check."""
        self.surface_points = np.zeros((0, 3))
        """Samples of the object's surface (object frame), for the material between the fingers."""
        self.material_points: int | None = None
        """Surface samples between the open fingers at the gizmo pose (None: an inner grasp, not counted)."""
        self.updates = 0
        self._lock = threading.RLock()
        self._syncing = False
        self._editing_fields = False
        self._ghost_state = ""
        gui = context.server.gui
        max_mm = round(context.session.gripper.finger_geometry.max_opening_m * 1e3, 1)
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

    # ------------------------------------------------------------------ session and scene

    def on_session(self, *, shown: bool) -> None:
        """New scene: a new probe, the ghost rebuilt and the gizmo (`shown` or not) at the default pose over
        the object."""
        context = self.context
        session = context.session
        with self._lock:
            self.probe = GraspProbe(session.scene)
            self.size = context.object_size()
            mesh = session.prepared.mesh
            self.surface_points = np.asarray(trimesh.sample.sample_surface(mesh, SURFACE_POINTS, seed=0)[0])
            scene = context.server.scene
            self.gizmo = scene.add_transform_controls(
                GIZMO, scale=max(0.02, 1.2 * self.size), line_width=3.0, depth_test=False, visible=shown
            )
            self.gizmo.on_update(self._on_gizmo)
            meshes = body_meshes(session.scene)
            self.bodies = np.array(sorted({m.body for m in meshes}), dtype=np.int64)
            self.frames = [scene.add_frame(f"{GIZMO}/ghost_{body}", show_axes=False) for body in self.bodies]
            self.meshes = [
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
            self.set_pose(self.default_pose())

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

    def show_gizmo(self, shown: bool, *, locked: bool) -> None:
        """Show or hide the gizmo; `locked` (snap mode) disables its handles, so that it cannot catch
        clicks meant for the object."""
        if self.gizmo is not None:
            self.gizmo.visible = shown
            self.gizmo.disable_axes = self.gizmo.disable_rotations = self.gizmo.disable_sliders = locked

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

    def place(self, object_T_gripper: Pose, *, mode: str, opening_m: float | None) -> None:
        """Show the ghost at a pose with that mode and opening (to the slider's 0.5 mm; None: kept)."""
        self.show_ghost()
        self.mode.value = mode
        if opening_m is not None:
            self.opening.value = float(np.clip(round(opening_m * 1e3 * 2) / 2, 0.0, float(self.opening.max)))
        self.set_pose(object_T_gripper)

    def copy_selected(self) -> Pose | None:
        """Put the ghost at the selected candidate's pose (and its mode and opening); None when nothing is
        selected."""
        candidate = self.selection.candidate
        if candidate is None:
            return None
        pose = candidate.object_T_gripper
        self.place(pose, mode=candidate.mode, opening_m=candidate.opening_m)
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

    def refresh(self) -> None:
        """Collision checks for the current pose and opening; ghost fingers, colour and indicator."""
        if self.gizmo is None or self.probe is None:
            return
        with self._lock:
            self.updates += 1
            pose = self.pose
            gripper_T_object = pose.inverse()
            self.start_check = self.probe.trial_start_check(gripper_T_object, mode=self.mode.value)
            self.check = self.probe.check(gripper_T_object, self.opening_m)  # last: the ghost uses its joints
            self.material_points = (
                None
                if self.mode.value == Mode.INNER
                else points_between_fingers(
                    self.surface_points, gripper_T_object, self.context.session.gripper.finger_geometry
                )
            )
            positions, quats = self.probe.body_poses_in_gref(self.bodies)
            with self.context.server.atomic():
                for frame, position, quat in zip(self.frames, positions, quats, strict=True):
                    frame.position = position
                    frame.wxyz = quat
                state = _state(self.check)
                if state != self._ghost_state:
                    self._ghost_state = state
                    for mesh in self.meshes:
                        mesh.color = GHOST_COLOURS[state]
            self.indicator.content = self._indicator_text()
            self._sync_fields(pose)
        self.on_change()  # outside the lock: the panel may unload a trial, which shows the ghost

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
        lines = [first, second]
        if self.material_points == 0:
            lines.append(
                f"{_dot('touching')} **no material between the open fingers**: they would close on nothing (no_contact)"
            )
        return "  \n".join(lines)
