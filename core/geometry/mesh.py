"""Mesh loading (docs/design.md §4): read a mesh file, decide its units, repair it and compute its mass
properties.

Functions first, plain numpy in and out. Everything stays in the file's own CAD frame (scaled to
metres, never re-centred), so grasp poses written against the prepared object apply to the user's file.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from graspstudio.core.errors import ConfigError, ObjectError, one_line

MESH_EXTENSIONS = ("stl", "obj", "ply", "glb", "gltf", "off")
CAD_EXTENSIONS = ("step", "stp", "iges", "igs")
UNIT_SCALES = {"m": 1.0, "mm": 0.001, "cm": 0.01}
MIN_SIZE_M = 0.002
MAX_SIZE_M = 1.0
MAX_FACES = 1_000_000
"""Meshes with more faces are refused (collision decomposition and every trial would crawl)."""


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
        return (
            scale,
            units,
            f"units: {units} as given (largest extent {extent:.4g} in file units = {extent * scale:.3f} m)",
        )
    # Prefer metres, then millimetres (most CAD), then centimetres; the size check reports a misfit.
    chosen = "cm"
    for name in ("m", "mm"):
        if MIN_SIZE_M <= extent * UNIT_SCALES[name] <= MAX_SIZE_M:
            chosen = name
            break
    scale = UNIT_SCALES[chosen]
    return (
        scale,
        chosen,
        f"units: auto chose {chosen} (largest extent {extent:.4g} in file units = {extent * scale:.3f} m)",
    )


def _read_trimesh(path: Path, ext: str) -> trimesh.Trimesh:
    """Read a file with trimesh as one mesh (scenes concatenated), turning its failures into ObjectError."""
    if ext in CAD_EXTENSIONS:
        # trimesh reads CAD through the optional cascadio (OpenCASCADE) backend.
        if importlib.util.find_spec("cascadio") is None:
            raise ObjectError(
                f"reading .{ext} (STEP/IGES) needs the optional cascadio backend: pip install cascadio", path=path
            )
        if ext not in trimesh.available_formats():
            raise ObjectError(
                f"trimesh's cascadio backend cannot read .{ext} files; export the part as STEP or STL", path=path
            )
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
    if ext in CAD_EXTENSIONS and units not in ("auto", "m"):
        # The CAD reader already converts the file's own units to metres: scaling again would shrink the part.
        raise ObjectError(
            f"units {units} do not apply to a .{ext} file: it carries its own units, which the reader converts "
            "to metres (use units auto)",
            path=path,
        )

    mesh = _read_trimesh(path, ext)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if not np.all(np.isfinite(vertices)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(vertices), axis=1)))
        raise ObjectError(f"{bad} vertices have NaN or infinite coordinates", path=path)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectError("faces refer to vertices that do not exist", path=path)

    if len(faces) > MAX_FACES:
        raise ObjectError(
            f"{len(faces)} faces, more than the {MAX_FACES} graspstudio prepares for collision "
            "(decimate the mesh first, e.g. in Blender or MeshLab)",
            path=path,
        )
    extent = float(np.max(np.ptp(vertices[np.unique(faces)], axis=0)))
    if (
        units == "auto"
        and ext not in CAD_EXTENSIONS
        and not any(MIN_SIZE_M <= extent * UNIT_SCALES[u] <= MAX_SIZE_M for u in ("m", "mm", "cm"))
    ):
        raise ObjectError(
            f"units auto: no reading of the largest extent {extent:.4g} (as m, mm or cm) lies between "
            f"{MIN_SIZE_M * 1000:g} mm and {MAX_SIZE_M:g} m; pass --units m, mm or cm if the size is right",
            path=path,
        )
    if ext in CAD_EXTENSIONS:
        scale, chosen = 1.0, "m"
        line = f"units: the .{ext} file's own, converted to m by the reader (largest extent {extent:.3f} m)"
    else:
        scale, chosen, line = decide_units(extent, units)
    size_m = extent * scale
    if size_m > MAX_SIZE_M:
        raise ObjectError(
            f"object is {size_m:.3f} m across with units {chosen}: larger than the {MAX_SIZE_M:g} m limit "
            "(wrong units? pass units m, mm or cm)",
            path=path,
        )
    if size_m < MIN_SIZE_M:
        raise ObjectError(
            f"object is {size_m * 1000:.3g} mm across with units {chosen}: smaller than the "
            f"{MIN_SIZE_M * 1000:g} mm limit (wrong units? pass units m, mm or cm)",
            path=path,
        )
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
        done.append(f"removed {int((~keep).sum())} zero-area faces")

    keep = mesh.unique_faces()  # mask: first occurrence of each face (any vertex order) kept
    if not keep.all():
        mesh.update_faces(keep)
        done.append(f"removed {int((~keep).sum())} duplicate faces")

    if len(mesh.faces) == 0:
        raise ObjectError("no faces left after removing zero-area faces: zero volume, nothing to simulate", path=path)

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
        raise ObjectError(
            "zero volume (all vertices lie in a plane or on a line): nothing to simulate", path=path
        ) from None


def _check_volume(volume: float, size_m: float, path: str | Path | None) -> None:
    # Relative test: a 0.1 mm sheet of a 50 mm part is thin but real; a flat plane is not.
    if not np.isfinite(volume) or abs(volume) <= max(1e-12, 1e-6 * size_m**3):
        raise ObjectError(
            f"zero volume ({abs(volume):.3g} m³) after repair (flat or open surface): nothing to simulate", path=path
        )


MASS_VOXELS_ACROSS = 120
"""Voxel grid resolution (voxels across the largest extent) when an open mesh is voxelised for its mass."""


def _boundary_loops(mesh: trimesh.Trimesh) -> list[list[int]] | None:
    """The mesh's open boundaries as vertex loops, in the direction its faces run along them; None when
    they are not simple loops (non-manifold edges or vertices: fan-filling would not close the mesh)."""
    directed = np.asarray(mesh.faces)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    if np.any(counts > 2):
        return None
    open_edges = {tuple(e) for e in undirected[counts == 1].tolist()}
    following: dict[int, int] = {}
    for a, b in directed.tolist():
        if (min(a, b), max(a, b)) in open_edges:
            if a in following:
                return None  # two open edges leave one vertex
            following[a] = b
    loops = []
    while following:
        start, vertex = following.popitem()
        loop = [start]
        while vertex != start:
            loop.append(vertex)
            if vertex not in following:
                return None
            vertex = following.pop(vertex)
        loops.append(loop)
    return loops


def close_boundaries(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int] | None:
    """A closed copy of an open mesh for its mass: every open boundary loop fanned to its centroid.

    Faces run against the loop so the winding stays consistent; a double-walled shell whose rim is
    missing (an open-top mug) closes into an outer solid and an inside-out cavity, whose signed volumes
    add up to the shell's. None when the result is not watertight, consistent and within the hull."""
    loops = _boundary_loops(mesh)
    if not loops:
        return None
    vertices = [np.asarray(mesh.vertices, dtype=np.float64)]
    faces = [np.asarray(mesh.faces, dtype=np.int64)]
    count = len(vertices[0])
    for loop in loops:
        ring = np.asarray(loop, dtype=np.int64)
        vertices.append(vertices[0][ring].mean(axis=0, keepdims=True))
        faces.append(np.column_stack([np.roll(ring, -1), ring, np.full(len(ring), count)]))
        count += 1
    closed = trimesh.Trimesh(np.vstack(vertices), np.vstack(faces), process=False)
    try:
        hull_volume = float(mesh.convex_hull.volume)
    except Exception:  # flat point set
        return None
    volume = float(closed.volume)
    if not (closed.is_watertight and closed.is_winding_consistent):
        return None
    if volume < 0:  # the loops ran the other way: the whole closed body is inside out
        closed.invert()
        volume = -volume
    if not 0 < volume <= hull_volume * (1 + 1e-6):
        return None
    return closed, len(loops)


def voxel_mass_properties(mesh: trimesh.Trimesh, pitch_m: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume, centre of mass and unit-density inertia about it of a mesh's filled voxelisation (volume 0
    when filling adds nothing: the surface encloses no space, e.g. a sheet or a shell open to the outside)."""
    surface = mesh.voxelized(pitch_m)
    grid = surface.copy().fill()
    if grid.filled_count <= surface.filled_count:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    points = np.asarray(grid.points, dtype=np.float64)  # voxel centres
    cell = float(pitch_m) ** 3
    volume = len(points) * cell
    com = points.mean(axis=0)
    rel = points - com
    # Point masses at the centres, plus each cube's own inertia (pitch²/6 per axis).
    inertia = cell * (np.eye(3) * np.einsum("ij,ij->", rel, rel) - rel.T @ rel)
    inertia += np.eye(3) * volume * pitch_m**2 / 6.0
    return volume, com, inertia


def mass_body(mesh: trimesh.Trimesh, *, path: str | Path | None = None) -> tuple[trimesh.Trimesh | None, str, str]:
    """What the mass properties integrate: (closed mesh or None for voxels, source, report line).

    source is `mesh` (watertight as repaired), `repaired` (open boundaries closed, see close_boundaries)
    or `voxelised` (neither: the filled voxelisation of the surface is weighed)."""
    if mesh.is_watertight and mesh.is_winding_consistent:
        return mesh, "mesh", "mass: from the watertight mesh"
    closed = close_boundaries(mesh)
    if closed is not None:
        body, loops = closed
        return (
            body,
            "repaired",
            (
                f"mass: mesh is not watertight; repaired for the mass by closing {loops} open boundaries "
                f"(fan-filled; collision and sampling use the mesh as it is)"
            ),
        )
    return None, "voxelised", "mass: mesh is not watertight and cannot be closed; mass from its filled voxelisation"


def mass_properties(
    mesh: trimesh.Trimesh,
    *,
    density_kg_m3: float = 1000.0,
    mass_kg: float | None = None,
    path: str | Path | None = None,
) -> tuple[float, np.ndarray, np.ndarray, list[str]]:
    """Mass, centre of mass (3,) and inertia about it (3, 3) of a repaired mesh: (mass, com, inertia, report)."""
    mass, com, inertia, lines, _ = weigh(mesh, density_kg_m3=density_kg_m3, mass_kg=mass_kg, path=path)
    return mass, com, inertia, lines


def weigh(
    mesh: trimesh.Trimesh,
    *,
    density_kg_m3: float = 1000.0,
    mass_kg: float | None = None,
    com_m: Sequence[float] | None = None,
    path: str | Path | None = None,
) -> tuple[float, np.ndarray, np.ndarray, list[str], str]:
    """mass_properties plus how the mass was found (see mass_body): mesh, repaired, voxelised or hull; with
    `com_m`, the centre of mass given and the inertia moved to it."""
    if not density_kg_m3 > 0:
        raise ConfigError(f"object density must be > 0 kg/m³, got {density_kg_m3!r}")
    if mass_kg is not None and not mass_kg > 0:
        raise ConfigError(f"object mass must be > 0 kg, got {mass_kg!r}")
    size_m = float(np.max(mesh.extents))
    body, source, how = mass_body(mesh, path=path)
    lines = [how]
    if body is None:
        pitch = size_m / MASS_VOXELS_ACROSS
        volume, com, unit_inertia = voxel_mass_properties(mesh, pitch)
        lines[0] += f" (pitch {pitch * 1e3:.2g} mm)"
        if volume <= max(1e-12, 1e-6 * size_m**3):
            # Nothing enclosed even by voxels (a flat open sheet): its hull is the last resort.
            body, source = _convex_hull(mesh, path), "hull"
            lines[0] = "mass: mesh is not watertight and encloses nothing; mass properties come from its convex hull"
    if body is not None:
        _check_volume(body.volume, size_m, path)
        if body.volume < 0:  # inside-out after repair: integrate the flipped copy
            body = body.copy()
            body.invert()
        props = body.mass_properties  # unit density: mass == volume
        volume = float(props["mass"])
        com = np.asarray(props["center_mass"], dtype=np.float64).copy()
        unit_inertia = np.asarray(props["inertia"], dtype=np.float64)
    inertia = unit_inertia * density_kg_m3  # about the COM, object axes
    mass = volume * density_kg_m3
    if mass_kg is not None:
        inertia = inertia * (mass_kg / mass)  # same shape, uniform density: inertia scales with mass
        lines.append(
            f"mass: {mass_kg:.4g} kg as given (volume {volume * 1e6:.3f} cm³; density "
            f"{density_kg_m3:g} kg/m³ would give {mass:.4g} kg)"
        )
        mass = float(mass_kg)
    else:
        lines.append(f"mass: {mass:.4g} kg (volume {volume * 1e6:.3f} cm³ at {density_kg_m3:g} kg/m³)")
    if com_m is not None:
        com, inertia, line = _given_com(mesh, np.asarray(com, dtype=np.float64), inertia, mass, com_m, path)
        lines.append(line)
    inertia = 0.5 * (inertia + inertia.T)
    return float(mass), np.asarray(com, dtype=np.float64), inertia, lines, source


def _given_com(
    mesh: trimesh.Trimesh,
    centroid_m: np.ndarray,
    inertia: np.ndarray,
    mass: float,
    com_m: Sequence[float],
    path: str | Path | None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """The given centre of mass and the uniform body's inertia about it (parallel axis: what a uniform
    part would have there, the best estimate without the part's own inertia), with the report's line."""
    com = np.asarray(com_m, dtype=np.float64)
    low, high = mesh.bounds
    slack = 1e-6 * float(np.max(mesh.extents))
    if com.shape != (3,) or not np.all(np.isfinite(com)) or np.any(com < low - slack) or np.any(com > high + slack):
        shown = ", ".join(f"{1e3 * v:g}" for v in np.ravel(com))
        raise ObjectError(
            f"object.com_m ({shown}) mm lies outside the mesh's bounding box "
            f"({', '.join(f'{1e3 * v:.1f}' for v in low)}) to ({', '.join(f'{1e3 * v:.1f}' for v in high)}) mm",
            path=path,
        )
    offset = com - centroid_m
    moved = inertia + mass * (float(offset @ offset) * np.eye(3) - np.outer(offset, offset))
    line = (
        f"centre of mass: ({', '.join(f'{1e3 * v:.1f}' for v in com)}) mm as given, "
        f"{1e3 * float(np.linalg.norm(offset)):.1f} mm from the volume centroid; inertia moved to it"
    )
    return com, moved, line
