"""The authoring panel's pose: the ghost gripper on its transform gizmo (`object_T_gripper`), the
numeric TCP and roll/pitch/yaw fields in step with it (edits move the ghost to exactly that pose), the
opening, the turns about the approach and closing axes, "Copy selected candidate", and after every
change the collision checks (core's `GraspProbe`) that colour the ghost and fill the indicator.

`GhostPose` is a part of `AuthoringPanel` (panels/authoring.py), which owns the widgets and the ghost."""

from __future__ import annotations

import threading

import numpy as np
import viser

from graspstudio.core.render.visual import GraspProbe, PoseCheck
from graspstudio.core.transforms import Pose, quat_from_axis_angle, quat_from_rpy_deg, quat_to_rpy_deg
from graspstudio.core.vocabulary import Mode
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.selection import Selection

GHOST_COLOURS = {"free": (235, 90, 200), "touching": (60, 190, 90), "colliding": (230, 50, 50)}
"""The ghost: its own pink when free (no outcome, the object or the selection uses it)."""
ROTATIONS = ("90° approach", "180° approach", "90° closing", "180° closing")
"""Turns of the ghost about its own approach (g_ref +z) or closing (g_ref +x) axis, about the TCP."""
_ROTATION_AXES = {"approach": np.array([0.0, 0.0, 1.0]), "closing": np.array([1.0, 0.0, 0.0])}
INDICATOR_COLOURS = {"free": (40, 175, 70), "touching": (225, 170, 20), "colliding": (220, 40, 40)}


def _dot(state: str) -> str:
    r, g, b = INDICATOR_COLOURS[state]
    return f'<span style="color:rgb({r},{g},{b})">&#9679;</span>'


def _state(check: PoseCheck) -> str:
    if check.colliding:
        return "colliding"
    return "touching" if check.in_contact else "free"


class GhostPose:
    """The authored pose and opening, shown by the gizmo, the ghost and the numeric fields."""

    context: StudioContext
    selection: Selection
    probe: GraspProbe
    gizmo: viser.TransformControlsHandle | None
    ghost_frames: list[viser.FrameHandle]
    ghost_meshes: list[viser.MeshHandle]
    ghost_bodies: np.ndarray
    check: PoseCheck | None
    start_check: PoseCheck | None
    updates: int
    _lock: threading.RLock
    _syncing: bool
    _editing_fields: bool
    _ghost_state: str
    show: viser.GuiCheckboxHandle
    opening: viser.GuiSliderHandle
    mode: viser.GuiDropdownHandle
    indicator: viser.GuiMarkdownHandle
    position_mm: viser.GuiVector3Handle
    rpy_deg: viser.GuiVector3Handle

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
