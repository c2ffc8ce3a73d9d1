"""The authoring panel's snap to the surface: a click on the object mesh (while the ghost is shown and
snapping is on) ray-casts the object on the server and puts the TCP on the hit, the approach along the
inward normal, the snap depth below it; snap mode also snaps on a drag there, so the camera stays put.

`SurfaceSnap` is a part of `AuthoringPanel` (panels/authoring.py): it owns the snap controls and the
object mesh's click and drag bindings, and is given the ghost's pose to read and set."""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser
from numpy.typing import ArrayLike

from graspstudio.core.render.visual import approach_pose, ray_cast
from graspstudio.core.transforms import Pose
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext


class SurfaceSnap:
    """Clicks and (in snap mode) drags on the object mesh `object_handle` snap the ghost.

    `pose()` and `set_pose(pose)` are the ghost's; `ghost_shown()` says whether the ghost is shown (only
    then does a click snap); `on_snap_mode(on)` hears when snap mode is switched.
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        pose: Callable[[], Pose],
        set_pose: Callable[[Pose], None],
        ghost_shown: Callable[[], bool],
        on_snap_mode: Callable[[bool], None],
    ) -> None:
        self.context = context
        self.pose = pose
        self.set_pose = set_pose
        self.ghost_shown = ghost_shown
        self.on_snap_mode = on_snap_mode
        self.object_handle: viser.MeshHandle | None = None
        gui = context.server.gui
        self.snap = gui.add_checkbox("Click on the object snaps the gripper", True, hint="while the ghost is shown")
        self.snap_mode = gui.add_checkbox(
            "Snap mode (camera stays)",
            False,
            hint="clicks and drags on the object always snap and never orbit the camera; the gizmo is hidden",
        )
        self.snap_mode.on_update(lambda _: self._on_snap_mode())
        finger_mm = round(context.session.gripper.finger_geometry.finger_length_m * 1e3, 1)
        self.depth = gui.add_slider(
            "Snap depth (mm)",
            0.0,
            finger_mm,
            0.5,
            round(0.5 * finger_mm * 2) / 2,
            hint="how far the TCP goes below the clicked point along the approach (default half a finger)",
        )

    def attach_object(self, handle: viser.MeshHandle) -> None:
        """The object mesh of the current scene: clicks on it snap; in snap mode, so do drags."""
        self.object_handle = handle
        handle.on_click(self.on_object_click)
        self._on_snap_mode()

    def _on_snap_mode(self) -> None:
        """Snap mode: a drag binding on the object makes the viewer lock its camera on every press there
        (viser's own rule); the panel disables the gizmo's handles and shows the ghost."""
        handle = self.object_handle
        if handle is not None:
            handle.remove_drag_callback("all")
            if self.snap_mode.value:
                handle.on_drag(self.on_object_drag)
        self.on_snap_mode(bool(self.snap_mode.value))

    def on_object_drag(self, event: viser.SceneNodeDragEvent) -> None:
        """A press on the object that moved (snap mode): snap where it was pressed, when released."""
        if event.phase != "end" or not self.ghost_shown():
            return
        origin = np.asarray(event.client.camera.position, dtype=float)
        self.snap_to(origin, np.asarray(event.start_position, dtype=float) - origin)

    def snap_to(self, ray_origin: ArrayLike, ray_direction: ArrayLike) -> Pose | None:
        """Ray-cast the object (server side) and put the TCP on the hit, approach along the inward normal,
        keeping the current closing axis as well as it can. None when the ray misses."""
        hit = ray_cast(self.context.prepared.mesh, np.asarray(ray_origin), np.asarray(ray_direction))
        if hit is None:
            return None
        closing = self.pose().matrix[:3, 0]
        pose = approach_pose(hit.point, hit.normal, closing_hint=closing, depth_m=bounded(self.depth) * 1e-3)
        self.set_pose(pose)
        return pose

    def on_object_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the object mesh: snap the gripper there (while the ghost is shown and snapping is on,
        or always in snap mode)."""
        if not (self.snap.value or self.snap_mode.value) or not self.ghost_shown():
            return
        if self.snap_to(event.ray_origin, event.ray_direction) is None:
            self.context.notify("Missed", "the click ray does not meet the object mesh", client=event.client)
