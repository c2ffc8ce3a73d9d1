"""GPD local frames: the surface normal and curvature axis at each sample, from its neighbours' normals.

M = sum n n^T over the neighbours' normals: its largest eigenvector is the normal, its smallest the
curvature axis. Where the neighbourhood is flat the curvature axis is undefined, and the object's
longest principal direction in the tangent plane is used instead.
"""

from __future__ import annotations

import numpy as np

from graspstudio.core.sampling.cloud import ReferenceCloud

FLAT_EIGENVALUE = 1e-3
"""Below this (normalised) middle eigenvalue the neighbourhood is flat and its curvature axis undefined."""


def local_frames(
    points: np.ndarray,
    face_normals: np.ndarray,
    cloud: ReferenceCloud,
    radius_m: float,
    *,
    same_surface: bool = False,
    fallback_axes: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """GPD local frames: (normals, curvature axes), each (n, 3), from the neighbours' normals within radius_m."""
    neighbours = cloud.surface_tree.query_ball_point(points, r=radius_m)
    counts = np.array([len(nb) for nb in neighbours], dtype=np.int64)
    owner = np.repeat(np.arange(len(points)), counts)
    flat_index = (
        np.concatenate([np.asarray(nb, dtype=np.int64) for nb in neighbours])
        if counts.sum()
        else np.zeros(0, dtype=np.int64)
    )
    nb_normals = cloud.surface_normals[flat_index]
    weights = np.ones(len(flat_index))
    if same_surface:
        # Only normals of the same surface (within 60 deg): a hole wall's axis without the rim faces.
        weights = (np.einsum("ij,ij->i", nb_normals, face_normals[owner]) > 0.5).astype(float)
    outer = np.einsum("i,ij,ik->ijk", weights, nb_normals, nb_normals).reshape(-1, 9)
    m = np.zeros((len(points), 9))
    np.add.at(m, owner, outer)
    m = m.reshape(-1, 3, 3) + np.einsum("ij,ik->ijk", face_normals, face_normals)  # the sample's own normal
    eigvals, eigvecs = np.linalg.eigh(m)  # ascending
    normal = eigvecs[:, :, 2]
    normal *= np.where(np.einsum("ij,ij->i", normal, face_normals) < 0, -1.0, 1.0)[:, None]
    axis = eigvecs[:, :, 0]
    # A flat neighbourhood has no curvature axis (any in-plane direction is an eigenvector): take the
    # object's longest principal direction in the tangent plane instead, so hands line up with the part.
    flat = eigvals[:, 1] / np.maximum(eigvals.sum(axis=1), 1e-12) < FLAT_EIGENVALUE
    if fallback_axes is not None and flat.any():
        axis[flat] = tangent_axis(normal[flat], fallback_axes)
    axis -= np.einsum("ij,ij->i", axis, normal)[:, None] * normal
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return normal, axis


def principal_axes(points: np.ndarray) -> np.ndarray:
    """Principal directions of a point set, longest first (rows)."""
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    return vecs[:, ::-1].T


def tangent_axis(normals: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Per normal: the first of `axes` with a clear projection onto the tangent plane, projected."""
    out = np.zeros_like(normals)
    done = np.zeros(len(normals), dtype=bool)
    for axis in axes:  # three axes at most
        proj = axis[None, :] - (normals @ axis)[:, None] * normals
        norm = np.linalg.norm(proj, axis=1)
        use = ~done & (norm > 0.3)
        out[use] = proj[use] / norm[use, None]
        done |= use
    if not done.all():
        out[~done] = unit_or_perpendicular(np.zeros((int((~done).sum()), 3)), normals[~done])
    return out


def unit_or_perpendicular(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Normalise v (n, 3); where v is ~zero, any unit vector perpendicular to n instead."""
    norm = np.linalg.norm(v, axis=1)
    out = v / np.maximum(norm, 1e-12)[:, None]
    bad = norm < 1e-6
    if bad.any():
        helper = np.where(np.abs(n[bad, 0:1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
        p = np.cross(n[bad], helper)
        out[bad] = p / np.linalg.norm(p, axis=1, keepdims=True)
    return out
