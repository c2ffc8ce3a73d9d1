"""Cutting one body's subtree out of a whole-robot MJCF in place (e.g. the hand at the end of an arm model).

Nothing is attached or renamed and no number is rounded (an `attach` with an empty prefix warns on every
compile; `to_xml` rounds): the bodies above the subtree stay as a fixed, empty, massless chain at the origin.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from graspstudio.core.errors import GripperError


def extract_subtree(full: mujoco.MjSpec, body_name: str, path: Path) -> mujoco.MjSpec:
    """`full` cut down to `body_name`'s subtree (changed in place and returned).

    The ancestors lose their joints, geoms, sites, cameras, lights, other branches and mass; the subtree
    is put at the origin; actuators, equalities and sensors on deleted joints, keyframes and unused meshes go.
    """
    body = full.body(body_name)
    if body is None:
        names = ", ".join(b.name for b in full.bodies if b.name and b.name != "world")
        raise GripperError(f"subtree body {body_name!r} not found in {path.name} (bodies: {names})", path=path)
    chain = []
    parent = body.parent
    while parent is not None and parent.name != "world":
        chain.append(parent)
        parent = parent.parent
    on_path = {id(b) for b in chain} | {id(body)}
    for ancestor in chain:
        for child in list(ancestor.bodies):
            if id(child) not in on_path:
                full.delete(child)  # another branch (a second arm, a camera mount)
        for kind in ("joints", "geoms", "sites", "cameras", "lights"):
            for element in list(getattr(ancestor, kind)):
                full.delete(element)
        ancestor.pos, ancestor.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
        # No mass: in the scene the chain rides on the lift, and an arm's 17 kg would slow the lift down.
        ancestor.explicitinertial = True
        ancestor.mass, ancestor.inertia = 0.0, [0.0, 0.0, 0.0]
        ancestor.fullinertia = [float("nan")] * 6
        ancestor.ipos, ancestor.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    # At the origin, as in a hand-only file: exact axes, no float noise from the arm's chain of rotations
    # (pad corners tied along the approach stay tied, so the fingertip rule picks the same pad).
    body.pos, body.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    kept = {j.name for j in full.joints}
    for actuator in list(full.actuators):
        if actuator.trntype == mujoco.mjtTrn.mjTRN_JOINT and actuator.target not in kept:
            full.delete(actuator)
    for equality in list(full.equalities):
        if equality.type == mujoco.mjtEq.mjEQ_JOINT and not {equality.name1, equality.name2 or equality.name1} <= kept:
            full.delete(equality)
    for sensor in list(full.sensors):
        if sensor.objtype == mujoco.mjtObj.mjOBJ_JOINT and sensor.objname not in kept:
            full.delete(sensor)
    for key in list(full.keys):
        full.delete(key)
    used = {g.meshname for g in full.geoms if g.meshname}
    for mesh in list(full.meshes):  # the arm's meshes would be loaded for nothing
        if mesh.name not in used:
            full.delete(mesh)
    return full


__all__ = ["extract_subtree"]
