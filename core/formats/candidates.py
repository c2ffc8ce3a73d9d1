"""Candidate files: the JSON file format of grasp candidates (the Candidate itself is core/vocabulary/candidate.py).

File format (metres, wxyz quaternions, frame g_ref; docs/design.md §2, §7):

    {"frame": "g_ref", "units": "m", "quaternion_order": "wxyz",
     "candidates": [{"id": 0, "mode": "outer",
                     "gripper_T_object": {"pos": [x, y, z], "quat": [w, x, y, z]},
                     "opening_m": 0.04, "antipodal": true, "source": "sampler"}, ...]}

Only "candidates" is required at the top level, and only id, mode and gripper_T_object per entry;
the frame/units/quaternion_order keys, when present, must have exactly these values.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import read_input_text, write_json
from graspstudio.core.formats.parsing import parse_json
from graspstudio.core.vocabulary.candidate import Candidate, _is_int, _type_name

MAX_CANDIDATE_DISTANCE_M = 1000.0
"""The farthest a candidate's object may be from the gripper (|gripper_T_object.pos|): objects are at most a metre
across, so a kilometre is no grasp but a typo (10³⁰⁰ m would be simulated, and blow MuJoCo up)."""


def check_reach(candidate: Candidate, *, where: str, path: str | Path | None) -> Candidate:
    """`candidate`, or a one-line InputError when its object is absurdly far from the gripper."""
    distance = math.hypot(*candidate.gripper_T_object.pos)
    if not distance <= MAX_CANDIDATE_DISTANCE_M:
        raise InputError(
            f"{where}: gripper_T_object.pos is {distance:.3g} m from the gripper, more than "
            f"{MAX_CANDIDATE_DISTANCE_M:g} m (metres are expected)",
            path=path,
        )
    return candidate


# The metadata a file may state about itself; anything else would be silently misread, so refuse it.
_FILE_CONVENTIONS = {"frame": "g_ref", "units": "m", "quaternion_order": "wxyz"}


def read_candidates(path: str | Path) -> list[Candidate]:
    """Candidates from a JSON candidate file, strictly validated (InputError naming the file and the entry)."""
    path = Path(path)
    text = read_input_text(path, expected="a JSON candidate file", missing="candidate file not found")
    data = parse_json(text, path)
    if not isinstance(data, dict):
        raise InputError(f'top level must be an object {{"candidates": [...]}}, got {_type_name(data)}', path=path)
    if "candidates" not in data:
        raise InputError('no "candidates" list at the top level', path=path)
    entries = data["candidates"]
    if not isinstance(entries, list):
        raise InputError(f'"candidates" must be a list, got {_type_name(entries)}', path=path)
    for key, expected in _FILE_CONVENTIONS.items():
        if key in data and data[key] != expected:
            raise InputError(f"{key} is {data[key]!r}; graspstudio candidate files use {expected!r}", path=path)
    candidates: list[Candidate] = []
    first_index: dict[int, int] = {}
    for index, entry in enumerate(entries):
        where = f"candidate {index}"
        if isinstance(entry, dict) and _is_int(entry.get("id")):
            where += f" (id {entry['id']})"
        candidate = check_reach(Candidate.from_dict(entry, where=where, path=path), where=where, path=path)
        if candidate.id in first_index:
            raise InputError(
                f"{where}: duplicate id {candidate.id} (also candidate {first_index[candidate.id]})", path=path
            )
        first_index[candidate.id] = index
        candidates.append(candidate)
    return candidates


def write_candidates(path: str | Path, candidates: Iterable[Candidate]) -> None:
    """Write candidates as a JSON candidate file, atomically."""
    items = list(candidates)
    seen: set[int] = set()
    for c in items:
        # Refuse to write what read_candidates would refuse to read.
        if c.id in seen:
            raise ValueError(f"duplicate candidate id {c.id}")
        seen.add(c.id)
    write_json(path, {**_FILE_CONVENTIONS, "candidates": [c.to_dict() for c in items]})
