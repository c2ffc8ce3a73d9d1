"""grasps.xml writer and reader, and the shipped XSD (core/grasp_file.py, core/schemas/grasps.xsd)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

import graspstudio.core.formats
from graspstudio.core.config import Config
from graspstudio.core.errors import GraspFileError
from graspstudio.core.formats import fileio, grasp_file
from graspstudio.core.formats.grasp_file import now_iso, read_grasps, software_versions, write_grasps
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Grasp, GraspSet

XSD = Path(graspstudio.core.formats.__file__).parent / "schemas" / "grasps.xsd"
SHA = "0123456789abcdef" * 4


def _pose(rng) -> Pose:
    return Pose.from_arrays(rng.normal(size=3) * 0.05, rng.normal(size=4))


def _grasp_set(n: int = 4, **overrides) -> GraspSet:
    rng = np.random.default_rng(1)
    grasps = []
    for i in range(n):
        kind = ("validated", "discovered", "manual")[i % 3]
        pose = _pose(rng)
        grasps.append(
            Grasp(
                id=i,
                kind=kind,
                mode="outer" if i % 2 == 0 else "inner",
                gripper_T_object=pose,
                score=None if kind == "manual" else float(rng.uniform(0.8, 1.0)),
                score_second_half=None if kind == "manual" else float(rng.uniform(0.9, 1.0)),
                candidate_id=None if kind == "manual" else 10 + i,
                opening_m=None if kind == "manual" else float(rng.uniform(0.01, 0.08)),
                settled_gripper_T_object=_pose(rng)
                if kind == "validated"
                else (pose if kind == "discovered" else None),
                extra={"robustness": "0.75"} if i == 0 else {},
            )
        )
    fields = dict(
        object_file="bracket.stl",
        object_sha256=SHA,
        gripper="parallel_jaw",
        grasps=tuple(grasps),
        config=Config().to_dict(),
        software=software_versions(),
        created=now_iso(),
    )
    fields.update(overrides)
    return GraspSet(**fields)


def _schema() -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(XSD)))


def _read_error(path) -> str:
    with pytest.raises(GraspFileError) as exc:
        read_grasps(path)
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ")
    return text


@pytest.fixture
def valid_text(tmp_path) -> str:
    path = tmp_path / "valid.xml"
    write_grasps(path, _grasp_set(3))
    return path.read_text(encoding="utf-8")


def _mutated(tmp_path, text: str, old: str, new: str, count: int = 1) -> Path:
    assert old in text, old
    path = tmp_path / "bad.xml"
    path.write_text(text.replace(old, new, count), encoding="utf-8")
    return path


# --------------------------------------------------------------------------------- round trips


def test_round_trip_is_exact(tmp_path):
    gs = _grasp_set(6)
    path = tmp_path / "grasps.xml"
    write_grasps(path, gs)
    back = read_grasps(path)
    assert back == gs
    for a, b in zip(gs.grasps, back.grasps, strict=True):
        for pa, pb in ((a.gripper_T_object, b.gripper_T_object), (a.object_T_gripper, b.object_T_gripper)):
            assert np.allclose(pa.pos, pb.pos, atol=1e-12, rtol=0)
            assert np.allclose(pa.quat, pb.quat, atol=1e-12, rtol=0)
    assert back.grasps[0].extra == {"robustness": "0.75"}
    assert (
        back.grasps[1].kind == "discovered"
        and back.grasps[1].settled_gripper_T_object == back.grasps[1].gripper_T_object
    )
    assert back.grasps[2].score is None and back.grasps[2].settled_gripper_T_object is None
    assert [p.name for p in tmp_path.iterdir()] == ["grasps.xml"]  # no temp file left


def test_config_restored_exactly_with_types(tmp_path):
    config = Config().to_dict()
    config["extra"] = {
        "none": None,
        "yes": True,
        "no": False,
        "big": 2**70,
        "neg": -3,
        "tenth": 0.1 + 0.2,
        "tiny": 1e-300,
        "inf": math.inf,
        "empty": "",
        "odd": "tab\tnew\nline <&> \"quoted\" 'single' ünïcode",
        "numeric_text": "1.5",
    }
    gs = _grasp_set(1, config=config)
    path = tmp_path / "grasps.xml"
    write_grasps(path, gs)
    restored = read_grasps(path).config
    assert restored == config
    assert list(restored) == list(config)  # section order kept
    for section, values in config.items():
        assert list(restored[section]) == list(values)
        for key, value in values.items():
            assert type(restored[section][key]) is type(value), (section, key)
    assert restored["object"]["mass_kg"] is None


def test_nan_config_value(tmp_path):
    path = tmp_path / "grasps.xml"
    write_grasps(path, _grasp_set(0, config={"s": {"x": math.nan}}))
    assert math.isnan(read_grasps(path).config["s"]["x"])


def test_written_file_validates_against_shipped_xsd(tmp_path):
    path = tmp_path / "grasps.xml"
    write_grasps(path, _grasp_set(5))
    _schema().assertValid(etree.parse(str(path)))
    assert grasp_file.schema_path().resolve() == XSD.resolve()


def test_empty_grasp_set_is_valid(tmp_path):
    gs = GraspSet(object_file="part.step", object_sha256=SHA, gripper="robotiq_2f85", grasps=())
    path = tmp_path / "grasps.xml"
    write_grasps(path, gs)
    _schema().assertValid(etree.parse(str(path)))
    assert read_grasps(path) == gs


def test_object_T_gripper_is_inverse_in_file(tmp_path):
    gs = _grasp_set(2)
    path = tmp_path / "grasps.xml"
    write_grasps(path, gs)
    root = etree.parse(str(path)).getroot()
    el = root.find("grasp")
    g = Pose.from_arrays(
        [float(v) for v in el.find("gripper_T_object").get("pos").split()],
        [float(v) for v in el.find("gripper_T_object").get("quat").split()],
    )
    o = Pose.from_arrays(
        [float(v) for v in el.find("object_T_gripper").get("pos").split()],
        [float(v) for v in el.find("object_T_gripper").get("quat").split()],
    )
    assert np.allclose((g @ o).matrix, np.eye(4), atol=1e-12)
    assert root.get("frame") == "g_ref" and root.get("units") == "m" and root.get("quaternion_order") == "wxyz"
    assert root.get("version") == "1"


def test_foreign_extra_attribute_is_kept_as_string(tmp_path, valid_text):
    path = _mutated(tmp_path, valid_text, '<grasp id="1"', '<grasp id="1" robustness="0.5" note="hi"')
    g = read_grasps(path).grasps[1]
    assert g.extra == {"robustness": "0.5", "note": "hi"}


# --------------------------------------------------------------------------------- atomic writes


def test_serialiser_failure_leaves_old_file(tmp_path, monkeypatch):
    path = tmp_path / "grasps.xml"
    write_grasps(path, _grasp_set(1))
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise RuntimeError("serialiser failed")

    monkeypatch.setattr(grasp_file.etree, "tostring", boom)
    with pytest.raises(RuntimeError):
        write_grasps(path, _grasp_set(3))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["grasps.xml"]


def test_disk_failure_mid_write_leaves_no_partial_target(tmp_path, monkeypatch):
    path = tmp_path / "grasps.xml"

    def broken_fsync(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(fileio.os, "fsync", broken_fsync)
    with pytest.raises(OSError):
        write_grasps(path, _grasp_set(2))
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_writer_refuses_invalid_set(tmp_path):
    path = tmp_path / "grasps.xml"
    bad_score = _grasp_set(1)
    bad_score = GraspSet(**{**bad_score.__dict__, "grasps": (Grasp(0, "validated", "outer", Pose(), score=1.5),)})
    with pytest.raises(GraspFileError) as exc:
        write_grasps(path, bad_score)
    assert "refusing to write" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(GraspFileError):
        write_grasps(path, _grasp_set(0, object_sha256="not-a-hash"))
    with pytest.raises(GraspFileError):
        write_grasps(path, _grasp_set(0, units="mm"))
    nan_pose = Grasp(0, "manual", "outer", Pose((math.nan, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    with pytest.raises((GraspFileError, ValueError)):
        write_grasps(path, _grasp_set(0, grasps=(nan_pose,)))
    with pytest.raises(GraspFileError):
        write_grasps(
            path, _grasp_set(0, grasps=(Grasp(0, "manual", "outer", Pose()), Grasp(0, "manual", "inner", Pose())))
        )
    with pytest.raises(ValueError):
        write_grasps(path, _grasp_set(0, config={"s": {"k": [1, 2]}}))
    assert list(tmp_path.iterdir()) == []


def test_grasp_rejects_bad_fields():
    with pytest.raises(ValueError):
        Grasp(0, "good", "outer", Pose())
    with pytest.raises(ValueError):
        Grasp(0, "manual", "both", Pose())
    with pytest.raises(ValueError):
        Grasp(0, "manual", "outer", Pose(), extra={"score": "1"})
    with pytest.raises(ValueError):
        Grasp(0, "manual", "outer", Pose(), extra={"r": 0.5})  # type: ignore[dict-item]


def test_object_T_gripper_property():
    p = Pose.from_arrays([0.1, 0.2, 0.3], [0.5, 0.5, 0.5, 0.5])
    g = Grasp(0, "manual", "outer", p)
    assert np.allclose((g.object_T_gripper @ p).matrix, np.eye(4), atol=1e-12)


# --------------------------------------------------------------------------------- malformed files


def test_missing_file(tmp_path):
    assert "not found" in _read_error(tmp_path / "nope.xml")


def test_directory(tmp_path):
    assert "directory" in _read_error(tmp_path)


@pytest.mark.parametrize("content", ["", "not xml at all", "<grasps>", "<?xml version='1.0'?><grasps></grsps>"])
def test_not_xml(tmp_path, content):
    path = tmp_path / "bad.xml"
    path.write_text(content)
    assert "not well-formed XML" in _read_error(path)


def test_wrong_root(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text("<mujoco model='x'/>")
    assert "root element is <mujoco>" in _read_error(path)


@pytest.mark.parametrize(
    "old, new, needle",
    [
        ('mode="outer"', 'mode="sideways"', "sideways"),
        ('version="1"', 'version="2"', "version"),
        ('units="m"', 'units="mm"', "units"),
        ('frame="g_ref"', 'frame="world"', "frame"),
        (f'object_sha256="{SHA}"', 'object_sha256="xyz"', "object_sha256"),
        ('kind="validated"', 'kind="great"', "kind"),
        ('id="1"', 'id="0"', "unique"),
        ('id="1"', 'id="one"', "id"),
        ('score="', 'score="1.5" x_score="', "score"),
        ("<object_T_gripper", "<wrong_T_gripper", "wrong_T_gripper"),
        ('pos="', 'pos="0.1 ', "pos"),
        ('quat="', 'quat="1 ', "quat"),
        ("<software>", '<software><package name="a"/>', "version"),
        ('type="float"', 'type="double"', "type"),
    ],
)
def test_schema_violations(tmp_path, valid_text, old, new, needle):
    path = _mutated(tmp_path, valid_text, old, new)
    text = _read_error(path)
    assert re.search(r": line \d+: ", text), text
    assert needle in text


def test_missing_pose_element(tmp_path, valid_text):
    text = re.sub(r"<object_T_gripper [^>]*/>", "", valid_text, count=1)
    path = tmp_path / "bad.xml"
    path.write_text(text)
    assert "line" in _read_error(path)


def test_non_unit_quaternion(tmp_path, valid_text):
    text = re.sub(r'(<gripper_T_object pos="[^"]*") quat="[^"]*"', r'\1 quat="1 1 0 0"', valid_text, count=1)
    path = tmp_path / "bad.xml"
    path.write_text(text)
    error = _read_error(path)
    assert "not a unit quaternion" in error and "norm 1.41421" in error and re.search(r"line \d+", error)


def test_inconsistent_object_T_gripper(tmp_path, valid_text):
    match = re.search(r'<object_T_gripper pos="([^ ]+) ', valid_text)
    x = float(match.group(1))
    text = valid_text.replace(match.group(0), f'<object_T_gripper pos="{x + 1e-4!r} ', 1)
    path = tmp_path / "bad.xml"
    path.write_text(text)
    error = _read_error(path)
    assert "not the inverse of gripper_T_object" in error and re.search(r"line \d+: grasp \d+: ", error)


def test_small_rounding_in_object_T_gripper_is_accepted(tmp_path, valid_text):
    match = re.search(r'<object_T_gripper pos="([^ ]+) ', valid_text)
    x = float(match.group(1))
    text = valid_text.replace(match.group(0), f'<object_T_gripper pos="{x + 1e-9!r} ', 1)
    path = tmp_path / "ok.xml"
    path.write_text(text)
    read_grasps(path)


def test_infinite_position(tmp_path, valid_text):
    text = re.sub(r'<gripper_T_object pos="[^"]*"', '<gripper_T_object pos="INF 0 0"', valid_text, count=1)
    path = tmp_path / "bad.xml"
    path.write_text(text)
    assert "finite" in _read_error(path)


@pytest.mark.parametrize(
    "param, needle",
    [
        ('<param name="x" type="int" value="abc"/>', "not a valid int"),
        ('<param name="x" type="bool" value="yes"/>', "not a valid bool"),
        ('<param name="x" type="float" value="fast"/>', "not a valid float"),
        ('<param name="x" type="none" value="0"/>', "must not have a value"),
        ('<param name="x" type="str"/>', "needs a value"),
    ],
)
def test_bad_config_params(tmp_path, valid_text, param, needle):
    path = _mutated(tmp_path, valid_text, '<section name="physics">', f'<section name="physics">{param}')
    text = _read_error(path)
    assert needle in text and re.search(r"line \d+", text)


def test_duplicate_config_names(tmp_path, valid_text):
    path = _mutated(tmp_path, valid_text, '<section name="trial">', '<section name="physics">')
    assert "unique" in _read_error(path)


def test_entities_are_not_expanded(tmp_path):
    path = tmp_path / "evil.xml"
    path.write_text(
        '<?xml version="1.0"?><!DOCTYPE grasps [<!ENTITY e SYSTEM "file:///etc/passwd">]>'
        f'<grasps version="1" object_file="&e;" object_sha256="{SHA}" gripper="g" frame="g_ref" units="m" '
        'quaternion_order="wxyz" created=""><software/><config/></grasps>'
    )
    try:
        gs = read_grasps(path)
    except GraspFileError as exc:
        assert "\n" not in str(exc)
    else:
        assert "root:" not in gs.object_file
