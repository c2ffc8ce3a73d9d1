"""isaac_grasp: Isaac Sim's grasp-editor YAML (format isaac_grasp, format_version 1.0), read and written.

Read: each grasp's gripper pose in the object frame about `gripper_frame`, landed in g_ref through the
base-to-TCP transform (`imported.py`), with its confidence and cspace opening. Written: g_ref poses
(gripper_frame g_ref), confidence = trial score (a manual grasp never tested, or authored colliding: 0, with
`tested: false` or `colliding: true`), cspace finger_opening_m = the grasp's opening; each grasp is named
`grasp_<candidate id>` (a manual grasp `manual_<grasp id>`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import yaml

from graspstudio.core.errors import InputError
from graspstudio.core.formats.documents import load_yaml, number, numbers, read_text, type_name
from graspstudio.core.formats.fileio import atomic_write_text
from graspstudio.core.interop.imported import (
    BASE_TO_TCP,
    ImportedGrasps,
    as_base_to_tcp,
    candidate_from_object_T_base,
    known_offset,
)
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Fail, Grasp, GraspKind, Mode, unit_quat

ISAAC_FORMAT = "isaac_grasp"
ISAAC_FORMAT_VERSION = "1.0"
OPENING_JOINT = "finger_opening_m"
"""The one 'joint' of graspstudio's isaac_grasp cspace positions: the distance between the finger pads (m)."""


def read_isaac_grasp(
    path: str | Path, *, base_to_tcp: Pose | str | None = None, mode: str = Mode.OUTER
) -> ImportedGrasps:
    """An isaac_grasp YAML (format_version 1.0): each grasp's gripper pose in the object frame, confidence, cspace."""
    path = Path(path)
    data = load_yaml(read_text(path, "isaac_grasp file"), path)
    if not isinstance(data, dict):
        raise InputError(f"top level must be a mapping with format: {ISAAC_FORMAT}, got {type_name(data)}", path=path)
    if data.get("format") != ISAAC_FORMAT:
        raise InputError(f"format is {data.get('format')!r}, expected {ISAAC_FORMAT!r}", path=path)
    version = data.get("format_version", ISAAC_FORMAT_VERSION)
    if str(version) not in (ISAAC_FORMAT_VERSION, "1"):
        raise InputError(f"format_version {version!r} is not supported (only {ISAAC_FORMAT_VERSION})", path=path)
    gripper_frame = data.get("gripper_frame", data.get("gripper_frame_link"))
    offset = as_base_to_tcp(base_to_tcp)
    if offset is None:
        if gripper_frame is None:
            raise InputError(
                "no gripper_frame: cannot tell which gripper frame the poses are about; pass "
                "--base-to-tcp x,y,z[,qw,qx,qy,qz] (--base-to-tcp 0,0,0 if they are g_ref)",
                path=path,
            )
        offset = known_offset(str(gripper_frame))
        if offset is None:
            raise InputError(
                f"gripper_frame {gripper_frame!r} is not g_ref and not a known gripper frame "
                f"({', '.join(BASE_TO_TCP)}); pass --base-to-tcp x,y,z[,qw,qx,qy,qz] (g_ref's pose in that frame)",
                path=path,
            )
    grasps = data.get("grasps")
    if not isinstance(grasps, dict) or not grasps:
        raise InputError(
            f"'grasps' must be a non-empty mapping of grasp name -> grasp, got {type_name(grasps)}", path=path
        )
    ids = _ids_from_names(list(grasps))
    candidates, confidences, succeeded = [], [], []
    for (name, entry), cid in zip(grasps.items(), ids, strict=True):

        def fail(problem: str, where: str = f"grasp {name!r}") -> InputError:
            return InputError(f"{where}: {problem}", path=path)

        object_T_base, confidence, opening = _read_entry(entry, fail)
        candidates.append(
            candidate_from_object_T_base(cid, object_T_base, offset, mode=mode, opening=opening, source="isaac_grasp")
        )
        confidences.append(confidence)
        succeeded.append(None if confidence is None else confidence > 0.0)
    return ImportedGrasps(
        "isaac_grasp",
        path,
        tuple(candidates),
        tuple(str(n) for n in grasps),
        tuple(confidences),
        tuple(succeeded),
        gripper=str(gripper_frame or ""),
        object_name=str(data.get("object_frame", data.get("object_frame_link", ""))),
    )


def _read_entry(entry: Any, fail: Fail) -> tuple[Pose, float | None, float | None]:
    """(gripper pose in the object frame, confidence, opening) of one isaac_grasp entry, strictly checked."""
    if not isinstance(entry, dict):
        raise fail(f"must be a mapping, got {type_name(entry)}")
    for key in ("position", "orientation"):
        if key not in entry:
            raise fail(f"missing {key!r}")
    position = numbers(entry["position"], 3)
    if position is None:
        raise fail(f"position must be 3 finite numbers [x, y, z], got {entry['position']!r}")
    orientation = entry["orientation"]
    if not isinstance(orientation, dict) or "w" not in orientation or "xyz" not in orientation:
        raise fail(f"orientation must be {{w: qw, xyz: [qx, qy, qz]}}, got {orientation!r}")
    w, xyz = number(orientation["w"]), numbers(orientation["xyz"], 3)
    if w is None or xyz is None:
        raise fail(f"orientation must be {{w: qw, xyz: [qx, qy, qz]}} with finite numbers, got {orientation!r}")
    quat = unit_quat((w, *xyz), fail=fail, name="orientation")
    confidence = entry.get("confidence")
    if confidence is not None:
        confidence = number(confidence)
        if confidence is None or not 0.0 <= confidence <= 1.0:
            raise fail(f"confidence must be a number in [0, 1], got {entry.get('confidence')!r}")
    opening = None
    for key in ("cspace_position", "pregrasp_cspace_position"):
        cspace = entry.get(key)
        if cspace is None:
            continue
        if not isinstance(cspace, dict) or not all(
            isinstance(k, str) and number(v) is not None for k, v in cspace.items()
        ):
            raise fail(f"{key} must be a mapping of joint name -> number, got {cspace!r}")
        if key == "cspace_position" and OPENING_JOINT in cspace:
            opening = number(cspace[OPENING_JOINT])
            if opening < 0:
                raise fail(f"cspace_position.{OPENING_JOINT} must be >= 0, got {opening!r}")
    return Pose(position, quat), confidence, opening


def _ids_from_names(names: list[Any]) -> list[int]:
    """grasp_<n> names keep their number as id (graspstudio writes candidate ids, so export -> validate keeps
    them); other names (manual_<n>, a user's own) get the ids after the largest; duplicates: 0..n-1."""
    numbered = {}
    for index, name in enumerate(names):
        text = str(name)
        head, _, tail = text.rpartition("_")
        # "²".isdigit() is True but int("²") fails: only ASCII digits name an id, and ids stay below 2**63.
        if head == "grasp" and tail.isascii() and tail.isdigit() and int(tail) < 2**63:
            numbered[index] = int(tail)
    if len(set(numbered.values())) != len(numbered):
        return list(range(len(names)))
    following = max(numbered.values(), default=-1) + 1
    ids = []
    for index in range(len(names)):
        if index in numbered:
            ids.append(numbered[index])
        else:
            ids.append(following)
            following += 1
    return ids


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
        confidence, flags = _confidence(g)
        entry: dict[str, Any] = {
            "confidence": confidence,
            "position": [float(v) for v in pose.pos],
            "orientation": {"w": float(pose.quat[0]), "xyz": [float(v) for v in pose.quat[1:]]},
            **flags,
        }
        if g.opening_m is not None:
            entry["cspace_position"] = {OPENING_JOINT: float(g.opening_m)}
        if pregrasp_opening_m is not None:
            entry["pregrasp_cspace_position"] = {OPENING_JOINT: float(pregrasp_opening_m)}
        # Named by candidate id, as every export (npz ids, acronym grasps/ids): grasp_<candidate id>. A manual
        # grasp has no candidate: manual_<grasp id>.
        name = f"grasp_{g.candidate_id}" if g.candidate_id is not None else f"manual_{g.id}"
        if name in entries:
            raise ValueError(f"duplicate grasp name {name}")
        entries[name] = entry
    return {
        "format": ISAAC_FORMAT,
        "format_version": float(ISAAC_FORMAT_VERSION),
        "object_frame": object_frame,
        "gripper_frame": "g_ref",
        "grasps": entries,
    }


def _confidence(grasp: Grasp) -> tuple[float, dict[str, bool]]:
    """A grasp's confidence (its trial score, clipped to [0, 1]) and the flags that zero it: a manual grasp never
    tested has no evidence (`tested: false`), one authored in collision would not start (`colliding: true`)."""
    flags: dict[str, bool] = {}
    if grasp.kind == GraspKind.MANUAL and grasp.score is None:
        flags["tested"] = False
    if grasp.authored_colliding:
        flags["colliding"] = True
    if flags:
        return 0.0, flags
    return (1.0 if grasp.score is None else min(1.0, max(0.0, float(grasp.score)))), flags


def isaac_grasp_text(grasps: Sequence[Grasp], *, object_frame: str, pregrasp_opening_m: float | None = None) -> str:
    """The isaac_grasp YAML text for grasps, header included (what `write_isaac_grasp` writes)."""
    document = isaac_grasp_document(grasps, object_frame=object_frame, pregrasp_opening_m=pregrasp_opening_m)
    header = (
        "# isaac_grasp v1.0 written by graspstudio: position/orientation = pose of g_ref (TCP between the closed\n"
        "# fingertips; +z approach, +x closing axis) in the object frame (metres, the mesh's own CAD frame);\n"
        f"# confidence = trial score (0 for a hand-authored grasp never tested or authored colliding, flagged);\n"
        f"# cspace {OPENING_JOINT} = distance between the finger pads (m).\n"
    )
    return header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120)


def write_isaac_grasp(
    path: str | Path, grasps: Sequence[Grasp], *, object_frame: str, pregrasp_opening_m: float | None = None
) -> None:
    """Write grasps as an isaac_grasp YAML file, atomically (floats written exactly)."""
    atomic_write_text(path, isaac_grasp_text(grasps, object_frame=object_frame, pregrasp_opening_m=pregrasp_opening_m))
