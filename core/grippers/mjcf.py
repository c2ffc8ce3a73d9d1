"""Grippers from an MJCF file (a MuJoCo Menagerie model or a user's own), adapted to the standard form.

The adapter (docs/design.md §3, source 2 and 3) takes the MJCF plus a short description,
`MjcfGripperDescription` (mjcf_description.py): the finger actuator and its open/closed control values,
the finger pad geoms, the base body. It then

- remaps the actuator to `finger_actuator`, ctrl 0..255 with 0 = open whatever the original sense
  (ctrl_orig = ctrl_open + (ctrl_closed - ctrl_open) / 255 * ctrl, folded into gain and bias);
- makes every collision geom collide with the object only (the standard collision filter bits);
- closes the empty hand in simulation and measures where the pads' fingertips meet (calibration.py):
  that point is the TCP, `g_ref` (a child of the base body); the hand is attached under the mount so
  that `g_ref` is the mount's origin;
- derives the sampler's finger geometry from the compiled model's pad geoms (calibration.py);
- hands the MJCF's own solver options (cone, impratio, noslip), which MjSpec attach does not copy, to
  the scene through `configure_options`.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from pathlib import Path
from typing import Any, Iterator

import mujoco
import numpy as np

from graspstudio.core.errors import GripperError, one_line
from graspstudio.core.grippers.base import (
    CONES,
    CTRL_CLOSED,
    FINGER_ACTUATOR,
    G_REF,
    GRIPPER_CONAFFINITY,
    GRIPPER_CONTYPE,
    FingerGeometry,
    Gripper,
)
from graspstudio.core.grippers.calibration import Calibration, calibrate
from graspstudio.core.grippers.mjcf_description import MjcfGripperDescription, PadContact, SolverOptions
from graspstudio.core.grippers.subtree import extract_subtree
from graspstudio.core.transforms import Pose, matrix_to_quat

# Every name of the MJCF gets this prefix in the scene (so none can clash with the scene's own names),
# except the finger actuator, renamed to `finger_actuator`.
HAND_PREFIX = "hand/"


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
            child, pad_names = self._prepared_child()
            self._options.apply(child)
            return calibrate(child, self.description, pad_names)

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
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as exc:  # MuJoCo reports parse errors as ValueError with several lines
            raise GripperError(f"{path.name} is not a usable MJCF ({one_line(exc)})", path=path) from None
        if self.description.subtree is None:
            return spec
        return extract_subtree(spec, self.description.subtree, path)

    def _prepared_child(self) -> tuple[mujoco.MjSpec, dict[str, list[str]]]:
        """The MJCF as a spec, validated and edited into the standard form's pieces (not yet attached),
        and the names of the pad geoms per side ("right", "left")."""
        d = self.description
        path = Path(d.mjcf)
        child = self._raw_child()
        if child.body(d.base_body) is None:
            raise GripperError(
                f"base body {d.base_body!r} not found in {path.name} (bodies: {_names(child.bodies)})", path=path
            )
        _check_base_is_fixed(child, d.base_body, path)
        tops = _top_level_bodies(child)
        if len(tops) != 1:
            raise GripperError(f"{path.name} must have exactly one top-level body, has {len(tops)}", path=path)
        for key in list(child.keys):
            child.delete(key)  # keyframes of the hand alone do not fit the scene's qpos
        _remap_actuator(child, d, path)
        selected = {
            side: _select_pads(child, entries, side, path)
            for side, entries in (("right", d.right_pads), ("left", d.left_pads))
        }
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
                    raise GripperError(
                        f"finger body {body!r} not found in {path.name} (bodies: {_names(spec.bodies)})", path=path
                    )
            return (HAND_PREFIX + d.finger_bodies[0], HAND_PREFIX + d.finger_bodies[1])
        out = []
        for side, entries in (("right", d.right_pads), ("left", d.left_pads)):
            bodies = {g.parent.name for g in _select_pads(spec, entries, side, path)}
            if len(bodies) != 1:
                raise GripperError(
                    f"the {side} pads lie in several bodies ({', '.join(sorted(bodies))}); name finger_bodies",
                    path=path,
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
        raise GripperError(
            f"actuator {d.actuator!r} not found in {path.name} (actuators: {_names(child.actuators)})", path=path
        )
    if child.actuator(FINGER_ACTUATOR) is not None and d.actuator != FINGER_ACTUATOR:
        raise GripperError(f"{path.name} already has an actuator named {FINGER_ACTUATOR!r}", path=path)
    if actuator.dyntype != mujoco.mjtDyn.mjDYN_NONE:
        raise GripperError(
            f"actuator {d.actuator!r} has activation dynamics; only direct (dyntype none) actuators can be remapped",
            path=path,
        )
    if actuator.gaintype not in (
        mujoco.mjtGain.mjGAIN_FIXED,
        mujoco.mjtGain.mjGAIN_AFFINE,
    ) or actuator.biastype not in (
        mujoco.mjtBias.mjBIAS_NONE,
        mujoco.mjtBias.mjBIAS_AFFINE,
    ):
        raise GripperError(f"actuator {d.actuator!r} must have a fixed or affine gain and no or affine bias", path=path)
    if not math.isfinite(d.ctrl_open) or not math.isfinite(d.ctrl_closed) or d.ctrl_open == d.ctrl_closed:
        raise GripperError(
            f"ctrl_open and ctrl_closed must be two different numbers, got {d.ctrl_open} and {d.ctrl_closed}", path=path
        )
    low, high = (float(v) for v in actuator.ctrlrange)
    limited = actuator.ctrllimited == mujoco.mjtLimited.mjLIMITED_TRUE or (
        actuator.ctrllimited == mujoco.mjtLimited.mjLIMITED_AUTO and low < high
    )
    if limited:
        for label, value in (("ctrl_open", d.ctrl_open), ("ctrl_closed", d.ctrl_closed)):
            if not low - 1e-9 <= value <= high + 1e-9:
                raise GripperError(
                    f"{label} = {value} is outside the ctrlrange [{low}, {high}] of actuator {d.actuator!r}", path=path
                )
    gain = np.array(actuator.gainprm, dtype=float)
    bias = np.array(actuator.biasprm, dtype=float)
    if actuator.biastype == mujoco.mjtBias.mjBIAS_NONE:
        bias[:] = 0.0
    if d.servo_kp is not None or d.servo_kv is not None:
        if (
            actuator.gaintype != mujoco.mjtGain.mjGAIN_FIXED
            or actuator.biastype != mujoco.mjtBias.mjBIAS_AFFINE
            or bias[1] >= 0
        ):
            raise GripperError(
                "servo_kp/servo_kv need a position-servo actuator (fixed gain, affine bias with biasprm[1] < 0)",
                path=path,
            )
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
                raise GripperError(
                    f"{side} pad {entry!r}: body {body_name!r} not found in {path.name} (bodies: {_names(child.bodies)})",
                    path=path,
                )
            found = [g for g in body.geoms if g.classname.name == class_name]
            if not found:
                classes = sorted({g.classname.name for g in body.geoms})
                raise GripperError(
                    f"{side} pad {entry!r}: no geom of class {class_name!r} in body {body_name!r} (classes there: {', '.join(classes)})",
                    path=path,
                )
        else:
            geom = child.geom(entry)
            if geom is None:
                raise GripperError(
                    f"{side} pad geom {entry!r} not found in {path.name} (geoms: {_names(child.geoms)}; "
                    f"an unnamed geom can be given as BODY/CLASS)",
                    path=path,
                )
            found = [geom]
        for geom in found:
            if not (geom.contype or geom.conaffinity):
                raise GripperError(
                    f"{side} pad {entry!r} is a visual geom (contype = conaffinity = 0); name collision geoms",
                    path=path,
                )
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
        cone = next(name for name, value in CONES.items() if value == option.cone)
    return SolverOptions(
        cone=cone,
        impratio=float(option.impratio) if option.impratio != default.impratio else None,
        noslip_iterations=int(option.noslip_iterations)
        if option.noslip_iterations != default.noslip_iterations
        else None,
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
