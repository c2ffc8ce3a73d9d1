"""What the MJCF adapter needs to know about a gripper MJCF (`MjcfGripperDescription`, in the MJCF's own
names), and reading it from a gripper .toml with `type = "mjcf"` (the fields are the keys, read by the one
table loader, checks.dataclass_from_table)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco

from graspstudio.core.checks import bounded, code_only, dataclass_from_table
from graspstudio.core.errors import GripperError
from graspstudio.core.grippers.base import CONES


@dataclass(frozen=True)
class SolverOptions:
    """Scene solver options a gripper needs; None leaves the scene's (the physics config's) value.

    `cone` is a requirement; `impratio` and `noslip_iterations` are minimums (a config asking for more wins).
    """

    cone: str | None = bounded(None, choices=tuple(CONES))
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
    name: str = code_only("")
    """Gripper name; empty means the MJCF file's stem (a .toml's `name` key, read by gripper_from_toml)."""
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
    source: str = code_only("mjcf")
    """Where it came from, for listings: "mjcf" (a user's file), "urdf" or "menagerie"."""
    described_in: Path | None = code_only(None)
    """The description file (a gripper .toml), if any: problems are reported against it."""

    @property
    def gripper_name(self) -> str:
        """The name, or the MJCF's stem."""
        return self.name or Path(self.mjcf).stem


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
    description = dataclass_from_table(MjcfGripperDescription, data, path=path, error=GripperError)
    mjcf = description.mjcf if description.mjcf.is_absolute() else path.parent / description.mjcf
    return dataclasses.replace(description, mjcf=mjcf, name=name, source="mjcf", described_in=path)
