"""Grasps imported from another system's file, and the base-to-TCP transform that lands them in g_ref.

isaac_grasp and MGG store the gripper pose in the object frame (object_T_gripper) about some gripper
frame (the gripper base). It lands in graspstudio's g_ref (TCP between the closed fingertips,
+z approach, +x closing axis) through a base-to-TCP transform `base_T_tcp` (g_ref in the base
frame): object_T_gref = object_T_base · base_T_tcp. The transform comes from `--base-to-tcp
x,y,z[,qw,qx,qy,qz]` when given, else from BASE_TO_TCP by MGG gripper name or by the last part of
the isaac_grasp `gripper_frame` path. With only x,y,z the base's axes are taken to be g_ref's
(+z approach, +x closing axis); give the quaternion when they differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from graspstudio.core.errors import InputError
from graspstudio.core.formats.documents import number
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, unit_quat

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
        return [c for c, ok in zip(self.candidates, self.succeeded, strict=True) if ok is not False]


def parse_base_to_tcp(text: str) -> Pose:
    """A base-to-TCP transform from "x,y,z" or "x,y,z,qw,qx,qy,qz" (metres, wxyz)."""
    parts = [p.strip() for p in str(text).split(",")]
    values = [number(p) for p in parts]
    if len(parts) not in (3, 7) or any(v is None for v in values):
        raise InputError(f"--base-to-tcp must be x,y,z or x,y,z,qw,qx,qy,qz (metres, numbers), got {text!r}")

    def fail(problem: str) -> InputError:
        return InputError(f"--base-to-tcp: {problem}")

    quat = unit_quat(values[3:], fail=fail, name="quaternion") if len(values) == 7 else (1.0, 0.0, 0.0, 0.0)
    return Pose(tuple(values[:3]), quat)  # type: ignore[arg-type]


def as_base_to_tcp(value: Pose | str | None) -> Pose | None:
    """A base-to-TCP given as a Pose or as "x,y,z[,qw,qx,qy,qz]" text, as a Pose (None stays None)."""
    return parse_base_to_tcp(value) if isinstance(value, str) else value


def known_offset(name: str) -> Pose | None:
    """BASE_TO_TCP entry for a gripper name or the last part of a frame path (/World/panda_hand)."""
    key = str(name).strip().rstrip("/").rsplit("/", 1)[-1]
    return BASE_TO_TCP.get(str(name)) or BASE_TO_TCP.get(key)


def candidate_from_object_T_base(
    cid: int, object_T_base: Pose, base_T_tcp: Pose, *, mode: str, opening: float | None, source: str
) -> Candidate:
    """A candidate from a gripper-base pose in the object frame: object_T_gref = object_T_base · base_T_tcp."""
    object_T_gref = object_T_base @ base_T_tcp
    return Candidate(id=cid, mode=mode, gripper_T_object=object_T_gref.inverse(), opening_m=opening, source=source)
