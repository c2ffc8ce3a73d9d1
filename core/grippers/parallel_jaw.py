"""The parametric parallel-jaw gripper: two box fingers on slide joints, like an industrial slide gripper."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import mujoco

from graspstudio.core.checks import Checked, bounded
from graspstudio.core.grippers.base import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    CTRL_CLOSED,
    FINGER_ACTUATOR,
    G_REF,
    GRIPPER_CONAFFINITY,
    GRIPPER_CONTYPE,
    FingerGeometry,
    Gripper,
)


@dataclass(frozen=True)
class ParallelJawParams(Checked):
    """Dimensions and drive of the parametric gripper (SI units)."""

    SECTION: ClassVar[str] = "gripper"

    max_opening_m: float = bounded(0.085, gt=0.0, le=0.5)
    finger_length_m: float = bounded(0.045, gt=0.0, le=0.5)
    """Along the approach axis."""
    finger_width_m: float = bounded(0.020, gt=0.0, le=0.5)
    """Along y, across the closing axis."""
    finger_thickness_m: float = bounded(0.008, gt=0.0, le=0.1)
    """Along the closing axis."""
    palm_thickness_m: float = bounded(0.020, gt=0.0, le=0.5)
    """Palm extent along the approach axis, behind the fingers."""
    palm_width_m: float = bounded(0.0, ge=0.0, le=1.0)
    """Palm extent along x; 0 means max opening + two finger thicknesses."""
    grip_force_n: float = bounded(20.0, gt=0.0, le=10000.0)
    """Squeeze force of each finger on the object (actuator force limit)."""
    pad_friction: float = bounded(1.0, gt=0.0, le=10.0)
    finger_mass_kg: float = bounded(0.03, ge=0.001, le=100.0)
    """At least a gram: lighter fingers have inertias MuJoCo cannot step (below its mjMINVAL)."""
    palm_mass_kg: float = bounded(0.4, ge=0.001, le=100.0)
    servo_kp_n_m: float = bounded(2000.0, ge=1.0, le=1e7)
    """Stiffness of the finger position servo; the force saturates at grip_force_n."""
    servo_kv_n_s_m: float = bounded(40.0, ge=0.0, le=1e6)


class ParallelJawGripper(Gripper):
    """Parametric parallel-jaw gripper built with MjSpec (the embedded default, works offline)."""

    finger_bodies = ("right_finger", "left_finger")

    def __init__(self, params: ParallelJawParams | None = None, *, name: str = "parallel_jaw") -> None:
        self.params = params or ParallelJawParams()
        self.name = name

    @property
    def finger_geometry(self) -> FingerGeometry:
        """Finger boxes straight from the parameters."""
        p = self.params
        return FingerGeometry(
            max_opening_m=p.max_opening_m,
            finger_length_m=p.finger_length_m,
            finger_width_m=p.finger_width_m,
            finger_thickness_m=p.finger_thickness_m,
            palm_width_m=self._palm_width(),
            palm_depth_m=p.palm_thickness_m,
            palm_breadth_m=self._palm_breadth(),
            pad_friction=p.pad_friction,
        )

    def pad_geom_names(self, side: str, *, in_scene: bool = True) -> list[str]:
        """The one box pad of each finger."""
        return [f"{side}_pad"]

    def _palm_width(self) -> float:
        p = self.params
        return p.palm_width_m or p.max_opening_m + 2.0 * p.finger_thickness_m

    def _palm_breadth(self) -> float:
        return self.params.finger_width_m + 0.01

    def _add_hand(self, spec: mujoco.MjSpec, mount: mujoco.MjsBody) -> None:
        p = self.params
        half_open = 0.5 * p.max_opening_m
        palm = mount.add_body(name="palm", pos=[0.0, 0.0, -p.finger_length_m - 0.5 * p.palm_thickness_m])
        palm.add_geom(
            name="palm",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * self._palm_width(), 0.5 * self._palm_breadth(), 0.5 * p.palm_thickness_m],
            mass=p.palm_mass_kg,
            rgba=[0.25, 0.27, 0.30, 1.0],
            contype=GRIPPER_CONTYPE,
            conaffinity=GRIPPER_CONAFFINITY,
        )
        mount.add_body(name=G_REF)
        # Finger joint q: inward travel from fully open (0) to touching at the centre (half_open).
        for side, sign in (("right", 1.0), ("left", -1.0)):
            finger = mount.add_body(name=f"{side}_finger", pos=[sign * half_open, 0.0, 0.0])
            finger.add_joint(
                name=f"{side}_finger_joint",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[-sign, 0.0, 0.0],
                range=[0.0, half_open],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                damping=1.0,
                armature=0.01,
            )
            finger.add_geom(
                name=f"{side}_pad",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[sign * 0.5 * p.finger_thickness_m, 0.0, -0.5 * p.finger_length_m],
                size=[0.5 * p.finger_thickness_m, 0.5 * p.finger_width_m, 0.5 * p.finger_length_m],
                mass=p.finger_mass_kg,
                friction=[p.pad_friction, 0.005, 0.0001],
                condim=3,
                solref=list(CONTACT_SOLREF),
                solimp=list(CONTACT_SOLIMP),
                rgba=[0.75, 0.55, 0.20, 1.0],
                contype=GRIPPER_CONTYPE,
                conaffinity=GRIPPER_CONAFFINITY,
            )
            finger.add_site(name=f"{side}_fingertip", pos=[0.0, 0.0, 0.0], size=[0.002, 0.002, 0.002])
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT,
            name1="right_finger_joint",
            name2="left_finger_joint",
            solref=[0.005, 1.0],
        )
        # Tendon = total closure q_right + q_left (0 open .. max_opening closed).
        closure = spec.add_tendon(name="closure")
        closure.wrap_joint("right_finger_joint", 1.0)
        closure.wrap_joint("left_finger_joint", 1.0)
        actuator = spec.add_actuator(
            name=FINGER_ACTUATOR,
            trntype=mujoco.mjtTrn.mjTRN_TENDON,
            target="closure",
            ctrlrange=[0.0, CTRL_CLOSED],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-p.grip_force_n, p.grip_force_n],
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        gain = p.servo_kp_n_m * p.max_opening_m / CTRL_CLOSED
        actuator.gainprm[0] = gain
        actuator.biasprm[0:3] = [0.0, -p.servo_kp_n_m, -p.servo_kv_n_s_m]
