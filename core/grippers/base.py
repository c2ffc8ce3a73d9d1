"""The standard gripper form (docs/design.md §3) and the small base class every gripper family implements.

A prepared gripper is an `MjSpec` whose world holds:

    lift (body, slide joint `lift_joint` along world +z, actuator `lift_actuator` 0..0.10 m)
      gripper_mount (approach = world -z: 180 degrees about world x)
        <the hand, in gripper coordinates>
          g_ref (body at the TCP: closed fingertips; +z approach, +x closing axis)

plus the actuator `finger_actuator` with ctrlrange 0..255, 0 = fully open, 255 = fully closed.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import mujoco

from graspstudio.core.transforms import Pose

G_REF = "g_ref"
FINGER_ACTUATOR = "finger_actuator"
LIFT_JOINT = "lift_joint"
LIFT_ACTUATOR = "lift_actuator"
LIFT_BODY = "lift"
MOUNT_BODY = "gripper_mount"
CTRL_OPEN = 0.0
CTRL_CLOSED = 255.0
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
"""MuJoCo's friction cones by name: `physics.cone` of the config and a gripper's `options.cone`."""
LIFT_RANGE_M = (0.0, 0.10)
LIFT_KP_N_PER_M = 20000.0
"""Stiffness of the lift's position servo."""

# Collision filter bits: the gripper collides with the object only, never with itself.
GRIPPER_CONTYPE, GRIPPER_CONAFFINITY = 1, 2
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 2, 1

# Gripper/object contacts: stiff and nearly hard (the Menagerie 2F-85 pad values); MuJoCo's soft
# defaults would let a 20 N squeeze sink the fingers centimetres into a light part.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)

# At rest the gripper frame is the world origin turned so that approach (+z) points down (world -z).
WORLD_T_GRIPPER_REST = Pose(pos=(0.0, 0.0, 0.0), quat=(0.0, 1.0, 0.0, 0.0))


@dataclass(frozen=True)
class FingerGeometry:
    """Finger boxes in the g_ref frame, what the sampler's collision model needs.

    Each finger is a box `finger_thickness_m` along x, `finger_width_m` along y, spanning
    z in [-finger_length_m, 0] (tips at z = 0). At opening w the inner faces are at x = ±w/2.
    Behind the fingers (z < -finger_length_m) lies the palm: `palm_width_m` along x, `palm_breadth_m`
    along y, `palm_depth_m` along the approach.
    """

    max_opening_m: float
    finger_length_m: float
    finger_width_m: float
    finger_thickness_m: float
    palm_width_m: float
    palm_depth_m: float = 0.02
    palm_breadth_m: float = 0.0
    """Palm extent along y; 0 means as broad as the fingers."""
    pad_friction: float = 1.0
    """Sliding friction coefficient of the pads (the sampler's friction cone uses the pad/object pair's)."""


class Gripper(abc.ABC):
    """A gripper family: builds the hand in gripper coordinates; the base class adds the standard parts."""

    name: str
    finger_bodies: tuple[str, str]
    """Names (in the prepared spec) of the two finger bodies; contacts on their subtrees count as finger contacts."""

    @property
    @abc.abstractmethod
    def finger_geometry(self) -> FingerGeometry:
        """Finger boxes for the sampler."""

    @abc.abstractmethod
    def _add_hand(self, spec: mujoco.MjSpec, mount: mujoco.MjsBody) -> None:
        """Add the hand under `mount` (gripper coordinates), with `g_ref` and `finger_actuator`."""

    def configure_options(self, spec: mujoco.MjSpec) -> None:
        """Solver options this gripper needs on the scene (attach does not copy a child's options)."""

    def pad_geom_names(self, side: str, *, in_scene: bool = True) -> list[str]:
        """Names of the pad geoms of `side` ("right" = finger_bodies[0], "left" = finger_bodies[1])."""
        return []

    def build_spec(self) -> mujoco.MjSpec:
        """The gripper in standard form, ready for an object to be added."""
        spec = mujoco.MjSpec()
        spec.modelname = self.name
        lift = spec.worldbody.add_body(name=LIFT_BODY)
        lift.add_joint(
            name=LIFT_JOINT,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, 0.0, 1.0],
            range=list(LIFT_RANGE_M),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=0.1,
        )
        # The lift body carries nearly no mass: the hand below dominates. A small inertia keeps it valid.
        lift.mass = 0.01
        lift.inertia = [1e-6, 1e-6, 1e-6]
        lift.explicitinertial = True
        mount = lift.add_body(name=MOUNT_BODY, pos=list(WORLD_T_GRIPPER_REST.pos), quat=list(WORLD_T_GRIPPER_REST.quat))
        self._add_hand(spec, mount)
        # Stiff position servo with critical damping, like the Stretch 3 lift in Menagerie.
        lift_actuator = spec.add_actuator(
            name=LIFT_ACTUATOR,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            target=LIFT_JOINT,
            ctrlrange=list(LIFT_RANGE_M),
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        lift_actuator.set_to_position(kp=LIFT_KP_N_PER_M, dampratio=1.0)
        # A robot arm holds the hand: its own weight must not pull on the lift servo.
        for body in lift.find_all(mujoco.mjtObj.mjOBJ_BODY):
            body.gravcomp = 1.0
        lift.gravcomp = 1.0
        self.configure_options(spec)
        return spec
