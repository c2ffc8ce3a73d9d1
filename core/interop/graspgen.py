"""GraspGen grasp files (one JSON per object), written and read.

GraspGen's dataset reader (NVlabs/GraspGen, `GraspJsonDatasetReader`) takes, per object::

    {"object": {"file": "<mesh path in the object dataset>", "scale": s},
     "grasps": {"transforms": [N 4x4 poses of the gripper's base link in the object frame],
                "object_in_gripper": [N bools]}}

plus train.txt / valid.txt split files (one object file per line) and a gripper config, which are the
dataset's and not written here. graspstudio writes the base link's poses (`base_body` of an MJCF/URDF
gripper, through the calibrated g_ref; g_ref itself for a gripper without a base, e.g. parallel_jaw) and
adds a "graspstudio" section GraspGen ignores: the frame and its pose in g_ref, candidate ids, outcomes,
scores. object_in_gripper is true for the outcomes good and discovery (held to the end of the trial).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.errors import InputError
from graspstudio.core.formats.documents import load_json, read_text
from graspstudio.core.formats.fileio import atomic_write_text
from graspstudio.core.interop.acronym import held_labels
from graspstudio.core.interop.dataset_frames import DatasetFrame, base_frame
from graspstudio.core.interop.imported import ImportedGrasps
from graspstudio.core.interop.npz import candidate_arrays
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Mode


def graspgen_document(
    records: Sequence[dict[str, Any]], *, gripper: str, object_file: str, object_scale: float, frame: DatasetFrame
) -> dict[str, Any]:
    """The GraspGen JSON mapping of a run's candidates.jsonl records."""
    arrays = candidate_arrays(records)
    transforms = frame.object_T_frame(arrays["object_T_gripper"]) if len(records) else np.zeros((0, 4, 4))
    return {
        "object": {"file": str(object_file), "scale": float(object_scale)},
        "grasps": {
            "transforms": transforms.tolist(),
            "object_in_gripper": [bool(v) for v in held_labels(arrays["outcome"])],
        },
        "graspstudio": {
            "gripper": gripper,
            "frame": frame.name,
            "gref_T_frame": frame.gref_T_frame.tolist(),
            "ids": [int(i) for i in arrays["ids"]],
            "outcome": [str(o) for o in arrays["outcome"]],
            "score": [None if not np.isfinite(s) else float(s) for s in arrays["score"]],
            "load_margin_g": [None if not np.isfinite(m) else float(m) for m in arrays["load_margin_g"]],
        },
    }


def write_graspgen(
    path: str | Path,
    records: Sequence[dict[str, Any]],
    *,
    gripper: str,
    object_file: str,
    object_scale: float,
    frame: DatasetFrame | None = None,
) -> DatasetFrame:
    """Write the GraspGen JSON (atomically); return the frame of its transforms."""
    frame = frame if frame is not None else base_frame(gripper)
    document = graspgen_document(
        records, gripper=gripper, object_file=object_file, object_scale=object_scale, frame=frame
    )
    atomic_write_text(path, json.dumps(document) + "\n")
    return frame


def is_graspgen(data: Any) -> bool:
    """Whether a parsed JSON document has GraspGen's shape."""
    return isinstance(data, dict) and isinstance(data.get("grasps"), dict) and "transforms" in data["grasps"]


def read_graspgen(path: str | Path, *, base_to_tcp: Pose | None = None, mode: str = Mode.OUTER) -> ImportedGrasps:
    """A GraspGen JSON as candidates in g_ref with its object_in_gripper labels."""
    path = Path(path)
    data = load_json(read_text(path, "GraspGen file"), path)
    if not is_graspgen(data):
        raise InputError('not a GraspGen file (expected {"grasps": {"transforms": [...]}, ...})', path=path)
    try:
        transforms = np.asarray(data["grasps"]["transforms"], dtype=float)
    except (TypeError, ValueError):
        raise InputError("grasps.transforms must be a list of 4x4 number matrices", path=path) from None
    if transforms.size == 0:
        transforms = transforms.reshape(0, 4, 4)
    if transforms.ndim != 3 or transforms.shape[1:] != (4, 4) or not np.isfinite(transforms).all():
        raise InputError(f"grasps.transforms must be N finite 4x4 matrices, got shape {transforms.shape}", path=path)
    n = len(transforms)
    raw_labels = data["grasps"].get("object_in_gripper")
    labels: tuple[bool | None, ...] = (None,) * n
    if raw_labels is not None:
        if not isinstance(raw_labels, list) or len(raw_labels) != n:
            raise InputError(f"grasps.object_in_gripper must list {n} labels", path=path)
        labels = tuple(bool(v) for v in raw_labels)
    ours = data.get("graspstudio") if isinstance(data.get("graspstudio"), dict) else {}
    ids = list(range(n))
    if isinstance(ours.get("ids"), list) and len(ours["ids"]) == n and len(set(ours["ids"])) == n:
        ids = [int(i) for i in ours["ids"]]
    if base_to_tcp is not None:
        frame = DatasetFrame("--base-to-tcp", np.linalg.inv(base_to_tcp.matrix))
    elif "gref_T_frame" in ours:
        frame = DatasetFrame(str(ours.get("frame", "stated")), np.asarray(ours["gref_T_frame"], dtype=float))
    else:
        raise InputError(
            "GraspGen transforms are about the gripper's base link: pass --base-to-tcp x,y,z[,qw,qx,qy,qz] "
            "(the g_ref pose in that frame)",
            path=path,
        )
    object_T_gref = frame.object_T_gref(transforms)
    candidates = tuple(
        Candidate(id=cid, mode=mode, gripper_T_object=Pose.from_matrix(np.linalg.inv(m)), source="graspgen")
        for cid, m in zip(ids, object_T_gref, strict=True)
    )
    scores = ours.get("score") if isinstance(ours.get("score"), list) and len(ours["score"]) == n else [None] * n
    obj = data.get("object") if isinstance(data.get("object"), dict) else {}
    return ImportedGrasps(
        "graspgen",
        path,
        candidates,
        tuple(str(i) for i in ids),
        tuple(scores),
        labels,
        gripper=str(ours.get("gripper", "")),
        object_name=str(obj.get("file", "")),
    )


__all__ = ["graspgen_document", "is_graspgen", "read_graspgen", "write_graspgen"]
