"""Grasp-file interoperability: one reader for every grasp format we accept.

Formats read (`read_candidate_file`, `read_grasp_source`), detected from the suffix and the content:

- `candidates`: graspstudio's JSON candidate file (see candidates.py);
- `grasps_xml`: a grasps.xml (validated, discovered or manual grasps; see grasp_file.py);
- `isaac_grasp`: Isaac Sim's grasp-editor YAML, format isaac_grasp, format_version 1.0 (`.yaml`/`.yml`;
  see isaac_grasp.py);
- `mgg`: a MultiGripperGrasp JSON (see mgg.py);
- `acronym`: an ACRONYM HDF5 grasp file (`.h5`/`.hdf5`; see acronym.py);
- `graspgen`: a GraspGen per-object JSON (see graspgen.py).

isaac_grasp and MGG poses are about a gripper base frame and land in g_ref through a base-to-TCP
transform (see imported.py); ACRONYM and GraspGen poses through the frame the file states (see
dataset_frames.py). Exports: isaac_grasp YAML (`isaac_grasp.write_isaac_grasp`), NumPy arrays of every
candidate of a run (`npz.export_npz`), ACRONYM HDF5 and GraspGen JSON of every candidate with its label.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from graspstudio.core.checks import ID_LIMIT
from graspstudio.core.config import MAX_CANDIDATES
from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import read_candidates
from graspstudio.core.formats.documents import load_json, load_yaml, read_text
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.interop.graspgen import is_graspgen, read_graspgen
from graspstudio.core.interop.imported import ImportedGrasps, as_base_to_tcp
from graspstudio.core.interop.isaac_grasp import ISAAC_FORMAT, read_isaac_grasp
from graspstudio.core.interop.mgg import read_mgg_json
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Mode

FORMATS = ("auto", "candidates", "grasps_xml", "isaac_grasp", "mgg", "acronym", "graspgen")


def detect_format(path: str | Path) -> str:
    """The format of a grasp file (one of FORMATS without "auto"), from its suffix and then its content."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return "grasps_xml"
    if suffix in (".yaml", ".yml"):
        return "isaac_grasp"
    if suffix in (".h5", ".hdf5"):
        return "acronym"
    if suffix == ".npz":
        raise InputError(
            "a .npz file is an export for learning pipelines; graspstudio does not read it back", path=path
        )
    if path.is_file() and _starts_with(path, b"\x89HDF\r\n\x1a\n"):  # HDF5 under another suffix
        return "acronym"
    text = read_text(path, "grasp file")
    stripped = text.lstrip()
    if stripped.startswith("<"):
        return "grasps_xml"
    if suffix == ".json" or stripped.startswith(("{", "[")):
        return _json_kind(load_json(text, path), path)
    data = load_yaml(text, path)
    if isinstance(data, dict) and data.get("format") == ISAAC_FORMAT:
        return "isaac_grasp"
    raise InputError(
        "unrecognised grasp file (expected graspstudio candidate JSON, grasps.xml, isaac_grasp YAML, "
        "MultiGripperGrasp JSON, ACRONYM HDF5 or GraspGen JSON)",
        path=path,
    )


def _starts_with(path: Path, signature: bytes) -> bool:
    try:
        with open(path, "rb") as handle:
            return handle.read(len(signature)) == signature
    except OSError:
        return False  # read_text reports it


def _json_kind(data: Any, path: Path) -> str:
    if isinstance(data, dict):
        if "candidates" in data:
            return "candidates"
        if is_graspgen(data):
            return "graspgen"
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


MAX_CANDIDATE_FILE_BYTES = 256 * 10**6
"""Candidate files larger than this are refused before they are read."""


def read_grasp_source(
    path: str | Path, *, format: str = "auto", base_to_tcp: Pose | str | None = None, mode: str = Mode.OUTER
) -> ImportedGrasps:
    """Read any supported grasp file into candidates (g_ref convention) with their labels."""
    path = Path(path)
    if format not in FORMATS:
        raise InputError(f"unknown grasp file format {format!r} (known: {', '.join(FORMATS)})")
    try:
        size = path.stat().st_size
    except OSError:
        size = 0  # the reader says what is wrong with the path
    if size > MAX_CANDIDATE_FILE_BYTES:
        raise InputError(
            f"candidate file is {size / 1e6:.0f} MB, more than the {MAX_CANDIDATE_FILE_BYTES / 1e6:.0f} MB limit",
            path=path,
        )
    imported = _read_grasp_source(path, format=format, base_to_tcp=base_to_tcp, mode=mode)
    if len(imported.candidates) > MAX_CANDIDATES:
        raise InputError(
            f"{len(imported.candidates)} candidates, more than the limit of {MAX_CANDIDATES} per run", path=path
        )
    for candidate in imported.candidates:
        if not 0 <= candidate.id < ID_LIMIT:
            raise InputError(
                f"candidate id {candidate.id} is out of range: must be an integer in [0, 2**63)", path=path
            )
    return imported


def _read_grasp_source(path: Path, *, format: str, base_to_tcp: Pose | str | None, mode: str) -> ImportedGrasps:
    kind = detect_format(path) if format == "auto" else format
    offset = as_base_to_tcp(base_to_tcp)
    if kind == "candidates":
        candidates = read_candidates(path)
        n = len(candidates)
        return ImportedGrasps(
            "candidates", path, tuple(candidates), tuple(str(c.id) for c in candidates), (None,) * n, (None,) * n
        )
    if kind == "grasps_xml":
        grasp_set = read_grasps(path)
        candidates = tuple(
            Candidate(
                id=g.id,
                mode=g.mode,
                gripper_T_object=g.gripper_T_object,
                opening_m=g.opening_m,
                source=f"grasps.xml:{g.kind}",
            )
            for g in grasp_set.grasps
        )
        return ImportedGrasps(
            "grasps_xml",
            path,
            candidates,
            tuple(str(g.id) for g in grasp_set.grasps),
            tuple(g.score for g in grasp_set.grasps),
            (True,) * len(candidates),
            gripper=grasp_set.gripper,
            object_name=grasp_set.object_file,
        )
    if kind == "isaac_grasp":
        return read_isaac_grasp(path, base_to_tcp=offset, mode=mode)
    if kind == "acronym":
        from graspstudio.core.interop.acronym import read_acronym  # lazy: h5py loads only for HDF5 files

        return read_acronym(path, base_to_tcp=offset, mode=mode)
    if kind == "graspgen":
        return read_graspgen(path, base_to_tcp=offset, mode=mode)
    return read_mgg_json(path, base_to_tcp=offset, mode=mode)


def read_candidate_file(
    path: str | Path, *, format: str = "auto", base_to_tcp: Pose | str | None = None, mode: str = Mode.OUTER
) -> list[Candidate]:
    """Candidates from any supported grasp file (format detected unless given); every problem is one InputError.

    Every entry becomes a candidate, including those the file marks as failed: validating them is the point.
    Imported isaac_grasp and MGG grasps get `mode` ("outer" unless told otherwise).
    """
    return list(read_grasp_source(path, format=format, base_to_tcp=base_to_tcp, mode=mode).candidates)
