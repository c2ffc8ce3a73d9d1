"""Write a compiled scene as MJCF with its meshes as STL files beside it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from graspstudio.core.formats.fileio import atomic_write_bytes, atomic_write_text

if TYPE_CHECKING:
    from graspstudio.core.sim.scene import Scene

MESH_DIR = "meshes"


def export_scene_xml(scene: "Scene", path: Path) -> Path:
    """MJCF at `path`, in-memory meshes written to `<dir>/meshes/*.stl` (MuJoCo's own tools can open it)."""
    spec = scene.spec.copy()
    spec.modelfiledir = str(path.parent.resolve())  # mesh files are resolved relative to the XML
    mesh_dir = path.parent / MESH_DIR
    mesh_dir.mkdir(parents=True, exist_ok=True)
    for mesh in spec.meshes:
        vertices = np.asarray(mesh.uservert, dtype=float).reshape(-1, 3)
        if not len(vertices):
            continue
        faces = np.asarray(mesh.userface, dtype=np.int64).reshape(-1, 3)
        stl = trimesh.Trimesh(vertices, faces, process=False).export(file_type="stl")
        atomic_write_bytes(mesh_dir / f"{mesh.name}.stl", stl)
        mesh.uservert = []
        mesh.userface = []
        mesh.file = f"{MESH_DIR}/{mesh.name}.stl"
    atomic_write_text(path, spec.to_xml())
    return path
