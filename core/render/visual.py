"""What a viewer needs from a trial scene, in plain numpy (no viewer library): the meshes of the scene's
bodies in their own frames, the bodies' poses from `MjData`, the gripper/object contacts, a ray cast on
the object mesh, a simple gripper marker mesh, and a live gripper/object collision check for a pose and
an opening (the same penetration test as the trial's pre-check).

The studio (viser), the recorder or any other viewer sends each body's mesh once and then only streams
poses, so what it shows is exactly the MuJoCo state the trial computed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.state import max_penetration_m, touching_fingers
from graspstudio.core.transforms import (
    Pose,
    invert_pose_arrays,
    pose_to_matrix,
)
from graspstudio.core.vocabulary import Mode

VISUAL_GROUPS = (0, 1, 2)
"""Geom groups treated as visual; a body with no geom in them is drawn from all its geoms."""


@dataclass(frozen=True)
class BodyMesh:
    """The geoms of one body (of one colour) merged into one triangle mesh, in the body's frame."""

    body: int
    name: str
    vertices: np.ndarray
    """(n, 3) float32, metres, body frame."""
    faces: np.ndarray
    """(m, 3) uint32."""
    rgba: tuple[float, float, float, float]

    @property
    def rgb255(self) -> tuple[int, int, int]:
        """The colour as 0..255 integers."""
        return tuple(int(round(255 * c)) for c in self.rgba[:3])  # type: ignore[return-value]


def _geom_trimesh(model: mujoco.MjModel, geom: int) -> trimesh.Trimesh | None:
    """One geom as a mesh in its own frame (None for planes, height fields and unknown types)."""
    kind = int(model.geom_type[geom])
    size = np.asarray(model.geom_size[geom], dtype=float)
    g = mujoco.mjtGeom
    if kind == g.mjGEOM_BOX:
        return trimesh.creation.box(extents=2.0 * size)
    if kind == g.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == g.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
        return mesh
    if kind == g.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[16, 16])
    if kind == g.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    if kind == g.mjGEOM_MESH:
        mesh_id = int(model.geom_dataid[geom])
        v0, nv = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
        f0, nf = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
        return trimesh.Trimesh(
            np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=float),
            np.asarray(model.mesh_face[f0 : f0 + nf], dtype=np.int64),
            process=False,
        )
    return None


def _geom_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The geom's colour: its material's when it has one (as MuJoCo draws it), else its own rgba."""
    material = int(model.geom_matid[geom])
    return model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]


def body_name(model: mujoco.MjModel, body: int) -> str:
    """The body's name, or `body_<id>` for an unnamed body."""
    return model.body(body).name or f"body_{body}"


def body_meshes(scene: Scene, *, include_object: bool = False) -> list[BodyMesh]:
    """Meshes of every body that has geoms (one per body and colour), in body frames.

    The object body is left out unless `include_object` (viewers usually draw the prepared mesh itself).
    Per body, only the visual geoms (groups 0-2, alpha > 0) are used when there are any, else all.
    """
    model = scene.model
    out: list[BodyMesh] = []
    for body in range(1, model.nbody):
        if body == scene.object_body and not include_object:
            continue
        geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == body]
        visual = [g for g in geoms if int(model.geom_group[g]) in VISUAL_GROUPS and _geom_rgba(model, g)[3] > 0]
        if body == scene.object_body:
            visual = [g for g in geoms if int(model.geom_group[g]) == 1] or visual
        chosen = visual or geoms
        by_colour: dict[tuple[float, ...], list[trimesh.Trimesh]] = {}
        for geom in chosen:
            mesh = _geom_trimesh(model, geom)
            if mesh is None or len(mesh.faces) == 0:
                continue
            mesh.apply_transform(pose_to_matrix(model.geom_pos[geom], model.geom_quat[geom]))
            rgba = tuple(float(round(c, 4)) for c in _geom_rgba(model, geom))
            by_colour.setdefault(rgba, []).append(mesh)
        for rgba, meshes in by_colour.items():
            merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
            out.append(
                BodyMesh(
                    body=body,
                    name=body_name(model, body),
                    vertices=np.asarray(merged.vertices, dtype=np.float32),
                    faces=np.asarray(merged.faces, dtype=np.uint32),
                    rgba=rgba,  # type: ignore[arg-type]
                )
            )
    return out


def body_poses(data: mujoco.MjData, bodies: np.ndarray | list[int]) -> tuple[np.ndarray, np.ndarray]:
    """World positions (k, 3) and wxyz orientations (k, 4) of the given bodies (from the last kinematics)."""
    index = np.asarray(bodies, dtype=np.int64)
    return np.array(data.xpos[index]), np.array(data.xquat[index])


def body_poses_in(
    data: mujoco.MjData, frame_body: int, bodies: np.ndarray | list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and wxyz orientations of `bodies` in the frame of `frame_body` (e.g. g_ref)."""
    index = np.asarray(bodies, dtype=np.int64)
    rotation = data.xmat[frame_body].reshape(3, 3)
    positions = (np.asarray(data.xpos[index]) - data.xpos[frame_body]) @ rotation
    inverse = np.empty(4)
    mujoco.mju_negQuat(inverse, data.xquat[frame_body])
    quats = np.empty((len(index), 4))
    for row, body in enumerate(index):
        mujoco.mju_mulQuat(quats[row], inverse, data.xquat[body])
    return positions, quats


def world_T_body(data: mujoco.MjData, body: int) -> np.ndarray:
    """4x4 world pose of one body."""
    out = np.eye(4)
    out[:3, :3] = data.xmat[body].reshape(3, 3)
    out[:3, 3] = data.xpos[body]
    return out


def object_contacts(scene: Scene, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """World positions (k, 3) and penetration depths (k,; > 0 inside) of the gripper/object contacts."""
    if data.ncon == 0:
        return np.zeros((0, 3)), np.zeros(0)
    geoms = data.contact.geom
    between = scene.geom_is_object[geoms[:, 0]] ^ scene.geom_is_object[geoms[:, 1]]
    return np.array(data.contact.pos[between]), np.array(-data.contact.dist[between])


# ----------------------------------------------------------------------------------------- picking


@dataclass(frozen=True)
class RayHit:
    """Where a ray first meets a mesh: the point, the outward face normal, the face and the distance."""

    point: np.ndarray
    normal: np.ndarray
    face: int
    distance: float


def ray_cast(mesh: trimesh.Trimesh, origin: np.ndarray, direction: np.ndarray) -> RayHit | None:
    """First intersection of a ray with a triangle mesh (Möller–Trumbore over all faces, vectorised).

    Returns None when the ray misses. The normal is the hit face's outward normal.
    """
    origin = np.asarray(origin, dtype=float).reshape(3)
    direction = np.asarray(direction, dtype=float).reshape(3)
    norm = np.linalg.norm(direction)
    if not np.isfinite(norm) or norm == 0.0:
        return None
    direction = direction / norm
    triangles = np.asarray(mesh.triangles, dtype=float)
    v0 = triangles[:, 0]
    e1 = triangles[:, 1] - v0
    e2 = triangles[:, 2] - v0
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-15
    inv = np.zeros_like(det)
    inv[ok] = 1.0 / det[ok]
    s = origin - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    eps = 1e-9
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps) & (t > eps)
    if not hit.any():
        return None
    faces = np.flatnonzero(hit)
    face = int(faces[np.argmin(t[faces])])
    normal = np.asarray(mesh.face_normals[face], dtype=float)
    return RayHit(point=origin + t[face] * direction, normal=normal, face=face, distance=float(t[face]))


def approach_pose(
    point: np.ndarray, outward_normal: np.ndarray, *, closing_hint: np.ndarray | None = None, depth_m: float = 0.0
) -> Pose:
    """`object_T_gripper` with the TCP at `point` (+ `depth_m` further in) and the approach along the
    inward normal; the closing axis is `closing_hint` made perpendicular to the approach (or any
    perpendicular when the hint is missing or parallel)."""
    z = -np.asarray(outward_normal, dtype=float)
    z /= np.linalg.norm(z)
    x = None
    if closing_hint is not None:
        hint = np.asarray(closing_hint, dtype=float)
        x = hint - z * float(hint @ z)
        if np.linalg.norm(x) < 1e-6:
            x = None
    if x is None:
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = helper - z * float(helper @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    matrix = np.eye(4)
    matrix[:3, :3] = np.column_stack([x, y, z])
    matrix[:3, 3] = np.asarray(point, dtype=float) + depth_m * z
    return Pose.from_matrix(matrix)


# ----------------------------------------------------------------------------------------- markers


def _box(lower: np.ndarray, upper: np.ndarray) -> trimesh.Trimesh:
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    box = trimesh.creation.box(extents=upper - lower)
    box.apply_translation(0.5 * (lower + upper))
    return box


def gripper_marker_mesh(
    fingers: FingerGeometry, *, opening_m: float | None = None, width_fraction: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """A light gripper-shaped marker in g_ref: two finger boxes at `opening_m` (default: the maximum),
    a palm bar behind them and a short stem along -approach. Fingers are `width_fraction` of the real
    width along y, so that many markers stay readable. Returns (vertices float32, faces uint32)."""
    opening = fingers.max_opening_m if opening_m is None else float(opening_m)
    half = 0.5 * opening
    t = max(0.002, 0.5 * fingers.finger_thickness_m)
    w = 0.5 * max(0.002, width_fraction * fingers.finger_width_m)
    length = fingers.finger_length_m
    bar = max(0.002, 0.1 * length)
    parts = [
        _box([half, -w, -length], [half + t, w, 0.0]),
        _box([-half - t, -w, -length], [-half, w, 0.0]),
        _box([-half - t, -w, -length - bar], [half + t, w, -length]),
        _box([-0.5 * bar, -0.5 * bar, -length - 0.6 * length], [0.5 * bar, 0.5 * bar, -length - bar]),
    ]
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


def object_T_gripper_arrays(gripper_T_object: list[Pose] | tuple[Pose, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and wxyz orientations (n, 4) of the gripper in the object frame, vectorised."""
    if not gripper_T_object:
        return np.zeros((0, 3)), np.zeros((0, 4))
    pos = np.array([p.pos for p in gripper_T_object], dtype=float)
    quat = np.array([p.quat for p in gripper_T_object], dtype=float)
    return invert_pose_arrays(pos, quat)


# ----------------------------------------------------------------------------------------- live checks


@dataclass(frozen=True)
class PoseCheck:
    """The gripper/object collision state of one pose and opening."""

    penetration_m: float
    """Deepest gripper/object penetration (0 when they do not overlap)."""
    limit_m: float
    """The trial's pre-check limit (TrialConfig.max_initial_penetration_m)."""
    touching: tuple[bool, bool]
    """Whether each finger touches the object."""

    @property
    def colliding(self) -> bool:
        """Deeper than the trial's limit: this pose would be outcome `collision`."""
        return self.penetration_m > self.limit_m

    @property
    def in_contact(self) -> bool:
        """Any gripper/object contact at all (touching or colliding)."""
        return self.penetration_m > 0.0 or any(self.touching)


class GraspProbe:
    """Poses the scene's gripper and object statically (its own MjData) to check collisions and to
    place a ghost gripper: a pose plus an opening, no stepping.

    The opening maps linearly between the empty gripper's settled open and closed joint values (exact
    for slide-joint grippers, an approximation for linkages).
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.data = scene.new_data()
        self.max_opening_m = float(scene.gripper.finger_geometry.max_opening_m)

    def _finish(self) -> PoseCheck:
        scene, data = self.scene, self.data
        return PoseCheck(
            penetration_m=max_penetration_m(scene, data),
            limit_m=scene.config.trial.max_initial_penetration_m,
            touching=touching_fingers(scene, data),
        )

    def check(self, gripper_T_object: Pose, opening_m: float | None = None) -> PoseCheck:
        """Collision state with the fingers at `opening_m` (None: fully open, as the trial starts)."""
        scene, data = self.scene, self.data
        scene.place_object(data, gripper_T_object, closed=False)
        if opening_m is not None:
            fraction = float(np.clip(opening_m / self.max_opening_m, 0.0, 1.0)) if self.max_opening_m > 0 else 1.0
            data.qpos[scene.gripper_qpos] = scene.qpos_closed + fraction * (scene.qpos_open - scene.qpos_closed)
            mujoco.mj_forward(scene.model, data)
        return self._finish()

    def trial_start_check(self, gripper_T_object: Pose, *, mode: str = Mode.OUTER) -> PoseCheck:
        """Exactly the trial's placement and pre-check (fingers open for outer grasps, closed for inner)."""
        self.scene.place_object(self.data, gripper_T_object, closed=mode == Mode.INNER)
        return self._finish()

    def body_poses_in_gref(self, bodies: np.ndarray | list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Poses of `bodies` in g_ref at the last checked pose and opening (to draw a ghost gripper)."""
        return body_poses_in(self.data, self.scene.g_ref_body, bodies)
