"""The one TOML-table loader (checks.dataclass_from_table): unknown keys, wrong types and out-of-range values
refused with one line naming the file and the key, the same in each of its users: config files, gripper
descriptions (parallel jaw, MJCF, URDF) and batch manifests."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
import trimesh
from mjcf_fixtures import write_toml_hand

from graspstudio.core.checks import bounded, code_only, dataclass_from_table
from graspstudio.core.config import Config
from graspstudio.core.errors import ConfigError, GraspStudioError, GripperError, InputError
from graspstudio.core.formats.tables import load_config
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.manifest import jobs_from_source

URDF_TOML = Path(__file__).parent / "grippers" / "data" / "parallel_jaw_urdf.toml"


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(text)
    load_config(path)
    return path


def _parallel_jaw(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "g.toml"
    path.write_text('type = "parallel_jaw"\n' + text)
    load_gripper(str(path))
    return path


def _mjcf(tmp_path: Path, text: str) -> Path:
    key, _, value = text.partition(" = ")
    path = write_toml_hand(tmp_path, **{key: value})
    load_gripper(str(path))
    return path


def _urdf(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "u.toml"
    (tmp_path / "parallel_jaw.urdf").write_text((URDF_TOML.parent / "parallel_jaw.urdf").read_text())
    path.write_text(text + "\n" + URDF_TOML.read_text())  # a key before the tables of the description
    load_gripper(str(path))
    return path


def _manifest(tmp_path: Path, text: str) -> Path:
    trimesh.creation.box(extents=[0.03, 0.02, 0.04]).export(tmp_path / "box.stl")
    path = tmp_path / "m.toml"
    path.write_text(f"[[objects]]\npath = 'box.stl'\n{text}\n")
    jobs_from_source(path, grippers=["parallel_jaw"], config=Config())
    return path


# (user, loader, kind of problem, TOML line, error class, what the one line says)
CASES = [
    ("config", _config, "unknown", "[trial]\nfall_distanse_m = 0.1", ConfigError, "unknown key trial.fall_distanse_m"),
    ("config", _config, "type", "[trial]\nfall_distance_m = 'far'", ConfigError, "fall_distance_m = 'far' is the wrong type: must be float"),
    ("config", _config, "range", "[trial]\nfall_distance_m = -1", ConfigError, "trial.fall_distance_m = -1.0 is out of range"),
    ("parallel jaw", _parallel_jaw, "unknown", "fingers = 3", GripperError, "unknown gripper parameter(s) fingers"),
    ("parallel jaw", _parallel_jaw, "type", "max_opening_m = 'wide'", GripperError, "max_opening_m = 'wide' is the wrong type: must be float"),
    ("parallel jaw", _parallel_jaw, "range", "max_opening_m = 2.0", GripperError, "max_opening_m = 2.0 is out of range"),
    ("mjcf", _mjcf, "unknown", "fingers = 3", GripperError, "unknown key(s) fingers"),
    ("mjcf", _mjcf, "type", "ctrl_open = 'zero'", GripperError, "ctrl_open = 'zero' is the wrong type: must be float"),
    ("mjcf", _mjcf, "type", "forcerange = [1, 2, 3]", GripperError, "forcerange = [1, 2, 3] is the wrong type: must be a list of 2 numbers"),
    ("mjcf", _mjcf, "range", "ctrl_open = nan", GripperError, "ctrl_open = nan is out of range: must be finite"),
    ("urdf", _urdf, "unknown", "tendons = 2", GripperError, "unknown key(s) tendons"),
    ("urdf", _urdf, "type", "couple = 'yes'", GripperError, "couple = 'yes' is the wrong type: must be bool"),
    ("urdf", _urdf, "range", "grip_force_n = inf", GripperError, "grip_force_n = inf is out of range"),
    ("manifest", _manifest, "unknown", "colour = 'red'", InputError, "[[objects]] #1: unknown key(s) colour"),
    ("manifest", _manifest, "type", "grippers = [1, 2]", InputError, "grippers = [1, 2] is the wrong type: must be a name or a list of names"),
    ("manifest", _manifest, "type", "mass_kg = 'heavy'", InputError, "object.mass_kg = 'heavy' is the wrong type"),
    ("manifest", _manifest, "range", "friction = -1", InputError, "object.friction = -1.0 is out of range"),
    ("manifest", _manifest, "range", "mode = 'sideways'", InputError, "mode = 'sideways' is not allowed"),
]  # fmt: skip


@pytest.mark.parametrize(
    "user, loader, kind, text, error, fragment", CASES, ids=[f"{c[0]}: {c[3].splitlines()[-1]}" for c in CASES]
)
def test_each_user_of_the_table_loader_refuses_bad_values_with_one_line(
    tmp_path, user, loader, kind, text, error, fragment
):
    with pytest.raises(error) as info:
        loader(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message
    assert str(tmp_path) in message  # the file
    assert fragment in message, message


def test_the_cases_cover_unknown_keys_wrong_types_and_ranges_in_every_user():
    users = {c[0] for c in CASES}
    assert users == {"config", "parallel jaw", "mjcf", "urdf", "manifest"}
    assert {(c[0], c[2]) for c in CASES} == {(u, k) for u in users for k in ("unknown", "type", "range")}


@dataclass(frozen=True)
class Inner:
    speed: float = bounded(1.0, gt=0.0)
    names: tuple[str, ...] = ("a",)


@dataclass(frozen=True)
class Outer:
    path: Path
    count: int = bounded(1, ge=1, le=9)
    inner: Inner = field(default_factory=Inner)
    origin: str = code_only("here")


def _load(table: dict, **options) -> Outer:
    return dataclass_from_table(Outer, table, path="f.toml", error=GraspStudioError, **options)


def test_the_loader_coerces_types_fills_defaults_and_reads_sub_tables():
    made = _load({"path": "x.stl", "count": 3, "inner": {"speed": 2, "names": "b"}})
    assert made == Outer(path=Path("x.stl"), count=3, inner=Inner(speed=2.0, names=("b",)))
    assert isinstance(made.inner.speed, float)
    assert _load({"path": "x.stl", "inner": {}}).inner == Inner()
    base = Outer(path=Path("y.stl"), count=5)
    assert _load({"count": 6}, base=base) == Outer(path=Path("y.stl"), count=6)  # a base gives the required keys
    assert _load({"path": "x", "n": 4}, renamed={"n": "count"}).count == 4
    assert _load({"path": "x", "extra": 1}, passthrough=("extra",)).path == Path("x")


@pytest.mark.parametrize(
    "table, fragment",
    [
        ({"count": 2}, "missing key(s) path"),
        ({"path": "x", "origin": "there"}, "unknown key(s) origin"),  # code_only fields are not keys
        ({"path": "x", "inner": 3}, "[inner] must be a table"),
        ({"path": "x", "inner": {"speed": 0}}, "inner.speed = 0.0 is out of range: must be > 0"),
        ({"path": "x", "inner": {"names": []}}, "inner.names = [] is the wrong type"),
        ({"path": "x", "count": True}, "count = True is the wrong type: must be int"),
        ({"path": "x", "count": 10}, "count = 10 is out of range: must be in [1, 9]"),
        ({"path": ""}, "path = '' is the wrong type"),
    ],
)
def test_the_loader_refuses_with_one_line_naming_the_file_and_key(table, fragment):
    with pytest.raises(GraspStudioError) as info:
        _load(table)
    assert str(info.value).startswith("f.toml: ") and fragment in str(info.value), str(info.value)
