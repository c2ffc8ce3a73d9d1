"""Object preparation (DESIGN §4): load a CAD mesh, decide its units, repair it, compute its mass
properties and split it into convex collision parts (CoACD, cached on disk).

Functions first, plain numpy in and out. Everything stays in the file's own CAD frame (scaled to
metres, never re-centred), so grasp poses written against the prepared object apply to the user's file.
"""

from __future__ import annotations

import hashlib
import io
import importlib.metadata
import importlib.util
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import coacd
import numpy as np
import trimesh

from graspstudio.core.config import ObjectConfig
from graspstudio.core.errors import ConfigError, ObjectError, one_line
from graspstudio.core.formats.fileio import atomic_write_bytes

Part = tuple[np.ndarray, np.ndarray]
"""One convex collision part: vertices float64 (n, 3) in metres, faces int32 (m, 3)."""

MESH_EXTENSIONS = ("stl", "obj", "ply", "glb", "gltf", "off")
CAD_EXTENSIONS = ("step", "stp", "iges", "igs")
UNIT_SCALES = {"m": 1.0, "mm": 0.001, "cm": 0.01}
MIN_SIZE_M = 0.002
MAX_SIZE_M = 1.0
CONVEX_TOLERANCE = 0.005
"""A mesh whose volume is within this fraction of its hull's volume is treated as convex (no CoACD)."""
MAX_HULL_VERTICES = 64
"""CoACD decimates each part's hull to at most this many vertices: small hulls collide faster."""
_COACD_SEED = 0  # fixed so a decomposition is reproducible (and cacheable)
_CACHE_FORMAT = "graspstudio-coacd-v1"


@dataclass(frozen=True, eq=False)
class PreparedObject:
    """A mesh turned into a simulatable rigid body: repaired mesh, convex parts and mass properties."""

    name: str
    source_path: Path
    sha256: str
    mesh: trimesh.Trimesh
    parts: tuple[Part, ...]
    mass_kg: float
    com_m: np.ndarray
    inertia_kg_m2: np.ndarray
    units: str
    scale: float
    report: tuple[str, ...]
    friction: float

    @property
    def size_m(self) -> float:
        """Largest bounding-box extent in metres."""
        return float(np.max(self.mesh.extents))


def content_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()




def decide_units(extent: float, units: str = "auto") -> tuple[float, str, str]:
    """Scale (file units -> m), the unit name and a report line, for a largest extent in file units."""
    if units not in ("auto", *UNIT_SCALES):
        raise ConfigError(f"object units must be auto, m, mm or cm, got {units!r}")
    if units != "auto":
        scale = UNIT_SCALES[units]
        return scale, units, f"units: {units} as given (largest extent {extent:.4g} in file units = {extent * scale:.3f} m)"
    # Prefer metres, then millimetres (most CAD), then centimetres; the size check reports a misfit.
    chosen = "cm"
    for name in ("m", "mm"):
        if MIN_SIZE_M <= extent * UNIT_SCALES[name] <= MAX_SIZE_M:
            chosen = name
            break
    scale = UNIT_SCALES[chosen]
    return scale, chosen, f"units: auto chose {chosen} (largest extent {extent:.4g} in file units = {extent * scale:.3f} m)"


def _read_trimesh(path: Path, ext: str) -> trimesh.Trimesh:
    """Read a file with trimesh as one mesh (scenes concatenated), turning its failures into ObjectError."""
    if ext in CAD_EXTENSIONS:
        # trimesh reads CAD through the optional cascadio (OpenCASCADE) backend.
        if importlib.util.find_spec("cascadio") is None:
            raise ObjectError(f"reading .{ext} (STEP/IGES) needs the optional cascadio backend: pip install cascadio", path=path)
        if ext not in trimesh.available_formats():
            raise ObjectError(f"trimesh's cascadio backend cannot read .{ext} files; export the part as STEP or STL", path=path)
    try:
        loaded = trimesh.load(str(path), file_type=ext, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types (ValueError, KeyError, struct.error, ...)
        raise ObjectError(f"cannot read as .{ext} mesh ({type(exc).__name__}: {one_line(exc)})", path=path) from None
    if isinstance(loaded, trimesh.Scene):  # older trimesh may still hand back a scene
        geometry = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geometry) if geometry else None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ObjectError(f"no triangle faces found (not a valid .{ext} mesh, or only points/lines)", path=path)
    return loaded


def load_mesh(path: str | Path, units: str = "auto") -> tuple[trimesh.Trimesh, float, str, list[str]]:
    """Load a mesh file, decide its units and scale it to metres: (mesh, scale, units, report lines)."""
    path = Path(path)
    ext = path.suffix.lower().lstrip(".")
    if not path.exists():
        raise ObjectError("file not found", path=path)
    if path.is_dir():
        raise ObjectError("is a directory, not a mesh file", path=path)
    if ext not in MESH_EXTENSIONS + CAD_EXTENSIONS:
        known = ", ".join(MESH_EXTENSIONS + CAD_EXTENSIONS)
        raise ObjectError(f"unsupported file type {path.suffix or '(no extension)'!r} (supported: {known})", path=path)
    if path.stat().st_size == 0:
        raise ObjectError("file is empty (0 bytes)", path=path)

    mesh = _read_trimesh(path, ext)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if not np.all(np.isfinite(vertices)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(vertices), axis=1)))
        raise ObjectError(f"{bad} vertices have NaN or infinite coordinates", path=path)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectError("faces refer to vertices that do not exist", path=path)

    extent = float(np.max(np.ptp(vertices[np.unique(faces)], axis=0)))
    scale, chosen, line = decide_units(extent, units)
    size_m = extent * scale
    if size_m > MAX_SIZE_M:
        raise ObjectError(f"object is {size_m:.3f} m across with units {chosen}: larger than the {MAX_SIZE_M:g} m limit "
                          "(wrong units? pass units m, mm or cm)", path=path)
    if size_m < MIN_SIZE_M:
        raise ObjectError(f"object is {size_m * 1000:.3g} mm across with units {chosen}: smaller than the "
                          f"{MIN_SIZE_M * 1000:g} mm limit (wrong units? pass units m, mm or cm)", path=path)
    # A fresh mesh without trimesh's visuals/metadata: only geometry matters downstream.
    scaled = trimesh.Trimesh(vertices * scale, faces.astype(np.int64), process=False)
    return scaled, scale, chosen, [line]


def _fix_normals(mesh: trimesh.Trimesh) -> int:
    """trimesh's winding/outward-normal repair, in place; returns how many faces changed."""
    before = np.asarray(mesh.faces).copy()
    trimesh.repair.fix_normals(mesh)
    after = np.asarray(mesh.faces)
    return int(np.count_nonzero(np.any(before != after, axis=1))) if before.shape == after.shape else len(after)


def repair_mesh(mesh: trimesh.Trimesh, *, path: str | Path | None = None) -> tuple[trimesh.Trimesh, list[str]]:
    """Repair a copy of the mesh (merge, drop bad faces, fix winding, fill small holes): (mesh, report lines)."""
    mesh = mesh.copy()
    done: list[str] = []

    n = len(mesh.vertices)
    mesh.merge_vertices()  # STL stores each triangle's corners separately: weld them
    if n - len(mesh.vertices):
        done.append(f"merged {n - len(mesh.vertices)} duplicate vertices")

    keep = mesh.nondegenerate_faces()
    if not keep.all():
        mesh.update_faces(keep)
        done.append(f"removed {int((~keep).sum())} degenerate faces")

    keep = mesh.unique_faces()  # mask: first occurrence of each face (any vertex order) kept
    if not keep.all():
        mesh.update_faces(keep)
        done.append(f"removed {int((~keep).sum())} duplicate faces")

    if len(mesh.faces) == 0:
        raise ObjectError("no faces left after removing degenerate faces: zero volume, nothing to simulate", path=path)

    n = len(mesh.vertices)
    mesh.remove_unreferenced_vertices()
    if n - len(mesh.vertices):
        done.append(f"removed {n - len(mesh.vertices)} unreferenced vertices")

    flipped = _fix_normals(mesh)
    if flipped:
        done.append(f"fixed winding/normals of {flipped} faces")

    if not mesh.is_watertight:
        # trimesh fills triangle and quad holes only: bigger holes are real openings, not defects.
        count = len(mesh.faces)
        trimesh.repair.fill_holes(mesh)
        added = len(mesh.faces) - count
        if added:
            done.append(f"filled small holes with {added} faces")
            flipped = _fix_normals(mesh)  # now closed: it may turn out to be inside out
            if flipped:
                done.append(f"fixed winding/normals of {flipped} faces after filling")

    lines = [f"repair: {'; '.join(done)}" if done else "repair: none needed"]
    state = "watertight" if mesh.is_watertight else "NOT watertight"
    lines.append(f"mesh: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, {state}")
    return mesh, lines


def _convex_hull(mesh: trimesh.Trimesh, path: str | Path | None) -> trimesh.Trimesh:
    try:
        return mesh.convex_hull
    except Exception:  # qhull refuses flat or collinear point sets
        raise ObjectError("zero volume (all vertices lie in a plane or on a line): nothing to simulate", path=path) from None


def _check_volume(volume: float, size_m: float, path: str | Path | None) -> None:
    # Relative test: a 0.1 mm sheet of a 50 mm part is thin but real; a flat plane is not.
    if not np.isfinite(volume) or abs(volume) <= max(1e-12, 1e-6 * size_m**3):
        raise ObjectError(f"zero volume ({abs(volume):.3g} m³) after repair (flat or open surface): nothing to simulate",
                          path=path)


def mass_properties(mesh: trimesh.Trimesh, *, density_kg_m3: float = 1000.0, mass_kg: float | None = None,
                    path: str | Path | None = None) -> tuple[float, np.ndarray, np.ndarray, list[str]]:
    """Mass, centre of mass (3,) and inertia about it (3, 3) of a repaired mesh: (mass, com, inertia, report)."""
    if not density_kg_m3 > 0:
        raise ConfigError(f"object density must be > 0 kg/m³, got {density_kg_m3!r}")
    if mass_kg is not None and not mass_kg > 0:
        raise ConfigError(f"object mass must be > 0 kg, got {mass_kg!r}")
    size_m = float(np.max(mesh.extents))
    lines = []
    body = mesh
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        # An open mesh has no inside: its volume integral is meaningless, its hull's is not.
        body = _convex_hull(mesh, path)
        lines.append("mass: mesh is not watertight after repair, mass properties come from its convex hull")
    _check_volume(body.volume, size_m, path)
    if body.volume < 0:  # inside-out after repair: integrate the flipped copy
        body = body.copy()
        body.invert()
    props = body.mass_properties  # unit density: mass == volume
    volume = float(props["mass"])
    com = np.asarray(props["center_mass"], dtype=np.float64).copy()
    inertia = np.asarray(props["inertia"], dtype=np.float64) * density_kg_m3  # about the COM, object axes
    mass = volume * density_kg_m3
    if mass_kg is not None:
        inertia = inertia * (mass_kg / mass)  # same shape, uniform density: inertia scales with mass
        lines.append(f"mass: {mass_kg:.4g} kg as given (volume {volume * 1e6:.3f} cm³; density "
                     f"{density_kg_m3:g} kg/m³ would give {mass:.4g} kg)")
        mass = float(mass_kg)
    else:
        lines.append(f"mass: {mass:.4g} kg (volume {volume * 1e6:.3f} cm³ at {density_kg_m3:g} kg/m³)")
    inertia = 0.5 * (inertia + inertia.T)
    return float(mass), com, inertia, lines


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


def _cache_key(vertices: np.ndarray, faces: np.ndarray, params: dict) -> str:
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


def _decompose(mesh: trimesh.Trimesh, *, threshold: float, max_parts: int, preprocess: str,
               cache_dir: str | Path | None) -> tuple[tuple[Part, ...], bool, list[str]]:
    """decompose() plus its report lines."""
    if preprocess not in ("auto", "on", "off"):
        raise ConfigError(f"object coacd_preprocess must be auto, on or off, got {preprocess!r}")
    if not 0 < threshold <= 1:
        raise ConfigError(f"object coacd_threshold must be in (0, 1], got {threshold!r}")
    if is_convex(mesh):
        # MuJoCo collides a mesh geom as its hull anyway: one part, exact, no CoACD needed.
        return (_hull_part(mesh),), False, ["collision: mesh is convex, 1 part (its convex hull), CoACD not needed"]

    params = {"threshold": float(threshold), "max_convex_hull": int(max_parts) if max_parts > 0 else -1,
              "preprocess_mode": preprocess, "seed": _COACD_SEED, "decimate": True,
              "max_ch_vertex": MAX_HULL_VERTICES}
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    key = _cache_key(vertices, faces, params)
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    cache_file = folder / f"{key}.npz"
    described = f"threshold {threshold:g}, max parts {max_parts}, preprocess {preprocess}"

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


def decompose(mesh: trimesh.Trimesh, *, threshold: float = 0.05, max_parts: int = 16, preprocess: str = "auto",
              cache_dir: str | Path | None = "") -> tuple[tuple[Part, ...], bool]:
    """Convex collision parts of a mesh (its hull if convex, else CoACD, cached on disk): (parts, cache_hit)."""
    parts, hit, _ = _decompose(mesh, threshold=threshold, max_parts=max_parts, preprocess=preprocess,
                               cache_dir=cache_dir)
    return parts, hit


def prepare_object(path: str | Path, config: ObjectConfig | None = None) -> PreparedObject:
    """Load, repair, weigh and decompose a mesh file into a PreparedObject."""
    config = config or ObjectConfig()
    path = Path(path)
    if not config.friction >= 0:
        raise ConfigError(f"object friction must be >= 0, got {config.friction!r}")
    mesh, scale, units, report = load_mesh(path, config.units)
    mesh, lines = repair_mesh(mesh, path=path)
    report += lines
    mass, com, inertia, lines = mass_properties(mesh, density_kg_m3=config.density_kg_m3, mass_kg=config.mass_kg,
                                                path=path)
    report += lines
    try:
        parts, _, lines = _decompose(mesh, threshold=config.coacd_threshold, max_parts=config.coacd_max_parts,
                                     preprocess=config.coacd_preprocess, cache_dir=config.cache_dir)
    except ObjectError as exc:
        raise ObjectError(exc.problem, path=path) from None
    report += lines
    return PreparedObject(
        name=path.stem,
        source_path=path.resolve(),
        sha256=content_sha256(path),
        mesh=mesh,
        parts=parts,
        mass_kg=mass,
        com_m=com,
        inertia_kg_m2=inertia,
        units=units,
        scale=scale,
        report=tuple(report),
        friction=float(config.friction),
    )
