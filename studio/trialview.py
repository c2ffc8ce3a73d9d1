"""A trial drawn in viser from its timeline: one scene node per body (meshes sent once), then per tick
only the stored poses; the tick's contacts as points, force arrows (scaled) and normals.

`/sim`-style root: its pose maps the simulation world into the studio's frame (see `root_pose`):
"gripper" view: g_ref stays at the candidate's pose (where its marker was drawn) and the object moves
only as it moves in the gripper, which is what the score measures; "world" view: as simulated, gravity
down and the gripper lifting (shifted so the object starts in frame). A second view of another trial
can be drawn as a ghost (translucent) beside the first, for comparing.
"""

from __future__ import annotations

import numpy as np
import trimesh
import viser

from graspstudio.core.grippers.base import WORLD_T_GRIPPER_REST
from graspstudio.core.render.visual import body_meshes
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.transforms import invert_transform, matrix_to_quat, quat_to_matrix
from graspstudio.studio.markers import OBJECT_COLOUR

VIEWS = ("gripper", "world")
CONTACT_COLOUR = (230, 30, 30)
FORCE_COLOURS = ((230, 120, 20), (20, 160, 230), (150, 150, 150))
"""Force arrows of finger 0, finger 1 and any other gripper body."""
NORMAL_COLOUR = (40, 180, 60)


def nice_number(value: float) -> float:
    """1, 2 or 5 times a power of ten, at least `value`."""
    if not np.isfinite(value) or value <= 0:
        return 1.0
    power = 10.0 ** np.floor(np.log10(value))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if factor * power >= value * (1 - 1e-12):
            return float(factor * power)
    return float(10.0 * power)


def force_scale_m_per_n(timeline: Timeline, object_size_m: float) -> tuple[float, float]:
    """(metres of arrow per newton, newtons a reference arrow of about half the object's size stands
    for): the largest contact force of the trial is drawn about as long as the object is wide."""
    forces = np.linalg.norm(timeline.contact_force_n, axis=1) if len(timeline.contact_force_n) else np.zeros(1)
    largest = float(np.max(forces)) if forces.size else 0.0
    reference_n = nice_number(max(largest, 1e-3) / 2.0)
    return 0.5 * object_size_m / reference_n, reference_n


def camera_framing(positions: np.ndarray, size_m: float) -> dict[str, tuple[float, float, float]]:
    """A camera looking at the centre of `positions` (viser frame) from a three-quarter view."""
    points = np.asarray(positions, float).reshape(-1, 3)
    centre = np.mean(points, axis=0)
    extent = max(size_m, float(np.ptp(points, axis=0).max()))
    position = centre + 2.6 * extent * np.array([0.55, -0.75, 0.45])
    return {"position": tuple(map(float, position)), "look_at": tuple(map(float, centre)), "up": (0.0, 0.0, 1.0)}


def root_pose(timeline: Timeline, tick: int, view: str, object_bounds: np.ndarray, g_ref_body: int) -> np.ndarray:
    """viser_T_world at `tick` for the view (4x4)."""
    candidate = timeline.candidate
    if view == "gripper":
        world_T_gref = np.eye(4)
        world_T_gref[:3, :3] = quat_to_matrix(timeline.xquat[tick, g_ref_body])
        world_T_gref[:3, 3] = timeline.xpos[tick, g_ref_body]
        return candidate.object_T_gripper.matrix @ invert_transform(world_T_gref)
    world_T_object = (WORLD_T_GRIPPER_REST @ candidate.gripper_T_object).matrix
    centre = 0.5 * (object_bounds[0] + object_bounds[1])
    viser_T_world = np.eye(4)
    viser_T_world[:3, 3] = centre - (world_T_object[:3, :3] @ centre + world_T_object[:3, 3])
    return viser_T_world


class TrialView:
    """The scene nodes of one trial under `name`; `show(timeline, tick)` poses them at a stored tick."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: Scene,
        object_mesh: trimesh.Trimesh,
        *,
        name: str = "/sim",
        object_size_m: float,
        opacity: float | None = None,
    ) -> None:
        self.server = server
        self.scene = scene
        self.name = name
        self.size = object_size_m
        self.opacity = opacity
        api = server.scene
        self.root = api.add_frame(name, show_axes=False, visible=False)
        meshes = body_meshes(scene)
        ids = sorted({m.body for m in meshes} | {scene.object_body, scene.g_ref_body})
        self.body_ids = np.array(ids, dtype=np.int64)
        self.body_handles: list[viser.FrameHandle] = []
        for body in ids:
            show_axes = body == scene.g_ref_body and opacity is None
            self.body_handles.append(
                api.add_frame(
                    f"{name}/body_{body}",
                    show_axes=show_axes,
                    axes_length=0.4 * object_size_m,
                    axes_radius=0.01 * object_size_m,
                )
            )
        for index, mesh in enumerate(meshes):
            api.add_mesh_simple(
                f"{name}/body_{mesh.body}/mesh_{index}",
                vertices=mesh.vertices,
                faces=mesh.faces,
                color=mesh.rgb255,
                flat_shading=True,
                opacity=opacity,
            )
        api.add_mesh_simple(
            f"{name}/body_{scene.object_body}/object",
            vertices=np.asarray(object_mesh.vertices, np.float32),
            faces=np.asarray(object_mesh.faces, np.uint32),
            color=OBJECT_COLOUR,
            side="double",
            opacity=opacity,
        )
        self.contacts = api.add_point_cloud(
            f"{name}/contacts",
            points=np.zeros((1, 3), np.float32),
            colors=CONTACT_COLOUR,
            point_size=max(0.002, 0.05 * object_size_m),
            point_shape="circle",
            precision="float32",
            visible=False,
        )
        self.forces: viser.ArrowsHandle | None = None
        self.normals: viser.LineSegmentsHandle | None = None
        self.force_points = np.zeros((0, 2, 3))
        """The force arrows drawn last (start, end), in the simulation world."""
        self.normal_points = np.zeros((0, 2, 3))
        self.shown_tick = -1
        """The tick shown last, and the body poses sent for it (world frame, `body_ids` order). viser skips
        a pose update within np.allclose of the last one sent, so a node can lag these by < 1e-5 relative."""
        self.shown_positions = np.zeros((len(ids), 3))
        self.shown_quats = np.zeros((len(ids), 4))

    @property
    def visible(self) -> bool:
        """Whether the trial is drawn."""
        return bool(self.root.visible)

    @visible.setter
    def visible(self, value: bool) -> None:
        self.root.visible = value
        if not value:
            self.hide_markers()

    def hide_markers(self) -> None:
        """Hide contacts, force arrows and normals."""
        for handle in (self.contacts, self.forces, self.normals):
            if handle is not None and handle.visible:
                handle.visible = False

    def show(
        self,
        timeline: Timeline,
        tick: int,
        viser_T_world: np.ndarray,
        *,
        contacts: bool = True,
        forces: bool = True,
        normals: bool = True,
        force_scale: float = 0.0,
    ) -> None:
        """Pose every body at `tick` (stored poses, no physics) and draw the tick's contact markers."""
        self.root.position = tuple(float(v) for v in viser_T_world[:3, 3])
        self.root.wxyz = tuple(float(v) for v in matrix_to_quat(viser_T_world[:3, :3]))
        positions, quats = timeline.xpos[tick, self.body_ids], timeline.xquat[tick, self.body_ids]
        self.shown_tick, self.shown_positions, self.shown_quats = tick, positions, quats
        for handle, position, quat in zip(self.body_handles, positions, quats, strict=True):
            handle.position = position
            handle.wxyz = quat
        rows = timeline.contacts(tick)
        points = timeline.contact_pos[rows]
        if contacts and len(points):
            self.contacts.points = points.astype(np.float32)
            self.contacts.visible = True
        elif self.contacts.visible:
            self.contacts.visible = False
        if forces and len(points) and force_scale > 0:
            force = timeline.contact_force_n[rows]
            self.force_points = np.stack([points, points + force * force_scale], axis=1)
            colours = np.array([FORCE_COLOURS[f] for f in timeline.contact_finger[rows]], dtype=np.uint8)
            self.forces = self.server.scene.add_arrows(
                f"{self.name}/forces",
                points=self.force_points.astype(np.float32),
                colors=colours,
                shaft_radius=0.01 * self.size,
                head_radius=0.025 * self.size,
                head_length=0.05 * self.size,
            )
        else:
            self.force_points = np.zeros((0, 2, 3))
            if self.forces is not None and self.forces.visible:
                self.forces.visible = False
        if normals and len(points):
            normal = timeline.contact_normal[rows]
            self.normal_points = np.stack([points, points + normal * 0.3 * self.size], axis=1)
            self.normals = self.server.scene.add_line_segments(
                f"{self.name}/normals", points=self.normal_points.astype(np.float32), colors=NORMAL_COLOUR
            )
        else:
            self.normal_points = np.zeros((0, 2, 3))
            if self.normals is not None and self.normals.visible:
                self.normals.visible = False
