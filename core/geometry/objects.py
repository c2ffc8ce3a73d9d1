"""Object preparation (docs/design.md §4): a mesh file turned into a simulatable rigid body.

`prepare_object` loads the mesh and decides its units, repairs it, computes its mass properties
(`geometry.mesh`) and splits it into convex collision parts (`geometry.decomposition`, CoACD cached
on disk). Everything stays in the file's own CAD frame (scaled to metres, never re-centred).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from graspstudio.core.config import ObjectConfig
from graspstudio.core.errors import ObjectError
from graspstudio.core.geometry.decomposition import (
    Part,
    decompose_with_report,
    hull_distance_m,
    hull_gap_m,
    limit_hull_vertices,
)
from graspstudio.core.geometry.mesh import content_sha256, load_mesh, repair_mesh, weigh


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
    mass_source: str = "mesh"
    """How the mass properties were found: mesh (watertight), repaired (open boundaries closed), voxelised or hull."""
    hull_distance_m: float = 0.0
    """Largest distance by which the convex collision parts reach outside the mesh surface."""

    @functools.cached_property
    def size_m(self) -> float:
        """Largest bounding-box extent in metres (kept: the trial reads it every tick)."""
        return float(np.max(self.mesh.extents))


def _limit_vertices(
    mesh: trimesh.Trimesh, parts: tuple[Part, ...], config: ObjectConfig, limit: int
) -> tuple[tuple[Part, ...], str]:
    """The parts with at most `limit` hull vertices each, unless that cuts them more than
    config.max_hull_distance_m short of the mesh (a large round part): then all vertices, and why."""
    limited = limit_hull_vertices(parts, limit)
    changed = sum(len(a[0]) != len(b[0]) for a, b in zip(parts, limited, strict=True))
    if not changed:
        return parts, ""
    gap = hull_gap_m(mesh, limited)
    if gap > config.max_hull_distance_m:
        return parts, (
            f"collision: all hull vertices kept: {limit} would fall {gap * 1e3:.2f} mm short of the mesh "
            f"(object.max_hull_distance_m = {config.max_hull_distance_m * 1e3:g} mm)"
        )
    return (
        limited,
        f"collision: {changed} part hull(s) limited to {limit} vertices ({gap * 1e3:.2f} mm short of the mesh at most)",
    )


def prepare_object(path: str | Path, config: ObjectConfig | None = None) -> PreparedObject:
    """Load, repair, weigh and decompose a mesh file into a PreparedObject."""
    config = config or ObjectConfig()
    path = Path(path)
    mesh, scale, units, report = load_mesh(path, config.units)
    mesh, lines = repair_mesh(mesh, path=path)
    report += lines
    mass, com, inertia, lines, mass_source = weigh(
        mesh, density_kg_m3=config.density_kg_m3, mass_kg=config.mass_kg, com_m=config.com_m, path=path
    )
    report += lines
    try:
        parts, _, lines = decompose_with_report(
            mesh,
            threshold=config.coacd_threshold,
            max_parts=config.coacd_max_parts,
            preprocess=config.coacd_preprocess,
            cache_dir=config.cache_dir,
            pca=config.coacd_pca,
        )
    except ObjectError as exc:
        raise ObjectError(exc.problem, path=path) from None
    report += lines
    limit = config.max_hull_vertices or 0  # unset or 0: every vertex
    if limit:
        parts, line = _limit_vertices(mesh, parts, config, limit)
        if line:
            report.append(line)
    begin = time.perf_counter()
    distance = hull_distance_m(mesh, parts)
    elapsed = time.perf_counter() - begin
    line = f"collision: hulls reach at most {distance * 1e3:.2f} mm outside the mesh (measured in {elapsed:.2f} s)"
    if distance > config.max_hull_distance_m:
        line += (
            f"; WARNING: above object.max_hull_distance_m = {config.max_hull_distance_m * 1e3:g} mm "
            "(lower object.coacd_threshold or raise coacd_max_parts)"
        )
    report.append(line)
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
        mass_source=mass_source,
        hull_distance_m=distance,
    )
