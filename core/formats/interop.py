"""Grasp-file interoperability: one reader for every grasp format we accept, and the exports.

Formats read (`read_candidate_file`, `read_grasp_source`), detected from the suffix and the content:

- `candidates`: graspstudio's JSON candidate file (see core/candidates.py);
- `grasps_xml`: a grasps.xml (validated, discovered or manual grasps; see core/grasp_file.py);
- `isaac_grasp`: Isaac Sim's grasp-editor YAML, format isaac_grasp, format_version 1.0 (`.yaml`/`.yml`);
- `mgg`: a MultiGripperGrasp JSON (`{"gripper", "object_id", "pose": [[x, y, z, qw, qx, qy, qz], ...],
  "dofs", "result"?, ...}`).

isaac_grasp and MGG store the gripper pose in the object frame (object_T_gripper) about some gripper
frame (the gripper base). It lands in graspstudio's g_ref (TCP between the closed fingertips,
+z approach, +x closing axis) through a base-to-TCP transform `base_T_tcp` (g_ref in the base
frame): object_T_gref = object_T_base · base_T_tcp. The transform comes from `--base-to-tcp
x,y,z[,qw,qx,qy,qz]` when given, else from BASE_TO_TCP by MGG gripper name or by the last part of
the isaac_grasp `gripper_frame` path. With only x,y,z the base's axes are taken to be g_ref's
(+z approach, +x closing axis); give the quaternion when they differ.

Exports: isaac_grasp YAML (`write_isaac_grasp`) and NumPy arrays of every candidate of a run
(`export_npz`).
"""

from __future__ import annotations

import argparse
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.formats.candidates import Candidate, read_candidates, unit_quat
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import (
    atomic_write_bytes,
    atomic_write_text,
    read_input_text,
    read_jsonl,
)
from graspstudio.core.formats.grasp_file import Grasp, read_grasps
from graspstudio.core.geometry.transforms import Pose, invert_transform
from graspstudio.core.vocabulary import OUTCOMES, Outcome

FORMATS = ("auto", "candidates", "grasps_xml", "isaac_grasp", "mgg")
ISAAC_FORMAT = "isaac_grasp"
ISAAC_FORMAT_VERSION = "1.0"
OPENING_JOINT = "finger_opening_m"
"""The one 'joint' of graspstudio's isaac_grasp cspace positions: the distance between the finger pads (m)."""

_SQRT_HALF = math.sqrt(0.5)
_PANDA_HAND = Pose((0.0, 0.0, 0.1034), (_SQRT_HALF, 0.0, 0.0, _SQRT_HALF))

BASE_TO_TCP: dict[str, Pose] = {
    "g_ref": Pose(),
    # Franka Hand: the TCP is 0.1034 m along the hand frame's +z (approach); the fingers slide along
    # the hand's y axis, so g_ref (+x closing) is the hand frame turned 90° about z.
    "franka_panda": _PANDA_HAND,
    "panda_hand": _PANDA_HAND,
}
"""g_ref pose in a gripper's base frame, by MGG gripper name or isaac_grasp gripper_frame name."""


@dataclass(frozen=True)
class ImportedGrasps:
    """What a grasp file holds, as candidates in the g_ref convention plus each entry's labels."""

    format: str
    path: Path
    candidates: tuple[Candidate, ...]
    names: tuple[str, ...]
    """Per entry: its name in the file (isaac_grasp key, MGG index, grasps.xml id)."""
    confidence: tuple[float | None, ...]
    """Per entry: isaac_grasp confidence, grasps.xml score; None where the file has none."""
    succeeded: tuple[bool | None, ...]
    """Per entry: MGG result (1 = passed), isaac_grasp confidence > 0, True for grasps.xml; None if unknown."""
    gripper: str = ""
    """MGG gripper, isaac_grasp gripper_frame or grasps.xml gripper."""
    object_name: str = ""
    wall_time_s: float | None = None
    """Wall time the other system reported for the whole file (MGG `runtime`), when it did."""

    def accepted(self) -> list[Candidate]:
        """The entries the file does not mark as failed (MGG result 0, isaac_grasp confidence 0)."""
        return [c for c, ok in zip(self.candidates, self.succeeded) if ok is not False]


# ----------------------------------------------------------------------------------------- helpers


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "list", dict: "mapping"}.get(
        type(value), type(value).__name__
    )


def _number(value: Any) -> float | None:
    """A finite float from a number (or a numeric string: YAML 1.1 reads 1e-3 as a string), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        result = float(value)
    elif isinstance(value, str):
        try:
            result = float(value)
        except ValueError:
            return None
    else:
        return None
    return result if math.isfinite(result) else None


def _numbers(value: Any, n: int) -> tuple[float, ...] | None:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        return None
    out = tuple(_number(v) for v in value)
    return None if any(v is None for v in out) else out  # type: ignore[return-value]


def parse_base_to_tcp(text: str) -> Pose:
    """A base-to-TCP transform from "x,y,z" or "x,y,z,qw,qx,qy,qz" (metres, wxyz)."""
    parts = [p.strip() for p in str(text).split(",")]
    values = [_number(p) for p in parts]
    if len(parts) not in (3, 7) or any(v is None for v in values):
        raise InputError(f"--base-to-tcp must be x,y,z or x,y,z,qw,qx,qy,qz (metres, numbers), got {text!r}")

    def fail(problem: str) -> InputError:
        return InputError(f"--base-to-tcp: {problem}")

    quat = unit_quat(values[3:], fail=fail, name="quaternion") if len(values) == 7 else (1.0, 0.0, 0.0, 0.0)
    return Pose(tuple(values[:3]), quat)  # type: ignore[arg-type]


def _as_base_to_tcp(value: Pose | str | None) -> Pose | None:
    return parse_base_to_tcp(value) if isinstance(value, str) else value


def _known_offset(name: str) -> Pose | None:
    """BASE_TO_TCP entry for a gripper name or the last part of a frame path (/World/panda_hand)."""
    key = str(name).strip().rstrip("/").rsplit("/", 1)[-1]
    return BASE_TO_TCP.get(str(name)) or BASE_TO_TCP.get(key)


def _candidate_from_object_T_base(
    cid: int, object_T_base: Pose, base_T_tcp: Pose, *, mode: str, opening: float | None, source: str
) -> Candidate:
    object_T_gref = object_T_base @ base_T_tcp
    return Candidate(id=cid, mode=mode, gripper_T_object=object_T_gref.inverse(), opening_m=opening, source=source)


def _read_text(path: Path, what: str) -> str:
    return read_input_text(path, expected=f"a {what}", missing=f"{what} not found")


def _load_json(text: str, path: Path) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path=path) from None


def _load_yaml(text: str, path: Path) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or type(exc).__name__
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"not valid YAML: {' '.join(str(problem).split())}{where}", path=path) from None


# ----------------------------------------------------------------------------------------- detection


def detect_format(path: str | Path) -> str:
    """The format of a grasp file (one of FORMATS without "auto"), from its suffix and then its content."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return "grasps_xml"
    if suffix in (".yaml", ".yml"):
        return "isaac_grasp"
    if suffix == ".npz":
        raise InputError("a .npz file is an export for learning pipelines; graspstudio does not read it back", path=path)
    text = _read_text(path, "grasp file")
    stripped = text.lstrip()
    if stripped.startswith("<"):
        return "grasps_xml"
    if suffix == ".json" or stripped.startswith(("{", "[")):
        return _json_kind(_load_json(text, path), path)
    data = _load_yaml(text, path)
    if isinstance(data, dict) and data.get("format") == ISAAC_FORMAT:
        return "isaac_grasp"
    raise InputError(
        "unrecognised grasp file (expected graspstudio candidate JSON, grasps.xml, isaac_grasp YAML or "
        "MultiGripperGrasp JSON)",
        path=path,
    )


def _json_kind(data: Any, path: Path) -> str:
    if isinstance(data, dict):
        if "candidates" in data:
            return "candidates"
        if data.get("format") == ISAAC_FORMAT:
            return "isaac_grasp"
        if "pose" in data:
            return "mgg"
    raise InputError(
        'unrecognised JSON: expected a graspstudio candidate file {"candidates": [...]} or a MultiGripperGrasp '
        'file {"gripper": ..., "pose": [[x, y, z, qw, qx, qy, qz], ...]}',
        path=path,
    )


# ----------------------------------------------------------------------------------------- readers


def read_grasp_source(
    path: str | Path, *, format: str = "auto", base_to_tcp: Pose | str | None = None, mode: str = "outer"
) -> ImportedGrasps:
    """Read any supported grasp file into candidates (g_ref convention) with their labels."""
    path = Path(path)
    if format not in FORMATS:
        raise InputError(f"unknown grasp file format {format!r} (known: {', '.join(FORMATS)})")
    kind = detect_format(path) if format == "auto" else format
    offset = _as_base_to_tcp(base_to_tcp)
    if kind == "candidates":
        candidates = read_candidates(path)
        n = len(candidates)
        return ImportedGrasps("candidates", path, tuple(candidates), tuple(str(c.id) for c in candidates),
                              (None,) * n, (None,) * n)
    if kind == "grasps_xml":
        grasp_set = read_grasps(path)
        candidates = tuple(
            Candidate(id=g.id, mode=g.mode, gripper_T_object=g.gripper_T_object, opening_m=g.opening_m,
                      source=f"grasps.xml:{g.kind}")
            for g in grasp_set.grasps
        )
        return ImportedGrasps(
            "grasps_xml", path, candidates, tuple(str(g.id) for g in grasp_set.grasps),
            tuple(g.score for g in grasp_set.grasps), (True,) * len(candidates),
            gripper=grasp_set.gripper, object_name=grasp_set.object_file,
        )
    if kind == "isaac_grasp":
        return read_isaac_grasp(path, base_to_tcp=offset, mode=mode)
    return read_mgg_json(path, base_to_tcp=offset, mode=mode)


def read_candidate_file(
    path: str | Path, *, format: str = "auto", base_to_tcp: Pose | str | None = None, mode: str = "outer"
) -> list[Candidate]:
    """Candidates from any supported grasp file (format detected unless given); every problem is one InputError.

    Every entry becomes a candidate, including those the file marks as failed: validating them is the point.
    Imported isaac_grasp and MGG grasps get `mode` ("outer" unless told otherwise).
    """
    return list(read_grasp_source(path, format=format, base_to_tcp=base_to_tcp, mode=mode).candidates)


def read_isaac_grasp(path: str | Path, *, base_to_tcp: Pose | str | None = None, mode: str = "outer") -> ImportedGrasps:
    """An isaac_grasp YAML (format_version 1.0): each grasp's gripper pose in the object frame, confidence, cspace."""
    path = Path(path)
    data = _load_yaml(_read_text(path, "isaac_grasp file"), path)
    if not isinstance(data, dict):
        raise InputError(f"top level must be a mapping with format: {ISAAC_FORMAT}, got {_type_name(data)}", path=path)
    if data.get("format") != ISAAC_FORMAT:
        raise InputError(f"format is {data.get('format')!r}, expected {ISAAC_FORMAT!r}", path=path)
    version = data.get("format_version", ISAAC_FORMAT_VERSION)
    if str(version) not in (ISAAC_FORMAT_VERSION, "1"):
        raise InputError(f"format_version {version!r} is not supported (only {ISAAC_FORMAT_VERSION})", path=path)
    gripper_frame = data.get("gripper_frame", data.get("gripper_frame_link"))
    offset = _as_base_to_tcp(base_to_tcp)
    if offset is None:
        if gripper_frame is None:
            raise InputError("no gripper_frame: cannot tell which gripper frame the poses are about; pass "
                             "--base-to-tcp x,y,z[,qw,qx,qy,qz] (--base-to-tcp 0,0,0 if they are g_ref)", path=path)
        offset = _known_offset(str(gripper_frame))
        if offset is None:
            raise InputError(
                f"gripper_frame {gripper_frame!r} is not g_ref and not a known gripper frame "
                f"({', '.join(BASE_TO_TCP)}); pass --base-to-tcp x,y,z[,qw,qx,qy,qz] (g_ref's pose in that frame)",
                path=path,
            )
    grasps = data.get("grasps")
    if not isinstance(grasps, dict) or not grasps:
        raise InputError(f"'grasps' must be a non-empty mapping of grasp name -> grasp, got {_type_name(grasps)}",
                         path=path)
    ids = _ids_from_names(list(grasps))
    candidates, confidences, succeeded = [], [], []
    for (name, entry), cid in zip(grasps.items(), ids):
        where = f"grasp {name!r}"

        def fail(problem: str, where: str = where) -> InputError:
            return InputError(f"{where}: {problem}", path=path)

        if not isinstance(entry, dict):
            raise fail(f"must be a mapping, got {_type_name(entry)}")
        for key in ("position", "orientation"):
            if key not in entry:
                raise fail(f"missing {key!r}")
        position = _numbers(entry["position"], 3)
        if position is None:
            raise fail(f"position must be 3 finite numbers [x, y, z], got {entry['position']!r}")
        orientation = entry["orientation"]
        if not isinstance(orientation, dict) or "w" not in orientation or "xyz" not in orientation:
            raise fail(f"orientation must be {{w: qw, xyz: [qx, qy, qz]}}, got {orientation!r}")
        w, xyz = _number(orientation["w"]), _numbers(orientation["xyz"], 3)
        if w is None or xyz is None:
            raise fail(f"orientation must be {{w: qw, xyz: [qx, qy, qz]}} with finite numbers, got {orientation!r}")
        quat = unit_quat((w, *xyz), fail=fail, name="orientation")
        confidence = entry.get("confidence")
        if confidence is not None:
            confidence = _number(confidence)
            if confidence is None or not 0.0 <= confidence <= 1.0:
                raise fail(f"confidence must be a number in [0, 1], got {entry.get('confidence')!r}")
        opening = None
        for key in ("cspace_position", "pregrasp_cspace_position"):
            cspace = entry.get(key)
            if cspace is None:
                continue
            if not isinstance(cspace, dict) or not all(isinstance(k, str) and _number(v) is not None
                                                       for k, v in cspace.items()):
                raise fail(f"{key} must be a mapping of joint name -> number, got {cspace!r}")
            if key == "cspace_position" and OPENING_JOINT in cspace:
                opening = _number(cspace[OPENING_JOINT])
                if opening < 0:
                    raise fail(f"cspace_position.{OPENING_JOINT} must be >= 0, got {opening!r}")
        candidates.append(
            _candidate_from_object_T_base(cid, Pose(position, quat), offset, mode=mode, opening=opening,
                                          source="isaac_grasp")
        )
        confidences.append(confidence)
        succeeded.append(None if confidence is None else confidence > 0.0)
    return ImportedGrasps(
        "isaac_grasp", path, tuple(candidates), tuple(str(n) for n in grasps), tuple(confidences), tuple(succeeded),
        gripper=str(gripper_frame or ""), object_name=str(data.get("object_frame", data.get("object_frame_link", ""))),
    )


def _ids_from_names(names: list[Any]) -> list[int]:
    """grasp_<n> names keep their number as id (so export -> import keeps ids); otherwise ids are 0..n-1."""
    ids = []
    for name in names:
        text = str(name)
        tail = text.rsplit("_", 1)[-1]
        if not tail.isdigit():
            return list(range(len(names)))
        ids.append(int(tail))
    return ids if len(set(ids)) == len(ids) else list(range(len(names)))


def read_mgg_json(path: str | Path, *, base_to_tcp: Pose | str | None = None, mode: str = "outer") -> ImportedGrasps:
    """A MultiGripperGrasp JSON: `pose` rows [x, y, z, qw, qx, qy, qz] (gripper base in the object frame)."""
    path = Path(path)
    data = _load_json(_read_text(path, "MultiGripperGrasp file"), path)
    if not isinstance(data, dict):
        raise InputError(f"top level must be an object with 'gripper' and 'pose', got {_type_name(data)}", path=path)
    if "pose" not in data:
        raise InputError("no 'pose' list (MultiGripperGrasp files hold N x [x, y, z, qw, qx, qy, qz])", path=path)
    gripper = data.get("gripper")
    if gripper is not None and not isinstance(gripper, str):
        raise InputError(f"'gripper' must be a string, got {_type_name(gripper)}", path=path)
    offset = _as_base_to_tcp(base_to_tcp)
    if offset is None:
        if gripper is None:
            raise InputError("no 'gripper': pass --base-to-tcp x,y,z[,qw,qx,qy,qz] (the TCP in the gripper base frame)",
                             path=path)
        offset = _known_offset(gripper)
        if offset is None:
            raise InputError(
                f"no base-to-TCP offset known for MultiGripperGrasp gripper {gripper!r} (known: "
                f"{', '.join(k for k in BASE_TO_TCP if k != 'g_ref')}); pass --base-to-tcp x,y,z[,qw,qx,qy,qz]",
                path=path,
            )
    poses = data["pose"]
    if not isinstance(poses, list) or not poses:
        raise InputError(f"'pose' must be a non-empty list of [x, y, z, qw, qx, qy, qz], got {_type_name(poses)}",
                         path=path)
    results = data.get("result")
    if results is not None:
        if not isinstance(results, list) or len(results) != len(poses):
            n = len(results) if isinstance(results, list) else _type_name(results)
            raise InputError(f"'result' must be a list with one 0/1 per pose ({len(poses)}), got {n}", path=path)
        for i, r in enumerate(results):
            if isinstance(r, str) or r not in (0, 1):
                raise InputError(f"result[{i}] must be 0 or 1, got {r!r}", path=path)
    source = f"mgg:{gripper}" if gripper else "mgg"
    candidates = []
    for i, row in enumerate(poses):
        values = _numbers(row, 7)
        if values is None:
            raise InputError(f"pose[{i}] must be 7 finite numbers [x, y, z, qw, qx, qy, qz], got {row!r}", path=path)

        def fail(problem: str, i: int = i) -> InputError:
            return InputError(f"pose[{i}]: {problem}", path=path)

        quat = unit_quat(values[3:], fail=fail, name="quaternion [qw, qx, qy, qz]")
        candidates.append(_candidate_from_object_T_base(i, Pose(values[:3], quat), offset, mode=mode, opening=None,
                                                        source=source))
    succeeded = tuple(None for _ in poses) if results is None else tuple(bool(r) for r in results)
    object_name = data.get("object_id", data.get("object_ID", ""))
    runtime = _number(data.get("runtime")) if data.get("runtime") is not None else None
    return ImportedGrasps("mgg", path, tuple(candidates), tuple(str(i) for i in range(len(poses))),
                          (None,) * len(poses), succeeded, gripper=gripper or "", object_name=str(object_name),
                          wall_time_s=runtime)


# ----------------------------------------------------------------------------------------- isaac_grasp export


def isaac_grasp_document(
    grasps: Sequence[Grasp], *, object_frame: str, pregrasp_opening_m: float | None = None
) -> dict[str, Any]:
    """The isaac_grasp v1.0 mapping for grasps: gripper_frame g_ref, object_T_gripper, confidence = score.

    cspace_position is {finger_opening_m: the grasp's opening} when known; pregrasp_cspace_position is
    {finger_opening_m: pregrasp_opening_m} when given (the gripper's full opening).
    """
    entries: dict[str, Any] = {}
    for g in grasps:
        pose = g.object_T_gripper
        confidence = 1.0 if g.score is None else min(1.0, max(0.0, float(g.score)))
        entry: dict[str, Any] = {
            "confidence": confidence,
            "position": [float(v) for v in pose.pos],
            "orientation": {"w": float(pose.quat[0]), "xyz": [float(v) for v in pose.quat[1:]]},
        }
        if g.opening_m is not None:
            entry["cspace_position"] = {OPENING_JOINT: float(g.opening_m)}
        if pregrasp_opening_m is not None:
            entry["pregrasp_cspace_position"] = {OPENING_JOINT: float(pregrasp_opening_m)}
        name = f"grasp_{g.id}"
        if name in entries:
            raise ValueError(f"duplicate grasp id {g.id}")
        entries[name] = entry
    return {
        "format": ISAAC_FORMAT,
        "format_version": float(ISAAC_FORMAT_VERSION),
        "object_frame": object_frame,
        "gripper_frame": "g_ref",
        "grasps": entries,
    }


def write_isaac_grasp(
    path: str | Path, grasps: Sequence[Grasp], *, object_frame: str, pregrasp_opening_m: float | None = None
) -> None:
    """Write grasps as an isaac_grasp YAML file, atomically (floats written exactly)."""
    import yaml

    document = isaac_grasp_document(grasps, object_frame=object_frame, pregrasp_opening_m=pregrasp_opening_m)
    header = (
        "# isaac_grasp v1.0 written by graspstudio: position/orientation = pose of g_ref (TCP between the closed\n"
        "# fingertips; +z approach, +x closing axis) in the object frame (metres, the mesh's own CAD frame);\n"
        f"# confidence = trial score; cspace {OPENING_JOINT} = distance between the finger pads (m).\n"
    )
    text = header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120)
    atomic_write_text(path, text)


# ----------------------------------------------------------------------------------------- npz export


def _pose_matrix(value: Any) -> np.ndarray:
    if not isinstance(value, dict):
        return np.full((4, 4), np.nan)
    return Pose.from_arrays(value["pos"], value["quat"]).matrix


def _float_or_nan(value: Any) -> float:
    number = _number(value) if value is not None else None
    return np.nan if number is None else number


def candidate_arrays(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """NumPy arrays of candidates.jsonl records (see export_npz for the keys)."""
    n = len(records)
    gripper_T_object = np.array([_pose_matrix(r.get("gripper_T_object")) for r in records]).reshape(n, 4, 4)
    settled = np.array([_pose_matrix(r.get("settled_gripper_T_object")) for r in records]).reshape(n, 4, 4)
    outcomes = np.array([str(r.get("outcome", "")) for r in records], dtype="U16").reshape(n)
    names = np.array(OUTCOMES, dtype="U16")
    code = np.array([OUTCOMES.index(o) if o in OUTCOMES else -1 for o in outcomes], dtype=np.int8).reshape(n)
    settled_inv = np.full_like(settled, np.nan)
    have = ~np.isnan(settled[:, 0, 0]) if n else np.zeros(0, dtype=bool)
    if have.any():
        settled_inv[have] = invert_transform(settled[have])
    return {
        "ids": np.array([int(r["id"]) for r in records], dtype=np.int64).reshape(n),
        "object_T_gripper": invert_transform(gripper_T_object) if n else np.zeros((0, 4, 4)),
        "gripper_T_object": gripper_T_object,
        "outcome": outcomes,
        "outcome_code": code,
        "outcome_names": names,
        "success": outcomes == Outcome.GOOD,
        "score": np.array([_float_or_nan(r.get("score")) for r in records], dtype=float).reshape(n),
        "score_second_half": np.array([_float_or_nan(r.get("score_second_half")) for r in records], dtype=float).reshape(n),
        "mode": np.array([str(r.get("mode", "")) for r in records], dtype="U8").reshape(n),
        "opening_m": np.array([_float_or_nan(r.get("opening_m")) for r in records], dtype=float).reshape(n),
        "settled_object_T_gripper": settled_inv,
    }


NPZ_KEYS = {
    "ids": "(N,) int64 candidate ids",
    "object_T_gripper": "(N, 4, 4) float64 g_ref pose in the object frame (what a robot commands)",
    "gripper_T_object": "(N, 4, 4) float64 object pose in g_ref (the candidate as validated)",
    "outcome": "(N,) str outcome (good, discovery, bad, fall, no_contact, collision, unstable)",
    "outcome_code": "(N,) int8 index of the outcome in outcome_names",
    "outcome_names": "(K,) str the outcome names, in report order",
    "success": "(N,) bool outcome == good (the binary label)",
    "score": "(N,) float64 trial score in [0, 1] (NaN where none)",
    "score_second_half": "(N,) float64 score of the second half of the records (NaN where none)",
    "mode": "(N,) str outer or inner",
    "opening_m": "(N,) float64 opening width at contact from the sampler (NaN where unknown)",
    "settled_object_T_gripper": "(N, 4, 4) float64 g_ref pose in the object frame at the end of the trial (NaN where none)",
}
"""What export_npz writes (plus string scalars frame, units, quaternion_order, object_file, gripper)."""


def export_npz(path: str | Path, records: Sequence[dict[str, Any]], *, metadata: dict[str, str] | None = None) -> None:
    """Write every candidate as arrays for learning pipelines (np.load(path), no pickle needed); see NPZ_KEYS."""
    arrays = candidate_arrays(records)
    meta = {"frame": "g_ref", "units": "m", "quaternion_order": "wxyz", **(metadata or {})}
    for key, value in meta.items():
        arrays[key] = np.array(str(value))
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_run_records(candidates_jsonl: str | Path) -> list[dict[str, Any]]:
    """The records of a run's candidates.jsonl (a half-written last line is dropped)."""
    path = Path(candidates_jsonl)
    if not path.exists():
        raise InputError("no candidates.jsonl (not a run folder?)", path=path.parent)
    return list(read_jsonl(path))


# ----------------------------------------------------------------------------------------- CLI helpers


def add_import_arguments(parser: argparse.ArgumentParser, *, format_option: str | None = "--candidates-format") -> None:
    """--candidates-format (when format_option is given) and --base-to-tcp, for commands that read grasp files."""
    if format_option:
        parser.add_argument(
            format_option, choices=FORMATS, default="auto",
            help="format of the grasp file: candidates (graspstudio JSON), grasps_xml, isaac_grasp (YAML v1.0), "
            "mgg (MultiGripperGrasp JSON); default auto: from the suffix and the content",
        )
    parser.add_argument(
        "--base-to-tcp", metavar="X,Y,Z[,QW,QX,QY,QZ]", default=None,
        help="pose of graspstudio's g_ref (TCP between the closed fingertips, +z approach, +x closing) in the "
        "gripper frame an isaac_grasp/MGG file's poses are about (metres, wxyz); default: from the file's "
        f"gripper name ({', '.join(k for k in BASE_TO_TCP if k != 'g_ref')}) or g_ref",
    )


def candidates_from_args(path: str | Path, args: argparse.Namespace) -> list[Candidate]:
    """read_candidate_file with the --candidates-format and --base-to-tcp options of `args`."""
    return read_candidate_file(
        path, format=getattr(args, "candidates_format", "auto") or "auto", base_to_tcp=getattr(args, "base_to_tcp", None)
    )
