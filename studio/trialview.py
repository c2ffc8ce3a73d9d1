"""A trial drawn in viser from its timeline: one named scene node per body (meshes sent once), then per
tick only the stored poses and the tick's contact markers.

The scene tree says what each node is: `/sim/object`, `/sim/<finger body>` (the two fingers, with their
pad faces under them), `/sim/palm`, `/sim/g_ref`... as the MuJoCo model names its bodies.

The contact markers (points, force arrows, normals) and the push arrow hang under the object's node, in
its body frame: they move with the object as drawn, so an arrow starts on the contact it belongs to in
every frame, live or replayed from a static page. They are created once and then only their points
change (a scene node made anew every tick is drawn for one frame before the client has placed it under
its parent, which is what made arrows float off the bodies in a recording).

X-ray: the body meshes are made translucent (their material is transparent from the start, so the switch
changes an opacity, no shader), and the opaque markers, drawn before every translucent body, show through
the fingers and the part.

Pad view: each finger's pad face as an outline, the bound of the pad engagement rule as a second outline
inside it (rules.min_pad_margin_m from the edges), the finger's force-weighted contact centre and a
segment from it to the nearest edge.

`/sim`-style root: its pose maps the simulation world into the studio's frame (see `root_pose`):
"gripper" view: g_ref stays at the candidate's pose (where its marker was drawn) and the object moves
only as it moves in the gripper, which is what the score measures; "world" view: as simulated, gravity
down and the gripper lifting (shifted so the object starts in frame). A second view of another trial
can be drawn as a ghost (translucent) beside the first, for comparing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
import viser

from graspstudio.core.grippers.base import WORLD_T_GRIPPER_REST
from graspstudio.core.render.visual import body_meshes, body_name
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.transforms import invert_transform, matrix_to_quat, quat_to_matrix
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS
from graspstudio.studio.markers import OBJECT_COLOUR

VIEWS = ("gripper", "world")
CONTACT_COLOUR = (230, 30, 30)
FORCE_COLOURS = ((230, 120, 20), (20, 160, 230), (150, 150, 150))
"""Force arrows of finger 0, finger 1 and any other gripper body."""
NORMAL_COLOUR = (40, 180, 60)
PUSH_COLOUR = (200, 40, 200)
PAD_COLOUR = (250, 200, 0)
"""The pad face's outline."""
PAD_BOUND_COLOUR = (230, 30, 30)
"""The pad engagement rule's bound, inside the pad face's outline."""
XRAY_OPACITY = {"gripper": 0.22, "object": 0.3}
"""Body opacities with X-ray on (the markers show through)."""


def camera_framing(
    positions: np.ndarray, size_m: float, *, distance: float = 2.6
) -> dict[str, tuple[float, float, float]]:
    """A camera looking at the centre of `positions` (viser frame) from a three-quarter view, `distance`
    times their extent (at least `size_m`) away."""
    points = np.asarray(positions, float).reshape(-1, 3)
    centre = np.mean(points, axis=0)
    extent = max(size_m, float(np.ptp(points, axis=0).max()))
    position = centre + distance * extent * np.array([0.55, -0.75, 0.45])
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


def world_T_body(timeline: Timeline, tick: int, body: int) -> np.ndarray:
    """The stored world pose of `body` at `tick` (4x4)."""
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(timeline.xquat[tick, body])
    out[:3, 3] = timeline.xpos[tick, body]
    return out


def push_direction_world(timeline: Timeline, tick: int, g_ref_body: int) -> np.ndarray | None:
    """The unit direction (world) of the push acting at `tick`, None when none acts: the push's
    DISTURB_DIRECTIONS entry (an axis of g_ref) in the world at that tick."""
    index = int(timeline.push[tick])
    if index < 0:
        return None
    name = DISTURB_DIRECTIONS[index]
    axis = np.zeros(3)
    axis["xyz".index(name[1])] = 1.0 if name[0] == "+" else -1.0
    return quat_to_matrix(timeline.xquat[tick, g_ref_body]) @ axis


def node_name(model: mujoco.MjModel, body: int) -> str:
    """A scene-tree name for a body: its MuJoCo name, made path-safe."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", body_name(model, body)) or f"body_{body}"


@dataclass(frozen=True)
class PadFace:
    """One finger's pad face, in the frame of its reference pad box (a box geom of the finger)."""

    finger: int
    body: int
    """The body the reference pad box is fixed to (the outline hangs under its node)."""
    body_T_pad: np.ndarray
    """4x4 pose of the reference pad box in that body's frame."""
    low: np.ndarray
    high: np.ndarray
    """(3,) bounds of the finger's pad boxes on that body, in the reference box's frame."""
    normal_axis: int
    """The box's thinnest axis: the face's normal."""

    @property
    def in_plane(self) -> tuple[int, int]:
        """The face's two in-plane axes."""
        a, b = (axis for axis in range(3) if axis != self.normal_axis)
        return a, b


def pad_faces(scene: Scene) -> list[PadFace]:
    """The box pads of each finger (scene.pad_geoms), one face per finger; fingers with non-box pads are
    left out (the pad engagement rule does not judge them either)."""
    model = scene.model
    faces = []
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    for finger, geoms in enumerate(scene.pad_geoms):
        geoms = [int(g) for g in geoms]
        if not geoms or any(int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX) for g in geoms):
            continue
        ref = max(geoms, key=lambda g: float(np.prod(model.geom_size[g])))
        body = int(model.geom_bodyid[ref])
        same = [g for g in geoms if int(model.geom_bodyid[g]) == body]
        body_T_ref = np.eye(4)
        body_T_ref[:3, :3] = quat_to_matrix(model.geom_quat[ref])
        body_T_ref[:3, 3] = model.geom_pos[ref]
        ref_T_body = invert_transform(body_T_ref)
        points = []
        for g in same:
            body_T_g = np.eye(4)
            body_T_g[:3, :3] = quat_to_matrix(model.geom_quat[g])
            body_T_g[:3, 3] = model.geom_pos[g]
            local = corners * model.geom_size[g]
            ref_T_g = ref_T_body @ body_T_g
            points.append(local @ ref_T_g[:3, :3].T + ref_T_g[:3, 3])
        points = np.concatenate(points)
        faces.append(
            PadFace(
                finger=finger,
                body=body,
                body_T_pad=body_T_ref,
                low=points.min(axis=0),
                high=points.max(axis=0),
                normal_axis=int(np.argmin(model.geom_size[ref])),
            )
        )
    return faces


def _rectangle(face: PadFace, side: float, inset: float) -> np.ndarray:
    """(4, 2, 3) the edges of the face on `side` (+1/-1 along its normal), `inset` inside its edges, in the
    reference pad box's frame."""
    a, b = face.in_plane
    lo, hi = face.low.copy(), face.high.copy()
    lo[[a, b]] += inset
    hi[[a, b]] -= inset
    if lo[a] > hi[a] or lo[b] > hi[b]:  # a bound wider than the pad: nothing can pass
        centre = 0.5 * (face.low + face.high)
        lo[[a, b]] = hi[[a, b]] = centre[[a, b]]
    level = face.high[face.normal_axis] if side > 0 else face.low[face.normal_axis]
    corners = []
    for u, v in ((lo[a], lo[b]), (hi[a], lo[b]), (hi[a], hi[b]), (lo[a], hi[b])):
        point = np.zeros(3)
        point[a], point[b], point[face.normal_axis] = u, v, level
        corners.append(point)
    return np.array([[corners[i], corners[(i + 1) % 4]] for i in range(4)])


class TrialView:
    """The scene nodes of one trial under `name`; `show(timeline, tick)` poses them at a stored tick.

    `opacity` makes a ghost (every body translucent, no markers); otherwise the view draws the markers
    and can be switched to X-ray (`set_xray`).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        scene: Scene,
        object_mesh: trimesh.Trimesh,
        *,
        name: str = "/sim",
        object_size_m: float,
        opacity: float | None = None,
        min_pad_margin_m: float = 0.0,
    ) -> None:
        self.server = server
        self.scene = scene
        self.name = name
        self.size = object_size_m
        self.opacity = opacity
        self.min_pad_margin_m = float(min_pad_margin_m)
        self.ghost = opacity is not None
        api = server.scene
        model = scene.model
        self.root = api.add_frame(name, show_axes=False, visible=False)
        meshes = body_meshes(scene)
        self.pad_faces = [] if self.ghost else pad_faces(scene)
        ids = sorted(
            {m.body for m in meshes} | {f.body for f in self.pad_faces} | {scene.object_body, scene.g_ref_body}
        )
        self.body_ids = np.array(ids, dtype=np.int64)
        self.node_names: dict[int, str] = {}
        taken: set[str] = set()
        for body in ids:
            label = "object" if body == scene.object_body else node_name(model, body)
            if label in taken:
                label = f"{label}_{body}"
            taken.add(label)
            self.node_names[body] = f"{name}/{label}"
        self.body_handles: list[viser.FrameHandle] = []
        for body in ids:
            show_axes = body == scene.g_ref_body and not self.ghost
            self.body_handles.append(
                api.add_frame(
                    self.node_names[body],
                    show_axes=show_axes,
                    axes_length=0.3 * object_size_m,
                    axes_radius=0.006 * object_size_m,
                )
            )
        # Opacity 1 still makes the materials transparent ones: X-ray is then an opacity change, no shader.
        body_opacity = opacity if opacity is not None else 1.0
        self.gripper_meshes: list[viser.MeshHandle] = []
        count: dict[int, int] = {}
        for mesh in meshes:
            count[mesh.body] = count.get(mesh.body, 0) + 1
            suffix = "" if count[mesh.body] == 1 else f"_{count[mesh.body]}"
            self.gripper_meshes.append(
                api.add_mesh_simple(
                    f"{self.node_names[mesh.body]}/visual{suffix}",
                    vertices=mesh.vertices,
                    faces=mesh.faces,
                    color=mesh.rgb255,
                    flat_shading=True,
                    opacity=body_opacity,
                )
            )
        object_node = self.node_names[scene.object_body]
        self.object_mesh = api.add_mesh_simple(
            f"{object_node}/mesh",
            vertices=np.asarray(object_mesh.vertices, np.float32),
            faces=np.asarray(object_mesh.faces, np.uint32),
            color=OBJECT_COLOUR,
            side="double",
            opacity=body_opacity,
        )
        self.xray = False
        self.com_object = np.asarray(model.body_ipos[scene.object_body], dtype=float)
        """The object's centre of mass in its body frame (where a push acts)."""
        self.contacts: viser.PointCloudHandle | None = None
        self.forces: viser.ArrowsHandle | None = None
        self.normals: viser.LineSegmentsHandle | None = None
        self.push_arrow: viser.ArrowsHandle | None = None
        self.push_label: viser.LabelHandle | None = None
        self.pad_outlines: list[viser.LineSegmentsHandle] = []
        self.pad_contacts: list[viser.LineSegmentsHandle] = []
        self.pad_label: viser.LabelHandle | None = None
        if not self.ghost:
            self.contacts = api.add_point_cloud(
                f"{object_node}/contacts",
                points=np.zeros((1, 3), np.float32),
                colors=CONTACT_COLOUR,
                point_size=max(0.0015, 0.03 * object_size_m),
                point_shape="circle",
                point_shading="flat",
                precision="float32",
                visible=False,
            )
            for face in self.pad_faces:
                pad_node = f"{self.node_names[face.body]}/pad_{face.finger}"
                self.pad_outlines.append(
                    api.add_line_segments(
                        f"{pad_node}/face",
                        points=np.zeros((8, 2, 3), np.float32),
                        colors=np.zeros((8, 2, 3), np.uint8),
                        thickness=0.004 * object_size_m,
                        visible=False,
                    )
                )
                self.pad_contacts.append(
                    api.add_line_segments(
                        f"{pad_node}/contact",
                        points=np.zeros((3, 2, 3), np.float32),
                        colors=CONTACT_COLOUR,
                        thickness=0.006 * object_size_m,
                        visible=False,
                    )
                )
        self.force_points = np.zeros((0, 2, 3))
        """The force arrows drawn last (start, end), in the simulation world."""
        self.force_points_object = np.zeros((0, 2, 3))
        """The same arrows as sent: in the object's body frame (their node hangs under the object's)."""
        self.normal_points = np.zeros((0, 2, 3))
        self.push_points = np.zeros((0, 2, 3))
        """The push arrow drawn last (start at the centre of mass, end), in the simulation world."""
        self.pad_centres: dict[int, np.ndarray] = {}
        """Per finger, its contact centre drawn last (world) and its distance to the pad's edge (m)."""
        self.pad_edge_m: dict[int, float] = {}
        self.shown_tick = -1
        """The tick shown last, and the body poses sent for it (world frame, `body_ids` order). viser skips
        a pose update within np.allclose of the last one sent, so a node can lag these by < 1e-5 relative."""
        self.shown_positions = np.zeros((len(ids), 3))
        self.shown_quats = np.zeros((len(ids), 4))

    # ------------------------------------------------------------------ visibility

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
        """Hide contacts, force arrows, normals, the push and the pad view."""
        handles = [self.contacts, self.forces, self.normals, self.push_arrow, self.push_label, self.pad_label]
        for handle in [*handles, *self.pad_outlines, *self.pad_contacts]:
            if handle is not None and handle.visible:
                handle.visible = False

    def set_xray(self, on: bool) -> None:
        """Bodies translucent (on) or opaque; the markers stay opaque and show through."""
        if self.ghost or on == self.xray:
            return
        self.xray = on
        for handle in self.gripper_meshes:
            handle.opacity = XRAY_OPACITY["gripper"] if on else 1.0
        self.object_mesh.opacity = XRAY_OPACITY["object"] if on else 1.0

    def pad_points(self, timeline: Timeline, tick: int) -> np.ndarray:
        """(k, 3) the corners of every pad face at `tick`, in the simulation world (to frame a camera on)."""
        out = []
        for face in self.pad_faces:
            world_T_pad = world_T_body(timeline, tick, face.body) @ face.body_T_pad
            corners = _rectangle(face, 1.0, 0.0)[:, 0]
            out.append(corners @ world_T_pad[:3, :3].T + world_T_pad[:3, 3])
        return np.concatenate(out) if out else np.zeros((0, 3))

    # ------------------------------------------------------------------ drawing

    def show(
        self,
        timeline: Timeline,
        tick: int,
        viser_T_world: np.ndarray,
        *,
        contacts: bool = True,
        forces: bool = True,
        normals: bool = False,
        force_scale: float = 0.0,
        push: bool = True,
        pads: bool = False,
        pad_text: str = "",
    ) -> None:
        """Pose every body at `tick` (stored poses, no physics) and draw the tick's markers."""
        self.root.position = tuple(float(v) for v in viser_T_world[:3, 3])
        self.root.wxyz = tuple(float(v) for v in matrix_to_quat(viser_T_world[:3, :3]))
        positions, quats = timeline.xpos[tick, self.body_ids], timeline.xquat[tick, self.body_ids]
        self.shown_tick, self.shown_positions, self.shown_quats = tick, positions, quats
        for handle, position, quat in zip(self.body_handles, positions, quats, strict=True):
            handle.position = position
            handle.wxyz = quat
        if self.ghost:
            return
        world_T_object = world_T_body(timeline, tick, self.scene.object_body)
        object_T_world = invert_transform(world_T_object)
        rows = timeline.contacts(tick)
        points = timeline.contact_pos[rows]
        points_object = points @ object_T_world[:3, :3].T + object_T_world[:3, 3]
        self._draw_contacts(points_object if contacts else np.zeros((0, 3)))
        if forces and len(points) and force_scale > 0:
            force = timeline.contact_force_n[rows] * force_scale
            self.force_points = np.stack([points, points + force], axis=1)
            force_object = force @ object_T_world[:3, :3].T
            self.force_points_object = np.stack([points_object, points_object + force_object], axis=1)
            colours = np.array([FORCE_COLOURS[f] for f in timeline.contact_finger[rows]], dtype=np.uint8)
            self._draw_forces(self.force_points_object, colours)
        else:
            self.force_points = self.force_points_object = np.zeros((0, 2, 3))
            self._draw_forces(self.force_points_object, np.zeros((0, 3), np.uint8))
        if normals and len(points):
            normal = timeline.contact_normal[rows] @ object_T_world[:3, :3].T
            self.normal_points = np.stack([points, points + timeline.contact_normal[rows] * 0.15 * self.size], axis=1)
            self._draw_normals(np.stack([points_object, points_object + normal * 0.15 * self.size], axis=1))
        else:
            self.normal_points = np.zeros((0, 2, 3))
            self._draw_normals(self.normal_points)
        self._draw_push(timeline, tick, world_T_object if push else None)
        self._draw_pads(timeline, tick, pads, pad_text)

    def _draw_contacts(self, points_object: np.ndarray) -> None:
        assert self.contacts is not None
        if len(points_object):
            self.contacts.points = points_object.astype(np.float32)
            self.contacts.visible = True
        elif self.contacts.visible:
            self.contacts.visible = False

    def _draw_forces(self, points_object: np.ndarray, colours: np.ndarray) -> None:
        if len(points_object) == 0:
            if self.forces is not None and self.forces.visible:
                self.forces.visible = False
            return
        points32 = points_object.astype(np.float32)
        if self.forces is None:
            self.forces = self.server.scene.add_arrows(
                f"{self.node_names[self.scene.object_body]}/forces",
                points=points32,
                colors=colours,
                shaft_radius=0.008 * self.size,
                head_radius=0.02 * self.size,
                head_length=0.04 * self.size,
            )
            return
        # Points and colours change together (one batch): an arrow count that changes between them would
        # give the page colours for another number of arrows.
        with self.server.atomic():
            self.forces.points = points32
            self.forces.colors = colours
            self.forces.visible = True

    def _draw_normals(self, points_object: np.ndarray) -> None:
        if len(points_object) == 0:
            if self.normals is not None and self.normals.visible:
                self.normals.visible = False
            return
        points32 = points_object.astype(np.float32)
        if self.normals is None:
            self.normals = self.server.scene.add_line_segments(
                f"{self.node_names[self.scene.object_body]}/normals",
                points=points32,
                colors=NORMAL_COLOUR,
                thickness=0.003 * self.size,
            )
            return
        self.normals.points = points32
        self.normals.visible = True

    def _draw_push(self, timeline: Timeline, tick: int, world_T_object: np.ndarray | None) -> None:
        """While a push acts: an arrow from the object's centre of mass along the push, and its name."""
        direction = None if world_T_object is None else push_direction_world(timeline, tick, self.scene.g_ref_body)
        if direction is None or world_T_object is None:
            self.push_points = np.zeros((0, 2, 3))
            for handle in (self.push_arrow, self.push_label):
                if handle is not None and handle.visible:
                    handle.visible = False
            return
        length = 0.6 * self.size
        direction_object = world_T_object[:3, :3].T @ direction
        start, end = self.com_object, self.com_object + length * direction_object
        com_world = world_T_object[:3, :3] @ self.com_object + world_T_object[:3, 3]
        self.push_points = np.array([[com_world, com_world + length * direction]])
        points = np.array([[start, end]], dtype=np.float32)
        text = f"push {DISTURB_DIRECTIONS[int(timeline.push[tick])]}"
        object_node = self.node_names[self.scene.object_body]
        if self.push_arrow is None:
            self.push_arrow = self.server.scene.add_arrows(
                f"{object_node}/push",
                points=points,
                colors=PUSH_COLOUR,
                shaft_radius=0.012 * self.size,
                head_radius=0.03 * self.size,
                head_length=0.07 * self.size,
            )
            self.push_label = self.server.scene.add_label(
                f"{object_node}/push_label", text, position=tuple(map(float, end)), font_screen_scale=0.8
            )
            return
        assert self.push_label is not None
        self.push_arrow.points = points
        self.push_arrow.visible = True
        self.push_label.text = text
        self.push_label.position = tuple(map(float, end))
        self.push_label.visible = True

    def _draw_pads(self, timeline: Timeline, tick: int, on: bool, text: str) -> None:
        """The pad view: each pad face, the rule's bound inside it, the finger's contact centre and its
        segment to the nearest edge; `text` labels the finger whose centre is nearest an edge."""
        self.pad_centres, self.pad_edge_m = {}, {}
        if not on:
            for handle in [*self.pad_outlines, *self.pad_contacts, self.pad_label]:
                if handle is not None and handle.visible:
                    handle.visible = False
            return
        rows = timeline.contacts(tick)
        nearest: tuple[float, np.ndarray, int] | None = None
        for face, outline, contact in zip(self.pad_faces, self.pad_outlines, self.pad_contacts, strict=True):
            world_T_pad = world_T_body(timeline, tick, face.body) @ face.body_T_pad
            pad_T_world = invert_transform(world_T_pad)
            mine = timeline.contact_finger[rows] == face.finger
            points = timeline.contact_pos[rows][mine]
            weights = np.abs(
                np.einsum("ij,ij->i", timeline.contact_force_n[rows][mine], timeline.contact_normal[rows][mine])
            )
            side = 1.0
            centre_pad = None
            if len(points) and weights.sum() > 0:
                centre_world = (weights[:, None] * points).sum(axis=0) / weights.sum()
                centre_pad = pad_T_world[:3, :3] @ centre_world + pad_T_world[:3, 3]
                middle = 0.5 * (face.low[face.normal_axis] + face.high[face.normal_axis])
                side = 1.0 if centre_pad[face.normal_axis] >= middle else -1.0
            segments_pad = np.concatenate([_rectangle(face, side, 0.0), _rectangle(face, side, self.min_pad_margin_m)])
            colours = np.zeros((8, 2, 3), np.uint8)
            colours[:4], colours[4:] = PAD_COLOUR, PAD_BOUND_COLOUR
            # The outline hangs under the pad's body: its points in that body's frame.
            body_points = segments_pad @ face.body_T_pad[:3, :3].T + face.body_T_pad[:3, 3]
            with self.server.atomic():
                outline.points = body_points.astype(np.float32)
                outline.colors = colours
                outline.visible = True
            if centre_pad is None:
                if contact.visible:
                    contact.visible = False
                continue
            a, b = face.in_plane
            level = face.high[face.normal_axis] if side > 0 else face.low[face.normal_axis]
            on_face = centre_pad.copy()
            on_face[face.normal_axis] = level
            distances = {
                (axis, bound): abs(on_face[axis] - value)
                for axis in (a, b)
                for bound, value in (("low", face.low[axis]), ("high", face.high[axis]))
            }
            (axis, bound), edge_m = min(distances.items(), key=lambda item: item[1])
            inside = face.low[axis] <= on_face[axis] <= face.high[axis]
            edge_point = on_face.copy()
            edge_point[axis] = face.low[axis] if bound == "low" else face.high[axis]
            cross = 0.04 * self.size
            segments = np.array(
                [
                    [on_face, edge_point],
                    [on_face - cross * np.eye(3)[a], on_face + cross * np.eye(3)[a]],
                    [on_face - cross * np.eye(3)[b], on_face + cross * np.eye(3)[b]],
                ]
            )
            contact.points = (segments @ face.body_T_pad[:3, :3].T + face.body_T_pad[:3, 3]).astype(np.float32)
            contact.visible = True
            world_centre = world_T_pad[:3, :3] @ on_face + world_T_pad[:3, 3]
            self.pad_centres[face.finger] = world_centre
            self.pad_edge_m[face.finger] = edge_m if inside else -edge_m
            if nearest is None or self.pad_edge_m[face.finger] < nearest[0]:
                nearest = (
                    self.pad_edge_m[face.finger],
                    on_face @ face.body_T_pad[:3, :3].T + face.body_T_pad[:3, 3],
                    face.body,
                )
        if nearest is None or not text:
            if self.pad_label is not None and self.pad_label.visible:
                self.pad_label.visible = False
            return
        _, position_body, body = nearest
        # The label hangs under the root, in the world frame of the finger's contact centre.
        world_T_b = world_T_body(timeline, tick, body)
        position = tuple(map(float, world_T_b[:3, :3] @ position_body + world_T_b[:3, 3]))
        if self.pad_label is None:
            self.pad_label = self.server.scene.add_label(
                f"{self.name}/pad_label", text, position=position, font_screen_scale=0.8, anchor="bottom-left"
            )
        else:
            self.pad_label.text = text
            self.pad_label.position = position
            self.pad_label.visible = True
