"""MultiGripperGrasp JSON: `pose` rows [x, y, z, qw, qx, qy, qz] of the gripper base in the object frame.

A file is `{"gripper", "object_id", "pose": [[x, y, z, qw, qx, qy, qz], ...], "dofs", "result"?,
"runtime"?, ...}`; the poses land in g_ref through the base-to-TCP transform (`imported.py`).
"""

from __future__ import annotations

from pathlib import Path

from graspstudio.core.errors import InputError
from graspstudio.core.formats.documents import load_json, number, numbers, read_text, type_name
from graspstudio.core.interop.imported import (
    BASE_TO_TCP,
    ImportedGrasps,
    as_base_to_tcp,
    candidate_from_object_T_base,
    known_offset,
)
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Mode, unit_quat


def read_mgg_json(path: str | Path, *, base_to_tcp: Pose | str | None = None, mode: str = Mode.OUTER) -> ImportedGrasps:
    """A MultiGripperGrasp JSON: `pose` rows [x, y, z, qw, qx, qy, qz] (gripper base in the object frame)."""
    path = Path(path)
    data = load_json(read_text(path, "MultiGripperGrasp file"), path)
    if not isinstance(data, dict):
        raise InputError(f"top level must be an object with 'gripper' and 'pose', got {type_name(data)}", path=path)
    if "pose" not in data:
        raise InputError("no 'pose' list (MultiGripperGrasp files hold N x [x, y, z, qw, qx, qy, qz])", path=path)
    gripper = data.get("gripper")
    if gripper is not None and not isinstance(gripper, str):
        raise InputError(f"'gripper' must be a string, got {type_name(gripper)}", path=path)
    offset = as_base_to_tcp(base_to_tcp)
    if offset is None:
        if gripper is None:
            raise InputError(
                "no 'gripper': pass --base-to-tcp x,y,z[,qw,qx,qy,qz] (the TCP in the gripper base frame)", path=path
            )
        offset = known_offset(gripper)
        if offset is None:
            raise InputError(
                f"no base-to-TCP offset known for MultiGripperGrasp gripper {gripper!r} (known: "
                f"{', '.join(k for k in BASE_TO_TCP if k != 'g_ref')}); pass --base-to-tcp x,y,z[,qw,qx,qy,qz]",
                path=path,
            )
    poses = data["pose"]
    if not isinstance(poses, list) or not poses:
        raise InputError(
            f"'pose' must be a non-empty list of [x, y, z, qw, qx, qy, qz], got {type_name(poses)}", path=path
        )
    results = data.get("result")
    if results is not None:
        if not isinstance(results, list) or len(results) != len(poses):
            n = len(results) if isinstance(results, list) else type_name(results)
            raise InputError(f"'result' must be a list with one 0/1 per pose ({len(poses)}), got {n}", path=path)
        for i, r in enumerate(results):
            if isinstance(r, str) or r not in (0, 1):
                raise InputError(f"result[{i}] must be 0 or 1, got {r!r}", path=path)
    source = f"mgg:{gripper}" if gripper else "mgg"
    candidates = []
    for i, row in enumerate(poses):
        values = numbers(row, 7)
        if values is None:
            raise InputError(f"pose[{i}] must be 7 finite numbers [x, y, z, qw, qx, qy, qz], got {row!r}", path=path)

        def fail(problem: str, i: int = i) -> InputError:
            return InputError(f"pose[{i}]: {problem}", path=path)

        quat = unit_quat(values[3:], fail=fail, name="quaternion [qw, qx, qy, qz]")
        candidates.append(
            candidate_from_object_T_base(i, Pose(values[:3], quat), offset, mode=mode, opening=None, source=source)
        )
    succeeded = tuple(None for _ in poses) if results is None else tuple(bool(r) for r in results)
    object_name = data.get("object_id", data.get("object_ID", ""))
    runtime = number(data.get("runtime")) if data.get("runtime") is not None else None
    return ImportedGrasps(
        "mgg",
        path,
        tuple(candidates),
        tuple(str(i) for i in range(len(poses))),
        (None,) * len(poses),
        succeeded,
        gripper=gripper or "",
        object_name=str(object_name),
        wall_time_s=runtime,
    )
