"""A grasp candidate: the object pose in g_ref a trial validates, and its strict JSON form (one entry of a
candidate file or a candidates.jsonl line; the files themselves are core/formats/candidates.py).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, Callable, Iterable

from graspstudio.core.checks import ID_LIMIT, is_finite_number, value_text
from graspstudio.core.errors import InputError
from graspstudio.core.transforms import QUAT_NORM_TOLERANCE, Pose
from graspstudio.core.vocabulary.terms import MODES


@dataclass(frozen=True)
class Candidate:
    """One grasp candidate: the object pose in g_ref coordinates, plus what the sampler knew about it."""

    id: int
    mode: str
    gripper_T_object: Pose
    opening_m: float | None = None
    """Opening width at contact (m), from the sampler."""
    antipodal: bool | None = None
    """The sampler's own antipodal flag."""
    source: str = ""
    """Where the candidate came from: "sampler", "manual", "isaac_grasp", ..."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"candidate {self.id}: mode must be one of {MODES}, got {self.mode!r}")

    @property
    def object_T_gripper(self) -> Pose:
        """The gripper pose in object coordinates (what a robot needs)."""
        return self.gripper_T_object.inverse()

    def to_dict(self) -> dict[str, Any]:
        """JSON form; optional fields are left out when unset."""
        d: dict[str, Any] = {"id": self.id, "mode": self.mode, "gripper_T_object": self.gripper_T_object.to_dict()}
        if self.opening_m is not None:
            d["opening_m"] = self.opening_m
        if self.antipodal is not None:
            d["antipodal"] = self.antipodal
        if self.source:
            d["source"] = self.source
        return d

    @staticmethod
    def from_dict(d: Any, *, where: str = "candidate", path: str | Path | None = None) -> "Candidate":
        """A Candidate from its JSON form, strictly checked; errors are InputError("<where>: <problem>")."""

        def fail(problem: str) -> InputError:
            return InputError(f"{where}: {problem}", path=path)

        if not isinstance(d, dict):
            raise fail(f"must be a JSON object, got {_type_name(d)}")
        for key in _REQUIRED:
            if key not in d:
                raise fail(f"missing field {key!r}")
        unknown = sorted(set(d) - set(CANDIDATE_FIELDS))
        if unknown:
            raise fail(f"unknown field(s) {', '.join(map(repr, unknown))} (known: {', '.join(CANDIDATE_FIELDS)})")
        cid = d["id"]
        if not _is_int(cid):
            raise fail(f"'id' must be an integer, got {_type_name(cid)} {value_text(cid)}")
        if not 0 <= cid < ID_LIMIT:
            raise fail(f"'id' = {value_text(cid)} is out of range: must be an integer in [0, 2**63)")
        mode = d["mode"]
        if not isinstance(mode, str):
            raise fail(f"'mode' must be a string, got {_type_name(mode)}")
        if mode not in MODES:
            raise fail(f"'mode' must be 'outer' or 'inner', got {value_text(mode)}")
        pose = parse_pose(d["gripper_T_object"], fail=fail, name="gripper_T_object")
        opening = d.get("opening_m")
        if opening is not None:
            if not is_finite_number(opening) or opening < 0:
                raise fail(f"'opening_m' must be a finite number >= 0 or null, got {value_text(opening)}")
            opening = float(opening)
        antipodal = d.get("antipodal")
        if antipodal is not None and not isinstance(antipodal, bool):
            raise fail(f"'antipodal' must be true, false or null, got {value_text(antipodal)}")
        source = d.get("source", "")
        if not isinstance(source, str):
            raise fail(f"'source' must be a string, got {_type_name(source)}")
        return Candidate(
            id=cid, mode=mode, gripper_T_object=pose, opening_m=opening, antipodal=antipodal, source=source
        )

    @staticmethod
    def from_record(record: dict[str, Any], *, where: str = "candidate", path: str | Path | None = None) -> "Candidate":
        """The Candidate inside a larger record (a candidates.jsonl line): its own fields, checked as `from_dict`."""
        return Candidate.from_dict({k: record[k] for k in CANDIDATE_FIELDS if k in record}, where=where, path=path)


CANDIDATE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Candidate))
"""The fields of a candidate, in file order: the keys of its JSON form."""
_REQUIRED = tuple(f.name for f in fields(Candidate) if f.default is MISSING and f.default_factory is MISSING)
"""The fields every candidate entry must have (those without a default)."""

Fail = Callable[[str], Exception]
"""Builds the error for one problem (the caller adds where it is)."""


def _type_name(value: Any) -> str:
    """JSON-flavoured type name for error messages."""
    if value is None:
        return "null"
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "object"}.get(
        type(value), type(value).__name__
    )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_pose(value: Any, *, fail: Fail, name: str) -> Pose:
    """A Pose from {"pos": [3 numbers], "quat": [4 numbers, unit norm]}; `fail(problem)` builds the error."""
    if not isinstance(value, dict):
        raise fail(f"{name!r} must be an object with 'pos' and 'quat', got {_type_name(value)}")
    for key in ("pos", "quat"):
        if key not in value:
            raise fail(f"{name!r} is missing {key!r}")
    extra = sorted(set(value) - {"pos", "quat"})
    if extra:
        raise fail(f"{name!r} has unknown field(s) {', '.join(map(repr, extra))}")
    pos, quat = value["pos"], value["quat"]
    if not (isinstance(pos, list) and len(pos) == 3 and all(is_finite_number(v) for v in pos)):
        raise fail(f"{name}.pos must be 3 finite numbers [x, y, z] in metres, got {value_text(pos)}")
    if not (isinstance(quat, list) and len(quat) == 4 and all(is_finite_number(v) for v in quat)):
        raise fail(f"{name}.quat must be 4 finite numbers [w, x, y, z], got {value_text(quat)}")
    return Pose(tuple(float(v) for v in pos), unit_quat(quat, fail=fail, name=f"{name}.quat"))


def unit_quat(quat: Iterable[float], *, fail: Fail, name: str) -> tuple[float, float, float, float]:
    """Check a quaternion is unit norm within QUAT_NORM_TOLERANCE and normalise it (sign kept)."""
    q = tuple(float(v) for v in quat)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise fail(f"{name} is not a unit quaternion (norm {norm:.6g}, tolerance {QUAT_NORM_TOLERANCE:g})")
    # Digits already unit to machine precision are kept as written, so write -> read is exact.
    if abs(norm - 1.0) > 1e-12:
        q = tuple(v / norm for v in q)
    return q  # type: ignore[return-value]
