"""The trial scene: one gripper in standard form plus one free object, compiled once per (object, gripper).

Per candidate only `MjData` is reset and the object's free joint set (`place_object`); the model is
never recompiled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspstudio.core.config import Config, PhysicsConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers.base import (
    CONES,
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    CTRL_CLOSED,
    CTRL_OPEN,
    FINGER_ACTUATOR,
    G_REF,
    LIFT_ACTUATOR,
    LIFT_KP_N_PER_M,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    WORLD_T_GRIPPER_REST,
    Gripper,
)
from graspstudio.core.sim.contact import ObjectContact, check_contact_options, surface_samples_m
from graspstudio.core.sim.protocols import DEFAULT, TrialProtocol, protocol_of
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import DISTURB_AXES, DISTURB_DIRECTIONS

if TYPE_CHECKING:
    pass

OBJECT_BODY = "object"
OBJECT_JOINT = "object_joint"
FINGER_CONTACT = "finger_contact_"
OBJECT_COM = "object_com_in_g_ref"
OBJECT_QUAT = "object_quat_in_g_ref"
OBJECT_DEEPEST_CONTACT = "object_deepest_contact"
PUSH_SITE = "object_push"
PUSH_REFERENCE_SITE = "push_reference"
PUSH_ACTUATOR = "push_"
# Where the object waits while the empty gripper's open/closed joint values are measured.
PARKED_POS = (0.0, 0.0, 10.0)
_REDUCE_MINDIST = 1
"""A contact sensor's `reduce="mindist"`: the contacts with the smallest distance first."""
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(eq=False)
class Scene:
    """A compiled trial scene and the indices a trial needs."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    gripper: Gripper
    object: PreparedObject
    config: Config
    object_body: int
    object_qpos: slice
    g_ref_body: int
    finger_actuator: int
    lift_actuator: int
    geom_is_object: np.ndarray
    finger_contact_adr: tuple[int, int]
    """sensordata addresses of the two fingers' contact sensors (number of contacts with the object)."""
    object_pose_adr: int
    """sensordata address of the object's centre of mass in g_ref (3 values), then its orientation (wxyz)."""
    deepest_contact_adr: int
    """sensordata address of the smallest contact distance of the object (0 without contacts)."""
    gripper_qpos: np.ndarray
    """qpos indices of the gripper's own joints (everything but the object's free joint)."""
    qpos_open: np.ndarray
    qpos_closed: np.ndarray
    """Gripper joint values of the empty gripper settled at ctrl 0 and ctrl 255."""
    pad_geoms: tuple[np.ndarray, np.ndarray] = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    """Geom ids of each finger's pads (finger_bodies order), for the pad engagement rule."""
    contact: ObjectContact | None = None
    """The object geoms' contact parameters (core/sim/contact.py)."""
    surface_points_m: np.ndarray | None = None
    """Object-frame points on the mesh surface, about 1 mm apart (the pad engagement rule)."""
    protocol: TrialProtocol = DEFAULT
    """The protocol (trial.protocol) its trials are judged by (protocols.py)."""
    push_actuators: tuple[int, ...] = ()
    """Where the protocol ramps its pushes: the actuator of each push direction (DISTURB_DIRECTIONS order), a
    force at the object's centre of mass along that axis of g_ref whose size is its integrated control."""

    @property
    def object_weight_n(self) -> float:
        """m·g of the object."""
        return float(self.model.body_mass[self.object_body] * np.linalg.norm(self.model.opt.gravity))

    def new_data(self) -> mujoco.MjData:
        """Fresh MjData for this scene (one per thread or process)."""
        return mujoco.MjData(self.model)

    def place_object(self, data: mujoco.MjData, gripper_T_object: Pose, *, closed: bool) -> None:
        """Reset `data`: gripper open (or closed, for inner grasps), object at the candidate pose."""
        mujoco.mj_resetData(self.model, data)
        data.qpos[self.gripper_qpos] = self.qpos_closed if closed else self.qpos_open
        data.ctrl[self.finger_actuator] = CTRL_CLOSED if closed else CTRL_OPEN
        world_T_object = WORLD_T_GRIPPER_REST @ gripper_T_object
        data.qpos[self.object_qpos] = np.concatenate([world_T_object.pos, world_T_object.quat])
        mujoco.mj_forward(self.model, data)

    def gripper_T_object(self, data: mujoco.MjData) -> Pose:
        """Current pose of the object in the g_ref frame (from the last kinematics pass)."""
        return Pose.from_matrix(self.gripper_T_object_matrix(data))

    def gripper_T_object_matrix(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 pose of the object in g_ref (both bodies from the same kinematics pass)."""
        world_T_gripper = np.eye(4)
        world_T_gripper[:3, :3] = data.xmat[self.g_ref_body].reshape(3, 3)
        world_T_gripper[:3, 3] = data.xpos[self.g_ref_body]
        world_T_object = np.eye(4)
        world_T_object[:3, :3] = data.xmat[self.object_body].reshape(3, 3)
        world_T_object[:3, 3] = data.xpos[self.object_body]
        rot_t = world_T_gripper[:3, :3].T
        out = np.eye(4)
        out[:3, :3] = rot_t @ world_T_object[:3, :3]
        out[:3, 3] = rot_t @ (world_T_object[:3, 3] - world_T_gripper[:3, 3])
        return out

    def object_in_gripper(self, data: mujoco.MjData, com_out: np.ndarray, quat_out: np.ndarray) -> None:
        """Object centre of mass and orientation (wxyz) in g_ref, written in place (the trial's hot path)."""
        gripper, obj = self.g_ref_body, self.object_body
        offset = data.xipos[obj] - data.xpos[gripper]
        mujoco.mju_mulMatTVec3(com_out, data.xmat[gripper], offset)
        inverse = np.empty(4)
        mujoco.mju_negQuat(inverse, data.xquat[gripper])
        mujoco.mju_mulQuat(quat_out, inverse, data.xquat[obj])


def apply_physics_options(spec: mujoco.MjSpec, physics: PhysicsConfig, *, protocol: TrialProtocol = DEFAULT) -> None:
    """Solver options of the trial (timestep, integrator, cone, impratio, noslip); an unset impratio is
    the protocol's."""
    try:
        spec.option.integrator = _INTEGRATORS[physics.integrator]
        spec.option.cone = CONES[physics.cone]
    except KeyError as exc:
        raise ConfigError(f"physics: unknown value {exc.args[0]!r}") from None
    spec.option.timestep = physics.timestep_s
    spec.option.impratio = protocol.physics_impratio(physics)
    spec.option.noslip_iterations = physics.noslip_iterations
    spec.option.iterations = physics.solver_iterations


def add_object(spec: mujoco.MjSpec, obj: PreparedObject, contact: ObjectContact) -> mujoco.MjsBody:
    """Add the object as one free body: convex collision parts, one visual mesh, inertia from the mesh.

    Its collision geoms carry `contact` (the protocol's) and the pads' solref/solimp."""
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=list(PARKED_POS))
    body.add_freejoint(name=OBJECT_JOINT)
    body.mass = float(obj.mass_kg)
    body.ipos = [float(v) for v in obj.com_m]
    eigvals, eigvecs = np.linalg.eigh(np.asarray(obj.inertia_kg_m2))
    if np.linalg.det(eigvecs) < 0:
        eigvecs[:, 0] *= -1.0
    body.inertia = [float(max(v, 1e-12)) for v in eigvals]
    body.iquat = list(Pose.from_matrix(_rotation_to_matrix4(eigvecs)).quat)
    body.explicitinertial = True
    for index, (vertices, faces) in enumerate(obj.parts):
        spec.add_mesh(
            name=f"object_part_{index}",
            uservert=np.asarray(vertices, dtype=float).ravel().tolist(),
            userface=np.asarray(faces, dtype=np.int32).ravel().tolist(),
        )
        body.add_geom(
            name=f"object_collision_{index}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_part_{index}",
            friction=list(contact.friction),
            condim=contact.condim,
            priority=contact.priority,
            solref=list(CONTACT_SOLREF),
            solimp=list(CONTACT_SOLIMP),
            contype=OBJECT_CONTYPE,
            conaffinity=OBJECT_CONAFFINITY,
            group=3,
            rgba=[0.3, 0.6, 0.9, 0.5],
        )
    spec.add_mesh(
        name="object_visual",
        uservert=np.asarray(obj.mesh.vertices, dtype=float).ravel().tolist(),
        userface=np.asarray(obj.mesh.faces, dtype=np.int32).ravel().tolist(),
    )
    body.add_geom(
        name="object_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object_visual",
        contype=0,
        conaffinity=0,
        group=1,
        rgba=[0.35, 0.62, 0.86, 1.0],
    )
    return body


def add_finger_contact_sensors(spec: mujoco.MjSpec, gripper: Gripper) -> None:
    """One contact sensor per finger (its body subtree against the object): the trial reads two numbers
    per physics step instead of scanning the contact list in Python."""
    found = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
    for side, body_name in enumerate(gripper.finger_bodies):
        spec.add_sensor(
            name=f"{FINGER_CONTACT}{side}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_XBODY,  # XBODY: the body's whole subtree
            objname=body_name,
            reftype=mujoco.mjtObj.mjOBJ_BODY,
            refname=OBJECT_BODY,
            intprm=[found, 0, 1],
        )


def add_object_sensors(spec: mujoco.MjSpec) -> None:
    """The object's centre of mass and orientation in g_ref and its deepest contact, computed by MuJoCo in
    every step: the trial reads them after a tick with one call (sensordata.tolist) instead of a dozen."""
    frame = {"reftype": mujoco.mjtObj.mjOBJ_XBODY, "refname": G_REF}  # XBODY: the body frame, not the inertial
    spec.add_sensor(
        name=OBJECT_COM,
        type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        objname=OBJECT_BODY,
        **frame,
    )
    spec.add_sensor(
        name=OBJECT_QUAT,
        type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
        objtype=mujoco.mjtObj.mjOBJ_XBODY,
        objname=OBJECT_BODY,
        **frame,
    )
    dist = 1 << int(mujoco.mjtConDataField.mjCONDATA_DIST)
    spec.add_sensor(
        name=OBJECT_DEEPEST_CONTACT,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_BODY,  # the object against anything: every other geom is the gripper's
        objname=OBJECT_BODY,
        intprm=[dist, _REDUCE_MINDIST, 1],
    )


def _rotation_to_matrix4(rotation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    return out


def build_scene(obj: PreparedObject, gripper: Gripper, config: Config | None = None) -> Scene:
    """Compile gripper + object once and measure the empty gripper's open and closed joint values."""
    config = config or Config()
    protocol = protocol_of(config)
    spec = gripper.build_spec()
    apply_physics_options(spec, config.physics, protocol=protocol)
    gripper.configure_options(spec)  # again, after the config: what the gripper needs must survive it
    contact = protocol.object_contact(pad_mu=gripper_pad_friction(spec, gripper), object_mu=obj.friction)
    add_object(spec, obj, contact)
    if protocol.smooth_lift:
        smooth_lift(spec, tick_s=config.physics.timestep_s * config.trial.record_every_steps)
    add_finger_contact_sensors(spec, gripper)
    add_object_sensors(spec)
    if protocol.ramped_pushes:
        add_push_actuators(spec, obj)
    model = spec.compile()
    check_contact_options(model)
    object_body = model.body(OBJECT_BODY).id
    joint = model.joint(OBJECT_JOINT)
    qadr = int(joint.qposadr[0])
    gripper_qpos = np.array([i for i in range(model.nq) if not qadr <= i < qadr + 7], dtype=np.int64)
    scene = Scene(
        model=model,
        spec=spec,
        gripper=gripper,
        object=obj,
        config=config,
        object_body=object_body,
        object_qpos=slice(qadr, qadr + 7),
        g_ref_body=model.body(G_REF).id,
        finger_actuator=model.actuator(FINGER_ACTUATOR).id,
        lift_actuator=model.actuator(LIFT_ACTUATOR).id,
        geom_is_object=model.geom_bodyid == object_body,
        finger_contact_adr=tuple(int(model.sensor(f"{FINGER_CONTACT}{side}").adr[0]) for side in (0, 1)),
        object_pose_adr=int(model.sensor(OBJECT_COM).adr[0]),
        deepest_contact_adr=int(model.sensor(OBJECT_DEEPEST_CONTACT).adr[0]),
        gripper_qpos=gripper_qpos,
        qpos_open=np.zeros(len(gripper_qpos)),
        qpos_closed=np.zeros(len(gripper_qpos)),
        pad_geoms=tuple(
            np.array([model.geom(n).id for n in gripper.pad_geom_names(side)], dtype=np.int64)
            for side in ("right", "left")
        ),
        contact=contact,
        surface_points_m=surface_samples_m(obj.mesh),
        protocol=protocol,
    )
    if protocol.ramped_pushes:
        scene.push_actuators = aim_push_actuators(model)
    scene.qpos_open = settle_empty_gripper(scene, CTRL_OPEN)
    scene.qpos_closed = settle_empty_gripper(scene, CTRL_CLOSED)
    return scene


def add_push_actuators(spec: mujoco.MjSpec, obj: PreparedObject) -> None:
    """The ramped pushes' actuators (`aim_push_actuators` gives their directions once compiled): one per push
    direction, a force at the object's centre of mass whose size is its activation, which integrates its
    control (a push sets the control to the ramp's rate, so MuJoCo ramps the load in every step, with no
    Python per step). The force's direction is fixed in the world (a site of the world body is the reference),
    so the reaction does not load the gripper: the push is the inertial load of the arm accelerating."""
    spec.body(OBJECT_BODY).add_site(name=PUSH_SITE, pos=[float(v) for v in obj.com_m])
    spec.worldbody.add_site(name=PUSH_REFERENCE_SITE)
    for direction in DISTURB_DIRECTIONS:
        actuator = spec.add_actuator(
            name=f"{PUSH_ACTUATOR}{direction}",
            trntype=mujoco.mjtTrn.mjTRN_SITE,
            target=PUSH_SITE,
            refsite=PUSH_REFERENCE_SITE,
            dyntype=mujoco.mjtDyn.mjDYN_INTEGRATOR,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_NONE,
        )
        actuator.gainprm[0] = 1.0


def aim_push_actuators(model: mujoco.MjModel) -> tuple[int, ...]:
    """Point each push actuator along its axis of g_ref in the world (the gripper only ever translates) and
    return their ids in DISTURB_DIRECTIONS order."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    world_R_gripper = data.xmat[model.body(G_REF).id].reshape(3, 3)
    ids = []
    for direction, axis in zip(DISTURB_DIRECTIONS, DISTURB_AXES, strict=True):
        index = model.actuator(f"{PUSH_ACTUATOR}{direction}").id
        model.actuator_gear[index] = [*(world_R_gripper @ np.asarray(axis, dtype=float)), 0.0, 0.0, 0.0]
        ids.append(index)
    return tuple(ids)


def smooth_lift(spec: mujoco.MjSpec, *, tick_s: float) -> None:
    """Where the protocol asks for it (`default`): the lift servo follows its per-tick target through a first-order filter of
    one tick. A stiff servo on a staircase target jerks the hand 3 mm at every tick of the lift; a
    1 kg bar held at 0.71 friction then slips 6.7 mm at a 2 ms timestep and 2.2 mm at 1 ms, with the
    filter 0.03 mm at both (the jerk, not the grip, decided the label)."""
    spec.actuator(LIFT_ACTUATOR).set_to_position(kp=LIFT_KP_N_PER_M, dampratio=1.0, timeconst=tick_s)


def gripper_pad_friction(spec: mujoco.MjSpec, gripper: Gripper) -> float:
    """The pads' sliding friction (the largest over all pad geoms; 1.0 for a gripper naming no pads)."""
    names = [n for side in ("right", "left") for n in gripper.pad_geom_names(side)]
    return max((float(spec.geom(n).friction[0]) for n in names), default=1.0)


def settle_empty_gripper(scene: Scene, ctrl: float, *, duration_s: float = 1.0) -> np.ndarray:
    """Gripper joint values after holding `finger_actuator` at `ctrl` with the object parked away."""
    model, data = scene.model, scene.new_data()
    data.qpos[scene.object_qpos] = [*PARKED_POS, 1.0, 0.0, 0.0, 0.0]
    data.ctrl[scene.finger_actuator] = ctrl
    data.xfrc_applied[scene.object_body, 2] = scene.object_weight_n
    mujoco.mj_step(model, data, nstep=max(1, int(round(duration_s / model.opt.timestep))))
    return data.qpos[scene.gripper_qpos].copy()
