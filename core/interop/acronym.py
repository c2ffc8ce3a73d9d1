"""ACRONYM grasp files (HDF5), written and read: what ACRONYM/Contact-GraspNet/GraspGen tools load.

Layout (the genuine ACRONYM files; `acronym_tools.load_grasps` reads the first two):

    grasps/transforms                          (N, 4, 4) float64  gripper pose in the object frame (m)
    grasps/qualities/flex/object_in_gripper    (N,) int64          1 = the object stayed in the gripper
    object/file                                str                 the mesh (as the run named it)
    object/scale                               float64             mesh units -> metres (0.001 for mm)
    gripper/type                               str                 "panda" for the Franka hand

graspstudio adds, where ACRONYM readers ignore them: `grasps/ids` (candidate ids), the frame of the
transforms in `grasps.attrs["frame"]` and its pose in g_ref in `grasps.attrs["gref_T_frame"]`, and
`grasps/qualities/graspstudio/{outcome, score, robustness}`.

Gripper frame: for the Panda hand the transforms are about ACRONYM's Franka frame (dataset_frames.py), so
ACRONYM tools draw them right; for every other gripper they are g_ref's (TCP between the closed fingertips,
+z approach, +x closing axis). `object_in_gripper` is 1 for the outcomes good and discovery (the object
stayed held to the end of the trial), as ACRONYM's label means; the strict label is `outcome == "good"`.

Read: transforms land in g_ref through `gref_T_frame` when the file states it, else through `--base-to-tcp`,
else (a genuine ACRONYM file, gripper/type panda) through the genuine Panda hand's ACRONYM frame.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.errors import InputError, one_line
from graspstudio.core.formats.fileio import atomic_write_bytes
from graspstudio.core.interop.dataset_frames import DatasetFrame, acronym_frame
from graspstudio.core.interop.imported import ImportedGrasps
from graspstudio.core.interop.npz import candidate_arrays
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import GRASP_OUTCOMES, Candidate, Mode

LABEL_KEY = "grasps/qualities/flex/object_in_gripper"
ACRONYM_GRIPPER_TYPES = {"panda_hand": "panda"}


def held_labels(outcomes: Sequence[str]) -> np.ndarray:
    """ACRONYM's object_in_gripper (1/0) of graspstudio outcomes: held to the end (good or discovery)."""
    return np.array([o in GRASP_OUTCOMES for o in outcomes], dtype=np.int64)


def write_acronym(
    path: str | Path,
    records: Sequence[dict[str, Any]],
    *,
    gripper: str,
    object_file: str,
    object_scale: float,
    frame: DatasetFrame | None = None,
) -> DatasetFrame:
    """Write a run's candidates.jsonl records as an ACRONYM HDF5 file (atomically); return the frame used."""
    import h5py  # lazy: only the ACRONYM format needs HDF5

    frame = frame if frame is not None else acronym_frame(gripper)
    arrays = candidate_arrays(records)
    transforms = frame.object_T_frame(arrays["object_T_gripper"]) if len(records) else np.zeros((0, 4, 4))
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        grasps = f.create_group("grasps")
        grasps.create_dataset("transforms", data=transforms.astype(np.float64))
        grasps.create_dataset("ids", data=arrays["ids"])
        f.create_dataset(LABEL_KEY, data=held_labels(arrays["outcome"]))
        ours = f.create_group("grasps/qualities/graspstudio")
        ours.create_dataset("outcome", data=[str(o) for o in arrays["outcome"]], dtype=h5py.string_dtype())
        ours.create_dataset("score", data=arrays["score"])
        ours.create_dataset("robustness", data=arrays["robustness"])
        ours.create_dataset("load_margin_g", data=arrays["load_margin_g"])
        grasps.attrs["frame"] = frame.name
        grasps.attrs["gref_T_frame"] = frame.gref_T_frame
        grasps.attrs["convention"] = (
            "transforms: gripper frame `frame` in the object frame (m); g_ref = TCP between the closed "
            "fingertips, +z approach, +x closing axis; object_in_gripper = outcome good or discovery"
        )
        f["object/file"] = str(object_file)
        f["object/scale"] = float(object_scale)
        f["gripper/type"] = ACRONYM_GRIPPER_TYPES.get(gripper, gripper)
        f["gripper/graspstudio_name"] = gripper
    atomic_write_bytes(path, buffer.getvalue())
    return frame


def _text(value: Any) -> str:
    value = value[()] if hasattr(value, "shape") else value
    return value.decode() if isinstance(value, bytes) else str(value)


def read_acronym(path: str | Path, *, base_to_tcp: Pose | None = None, mode: str = Mode.OUTER) -> ImportedGrasps:
    """An ACRONYM HDF5 file as candidates in g_ref, with its object_in_gripper labels (see the module docstring)."""
    import h5py  # lazy: only the ACRONYM format needs HDF5

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise InputError("grasp file not found", path=path) from None
    except OSError as exc:
        raise InputError(f"not an HDF5 file ({one_line(exc)})", path=path) from None
    with f:
        if "grasps/transforms" not in f:
            raise InputError("no grasps/transforms: not an ACRONYM grasp file", path=path)
        transforms = np.asarray(f["grasps/transforms"][()], dtype=float)
        if transforms.ndim != 3 or transforms.shape[1:] != (4, 4):
            raise InputError(f"grasps/transforms must be N x 4 x 4, got {transforms.shape}", path=path)
        if not np.isfinite(transforms).all():
            raise InputError("grasps/transforms holds NaN or infinite values", path=path)
        n = len(transforms)
        labels: tuple[bool | None, ...] = (None,) * n
        if LABEL_KEY in f:
            raw = np.asarray(f[LABEL_KEY][()]).reshape(-1)
            if len(raw) != n:
                raise InputError(f"{LABEL_KEY} has {len(raw)} entries for {n} transforms", path=path)
            labels = tuple(bool(v) for v in raw)
        ids = list(range(n))
        if "grasps/ids" in f:
            ids = [int(v) for v in np.asarray(f["grasps/ids"][()]).reshape(-1)]
            if len(ids) != n or len(set(ids)) != n:
                raise InputError("grasps/ids must hold one distinct id per transform", path=path)
        score: tuple[float | None, ...] = (None,) * n
        if "grasps/qualities/graspstudio/score" in f:
            score = tuple(None if not np.isfinite(v) else float(v) for v in f["grasps/qualities/graspstudio/score"][()])
        gripper = _text(f["gripper/type"]) if "gripper/type" in f else ""
        object_file = _text(f["object/file"]) if "object/file" in f else ""
        stated = "gref_T_frame" in f["grasps"].attrs
        frame = (
            DatasetFrame(str(f["grasps"].attrs.get("frame", "stated")), np.asarray(f["grasps"].attrs["gref_T_frame"]))
            if stated
            else None
        )
    if base_to_tcp is not None:
        frame = DatasetFrame("--base-to-tcp", np.linalg.inv(base_to_tcp.matrix))
    if frame is None:
        if gripper != "panda":
            raise InputError(
                f"the file does not say which gripper frame its poses are about (gripper/type {gripper!r}); "
                "pass --base-to-tcp x,y,z[,qw,qx,qy,qz] (--base-to-tcp 0,0,0 if they are g_ref)",
                path=path,
            )
        frame = acronym_frame("panda_hand")
    object_T_gref = frame.object_T_gref(transforms)
    candidates = tuple(
        Candidate(id=cid, mode=mode, gripper_T_object=Pose.from_matrix(np.linalg.inv(m)), source="acronym")
        for cid, m in zip(ids, object_T_gref, strict=True)
    )
    return ImportedGrasps(
        "acronym",
        path,
        candidates,
        tuple(str(i) for i in ids),
        score,
        labels,
        gripper=gripper,
        object_name=object_file,
    )


__all__ = ["LABEL_KEY", "held_labels", "read_acronym", "write_acronym"]
