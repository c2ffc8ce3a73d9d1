"""The inputs of an evaluation: a source (run folder or grasp file), its object, and the ground truth.

A *source* is a run folder (grasps.xml, with candidates.jsonl, summary.json and run.json when present)
or a grasp file of another system (isaac_grasp YAML, MultiGripperGrasp JSON, grasps.xml), read through
core.formats.interop. Its grasps are the stored ones: for a run folder, every grasp of grasps.xml
(validated and discovered); for a file, every entry the file does not mark as failed.

Centering needs the object's centre of mass, hence the object mesh. It is found, in this order:
1. the `object_path` argument (`--object PATH`);
2. `object_path` in the run folder's run.json (relative paths are taken from the run folder);
3. otherwise an InputError that says to pass --object.
The mesh is loaded, scaled (units from the run's config unless given) and repaired exactly as the run
prepared it (no collision decomposition is needed), so the centre of mass is the one the trials used.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import trimesh

from graspstudio.core.errors import InputError
from graspstudio.core.geometry.mesh import content_sha256, load_mesh, mass_properties, repair_mesh
from graspstudio.core.geometry.similarity import GraspPoses
from graspstudio.core.interop.imported import ImportedGrasps
from graspstudio.core.interop.readers import read_grasp_source
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, select_grasps


@dataclass(eq=False)
class Source:
    """The grasps of one system on one object, with whatever run data came with them."""

    name: str
    path: Path
    kind: str
    """"run" (a graspstudio run folder) or the format of a grasp file (isaac_grasp, mgg, grasps_xml, ...)."""
    grasps: GraspPoses
    """Stored grasps, object_T_gripper."""
    openings_m: np.ndarray
    """(n,) opening per grasp, NaN where unknown."""
    grasp_kinds: tuple[str, ...]
    records: list[dict[str, Any]] = field(default_factory=list)
    """candidates.jsonl records (empty for grasp files)."""
    summary: dict[str, Any] | None = None
    run_info: dict[str, Any] | None = None
    object_file: str = ""
    object_sha256: str = ""
    units: str | None = None
    """The object units the run used (from its config), when known."""
    entries: int = 0
    """Entries in a grasp file (all of them, failed ones too)."""
    labels: dict[str, int] = field(default_factory=dict)
    """Counts of a grasp file's own labels (passed/failed/unlabelled)."""
    wall_time_s: float | None = None
    """Wall time the other system reported (MGG `runtime`), for grasp files."""


def grasp_poses_from_candidates(candidates: Sequence[Candidate]) -> tuple[GraspPoses, np.ndarray]:
    """The grasps (object_T_gripper, by candidate id) and openings (NaN where unknown) of candidates."""
    poses = [c.gripper_T_object.inverse() for c in candidates]
    openings = np.array([np.nan if c.opening_m is None else c.opening_m for c in candidates], dtype=float)
    return GraspPoses.from_poses(poses, [c.id for c in candidates]), openings


def load_source(
    path: str | Path,
    *,
    name: str | None = None,
    base_to_tcp: Pose | str | None = None,
    min_load_margin_g: float | None = None,
    min_robustness: float | None = None,
) -> Source:
    """A run folder or a grasp file as a Source (InputError/GraspFileError on any problem); of a run folder,
    only the grasps with at least the load margin and robustness asked for."""
    path = Path(path)
    if path.is_dir():
        return _load_run_folder(path, name, min_load_margin_g=min_load_margin_g, min_robustness=min_robustness)
    if min_load_margin_g is not None or min_robustness is not None:
        raise InputError("--min-load-margin and --min-robustness select among a run folder's grasps", path=path)
    if not path.exists():
        raise InputError("no such run folder or grasp file", path=path)
    imported = read_grasp_source(path, base_to_tcp=base_to_tcp)
    return _source_from_file(imported, name or path.stem)


def _load_run_folder(
    path: Path, name: str | None, *, min_load_margin_g: float | None, min_robustness: float | None
) -> Source:
    folder = RunFolder(path)
    if not folder.grasps_xml.exists():
        raise InputError("not a run folder (no grasps.xml)", path=path)
    grasp_set = folder.read_grasps()
    grasp_set = dataclasses.replace(
        grasp_set,
        grasps=tuple(
            select_grasps(grasp_set.grasps, min_load_margin_g=min_load_margin_g, min_robustness=min_robustness)
        ),
    )
    records = folder.read_record_dicts()
    summary = folder.read_summary()
    summary = None if summary is None else summary.to_dict()
    run_info = folder.read_info().to_dict() if folder.is_run() else None
    poses = [g.object_T_gripper for g in grasp_set.grasps]
    openings = np.array([np.nan if g.opening_m is None else g.opening_m for g in grasp_set.grasps], dtype=float)
    units = None
    for config in ((run_info or {}).get("config"), grasp_set.config):
        if isinstance(config, dict) and isinstance(config.get("object"), dict) and config["object"].get("units"):
            units = str(config["object"]["units"])
            break
    return Source(
        name=name or path.resolve().name,
        path=path,
        kind="run",
        grasps=GraspPoses.from_poses(poses, [g.id for g in grasp_set.grasps]),
        openings_m=openings,
        grasp_kinds=tuple(g.kind for g in grasp_set.grasps),
        records=records,
        summary=summary,
        run_info=run_info,
        object_file=grasp_set.object_file,
        object_sha256=grasp_set.object_sha256,
        units=units,
        entries=len(records),
    )


def _source_from_file(imported: ImportedGrasps, name: str) -> Source:
    accepted = imported.accepted()
    poses, openings = grasp_poses_from_candidates(accepted)
    labels = Counter("unlabelled" if ok is None else ("passed" if ok else "failed") for ok in imported.succeeded)
    return Source(
        name=name,
        path=imported.path,
        kind=imported.format,
        grasps=poses,
        openings_m=openings,
        grasp_kinds=tuple(
            "validated" if imported.format != "grasps_xml" else c.source.split(":")[-1] for c in accepted
        ),
        object_file=imported.object_name,
        entries=len(imported.candidates),
        labels=dict(labels),
        wall_time_s=imported.wall_time_s,
    )


@dataclass(frozen=True, eq=False)
class ObjectInfo:
    """The object as the run saw it: mesh in metres (its own CAD frame), centre of mass, size."""

    path: Path
    found_by: str
    """How the mesh was found: "--object" or "run.json"."""
    mesh: trimesh.Trimesh
    com_m: np.ndarray
    size_m: float
    sha256: str
    units: str


def find_object(source: Source, object_path: str | Path | None) -> tuple[Path, str]:
    """The mesh of a source: --object, then run.json's object_path, else an InputError saying what to do."""
    if object_path is not None:
        return Path(object_path), "--object"
    info = source.run_info or {}
    named = info.get("object_path") or (info.get("object") if isinstance(info.get("object"), str) else None)
    if named:
        candidate = Path(named)
        if not candidate.is_absolute():
            candidate = source.path / candidate
        if candidate.exists():
            return candidate, "run.json"
        raise InputError(
            f"run.json names the object {named!r}, which does not exist; pass --object PATH", path=source.path
        )
    made = "the run was made from" if source.kind == "run" else "the file's object is"
    hint = f" ({made} {source.object_file!r})" if source.object_file else ""
    where = (
        "no run.json in the run folder" if source.kind == "run" else f"the {source.kind} file does not name its mesh"
    )
    raise InputError(f"cannot find the object mesh for centering: {where}; pass --object PATH{hint}", path=source.path)


def load_object_info(path: str | Path, *, units: str | None = None, found_by: str = "--object") -> ObjectInfo:
    """Load, scale and repair the mesh as the run did, and compute its centre of mass (ObjectError if unusable)."""
    path = Path(path)
    mesh, _, chosen, _ = load_mesh(path, units or "auto")
    mesh, _ = repair_mesh(mesh, path=path)
    _, com, _, _ = mass_properties(mesh, path=path)
    return ObjectInfo(
        path=path,
        found_by=found_by,
        mesh=mesh,
        com_m=np.asarray(com, dtype=float),
        size_m=float(np.max(mesh.extents)),
        sha256=content_sha256(path),
        units=chosen,
    )


def load_ground_truth(path: str | Path, *, base_to_tcp: Pose | str | None = None) -> GraspPoses:
    """Ground-truth grasps (object_T_gripper) from any supported grasp file (grasps.xml with kind manual, ...)."""
    imported = read_grasp_source(path, base_to_tcp=base_to_tcp)
    poses, _ = grasp_poses_from_candidates(imported.accepted())
    if len(poses) == 0:
        raise InputError("the ground truth has no grasps", path=path)
    return poses
