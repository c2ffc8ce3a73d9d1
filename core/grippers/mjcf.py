"""Grippers from an MJCF file (a MuJoCo Menagerie model or a user's own), adapted to the standard form.

The adapter (DESIGN §3, source 2 and 3) takes the MJCF plus a short description, `MjcfGripperDescription`:
the finger actuator and its open/closed control values, the finger pad geoms, the base body. It then

- remaps the actuator to `finger_actuator`, ctrl 0..255 with 0 = open whatever the original sense
  (ctrl_orig = ctrl_open + (ctrl_closed - ctrl_open) / 255 * ctrl, folded into gain and bias);
- makes every collision geom collide with the object only (the standard collision filter bits);
- closes the empty hand in simulation and measures where the pads' fingertips meet: that point is the
  TCP, `g_ref` (a child of the base body), with +x along the line between the pads and +z from the base
  towards the pads; the hand is attached under the mount so that `g_ref` is the mount's origin;
- derives the sampler's finger geometry (opening at ctrl 0, pad length, width, thickness, the palm
  behind the pads) from the compiled model's pad geoms;
- hands the MJCF's own solver options (cone, impratio, noslip), which MjSpec attach does not copy, to
  the scene through `configure_options`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import mujoco
import numpy as np

from graspstudio.core.errors import GripperError, one_line
from graspstudio.core.grippers.base import (
    CTRL_CLOSED,
    FINGER_ACTUATOR,
    G_REF,
    GRIPPER_CONAFFINITY,
    GRIPPER_CONTYPE,
    FingerGeometry,
    Gripper,
)
from graspstudio.core.geometry.transforms import Pose, matrix_to_quat

# Every name of the MJCF gets this prefix in the scene (so none can clash with the scene's own names),
# except the finger actuator, renamed to `finger_actuator`.
HAND_PREFIX = "hand/"
_CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
# How long the empty hand is held at a control value before it is measured (the scene settles for 1 s too).
_SETTLE_S = 1.0
_TIMESTEP_S = 0.002


@dataclass(frozen=True)
class SolverOptions:
    """Scene solver options a gripper needs; None leaves the scene's (the physics config's) value.

    `cone` is a requirement; `impratio` and `noslip_iterations` are minimums (a config asking for more wins).
    """

    cone: str | None = None
    """elliptic | pyramidal."""
    impratio: float | None = None
    noslip_iterations: int | None = None

    def merged(self, other: "SolverOptions") -> "SolverOptions":
        """These options with `other`'s set fields on top."""
        return SolverOptions(**{
            f.name: getattr(other, f.name) if getattr(other, f.name) is not None else getattr(self, f.name)
            for f in dataclasses.fields(self)
        })

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Set these options on a scene spec (requirements set, minimums raised)."""
        if self.cone is not None:
            spec.option.cone = _CONES[self.cone]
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
    source: str = "mjcf"
    """Where it came from, for listings: "mjcf" (a user's file) or "menagerie"."""
    described_in: Path | None = None
    """The description file (a gripper .toml), if any: problems are reported against it."""

    @property
    def gripper_name(self) -> str:
        """The name, or the MJCF's stem."""
        return self.name or Path(self.mjcf).stem


@dataclass(frozen=True)
class Calibration:
    """What closing and opening the empty hand in simulation showed (the base body's frame)."""

    base_T_gref: np.ndarray
    """4x4 pose of g_ref (the TCP) in the base body."""
    world_T_base: np.ndarray
    """4x4 pose of the base body in the MJCF's own world frame (where its top-level body is attached)."""
    finger_geometry: FingerGeometry
    closed_gap_m: float
    """Distance between the pads' inner faces when closed empty (negative: they pass through each other)."""


class MjcfGripper(Gripper):
    """A gripper MJCF adapted to the standard form (see the module docstring)."""

    def __init__(self, description: MjcfGripperDescription) -> None:
        self.description = description
        self.name = description.gripper_name
        # Parse and check now, so a bad description fails with a clear message before any scene is built.
        with _reported_at(description):
            spec, self._pad_names = self._prepared_child()
            self.finger_bodies = self._finger_bodies(spec)
            self._options = _own_options(self._raw_child()).merged(description.options)

    # ------------------------------------------------------------------ public
    @property
    def finger_geometry(self) -> FingerGeometry:
        """Finger boxes derived from the compiled pad geoms (see `Calibration`)."""
        return self.calibration.finger_geometry

    @property
    def options(self) -> SolverOptions:
        """The solver options this gripper sets on a scene."""
        return self._options

    @functools.cached_property
    def calibration(self) -> Calibration:
        """Close and open the empty hand in simulation and measure the pads (done once per instance)."""
        with _reported_at(self.description):
            return _calibrate(self)

    def configure_options(self, spec: mujoco.MjSpec) -> None:
        """The MJCF's own solver options plus the description's (attach does not copy them)."""
        self._options.apply(spec)

    # ------------------------------------------------------------------ standard form
    def _add_hand(self, spec: mujoco.MjSpec, mount: mujoco.MjsBody) -> None:
        calibration = self.calibration
        child, _ = self._prepared_child()
        # The MJCF's world frame, placed in the mount so that g_ref lands on the mount's origin (the
        # mount is the standard gripper frame): mount_T_world = gref_T_base · base_T_world.
        mount_T_world = np.linalg.inv(calibration.base_T_gref) @ np.linalg.inv(calibration.world_T_base)
        frame = mount.add_frame(pos=list(mount_T_world[:3, 3]), quat=list(matrix_to_quat(mount_T_world[:3, :3])))
        frame.attach_body(child.worldbody.first_body(), HAND_PREFIX, "")
        spec.actuator(HAND_PREFIX + FINGER_ACTUATOR).name = FINGER_ACTUATOR
        base = spec.body(HAND_PREFIX + self.description.base_body)
        gref_pose = Pose.from_matrix(calibration.base_T_gref)
        base.add_body(name=G_REF, pos=list(gref_pose.pos), quat=list(gref_pose.quat))

    # ------------------------------------------------------------------ loading
    def _raw_child(self) -> mujoco.MjSpec:
        path = Path(self.description.mjcf)
        if not path.is_file():
            where = f" {path}" if self.description.described_in is not None else ""
            raise GripperError(f"gripper MJCF{where} not found", path=path)
        try:
            return mujoco.MjSpec.from_file(str(path))
        except Exception as exc:  # MuJoCo reports parse errors as ValueError with several lines
            raise GripperError(f"{path.name} is not a usable MJCF ({one_line(exc)})", path=path) from None

    def _prepared_child(self) -> tuple[mujoco.MjSpec, dict[str, list[str]]]:
        """The MJCF as a spec, validated and edited into the standard form's pieces (not yet attached),
        and the names of the pad geoms per side ("right", "left")."""
        d = self.description
        path = Path(d.mjcf)
        child = self._raw_child()
        if child.body(d.base_body) is None:
            raise GripperError(f"base body {d.base_body!r} not found in {path.name} (bodies: {_names(child.bodies)})", path=path)
        _check_base_is_fixed(child, d.base_body, path)
        tops = _top_level_bodies(child)
        if len(tops) != 1:
            raise GripperError(f"{path.name} must have exactly one top-level body, has {len(tops)}", path=path)
        for key in list(child.keys):
            child.delete(key)  # keyframes of the hand alone do not fit the scene's qpos
        _remap_actuator(child, d, path)
        selected = {side: _select_pads(child, entries, side, path) for side, entries in (("right", d.right_pads), ("left", d.left_pads))}
        pad_names: dict[str, list[str]] = {}
        for side, pads in selected.items():
            _name_pads(child, pads, side)
            for geom in pads:
                _apply_pad_contact(geom, d.pad_contact)
            pad_names[side] = [g.name for g in pads]
        if set(pad_names["right"]) & set(pad_names["left"]):
            raise GripperError("the same geom is named as a left and a right pad", path=path)
        for geom in child.geoms:
            if geom.contype or geom.conaffinity:
                geom.contype, geom.conaffinity = GRIPPER_CONTYPE, GRIPPER_CONAFFINITY
        _absolute_asset_paths(child)
        _reset_options(child)
        return child, pad_names

    def pad_geom_names(self, side: str, *, in_scene: bool = True) -> list[str]:
        """Names of the pad geoms of `side` ("right" or "left") in the scene (or in the MJCF alone)."""
        return [(HAND_PREFIX if in_scene else "") + name for name in self._pad_names[side]]

    def _finger_bodies(self, spec: mujoco.MjSpec) -> tuple[str, str]:
        d = self.description
        path = Path(d.mjcf)
        if d.finger_bodies is not None:
            for body in d.finger_bodies:
                if spec.body(body) is None:
                    raise GripperError(f"finger body {body!r} not found in {path.name} (bodies: {_names(spec.bodies)})", path=path)
            return (HAND_PREFIX + d.finger_bodies[0], HAND_PREFIX + d.finger_bodies[1])
        out = []
        for side, entries in (("right", d.right_pads), ("left", d.left_pads)):
            bodies = {g.parent.name for g in _select_pads(spec, entries, side, path)}
            if len(bodies) != 1:
                raise GripperError(
                    f"the {side} pads lie in several bodies ({', '.join(sorted(bodies))}); name finger_bodies", path=path
                )
            out.append(bodies.pop())
        if out[0] == out[1]:
            raise GripperError(f"left and right pads are in the same body {out[0]!r}", path=path)
        return (HAND_PREFIX + out[0], HAND_PREFIX + out[1])


# ---------------------------------------------------------------------- checks and edits of the child spec


@contextlib.contextmanager
def _reported_at(description: MjcfGripperDescription) -> Iterator[None]:
    """Problems found in the MJCF are reported against the description file, when there is one."""
    try:
        yield
    except GripperError as exc:
        if description.described_in is None:
            raise
        raise GripperError(exc.problem, path=description.described_in) from None




def _names(elements: Any, limit: int = 12) -> str:
    names = [e.name for e in elements if e.name]
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "") if names else "none named"


def _check_base_is_fixed(child: mujoco.MjSpec, base_name: str, path: Path) -> None:
    body = child.body(base_name)
    while body is not None and body.name != "world":
        if body.first_joint() is not None:
            raise GripperError(f"base body {base_name!r} must be fixed, but {body.name!r} has a joint", path=path)
        body = body.parent


def _top_level_bodies(child: mujoco.MjSpec) -> list[mujoco.MjsBody]:
    return [b for b in child.bodies if b.parent is not None and b.parent.name == "world" and b.name != "world"]


def _remap_actuator(child: mujoco.MjSpec, d: MjcfGripperDescription, path: Path) -> None:
    """Rename the finger actuator and map ctrl 0..255 (0 = open) onto ctrl_open..ctrl_closed."""
    actuator = child.actuator(d.actuator)
    if actuator is None:
        raise GripperError(f"actuator {d.actuator!r} not found in {path.name} (actuators: {_names(child.actuators)})", path=path)
    if child.actuator(FINGER_ACTUATOR) is not None and d.actuator != FINGER_ACTUATOR:
        raise GripperError(f"{path.name} already has an actuator named {FINGER_ACTUATOR!r}", path=path)
    if actuator.dyntype != mujoco.mjtDyn.mjDYN_NONE:
        raise GripperError(f"actuator {d.actuator!r} has activation dynamics; only direct (dyntype none) actuators can be remapped", path=path)
    if actuator.gaintype not in (mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtGain.mjGAIN_AFFINE) or actuator.biastype not in (
        mujoco.mjtBias.mjBIAS_NONE,
        mujoco.mjtBias.mjBIAS_AFFINE,
    ):
        raise GripperError(f"actuator {d.actuator!r} must have a fixed or affine gain and no or affine bias", path=path)
    if not math.isfinite(d.ctrl_open) or not math.isfinite(d.ctrl_closed) or d.ctrl_open == d.ctrl_closed:
        raise GripperError(f"ctrl_open and ctrl_closed must be two different numbers, got {d.ctrl_open} and {d.ctrl_closed}", path=path)
    low, high = (float(v) for v in actuator.ctrlrange)
    limited = actuator.ctrllimited == mujoco.mjtLimited.mjLIMITED_TRUE or (
        actuator.ctrllimited == mujoco.mjtLimited.mjLIMITED_AUTO and low < high
    )
    if limited:
        for label, value in (("ctrl_open", d.ctrl_open), ("ctrl_closed", d.ctrl_closed)):
            if not low - 1e-9 <= value <= high + 1e-9:
                raise GripperError(f"{label} = {value} is outside the ctrlrange [{low}, {high}] of actuator {d.actuator!r}", path=path)
    gain = np.array(actuator.gainprm, dtype=float)
    bias = np.array(actuator.biasprm, dtype=float)
    if actuator.biastype == mujoco.mjtBias.mjBIAS_NONE:
        bias[:] = 0.0
    if d.servo_kp is not None or d.servo_kv is not None:
        if actuator.gaintype != mujoco.mjtGain.mjGAIN_FIXED or actuator.biastype != mujoco.mjtBias.mjBIAS_AFFINE or bias[1] >= 0:
            raise GripperError("servo_kp/servo_kv need a position-servo actuator (fixed gain, affine bias with biasprm[1] < 0)", path=path)
        if d.servo_kp is not None:
            scale = float(d.servo_kp) / -bias[1]
            gain[0] *= scale
            bias[0:2] *= scale
        if d.servo_kv is not None:
            bias[2] = -float(d.servo_kv)
    # force = gain·ctrl_orig + bias with ctrl_orig = a + b·ctrl: gain' = b·gain, bias' = bias + a·gain.
    a, b = float(d.ctrl_open), (float(d.ctrl_closed) - float(d.ctrl_open)) / CTRL_CLOSED
    terms = 1 if actuator.gaintype == mujoco.mjtGain.mjGAIN_FIXED else 3
    bias[:terms] += a * gain[:terms]
    gain[:terms] *= b
    actuator.gainprm = gain.tolist()
    actuator.biasprm = bias.tolist()
    actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    actuator.ctrlrange = [0.0, CTRL_CLOSED]
    actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    actuator.inheritrange = 0.0
    if d.forcerange is not None:
        actuator.forcerange = [float(d.forcerange[0]), float(d.forcerange[1])]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    actuator.name = FINGER_ACTUATOR


def _select_pads(child: mujoco.MjSpec, entries: tuple[str, ...], side: str, path: Path) -> list[mujoco.MjsGeom]:
    if not entries:
        raise GripperError(f"no {side} pad geoms given", path=path)
    pads: list[mujoco.MjsGeom] = []
    for entry in entries:
        if "/" in entry:
            body_name, class_name = entry.split("/", 1)
            body = child.body(body_name)
            if body is None:
                raise GripperError(f"{side} pad {entry!r}: body {body_name!r} not found in {path.name} (bodies: {_names(child.bodies)})", path=path)
            found = [g for g in body.geoms if g.classname.name == class_name]
            if not found:
                classes = sorted({g.classname.name for g in body.geoms})
                raise GripperError(f"{side} pad {entry!r}: no geom of class {class_name!r} in body {body_name!r} (classes there: {', '.join(classes)})", path=path)
        else:
            geom = child.geom(entry)
            if geom is None:
                raise GripperError(
                    f"{side} pad geom {entry!r} not found in {path.name} (geoms: {_names(child.geoms)}; "
                    f"an unnamed geom can be given as BODY/CLASS)", path=path,
                )
            found = [geom]
        for geom in found:
            if not (geom.contype or geom.conaffinity):
                raise GripperError(f"{side} pad {entry!r} is a visual geom (contype = conaffinity = 0); name collision geoms", path=path)
        pads.extend(g for g in found if all(g is not p for p in pads))
    return pads


def _name_pads(child: mujoco.MjSpec, pads: list[mujoco.MjsGeom], side: str) -> None:
    """Give unnamed pad geoms names (`right_pad_geom_0`, ...) so the compiled model can find them."""
    for index, geom in enumerate(pads):
        if not geom.name:
            name = f"{side}_pad_geom_{index}"
            while child.geom(name) is not None:
                name += "_"
            geom.name = name


def _apply_pad_contact(geom: mujoco.MjsGeom, contact: PadContact) -> None:
    if contact.friction is not None:
        geom.friction = list(contact.friction)
    if contact.priority is not None:
        geom.priority = int(contact.priority)
    if contact.condim is not None:
        geom.condim = int(contact.condim)
    if contact.solref is not None:
        geom.solref = list(contact.solref)
    if contact.solimp is not None:
        geom.solimp = list(contact.solimp)


def _absolute_asset_paths(child: mujoco.MjSpec) -> None:
    """Mesh and texture files as absolute paths: after attach the child's meshdir no longer applies."""
    base = Path(child.modelfiledir or ".")
    for elements, subdir in ((child.meshes, child.meshdir), (child.textures, child.texturedir)):
        for element in elements:
            if element.file and not os.path.isabs(element.file):
                element.file = str((base / (subdir or "") / element.file).resolve())


def _own_options(child: mujoco.MjSpec) -> SolverOptions:
    """The MJCF's <option> cone/impratio/noslip_iterations where they differ from MuJoCo's defaults."""
    default = mujoco.MjSpec().option
    option = child.option
    cone = None
    if option.cone != default.cone:
        cone = "elliptic" if option.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else "pyramidal"
    return SolverOptions(
        cone=cone,
        impratio=float(option.impratio) if option.impratio != default.impratio else None,
        noslip_iterations=int(option.noslip_iterations) if option.noslip_iterations != default.noslip_iterations else None,
    )


def _reset_options(child: mujoco.MjSpec) -> None:
    """MuJoCo's default options on the child, so attaching it raises no option-conflict warning."""
    default = mujoco.MjSpec().option
    for name in dir(default):
        if name.startswith("_"):
            continue
        value = getattr(default, name)
        if callable(value):
            continue
        try:
            setattr(child.option, name, value)
        except (AttributeError, TypeError):
            pass


# ---------------------------------------------------------------------- calibration in simulation


def _calibrate(gripper: MjcfGripper) -> Calibration:
    d = gripper.description
    path = Path(d.mjcf)
    child, _ = gripper._prepared_child()
    gripper._options.apply(child)
    child.option.timestep = _TIMESTEP_S
    child.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    child.option.gravity = [0.0, 0.0, 0.0]  # in the scene the hand is gravity-compensated
    try:
        model = child.compile()
    except Exception as exc:
        raise GripperError(f"{path.name} does not compile ({one_line(exc)})", path=path) from None
    data = mujoco.MjData(model)
    actuator = model.actuator(FINGER_ACTUATOR).id
    base = model.body(d.base_body).id
    pads = {side: [model.geom(n).id for n in gripper.pad_geom_names(side, in_scene=False)] for side in ("right", "left")}
    nonpad = [
        g for g in range(model.ngeom)
        if (model.geom_contype[g] or model.geom_conaffinity[g]) and g not in pads["right"] + pads["left"]
    ]

    def settle(ctrl: float) -> None:
        mujoco.mj_resetData(model, data)
        data.ctrl[actuator] = ctrl
        mujoco.mj_step(model, data, nstep=int(round(_SETTLE_S / model.opt.timestep)))
        if not np.isfinite(data.qpos).all() or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise GripperError(f"the empty hand is numerically unstable when held at ctrl {ctrl:g}", path=path)

    mujoco.mj_kinematics(model, data)
    world_T_base = _body_pose(data, base)

    settle(0.0)
    open_boxes = {side: [_box_in(data, model, g, world_T_base) for g in ids] for side, ids in pads.items()}
    open_rest = [_box_in(data, model, g, world_T_base) for g in nonpad]
    settle(CTRL_CLOSED)
    closed_boxes = {side: [_box_in(data, model, g, world_T_base) for g in ids] for side, ids in pads.items()}

    # Axes from the open hand, where the pads stand well apart: +x towards the right pads, +z from the
    # base origin towards the pads.
    centre = {side: np.mean([b.centre for b in boxes], axis=0) for side, boxes in open_boxes.items()}
    x_axis = centre["right"] - centre["left"]
    if np.linalg.norm(x_axis) < 1e-6:
        raise GripperError("the left and right pads do not move apart at ctrl_open; check ctrl_open/ctrl_closed", path=path)
    x_axis /= np.linalg.norm(x_axis)
    towards = 0.5 * (centre["right"] + centre["left"])
    z_axis = towards - (towards @ x_axis) * x_axis
    if np.linalg.norm(z_axis) < 1e-6:
        raise GripperError(f"the pads lie level with the base body {d.base_body!r}; cannot tell the approach direction", path=path)
    z_axis /= np.linalg.norm(z_axis)
    y_axis = np.cross(z_axis, x_axis)
    rotation = np.column_stack([x_axis, y_axis, z_axis])

    # TCP: midpoint of the two fingertips, each the middle of the pad's inner-face edge at the tip end.
    tips = {side: _fingertip(boxes, rotation, inward=-1.0 if side == "right" else 1.0) for side, boxes in closed_boxes.items()}
    tcp = 0.5 * (tips["right"] + tips["left"])
    base_T_gref = np.eye(4)
    base_T_gref[:3, :3] = rotation
    base_T_gref[:3, 3] = tcp

    def in_gref(boxes: list["_Box"]) -> np.ndarray:
        corners = np.concatenate([b.corners for b in boxes])
        return (corners - tcp) @ rotation

    open_r, open_l = in_gref(open_boxes["right"]), in_gref(open_boxes["left"])
    closed_r, closed_l = in_gref(closed_boxes["right"]), in_gref(closed_boxes["left"])
    opening = float(open_r[:, 0].min() - open_l[:, 0].max())
    if opening <= 0.0:
        raise GripperError(f"the pads do not open at ctrl_open (opening {opening * 1e3:.1f} mm); check ctrl_open/ctrl_closed", path=path)
    thickness = float(max(_extent_along(b, rotation[:, 0]) for b in closed_boxes["right"] + closed_boxes["left"]))
    width = float(np.mean([np.ptp(c[:, 1]) for c in (closed_r, closed_l)]))
    length = float(np.mean([c[:, 2].max() - c[:, 2].min() for c in (closed_r, closed_l)]))
    # The palm: every other collision geom behind the pads (the open hand, its widest).
    palm_width, palm_depth, palm_breadth = opening + 2.0 * thickness, 0.02, width
    if open_rest:
        rest = np.concatenate([(b.corners - tcp) @ rotation for b in open_rest])
        behind = rest[rest[:, 2] < -length + 1e-9]
        if len(behind):
            palm_width = max(palm_width, float(2.0 * np.abs(behind[:, 0]).max()))
            palm_breadth = max(palm_breadth, float(2.0 * np.abs(behind[:, 1]).max()))
            palm_depth = float(-length - behind[:, 2].min())
    geometry = FingerGeometry(
        max_opening_m=opening,
        finger_length_m=length,
        finger_width_m=width,
        finger_thickness_m=thickness,
        palm_width_m=palm_width,
        palm_depth_m=max(palm_depth, 1e-3),
        palm_breadth_m=palm_breadth,
    )
    return Calibration(
        base_T_gref=base_T_gref,
        world_T_base=world_T_base,
        finger_geometry=geometry,
        closed_gap_m=float(closed_r[:, 0].min() - closed_l[:, 0].max()),
    )


@dataclass(frozen=True)
class _Box:
    """A geom's local bounding box (exact for boxes) in the base frame: centre, axes (columns), half sizes."""

    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray

    @property
    def corners(self) -> np.ndarray:
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        return self.centre + (signs * self.half) @ self.axes.T


def _body_pose(data: mujoco.MjData, body: int) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = data.xmat[body].reshape(3, 3)
    out[:3, 3] = data.xpos[body]
    return out


def _box_in(data: mujoco.MjData, model: mujoco.MjModel, geom: int, world_T_frame: np.ndarray) -> _Box:
    rotation = data.geom_xmat[geom].reshape(3, 3)
    aabb = model.geom_aabb[geom]
    centre_world = data.geom_xpos[geom] + rotation @ aabb[:3]
    frame_R = world_T_frame[:3, :3]
    return _Box(
        centre=frame_R.T @ (centre_world - world_T_frame[:3, 3]),
        axes=frame_R.T @ rotation,
        half=np.array(aabb[3:], dtype=float),
    )


def _extent_along(box: _Box, axis: np.ndarray) -> float:
    """The box's own size along its axis most aligned with `axis` (a tilted pad keeps its thickness)."""
    k = int(np.argmax(np.abs(box.axes.T @ axis)))
    return float(2.0 * box.half[k])


def _fingertip(boxes: list[_Box], rotation: np.ndarray, *, inward: float) -> np.ndarray:
    """Middle of the inner-face edge at the tip end of the pad box reaching furthest along approach.

    `inward` is the sign of the closing-axis direction that points from this pad towards the other.
    """
    x_axis, z_axis = rotation[:, 0], rotation[:, 2]
    best, best_z = None, -np.inf
    for box in boxes:
        # The box axis most along the closing axis is its thickness; the one most along approach its length.
        tx = int(np.argmax(np.abs(box.axes.T @ x_axis)))
        tz = int(np.argmax(np.abs(box.axes.T @ z_axis)))
        if tz == tx:
            tz = int(np.argsort(np.abs(box.axes.T @ z_axis))[-2])
        sx = np.sign(box.axes[:, tx] @ x_axis) * inward
        sz = np.sign(box.axes[:, tz] @ z_axis)
        point = box.centre + sx * box.half[tx] * box.axes[:, tx] + sz * box.half[tz] * box.axes[:, tz]
        if point @ z_axis > best_z + 1e-9:
            best, best_z = point, float(point @ z_axis)
    assert best is not None
    return best


# ---------------------------------------------------------------------- the TOML description file

_TOML_REQUIRED = ("mjcf", "actuator", "ctrl_open", "ctrl_closed", "left_pads", "right_pads", "base_body")
_TOML_OPTIONAL = ("finger_bodies", "forcerange", "servo_kp", "servo_kv", "options", "pad_contact")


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
        [options]                     # optional: cone, impratio, noslip_iterations
        noslip_iterations = 2
        [pad_contact]                 # optional: friction, priority, condim, solref, solimp
        friction = [1.0, 0.005, 0.0001]
    """
    path = Path(path)
    missing = [k for k in _TOML_REQUIRED if k not in data]
    if missing:
        raise GripperError(f"missing key(s) {', '.join(missing)} (type = \"mjcf\" needs {', '.join(_TOML_REQUIRED)})", path=path)
    unknown = sorted(set(data) - set(_TOML_REQUIRED) - set(_TOML_OPTIONAL))
    if unknown:
        raise GripperError(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(_TOML_REQUIRED + _TOML_OPTIONAL)})", path=path)

    def text(key: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise GripperError(f"{key} must be a non-empty string, got {value!r}", path=path)
        return value

    def number(key: str, value: Any) -> float:
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise GripperError(f"{key} must be a number, got {value!r}", path=path)
        return float(value)

    def integer(key: str, value: Any) -> int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise GripperError(f"{key} must be an integer, got {value!r}", path=path)
        return value

    def strings(key: str, value: Any, count: int | None = None) -> tuple[str, ...]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
            raise GripperError(f"{key} must be a list of names, got {value!r}", path=path)
        if count is not None and len(value) != count:
            raise GripperError(f"{key} must list {count} names, got {len(value)}", path=path)
        return tuple(value)

    def numbers(key: str, value: Any, count: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != count:
            raise GripperError(f"{key} must be a list of {count} numbers, got {value!r}", path=path)
        return tuple(number(key, v) for v in value)

    def table(key: str, fields: dict[str, Callable[[str, Any], Any]]) -> dict[str, Any]:
        raw = data.get(key, {})
        if not isinstance(raw, dict):
            raise GripperError(f"[{key}] must be a table", path=path)
        bad = sorted(set(raw) - set(fields))
        if bad:
            raise GripperError(f"unknown key(s) {', '.join(f'{key}.{b}' for b in bad)} (known: {', '.join(fields)})", path=path)
        return {k: fields[k](f"{key}.{k}", v) for k, v in raw.items()}

    def cone(key: str, value: Any) -> str:
        if value not in _CONES:
            raise GripperError(f"{key} must be one of {', '.join(_CONES)}, got {value!r}", path=path)
        return value

    options = table("options", {"cone": cone, "impratio": number, "noslip_iterations": integer})
    pad_contact = table("pad_contact", {
        "friction": lambda k, v: numbers(k, v, 3),
        "priority": integer,
        "condim": integer,
        "solref": lambda k, v: numbers(k, v, 2),
        "solimp": lambda k, v: numbers(k, v, 5),
    })
    mjcf = Path(text("mjcf", data["mjcf"]))
    if not mjcf.is_absolute():
        mjcf = path.parent / mjcf
    description = MjcfGripperDescription(
        mjcf=mjcf,
        name=name,
        actuator=text("actuator", data["actuator"]),
        ctrl_open=number("ctrl_open", data["ctrl_open"]),
        ctrl_closed=number("ctrl_closed", data["ctrl_closed"]),
        left_pads=strings("left_pads", data["left_pads"]),
        right_pads=strings("right_pads", data["right_pads"]),
        base_body=text("base_body", data["base_body"]),
        finger_bodies=strings("finger_bodies", data["finger_bodies"], 2) if "finger_bodies" in data else None,  # type: ignore[arg-type]
        forcerange=numbers("forcerange", data["forcerange"], 2) if "forcerange" in data else None,  # type: ignore[arg-type]
        servo_kp=number("servo_kp", data["servo_kp"]) if "servo_kp" in data else None,
        servo_kv=number("servo_kv", data["servo_kv"]) if "servo_kv" in data else None,
        options=SolverOptions(**options),
        pad_contact=PadContact(**pad_contact),
        source="mjcf",
        described_in=path,
    )
    return description


__all__ = ["Calibration", "MjcfGripper", "MjcfGripperDescription", "PadContact", "SolverOptions", "description_from_toml"]
