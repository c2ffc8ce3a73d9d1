"""Convex collision parts of a mesh (docs/design.md §4): its hull when convex, else a CoACD
decomposition, cached on disk by mesh, parameters and CoACD version.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import io
import json
import os
import time
from pathlib import Path

import coacd
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspstudio.core.errors import ConfigError, ObjectError, one_line
from graspstudio.core.formats.fileio import atomic_write_bytes

Part = tuple[np.ndarray, np.ndarray]
"""One convex collision part: vertices float64 (n, 3) in metres, faces int32 (m, 3)."""

CONVEX_TOLERANCE = 0.005
"""A mesh whose volume is within this fraction of its hull's volume is treated as convex (no CoACD)."""
MAX_HULL_VERTICES = 64
"""CoACD decimates each part's hull to at most this many vertices: small hulls collide faster."""
_COACD_SEED = 0  # fixed so a decomposition is reproducible (and cacheable)
_CACHE_FORMAT = "graspstudio-coacd-v1"
HULL_SAMPLES = 4000
"""Surface samples on the collision parts (plus their vertices) for the hull-to-mesh distance."""
_REFINE = 256  # candidates whose distance is computed exactly (closest point on the mesh)


def default_cache_dir() -> Path:
    """The decomposition cache folder: $XDG_CACHE_HOME/graspstudio/coacd or ~/.cache/graspstudio/coacd."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "graspstudio" / "coacd"


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """Whether a mesh is convex: volume within 0.5 % of its hull's, or (if open) every vertex on the hull."""
    try:
        hull = mesh.convex_hull
        hull_volume = float(hull.volume)
    except Exception:  # flat or degenerate point set
        return False
    if hull_volume <= 0:
        return False
    if mesh.is_watertight:
        return abs(hull_volume - abs(float(mesh.volume))) <= CONVEX_TOLERANCE * hull_volume
    # An open mesh has no volume to compare; it is convex when no vertex lies inside its hull.
    # (CoACD is also very slow on open meshes: a convex open shell is better served by its hull.)
    equations = np.column_stack([hull.face_normals, -np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])])
    heights = np.asarray(mesh.vertices) @ equations[:, :3].T + equations[:, 3]  # <= 0 inside every face plane
    return bool(np.all(heights.max(axis=1) >= -1e-3 * float(np.max(mesh.extents))))


def _coacd_version() -> str:
    try:
        return importlib.metadata.version("coacd")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _cache_key(vertices: np.ndarray, faces: np.ndarray, params: dict[str, object]) -> str:
    digest = hashlib.sha256(_CACHE_FORMAT.encode())
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(faces, dtype=np.int32).tobytes())
    digest.update(json.dumps({**params, "coacd": _coacd_version()}, sort_keys=True).encode())
    return digest.hexdigest()


def _read_cache(path: Path, key: str) -> tuple[Part, ...] | None:
    """The parts stored at `path`, or None when missing or unusable (corrupt files are recomputed)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            parts = []
            for i in range(int(data["count"])):
                v = np.asarray(data[f"v{i}"], dtype=np.float64)
                f = np.asarray(data[f"f{i}"], dtype=np.int32)
                if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
                    return None
                if f.min() < 0 or f.max() >= len(v) or not np.all(np.isfinite(v)):
                    return None
                parts.append((v, f))
    except Exception:  # truncated zip, bad header, missing keys, ...
        return None
    return tuple(parts) or None


def _write_cache(path: Path, key: str, parts: tuple[Part, ...]) -> None:
    """Write parts atomically: a reader sees the old file, no file, or the whole new file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"key": np.array(key), "count": np.array(len(parts))}
    for i, (v, f) in enumerate(parts):
        arrays[f"v{i}"], arrays[f"f{i}"] = v, f
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def _hull_part(mesh: trimesh.Trimesh) -> Part:
    hull = mesh.convex_hull
    return np.asarray(hull.vertices, dtype=np.float64).copy(), np.asarray(hull.faces, dtype=np.int32).copy()


def decompose_with_report(
    mesh: trimesh.Trimesh,
    *,
    threshold: float,
    max_parts: int,
    preprocess: str,
    cache_dir: str | Path | None,
    pca: bool,
) -> tuple[tuple[Part, ...], bool, list[str]]:
    """decompose() plus its report lines: (parts, cache_hit, report lines)."""
    if preprocess not in ("auto", "on", "off"):
        raise ConfigError(f"object coacd_preprocess must be auto, on or off, got {preprocess!r}")
    if not 0 < threshold <= 1:
        raise ConfigError(f"object coacd_threshold must be in (0, 1], got {threshold!r}")
    if is_convex(mesh):
        # MuJoCo collides a mesh geom as its hull anyway: one part, exact, no CoACD needed.
        return (_hull_part(mesh),), False, ["collision: mesh is convex, 1 part (its convex hull), CoACD not needed"]

    params = {
        "threshold": float(threshold),
        "max_convex_hull": int(max_parts) if max_parts > 0 else -1,
        "preprocess_mode": preprocess,
        "seed": _COACD_SEED,
        "decimate": True,
        "max_ch_vertex": MAX_HULL_VERTICES,
        # PCA alignment before cutting: an L-bracket is cut along its plates instead of across its corner
        # (default settings left a 3 mm wedge of hull in the bracket's inside corner).
        "pca": bool(pca),
    }
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    key = _cache_key(vertices, faces, params)
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    cache_file = folder / f"{key}.npz"
    described = f"threshold {threshold:g}, max parts {max_parts}, preprocess {preprocess}, pca {'on' if pca else 'off'}"

    cached = _read_cache(cache_file, key)
    if cached is not None:
        return cached, True, [f"collision: CoACD cache hit, {len(cached)} parts ({described}) from {cache_file}"]
    lines = []
    if not mesh.is_watertight:
        lines.append("collision: mesh is not watertight, CoACD may be slow and its parts approximate")
    if cache_file.exists():
        lines.append(f"collision: cache file {cache_file} is unreadable, recomputing")

    coacd.set_log_level("error")  # CoACD logs every step to stdout by default
    start = time.perf_counter()
    try:
        raw = coacd.run_coacd(coacd.Mesh(vertices, faces), **params)
    except Exception as exc:
        raise ObjectError(f"convex decomposition (CoACD) failed: {one_line(exc)}") from None
    elapsed = time.perf_counter() - start

    parts = []
    for v, f in raw:
        v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(f, dtype=np.int32).reshape(-1, 3)
        # Drop slivers: a flat hull has no volume and MuJoCo refuses such a mesh geom.
        if len(v) >= 4 and len(f) >= 4 and trimesh.Trimesh(v, f, process=False).convex_hull.volume > 1e-12:
            parts.append((v, f))
    if not parts:  # nothing usable came back: the hull is a coarse but valid collision shape
        parts = [_hull_part(mesh)]
        lines.append("collision: CoACD returned no usable parts, using the convex hull")
    parts_t = tuple(parts)
    lines.append(f"collision: CoACD ran in {elapsed:.2f} s, {len(parts_t)} parts ({described})")
    try:
        _write_cache(cache_file, key, parts_t)
    except OSError as exc:  # a read-only cache costs time, not correctness
        lines.append(f"collision: could not write cache {cache_file} ({one_line(exc)})")
    return parts_t, False, lines


def decompose(
    mesh: trimesh.Trimesh,
    *,
    threshold: float = 0.03,
    max_parts: int = 16,
    preprocess: str = "auto",
    cache_dir: str | Path | None = "",
    pca: bool = True,
) -> tuple[tuple[Part, ...], bool]:
    """Convex collision parts of a mesh (its hull if convex, else CoACD, cached on disk): (parts, cache_hit)."""
    parts, hit, _ = decompose_with_report(
        mesh, threshold=threshold, max_parts=max_parts, preprocess=preprocess, cache_dir=cache_dir, pca=pca
    )
    return parts, hit


def hull_distance_m(mesh: trimesh.Trimesh, parts: tuple[Part, ...], *, seed: int = 0) -> float:
    """Largest distance by which the collision parts reach outside the mesh surface, in metres.

    Points: every part vertex plus HULL_SAMPLES area-weighted samples of the parts' surfaces. Each is
    first matched to the nearest of a dense set of mesh surface samples (KD-tree; outside when it lies
    on the outer side of that sample's face); the _REFINE farthest outside candidates then get their
    exact closest point on the mesh (trimesh.proximity), whose distance is the answer. Points inside the
    mesh (cut faces between parts) count as 0: only material that MuJoCo adds outside the part matters.
    """
    rng = np.random.default_rng(seed)
    hulls = [trimesh.Trimesh(v, f, process=False) for v, f in parts]
    total = sum(float(h.area) for h in hulls) or 1.0
    points = [np.asarray(h.vertices, dtype=np.float64) for h in hulls]
    for h in hulls:
        count = max(8, int(HULL_SAMPLES * float(h.area) / total))
        points.append(np.asarray(trimesh.sample.sample_surface(h, count, seed=rng)[0], dtype=np.float64))
    p = np.vstack(points)
    dense = int(np.clip(float(mesh.area) / (0.5e-3) ** 2, 5000, 60000))  # ~0.5 mm spacing
    samples, faces = trimesh.sample.sample_surface(mesh, dense, seed=rng)
    normals = np.asarray(mesh.face_normals)[faces]
    near, index = cKDTree(samples).query(p)
    outside = np.einsum("ij,ij->i", p - samples[index], normals[index]) > 0
    candidates = np.flatnonzero(outside)
    if not len(candidates):
        return 0.0
    candidates = candidates[np.argsort(-near[candidates])[:_REFINE]]
    closest, distance, triangle = trimesh.proximity.closest_point(mesh, p[candidates])
    side = np.einsum("ij,ij->i", p[candidates] - closest, np.asarray(mesh.face_normals)[triangle])
    largest = float(np.max(np.where(side > 0, distance, 0.0), initial=0.0))
    return largest if largest > 1e-9 else 0.0  # rounding noise of points on the surface


def hull_gap_m(mesh: trimesh.Trimesh, parts: tuple[Part, ...], *, seed: int = 0) -> float:
    """Largest distance by which the mesh surface lies outside every collision part (the parts fall short
    of the mesh: a hull with fewer vertices cuts its corners), in metres.

    Mesh surface samples (~0.5 mm apart) inside or on some part count as 0. For the others, each part's
    face planes give a lower bound of the distance to it (exact where a face is nearest); the _REFINE
    farthest by that bound get their exact distance to every part (trimesh.proximity)."""
    rng = np.random.default_rng(seed)
    dense = int(np.clip(float(mesh.area) / (0.5e-3) ** 2, 5000, 60000))
    points = np.asarray(trimesh.sample.sample_surface(mesh, dense, seed=rng)[0], dtype=np.float64)
    hulls = [trimesh.Trimesh(v, f, process=False) for v, f in parts]
    # Per point and part: how far outside the part's face planes (<= 0: inside or on it).
    beyond = np.stack(
        [
            np.max(points @ h.face_normals.T - np.einsum("ij,ij->i", h.face_normals, h.triangles[:, 0]), axis=1)
            for h in hulls
        ]
    )
    bound = np.min(beyond, axis=0)
    uncovered = np.flatnonzero(bound > 1e-7)
    if not len(uncovered):
        return 0.0
    candidates = points[uncovered[np.argsort(-bound[uncovered])[:_REFINE]]]
    exact = np.min([trimesh.proximity.closest_point(h, candidates)[1] for h in hulls], axis=0)
    return float(np.max(exact))


def limit_hull_vertices(parts: tuple[Part, ...], max_vertices: int) -> tuple[Part, ...]:
    """Each part with more than `max_vertices` vertices replaced by the hull of `max_vertices` of them, spread
    by farthest-point order from the vertex farthest from the part's centroid (deterministic). 0 = as is.

    Fewer hull vertices make MuJoCo's convex collision (support-function searches) cheaper."""
    if max_vertices <= 0:
        return parts
    if max_vertices < 4:
        raise ConfigError(f"a hull needs at least 4 vertices, got a limit of {max_vertices}")
    out = []
    for vertices, faces in parts:
        if len(vertices) <= max_vertices:
            out.append((vertices, faces))
            continue
        chosen = [int(np.argmax(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1)))]
        distance = np.linalg.norm(vertices - vertices[chosen[0]], axis=1)
        while len(chosen) < max_vertices:
            chosen.append(int(np.argmax(distance)))
            distance = np.minimum(distance, np.linalg.norm(vertices - vertices[chosen[-1]], axis=1))
        out.append(_hull_part(trimesh.Trimesh(vertices[sorted(chosen)], np.zeros((0, 3), dtype=np.int32))))
    return tuple(out)
