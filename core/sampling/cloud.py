"""The sampler's reference cloud: dense surface points of the object for local frames and collision tests.

Face samples carry their exact outward normals; points along sharp mesh edges (where random face
samples are sparsest) and the skin of collision parts that bulge out of the mesh carry NaN normals.
On an open (non-watertight) mesh the faces of its open components have no known outside: their samples
are two-sided, facing both jaws (a scan's thin wall whose inner sheet came out inside out still grasps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspstudio.core.geometry.objects import PreparedObject

EDGE_ANGLE_RAD = math.radians(20.0)
"""Mesh edges sharper than this get extra cloud points."""
PART_OUTSIDE_M = 2e-4
"""Collision-part surface further outside the mesh than this joins the cloud."""


@dataclass(frozen=True)
class ReferenceCloud:
    """Reference cloud: points (n, 3), outward normals (n, 3; NaN where not a face sample), KD-tree of face samples."""

    points: np.ndarray
    normals: np.ndarray
    surface_tree: cKDTree
    surface_normals: np.ndarray
    two_sided: np.ndarray | None = None
    """Per point: a sample of an open component's face, whose normal counts both ways (None: none is)."""


def reference_cloud(obj: PreparedObject, count: int, *, seed: np.random.Generator | int = 0) -> ReferenceCloud:
    """Dense collision cloud: face samples (with normals), points along sharp edges, bulging collision parts."""
    mesh = obj.mesh
    rng = np.random.default_rng(seed)
    points, faces = trimesh.sample.sample_surface(mesh, count, seed=rng)
    normals = np.asarray(mesh.face_normals)[faces]
    spacing = math.sqrt(float(mesh.area) / max(count, 1))
    extra = [edge_points(mesh, spacing)]
    tree = cKDTree(points)
    # MuJoCo collides the convex parts, which may bulge ~1 mm out of the mesh (into holes): add that skin.
    for vertices, _ in obj.parts:
        try:
            hull = trimesh.convex.convex_hull(np.asarray(vertices))
        except Exception:  # a degenerate part: the mesh samples cover it
            continue
        n = max(16, int(round(hull.area / spacing**2)))
        part_points, _ = trimesh.sample.sample_surface(hull, n, seed=rng)
        _, nearest = tree.query(part_points)
        outside = np.einsum("ij,ij->i", part_points - points[nearest], normals[nearest]) > PART_OUTSIDE_M
        extra.append(part_points[outside])
    extra_points = np.concatenate(extra)
    # Plain float64 arrays (trimesh's tracked arrays cost a hook per numpy call).
    all_points = np.array(np.concatenate([points, extra_points]), dtype=np.float64)
    all_normals = np.array(np.concatenate([normals, np.full_like(extra_points, np.nan)]), dtype=np.float64)
    open_faces = open_component_faces(mesh)
    two_sided = None
    if open_faces is not None:
        two_sided = np.concatenate([open_faces[faces], np.zeros(len(extra_points), dtype=bool)])
    return ReferenceCloud(
        points=all_points,
        normals=all_normals,
        surface_tree=tree,
        surface_normals=np.array(normals, dtype=np.float64),
        two_sided=two_sided,
    )


def open_component_faces(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """Per face: whether it belongs to a connected component with an open edge (None when the mesh is
    watertight). Such a component's outside is a guess: repair may have turned it inside out."""
    if mesh.is_watertight:
        return None
    faces = np.asarray(mesh.faces)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    open_face = (counts[inverse.reshape(-1)] != 2).reshape(-1, 3).any(axis=1)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(faces))
    open_component = np.zeros(int(labels.max()) + 1, dtype=bool)
    open_component[labels[open_face]] = True
    faces_open = open_component[labels]
    return faces_open if faces_open.any() else None


def edge_points(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points every `spacing` along the mesh's sharp edges (where random face samples are sparsest)."""
    angles = np.asarray(mesh.face_adjacency_angles)
    edges = np.asarray(mesh.face_adjacency_edges)[angles > EDGE_ANGLE_RAD]
    if len(edges) == 0:
        return np.zeros((0, 3))
    a = np.asarray(mesh.vertices)[edges[:, 0]]
    b = np.asarray(mesh.vertices)[edges[:, 1]]
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(np.int64))
    owner = np.repeat(np.arange(len(edges)), n + 1)
    first = np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
    t = (np.arange(owner.size) - first) / np.repeat(n, n + 1)
    return a[owner] + (b - a)[owner] * t[:, None]
