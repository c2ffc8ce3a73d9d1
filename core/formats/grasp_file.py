"""grasps.xml: the deliverable of a run (docs/design.md §9): the validated, discovered and manual grasps of one object.

The layout is specified and documented in `core/formats/schemas/grasps.xsd`, which ships with the package;
`write_grasps` validates its own output against it before the file appears, and `read_grasps`
rejects any file that does not validate (or whose poses are not consistent) with a one-line
GraspFileError naming the file and the line.
"""

from __future__ import annotations

import math
import numbers
import platform
from datetime import datetime, timezone
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from lxml import etree

from graspstudio.core.checks import ID_LIMIT
from graspstudio.core.errors import GraspFileError, one_line
from graspstudio.core.formats.fileio import atomic_write_bytes, read_input
from graspstudio.core.transforms import Pose, invert_transform, inverted, pose_to_matrix
from graspstudio.core.vocabulary import GRASP_ATTRIBUTES, Grasp, GraspSet, unit_quat

FORMAT_VERSION = "1"
INVERSE_TOLERANCE = 1e-6
"""Largest allowed entry of |inverse(gripper_T_object) - object_T_gripper| (4x4 matrices)."""


def now_iso() -> str:
    """The current UTC time as ISO 8601 (for GraspSet.created)."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def software_versions() -> dict[str, str]:
    """Versions of graspstudio, Python and the libraries that shape the results (those installed)."""
    versions = {"python": platform.python_version()}
    # importlib.metadata, not imports: asking for mujoco's version must not load (or need) mujoco.
    for dist in ("graspstudio", "mujoco", "numpy", "scipy", "trimesh", "coacd", "lxml"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return versions


# ----------------------------------------------------------------------------------------- schema


def schema_path() -> Path:
    """Path of the shipped grasps.xsd."""
    return Path(str(resources.files("graspstudio.core.formats").joinpath("schemas", "grasps.xsd")))


@lru_cache(maxsize=1)
def grasp_schema() -> etree.XMLSchema:
    """The compiled grasps.xsd (cached)."""
    data = resources.files("graspstudio.core.formats").joinpath("schemas", "grasps.xsd").read_bytes()
    return etree.XMLSchema(etree.fromstring(data))


# ----------------------------------------------------------------------------------------- writing


def _num(value: float) -> str:
    """Shortest text that reads back as exactly the same double."""
    return repr(float(value))


def _vec(values: tuple[float, ...]) -> str:
    return " ".join(_num(v) for v in values)


def _encode_param(value: Any, where: str) -> tuple[str, str | None]:
    """(type, value text) of one config value; None is type "none" with no value."""
    # bool before int: bool is a subclass of int.
    if value is None:
        return "none", None
    if isinstance(value, (bool, np.bool_)):
        return "bool", "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return "int", str(int(value))
    if isinstance(value, numbers.Real):
        return "float", _num(value)
    if isinstance(value, str):
        return "str", value
    raise ValueError(f"config {where}: cannot store a {type(value).__name__} (only float, int, bool, str, None)")


def _pose_element(parent: etree._Element, tag: str, pose: Pose) -> None:
    etree.SubElement(parent, tag, pos=_vec(pose.pos), quat=_vec(pose.quat))


def _build_tree(grasp_set: GraspSet) -> etree._Element:
    """The XML element tree of a GraspSet."""
    root = etree.Element("grasps")
    root.set("version", FORMAT_VERSION)
    root.set("object_file", grasp_set.object_file)
    root.set("object_sha256", grasp_set.object_sha256)
    root.set("gripper", grasp_set.gripper)
    root.set("frame", grasp_set.frame)
    root.set("units", grasp_set.units)
    root.set("quaternion_order", grasp_set.quaternion_order)
    root.set("created", grasp_set.created)
    if grasp_set.protocol is not None:
        root.set("protocol", grasp_set.protocol)

    software = etree.SubElement(root, "software")
    for name, version in grasp_set.software.items():
        etree.SubElement(software, "package", name=str(name), version=str(version))

    config = etree.SubElement(root, "config")
    for section_name, values in grasp_set.config.items():
        if not isinstance(values, dict):
            raise ValueError(f"config section {section_name!r} must be a dict, got {type(values).__name__}")
        section = etree.SubElement(config, "section", name=str(section_name))
        for key, value in values.items():
            type_name, text = _encode_param(value, f"{section_name}.{key}")
            param = etree.SubElement(section, "param", name=str(key), type=type_name)
            if text is not None:
                param.set("value", text)

    inverses = inverted([g.gripper_T_object for g in grasp_set.grasps])  # one vectorised pass
    for g, object_T_gripper in zip(grasp_set.grasps, inverses, strict=True):
        el = etree.SubElement(root, "grasp")
        el.set("id", str(int(g.id)))
        el.set("kind", g.kind)
        el.set("mode", g.mode)
        for name in ("score", "score_second_half"):
            value = getattr(g, name)
            if value is not None:
                el.set(name, _num(value))
        if g.candidate_id is not None:
            el.set("candidate_id", str(int(g.candidate_id)))
        if g.opening_m is not None:
            el.set("opening_m", _num(g.opening_m))
        for key, value in g.extra.items():
            el.set(key, value)
        _pose_element(el, "gripper_T_object", g.gripper_T_object)
        _pose_element(el, "object_T_gripper", object_T_gripper)
        if g.settled_gripper_T_object is not None:
            _pose_element(el, "settled_gripper_T_object", g.settled_gripper_T_object)
        if g.commanded_gripper_T_object is not None:
            _pose_element(el, "commanded_gripper_T_object", g.commanded_gripper_T_object)
    return root


def grasps_to_bytes(grasp_set: GraspSet) -> bytes:
    """The grasps.xml document of a GraspSet, as UTF-8 bytes (not yet validated)."""
    return etree.tostring(_build_tree(grasp_set), xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_grasps(path: str | Path, grasp_set: GraspSet) -> None:
    """Write grasps.xml atomically, after checking the output against the XSD and the reader's own checks."""
    path = Path(path)
    data = grasps_to_bytes(grasp_set)
    try:
        # Parse back what we would write: a file we could not read ourselves never reaches the disk.
        _parse(data, path)
    except GraspFileError as exc:
        raise GraspFileError(f"refusing to write an invalid grasp file: {exc.problem}", path=path) from None
    atomic_write_bytes(path, data)


# ----------------------------------------------------------------------------------------- reading


class _Fail(Exception):
    """Internal: a problem at a source line, turned into GraspFileError by _parse."""

    def __init__(self, line: int | None, problem: str) -> None:
        super().__init__(problem)
        self.line = line
        self.problem = problem


def _float(el: etree._Element, name: str) -> float | None:
    text = el.get(name)
    if text is None:
        return None
    value = float(text)
    if not math.isfinite(value):
        raise _Fail(el.sourceline, f"<{el.tag}> {name} must be finite, got {text!r}")
    return value


def _int(el: etree._Element, name: str) -> int | None:
    text = el.get(name)
    if text is None:
        return None
    value = int(text)
    if name in ("id", "candidate_id") and not 0 <= value < ID_LIMIT:
        raise _Fail(el.sourceline, f"<{el.tag}> {name} {value} is out of range: must be an integer in [0, 2**63)")
    return value


def _read_pose(el: etree._Element) -> Pose:
    """A Pose from a schema-valid pose element, with the checks the schema cannot express."""
    pos = tuple(float(v) for v in el.get("pos").split())
    quat = tuple(float(v) for v in el.get("quat").split())
    if not all(math.isfinite(v) for v in pos + quat):
        raise _Fail(el.sourceline, f"<{el.tag}> pos and quat must be finite numbers")

    def fail(problem: str) -> _Fail:
        return _Fail(el.sourceline, problem)

    return Pose(pos, unit_quat(quat, fail=fail, name=f"<{el.tag}> quat"))  # type: ignore[arg-type]


def _read_param(el: etree._Element) -> Any:
    type_name, text = el.get("type"), el.get("value")
    where = f"<param name={el.get('name')!r}>"
    if type_name == "none":
        if text is not None:
            raise _Fail(el.sourceline, f"{where} of type none must not have a value")
        return None
    if text is None:
        raise _Fail(el.sourceline, f"{where} of type {type_name} needs a value")
    try:
        if type_name == "float":
            return float(text)
        if type_name == "int":
            return int(text)
        if type_name == "bool":
            if text not in ("true", "false"):
                raise ValueError
            return text == "true"
    except ValueError:
        raise _Fail(el.sourceline, f"{where}: {text!r} is not a valid {type_name}") from None
    return text  # str


def _read_grasp(el: etree._Element) -> tuple[Grasp, Pose, int | None]:
    """A grasp, its stored object_T_gripper and that element's line (checked by `_check_inverses`)."""
    gid = _int(el, "id")
    poses = {child.tag: child for child in el}
    try:
        gripper_T_object = _read_pose(poses["gripper_T_object"])
        object_T_gripper = _read_pose(poses["object_T_gripper"])
        settled = poses.get("settled_gripper_T_object")
        settled_pose = None if settled is None else _read_pose(settled)
        commanded = poses.get("commanded_gripper_T_object")
        commanded_pose = None if commanded is None else _read_pose(commanded)
    except _Fail as fail:
        raise _Fail(fail.line, f"grasp {gid}: {fail.problem}") from None
    extra = {key: value for key, value in el.attrib.items() if key not in GRASP_ATTRIBUTES}
    grasp = Grasp(
        id=gid,
        kind=el.get("kind"),
        mode=el.get("mode"),
        gripper_T_object=gripper_T_object,
        score=_float(el, "score"),
        score_second_half=_float(el, "score_second_half"),
        candidate_id=_int(el, "candidate_id"),
        opening_m=_float(el, "opening_m"),
        settled_gripper_T_object=settled_pose,
        commanded_gripper_T_object=commanded_pose,
        extra=extra,
    )
    return grasp, object_T_gripper, poses["object_T_gripper"].sourceline


def _check_inverses(read: Sequence[tuple[Grasp, Pose, int | None]]) -> None:
    """Each grasp's object_T_gripper must be the inverse of its gripper_T_object (all in one pass)."""
    if not read:
        return
    forward = pose_to_matrix(
        [g.gripper_T_object.pos for g, _, _ in read], [g.gripper_T_object.quat for g, _, _ in read]
    )
    stored = pose_to_matrix([p.pos for _, p, _ in read], [p.quat for _, p, _ in read])
    difference = np.abs(invert_transform(forward) - stored).max(axis=(-2, -1))
    for index in np.nonzero(difference > INVERSE_TOLERANCE)[0][:1]:
        grasp, _, line = read[index]
        raise _Fail(
            line,
            f"grasp {grasp.id}: object_T_gripper is not the inverse of gripper_T_object "
            f"(differs by {difference[index]:.3g}, tolerance {INVERSE_TOLERANCE:g})",
        )


def _parse(data: bytes, path: Path) -> GraspSet:
    """A GraspSet from grasps.xml bytes; any problem is one GraspFileError(path=path)."""
    # No entity expansion, no network, no DTD: a grasp file is data, not a program.
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, remove_comments=True, remove_pis=True
    )
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise GraspFileError(f"not well-formed XML: {one_line(exc.msg)}", path=path) from None
    if root.tag != "grasps":
        raise GraspFileError(f"root element is <{root.tag}>, expected <grasps> (not a grasps.xml file)", path=path)
    schema = grasp_schema()
    if not schema.validate(root):
        err = schema.error_log[0]
        raise GraspFileError(f"line {err.line}: {one_line(err.message)}", path=path)
    try:
        software = {p.get("name"): p.get("version") for p in root.find("software").iterchildren("package")}
        config: dict[str, dict[str, Any]] = {}
        for section in root.find("config").iterchildren("section"):
            config[section.get("name")] = {p.get("name"): _read_param(p) for p in section.iterchildren("param")}
        read = [_read_grasp(el) for el in root.iterchildren("grasp")]
        _check_inverses(read)
        grasps = tuple(grasp for grasp, _, _ in read)
    except _Fail as fail:
        prefix = f"line {fail.line}: " if fail.line is not None else ""
        raise GraspFileError(prefix + one_line(fail.problem), path=path) from None
    return GraspSet(
        object_file=root.get("object_file"),
        object_sha256=root.get("object_sha256"),
        gripper=root.get("gripper"),
        grasps=grasps,
        config=config,
        software=software,
        units=root.get("units"),
        frame=root.get("frame"),
        quaternion_order=root.get("quaternion_order"),
        created=root.get("created"),
        protocol=root.get("protocol"),
    )


def read_grasps(path: str | Path) -> GraspSet:
    """Read and validate a grasps.xml; every problem is a one-line GraspFileError naming the file."""
    path = Path(path)
    data = read_input(path, expected="a grasps.xml file", error=GraspFileError, missing="grasp file not found")
    return _parse(data, path)
