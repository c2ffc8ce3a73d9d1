"""Calibration of an MJCF gripper in simulation: close and open the empty hand and measure its pads.

The TCP, `g_ref`, is the point where the pads' fingertips meet when closed, with +x along the line
between the pads and +z from the base towards the pads; the sampler's finger geometry (opening at
ctrl 0, pad length, width, thickness, the palm behind the pads) comes from the compiled pad geoms.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from graspstudio.core.errors import GripperError, one_line
from graspstudio.core.grippers.base import CTRL_CLOSED, FINGER_ACTUATOR, FingerGeometry
from graspstudio.core.grippers.mjcf_description import MjcfGripperDescription

# How long the empty hand is held at a control value before it is measured (the scene settles for 1 s too).
_SETTLE_S = 1.0
_TIMESTEP_S = 0.002


@dataclass(frozen=True)
class Calibration:
    """What closing and opening the empty hand in simulation showed (the base body's frame)."""

    base_T_gref: np.ndarray
    """4x4 pose of g_ref (the TCP) in the base body."""
    world_T_base: np.ndarray
    """4x4 pose of the base body in the MJCF's own world frame (where its top-level body is attached)."""
    finger_geometry: FingerGeometry


def calibrate(child: mujoco.MjSpec, d: MjcfGripperDescription, pad_names: dict[str, list[str]]) -> Calibration:
    """Close and open the empty hand in simulation and measure the pads: g_ref and the finger geometry.

    `child` is the adapted MJCF alone (MjcfGripper's standard-form edits and solver options applied; it
    is changed here), `pad_names` its pad geoms per side ("right", "left")."""
    path = Path(d.mjcf)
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
    pads = {side: [model.geom(n).id for n in pad_names[side]] for side in ("right", "left")}
    nonpad = [
        g
        for g in range(model.ngeom)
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
        raise GripperError(
            "the left and right pads do not move apart at ctrl_open; check ctrl_open/ctrl_closed", path=path
        )
    x_axis /= np.linalg.norm(x_axis)
    towards = 0.5 * (centre["right"] + centre["left"])
    z_axis = towards - (towards @ x_axis) * x_axis
    if np.linalg.norm(z_axis) < 1e-6:
        raise GripperError(
            f"the pads lie level with the base body {d.base_body!r}; cannot tell the approach direction", path=path
        )
    z_axis /= np.linalg.norm(z_axis)
    y_axis = np.cross(z_axis, x_axis)
    rotation = np.column_stack([x_axis, y_axis, z_axis])

    # TCP: midpoint of the two fingertips, each the middle of the pad's inner-face edge at the tip end.
    tips = {
        side: fingertip(boxes, rotation, inward=-1.0 if side == "right" else 1.0)
        for side, boxes in closed_boxes.items()
    }
    tcp = 0.5 * (tips["right"] + tips["left"])
    base_T_gref = np.eye(4)
    base_T_gref[:3, :3] = rotation
    base_T_gref[:3, 3] = tcp

    def in_gref(boxes: list[PadBox]) -> np.ndarray:
        corners = np.concatenate([b.corners for b in boxes])
        return (corners - tcp) @ rotation

    open_r, open_l = in_gref(open_boxes["right"]), in_gref(open_boxes["left"])
    closed_r, closed_l = in_gref(closed_boxes["right"]), in_gref(closed_boxes["left"])
    opening = float(open_r[:, 0].min() - open_l[:, 0].max())
    if opening <= 0.0:
        raise GripperError(
            f"the pads do not open at ctrl_open (opening {opening * 1e3:.1f} mm); check ctrl_open/ctrl_closed",
            path=path,
        )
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
    return Calibration(base_T_gref=base_T_gref, world_T_base=world_T_base, finger_geometry=geometry)


@dataclass(frozen=True)
class PadBox:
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


def _box_in(data: mujoco.MjData, model: mujoco.MjModel, geom: int, world_T_frame: np.ndarray) -> PadBox:
    rotation = data.geom_xmat[geom].reshape(3, 3)
    aabb = model.geom_aabb[geom]
    centre_world = data.geom_xpos[geom] + rotation @ aabb[:3]
    frame_R = world_T_frame[:3, :3]
    return PadBox(
        centre=frame_R.T @ (centre_world - world_T_frame[:3, 3]),
        axes=frame_R.T @ rotation,
        half=np.array(aabb[3:], dtype=float),
    )


def _extent_along(box: PadBox, axis: np.ndarray) -> float:
    """The box's own size along its axis most aligned with `axis` (a tilted pad keeps its thickness)."""
    k = int(np.argmax(np.abs(box.axes.T @ axis)))
    return float(2.0 * box.half[k])


def fingertip(boxes: list[PadBox], rotation: np.ndarray, *, inward: float) -> np.ndarray:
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
