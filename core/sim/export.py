"""Write a compiled scene as MJCF with its meshes as STL files beside it.

With a candidate, the object starts at that candidate's pose in the open gripper (closed for an inner
grasp), the trial's start: its body pose is the candidate's (MuJoCo's viewer and `simulate` load that as
qpos0) and a keyframe `trial_start` holds the settled open finger joints and controls as well.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from graspstudio.core.formats.fileio import atomic_write_bytes, atomic_write_text
from graspstudio.core.sim.scene import OBJECT_BODY, Scene

if TYPE_CHECKING:
    from graspstudio.core.vocabulary import Candidate

MESH_DIR = "meshes"
START_KEY = "trial_start"


def export_scene_xml(scene: "Scene", path: Path, *, candidate: "Candidate | None" = None) -> Path:
    """MJCF at `path`, in-memory meshes written to `<dir>/meshes/*.stl` (MuJoCo's own tools can open it);
    with `candidate`, the object placed at its pose in the open gripper (see the module docstring)."""
    spec = scene.spec.copy()
    if candidate is not None:
        _place_at_start(scene, spec, candidate)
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


def _place_at_start(scene: "Scene", spec, candidate: "Candidate") -> None:
    """The object body at the candidate's pose, and the keyframe of the trial's start (`Scene.place_object`)."""

    data = scene.new_data()
    scene.place_object(data, candidate.gripper_T_object, closed=candidate.mode == "inner")
    start = data.qpos[scene.object_qpos]
    body = spec.body(OBJECT_BODY)
    body.pos, body.quat = [float(v) for v in start[:3]], [float(v) for v in start[3:7]]
    spec.add_key(name=START_KEY, qpos=data.qpos.tolist(), ctrl=data.ctrl.tolist(), time=0.0)
