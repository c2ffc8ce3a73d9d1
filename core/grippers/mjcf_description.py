"""What the MJCF adapter needs to know about a gripper MJCF (`MjcfGripperDescription`, in the MJCF's own
names), and reading it from a gripper .toml with `type = "mjcf"`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import mujoco

from graspstudio.core.errors import GripperError
from graspstudio.core.grippers.base import CONES


@dataclass(frozen=True)
class SolverOptions:
    """Scene solver options a gripper needs; None leaves the scene's (the physics config's) value.

    `cone` is a requirement; `impratio` and `noslip_iterations` are minimums (a config asking for more wins).
    """

    cone: str | None = None
    """elliptic | pyramidal."""
    impratio: float | None = None
    noslip_iterations: int | None = None

    def merged(self, other: SolverOptions) -> SolverOptions:
        """These options with `other`'s set fields on top."""
        return SolverOptions(
            **{
                f.name: getattr(other, f.name) if getattr(other, f.name) is not None else getattr(self, f.name)
                for f in dataclasses.fields(self)
            }
        )

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Set these options on a scene spec (requirements set, minimums raised)."""
        if self.cone is not None:
            spec.option.cone = CONES[self.cone]
        if self.impratio is not None:
            spec.option.impratio = max(float(spec.option.impratio), float(self.impratio))
        if self.noslip_iterations is not None:
            spec.option.noslip_iterations = max(int(spec.option.noslip_iterations), int(self.noslip_iterations))


@dataclass(frozen=True)
class PadContact:
    """Contact parameters to set on the pad geoms (None keeps the MJCF's value)."""

    friction: tuple[float, float, float] | None = None
    priority: int | None = None
    condim: int | None = None
    solref: tuple[float, float] | None = None
    solimp: tuple[float, float, float, float, float] | None = None


@dataclass(frozen=True)
class MjcfGripperDescription:
    """What the adapter needs to know about a gripper MJCF, in the MJCF's own names.

    A pad entry is a geom name, or `BODY/CLASS` for the geoms of default class CLASS in body BODY
    (Menagerie pads are often unnamed, e.g. the Panda hand's `left_finger/fingertip_pad_collision_1`).
    """

    mjcf: Path
    actuator: str
    ctrl_open: float
    ctrl_closed: float
    left_pads: tuple[str, ...]
    right_pads: tuple[str, ...]
    base_body: str
    name: str = ""
    """Gripper name; empty means the MJCF file's stem."""
    finger_bodies: tuple[str, str] | None = None
    """(right, left) bodies whose subtrees count as finger contacts; default: the bodies holding the pads."""
    options: SolverOptions = field(default_factory=SolverOptions)
    """Solver options on top of the MJCF's own <option> cone/impratio/noslip_iterations."""
    pad_contact: PadContact = field(default_factory=PadContact)
    forcerange: tuple[float, float] | None = None
    """Finger actuator force limits (the MJCF's units: N or N·m per unit of the transmission)."""
    servo_kp: float | None = None
    """Position-servo stiffness of the finger actuator (per unit transmission length); the ctrl->target
    mapping is kept. None keeps the MJCF's."""
    servo_kv: float | None = None
    """Position-servo damping of the finger actuator. None keeps the MJCF's."""
    subtree: str | None = None
    """Use only this body's subtree of the MJCF ("my MJCF is a whole robot; the gripper is body X"): the
    tendons, equalities and actuators of the hand come along, the arm, keyframes and lights are dropped."""
    source: str = "mjcf"
    """Where it came from, for listings: "mjcf" (a user's file), "urdf" or "menagerie"."""
    described_in: Path | None = None
    """The description file (a gripper .toml), if any: problems are reported against it."""

    @property
    def gripper_name(self) -> str:
        """The name, or the MJCF's stem."""
        return self.name or Path(self.mjcf).stem


_TOML_REQUIRED = ("mjcf", "actuator", "ctrl_open", "ctrl_closed", "left_pads", "right_pads", "base_body")
_TOML_OPTIONAL = ("finger_bodies", "forcerange", "servo_kp", "servo_kv", "subtree", "options", "pad_contact")


class TomlFields:
    """Typed readers of a gripper .toml's values; each failure is a GripperError naming the file and the key."""

    def __init__(self, data: dict[str, Any], path: Path) -> None:
        self.data = data
        self.path = path

    def check_keys(self, *, kind: str, required: tuple[str, ...], optional: tuple[str, ...]) -> None:
        """Every required key present and no unknown one, for a `type = kind` description."""
        missing = [k for k in required if k not in self.data]
        if missing:
            raise GripperError(
                f'missing key(s) {", ".join(missing)} (type = "{kind}" needs {", ".join(required)})', path=self.path
            )
        unknown = sorted(set(self.data) - set(required) - set(optional))
        if unknown:
            raise GripperError(
                f"unknown key(s) {', '.join(unknown)} (known: {', '.join(required + optional)})", path=self.path
            )

    def text(self, key: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise GripperError(f"{key} must be a non-empty string, got {value!r}", path=self.path)
        return value

    def number(self, key: str, value: Any) -> float:
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise GripperError(f"{key} must be a number, got {value!r}", path=self.path)
        return float(value)

    def integer(self, key: str, value: Any) -> int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise GripperError(f"{key} must be an integer, got {value!r}", path=self.path)
        return value

    def strings(self, key: str, value: Any, count: int | None = None) -> tuple[str, ...]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
            raise GripperError(f"{key} must be a list of names, got {value!r}", path=self.path)
        if count is not None and len(value) != count:
            raise GripperError(f"{key} must list {count} names, got {len(value)}", path=self.path)
        return tuple(value)

    def numbers(self, key: str, value: Any, count: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != count:
            raise GripperError(f"{key} must be a list of {count} numbers, got {value!r}", path=self.path)
        return tuple(self.number(key, v) for v in value)

    def cone(self, key: str, value: Any) -> str:
        if value not in CONES:
            raise GripperError(f"{key} must be one of {', '.join(CONES)}, got {value!r}", path=self.path)
        return value

    def table(self, key: str, fields: dict[str, Callable[[str, Any], Any]]) -> dict[str, Any]:
        raw = self.data.get(key, {})
        if not isinstance(raw, dict):
            raise GripperError(f"[{key}] must be a table", path=self.path)
        bad = sorted(set(raw) - set(fields))
        if bad:
            known = ", ".join(fields)
            raise GripperError(
                f"unknown key(s) {', '.join(f'{key}.{b}' for b in bad)} (known: {known})", path=self.path
            )
        return {k: fields[k](f"{key}.{k}", v) for k, v in raw.items()}

    def optional(self, key: str, read: Callable[[str, Any], Any]) -> Any:
        return read(key, self.data[key]) if key in self.data else None

    def options(self) -> dict[str, Any]:
        """The [options] table: cone, impratio, noslip_iterations."""
        return self.table("options", {"cone": self.cone, "impratio": self.number, "noslip_iterations": self.integer})

    def pad_contact(self) -> dict[str, Any]:
        """The [pad_contact] table: friction, priority, condim, solref, solimp."""
        return self.table(
            "pad_contact",
            {
                "friction": lambda k, v: self.numbers(k, v, 3),
                "priority": self.integer,
                "condim": self.integer,
                "solref": lambda k, v: self.numbers(k, v, 2),
                "solimp": lambda k, v: self.numbers(k, v, 5),
            },
        )


def description_from_toml(data: dict[str, Any], path: Path, name: str) -> MjcfGripperDescription:
    """A description from a gripper .toml with `type = "mjcf"` (already parsed, `type`/`name` removed).

    `mjcf` is relative to the .toml file. Example::

        type = "mjcf"
        mjcf = "robot.xml"
        actuator = "fingers"
        ctrl_open = 0
        ctrl_closed = 255
        left_pads = ["left_pad"]
        right_pads = ["right_pad"]
        base_body = "base"
        forcerange = [-20, 20]        # optional
        subtree = "hand"              # optional: only this body of a whole-robot MJCF
        [options]                     # optional: cone, impratio, noslip_iterations
        noslip_iterations = 2
        [pad_contact]                 # optional: friction, priority, condim, solref, solimp
        friction = [1.0, 0.005, 0.0001]
    """
    path = Path(path)
    f = TomlFields(data, path)
    f.check_keys(kind="mjcf", required=_TOML_REQUIRED, optional=_TOML_OPTIONAL)
    options = f.options()
    pad_contact = f.pad_contact()
    mjcf = Path(f.text("mjcf", data["mjcf"]))
    if not mjcf.is_absolute():
        mjcf = path.parent / mjcf
    description = MjcfGripperDescription(
        mjcf=mjcf,
        name=name,
        actuator=f.text("actuator", data["actuator"]),
        ctrl_open=f.number("ctrl_open", data["ctrl_open"]),
        ctrl_closed=f.number("ctrl_closed", data["ctrl_closed"]),
        left_pads=f.strings("left_pads", data["left_pads"]),
        right_pads=f.strings("right_pads", data["right_pads"]),
        base_body=f.text("base_body", data["base_body"]),
        finger_bodies=f.optional("finger_bodies", lambda k, v: f.strings(k, v, 2)),
        forcerange=f.optional("forcerange", lambda k, v: f.numbers(k, v, 2)),
        servo_kp=f.optional("servo_kp", f.number),
        servo_kv=f.optional("servo_kv", f.number),
        subtree=f.optional("subtree", f.text),
        options=SolverOptions(**options),
        pad_contact=PadContact(**pad_contact),
        source="mjcf",
        described_in=path,
    )
    return description
