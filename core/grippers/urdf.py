"""Grippers from a URDF file (`type = "urdf"`), adapted with the MJCF adapter's steps.

MuJoCo compiles URDF itself: links become bodies, prismatic/revolute joints slide/hinge joints, `<limit
effort>` the joint's actuatorfrcrange, `<dynamics damping>` damping, `<mimic>` a joint equality,
`<collision>` geoms (contype = conaffinity = 1). It makes no actuator and no tendon and knows no friction,
contact softness or armature. So before the MJCF steps this module

- resolves `package://PKG/...` and relative mesh names to absolute files (MuJoCo 4.0.1 leaves `package://`
  unresolved and fails), and keeps visuals and fixed links (injects `<mujoco><compiler discardvisual="false"
  fusestatic="false"/></mujoco>` unless the file has a `<mujoco>` element: fused links would vanish);
- adds a fixed tendon `closure` = sum of s_i·q_i over the finger joints (s_i = +1 where closing increases
  q_i; coefficient 1 puts the servo's full force on each finger, as in the built-in gripper), a joint
  equality between the two finger joints when the URDF has no `<mimic>`, and a position servo on the tendon;
- then hands over to `MjcfGripper`: the remap to `finger_actuator` 0..255, pad contact, collision bits,
  g_ref calibrated by closing the empty hand, finger geometry, solver options.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco

from graspstudio.core.checks import code_only, dataclass_from_table
from graspstudio.core.errors import GripperError, one_line
from graspstudio.core.grippers.base import CONTACT_SOLIMP, CONTACT_SOLREF
from graspstudio.core.grippers.mjcf import MjcfGripper
from graspstudio.core.grippers.mjcf_description import MjcfGripperDescription, PadContact, SolverOptions

URDF_ACTUATOR = "urdf_finger_servo"
CLOSURE_TENDON = "closure"
_COMPILER = '<mujoco><compiler discardvisual="false" fusestatic="false"/></mujoco>'


@dataclass(frozen=True)
class UrdfGripperDescription:
    """What a `type = "urdf"` gripper description gives, in the URDF's own names."""

    urdf: Path
    finger_joints: tuple[str, ...]
    """The joints that move the fingers, right (the adapter's +x side) first."""
    joint_open: tuple[float, ...]
    """Each finger joint's value when fully open (URDF units: m or rad)."""
    joint_closed: tuple[float, ...]
    left_pads: tuple[str, ...]
    right_pads: tuple[str, ...]
    base_body: str
    """Usually the URDF's root link."""
    grip_force_n: float | None = None
    """Force limit of the closure servo (N on each prismatic finger); None: the first finger joint's
    `<limit effort>`, or 20 N when it has none."""
    servo_kp: float = 2000.0
    servo_kv: float = 40.0
    armature: float = 0.01
    """Minimum finger joint armature (URDF has none; a little keeps the stiff servo stable)."""
    couple: bool = True
    """Add a joint equality between the first two finger joints when the URDF has no <mimic> for them."""
    couple_solref: tuple[float, float] = (0.005, 1.0)
    packages: dict[str, Path] = field(default_factory=dict)
    """package:// roots; an unknown package is looked for as a folder of that name above the URDF."""
    name: str = code_only("")
    pad_contact: PadContact = field(default_factory=lambda: PadContact(solref=CONTACT_SOLREF, solimp=CONTACT_SOLIMP))
    """URDF has no contact softness: the pads get the standard stiff contacts unless the description says."""
    options: SolverOptions = field(default_factory=SolverOptions)
    described_in: Path | None = code_only(None)


def _resolve_package(pkg: str, urdf: Path, packages: dict[str, Path]) -> Path:
    if pkg in packages:
        return Path(packages[pkg])
    for folder in [urdf.parent, *urdf.parent.parents]:
        if folder.name == pkg:
            return folder
        if (folder / pkg).is_dir():
            return folder / pkg
    raise GripperError(f"package://{pkg}/ not found above {urdf.parent} (give it in [packages])", path=urdf)


def _urdf_text(d: UrdfGripperDescription, urdf: Path) -> str:
    try:
        text = urdf.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise GripperError(f"gripper URDF cannot be read ({one_line(exc)})", path=urdf) from None

    def absolute(match: re.Match) -> str:
        name = match.group(2)
        if name.startswith("package://"):
            pkg, _, rest = name[len("package://") :].partition("/")
            name = str(_resolve_package(pkg, urdf, d.packages) / rest)
        elif name.startswith("file://"):
            name = name[len("file://") :]
        elif not Path(name).is_absolute():
            name = str(urdf.parent / name)
        return f"{match.group(1)}{name}{match.group(3)}"

    text = re.sub(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]*)(")', absolute, text)
    if "<mujoco" not in text:
        text = re.sub(r"(<robot\b[^>]*>)", r"\1" + _COMPILER, text, count=1)
    return text


def load_urdf_spec(d: UrdfGripperDescription) -> tuple[mujoco.MjSpec, float, float]:
    """The URDF as a spec (absolute mesh files, visuals kept) with the closure tendon and its servo added,
    and the servo's ctrl (tendon length) when open and when closed."""
    urdf = Path(d.urdf).resolve()
    if not urdf.is_file():
        raise GripperError("gripper URDF not found", path=urdf)
    try:
        spec = mujoco.MjSpec.from_string(_urdf_text(d, urdf))
    except Exception as exc:  # MuJoCo reports parse errors as ValueError with several lines
        raise GripperError(f"{urdf.name} is not a usable URDF ({one_line(exc)})", path=urdf) from None
    spec.modelfiledir = str(urdf.parent)  # from_string leaves it empty; the MJCF adapter resolves against it
    if not d.finger_joints or not len(d.finger_joints) == len(d.joint_open) == len(d.joint_closed):
        raise GripperError("finger_joints, joint_open and joint_closed must list the same joints", path=urdf)
    tendon = spec.add_tendon(name=CLOSURE_TENDON)
    ctrl_open = ctrl_closed = 0.0
    efforts = []
    for name, q_open, q_closed in zip(d.finger_joints, d.joint_open, d.joint_closed, strict=True):
        joint = spec.joint(name)
        if joint is None:
            known = ", ".join(j.name for j in spec.joints) or "none"
            raise GripperError(f"finger joint {name!r} not found in {urdf.name} (joints: {known})", path=urdf)
        if q_open == q_closed:
            raise GripperError(f"joint_open and joint_closed of {name!r} are the same ({q_open})", path=urdf)
        joint.armature = max(float(joint.armature), d.armature)
        efforts.append(float(joint.actfrcrange[1]))
        sign = 1.0 if q_closed > q_open else -1.0
        tendon.wrap_joint(name, sign)
        ctrl_open += sign * q_open
        ctrl_closed += sign * q_closed
    if d.couple and len(d.finger_joints) >= 2:
        pair = frozenset(d.finger_joints[:2])
        mimics = [e for e in spec.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT and {e.name1, e.name2} == pair]
        for equality in mimics:  # a <mimic>: kept, with the same stiffness as the built-in gripper's coupling
            equality.solref = list(d.couple_solref)
        if not mimics:
            spec.add_equality(
                type=mujoco.mjtEq.mjEQ_JOINT,
                name1=d.finger_joints[0],
                name2=d.finger_joints[1],
                solref=list(d.couple_solref),
            )
    force = d.grip_force_n if d.grip_force_n is not None else (efforts[0] if efforts[0] > 0 else 20.0)
    actuator = spec.add_actuator(
        name=URDF_ACTUATOR,
        trntype=mujoco.mjtTrn.mjTRN_TENDON,
        target=CLOSURE_TENDON,
        ctrlrange=sorted([ctrl_open, ctrl_closed]),
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        forcerange=[-force, force],
        forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    actuator.gainprm[0] = d.servo_kp
    actuator.biasprm[0:3] = [0.0, -d.servo_kp, -d.servo_kv]
    return spec, ctrl_open, ctrl_closed


class UrdfGripper(MjcfGripper):
    """A URDF gripper: the URDF-specific steps above, then the MJCF adapter."""

    def __init__(self, description: UrdfGripperDescription) -> None:
        self.urdf_description = description
        try:
            _, ctrl_open, ctrl_closed = load_urdf_spec(description)
        except GripperError as exc:
            if description.described_in is None:
                raise
            raise GripperError(exc.problem, path=description.described_in) from None
        super().__init__(
            MjcfGripperDescription(
                mjcf=Path(description.urdf),
                actuator=URDF_ACTUATOR,
                ctrl_open=ctrl_open,
                ctrl_closed=ctrl_closed,
                left_pads=description.left_pads,
                right_pads=description.right_pads,
                base_body=description.base_body,
                name=description.name or Path(description.urdf).stem,
                pad_contact=description.pad_contact,
                options=description.options,
                source="urdf",
                described_in=description.described_in,
            )
        )

    def _raw_child(self) -> mujoco.MjSpec:
        return load_urdf_spec(self.urdf_description)[0]


def urdf_description_from_toml(data: dict[str, Any], path: Path, name: str) -> UrdfGripperDescription:
    """A description from a gripper .toml with `type = "urdf"` (already parsed, `type`/`name` removed).

    `urdf` and the [packages] folders are relative to the .toml file. Example::

        type = "urdf"
        urdf = "robot.urdf"
        finger_joints = ["right_finger_joint", "left_finger_joint"]   # right (+x side) first
        joint_open = [0.0, 0.0]
        joint_closed = [0.0425, 0.0425]
        left_pads = ["left_pad"]           # <collision name=...>
        right_pads = ["right_pad"]
        base_body = "base_link"
        grip_force_n = 20                  # optional (default: the joint's <limit effort>)
        [packages]                         # optional: package://NAME roots
        my_gripper = ".."
        [pad_contact]                      # optional: URDF has no friction or contact softness
        friction = [1.0, 0.005, 0.0001]
    """
    path = Path(path)
    description = dataclass_from_table(UrdfGripperDescription, data, path=path, error=GripperError)
    return dataclasses.replace(
        description,
        urdf=description.urdf if description.urdf.is_absolute() else path.parent / description.urdf,
        packages={k: (path.parent / v).resolve() for k, v in description.packages.items()},
        name=name,
        described_in=path,
    )


__all__ = ["UrdfGripper", "UrdfGripperDescription", "load_urdf_spec", "urdf_description_from_toml"]
