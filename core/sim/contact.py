"""The gripper/object contact model's parts (docs/design.md §4): the pair friction rule, what the object's
collision geoms carry, the multiccd check, and the pad engagement measure. Which of them a protocol uses,
and with which numbers, is the protocol's (core/sim/protocols.py).

- Friction as a pair rule, μ_pair = √(μ_pad · μ_object) (`pair_friction`): both surfaces count, a
  rubber pad (1.0) on a rigid part (0.5) gives 0.71, inside the published 0.6-0.8 for rubber on steel
  or plastic. MuJoCo itself mixes two geoms by taking the larger coefficient, so the object's collision
  geoms get `priority` 1 and carry the pre-combined μ: with unequal priorities MuJoCo takes friction,
  condim, solref and solimp all from the higher-priority geom, hence the object geoms carry those too.
- condim 4: torsional friction about the contact normal, coefficient (3π/16)·μ·a for a Hertz patch
  of radius a ≈ 4 mm (a 20 N squeeze of a rubber pad on a curved part): 0.002 m. Without it a part
  held through its centre spins freely about the grasp line (the contact has 1-4 points per pad).
  MuJoCo's default 5 mm would let a 2 mm corner sliver hold a bar; 2 mm does not.
- multiccd (several contact points per convex pair) must stay on; in MuJoCo 4.0.1 it is on unless
  disabled (`check_contact_options`).
- Stiffness: the time-constant solref of the gripper pads (CONTACT_SOLREF); never a negative (direct)
  solref, which also makes the friction rows damping-only and lets a 1 kg bar slide out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from graspstudio.core.errors import ConfigError


def pair_friction(pad_mu: float, object_mu: float) -> float:
    """Sliding friction of a pad/object contact: the geometric mean √(μ_pad · μ_object)."""
    if not (pad_mu >= 0 and object_mu >= 0):
        raise ValueError(f"friction coefficients must be >= 0, got pad {pad_mu!r}, object {object_mu!r}")
    return math.sqrt(pad_mu * object_mu)


@dataclass(frozen=True)
class ObjectContact:
    """What the object's collision geoms carry (the contact parameters of every gripper/object contact
    under `default`, the object's side of MuJoCo's mix under `paper`)."""

    friction: tuple[float, float, float]
    condim: int
    priority: int


def check_contact_options(model: mujoco.MjModel) -> None:
    """multiccd must be on: without it flat faces get one contact point and a centred bar spins out."""
    if model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_MULTICCD):
        raise ConfigError("the scene disables multiccd (mjDSBL_MULTICCD); the contact model needs it on")


def surface_samples_m(mesh: trimesh.Trimesh, *, spacing_m: float = 1e-3, max_points: int = 20000) -> np.ndarray:
    """Object-frame points on the mesh surface about `spacing_m` apart (at most `max_points`; seeded):
    what the pad engagement rule tests against the pad faces."""
    count = int(min(max_points, max(1000, math.ceil(float(mesh.area) / spacing_m**2))))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=np.random.default_rng(0))
    return np.ascontiguousarray(np.concatenate([np.asarray(mesh.vertices), points]), dtype=np.float64)


def pad_margins_m(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pad_geoms: tuple[np.ndarray, np.ndarray],
    object_geom: np.ndarray,
    *,
    approach_world: np.ndarray | None = None,
    surface_points_m: np.ndarray | None = None,
    object_body: int = -1,
    engagement_depth_m: float = 0.001,
) -> tuple[float, float]:
    """Per finger: how far inside the pad's edges the part engages it (m).

    Two measures, the larger counts:
    - contacts: the finger's pad/object contacts' normal-force-weighted centroid, taken in the frame of
      the pad box carrying the most force; its least distance to the pad face's edges along the two
      in-plane axes (the pad face is the bounding box of all that finger's pad boxes in that frame: the
      2F-85 pad is two stacked boxes; the normal is the box's thinnest axis);
    - surface (with `surface_points_m`, object-frame points of the body `object_body`): the part's
      surface points within `engagement_depth_m` of the pad face (inside the face's outline), per in-plane axis the
      larger of their centroid's distance to the edges and half their extent.
    The surface measure makes the rule independent of which contact points MuJoCo keeps: a flat face
    pressed on the whole pad but tilted by a degree may get a single contact at the pad's edge. A strip
    of part w wide along a pad edge has margin ≤ w under both; no pad contact gives 0; a finger with a
    non-box pad is not judged (inf).

    With `approach_world` (inner grasps) only the in-plane axis nearest the approach direction is
    judged: a flat pad pressed into a concave hole wall meets it at the pad's side edges by geometry,
    what matters is how deep the wall is engaged along the finger."""
    force = np.zeros(6)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    surface_world = None
    if surface_points_m is not None:
        body_rotation = data.xmat[object_body].reshape(3, 3)
        surface_world = surface_points_m @ body_rotation.T + data.xpos[object_body]
    margins = []
    for pads in pad_geoms:
        if any(model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX for g in pads):
            margins.append(math.inf)
            continue
        weighted, total, force_by_pad = np.zeros(3), 0.0, {}
        for i in range(data.ncon):
            contact = data.contact[i]
            g1, g2 = contact.geom
            pad = g1 if object_geom[g2] else g2 if object_geom[g1] else -1
            if pad not in pads:
                continue
            mujoco.mj_contactForce(model, data, i, force)
            weighted += abs(force[0]) * contact.pos
            total += abs(force[0])
            force_by_pad[pad] = force_by_pad.get(pad, 0.0) + abs(force[0])
        if total <= 0:
            margins.append(0.0)
            continue
        ref = max(force_by_pad, key=force_by_pad.get)
        rotation, origin = data.geom_xmat[ref].reshape(3, 3), data.geom_xpos[ref]
        local = rotation.T @ (weighted / total - origin)
        # Every pad box of this finger in the reference pad's frame: their corners bound the pad face.
        points = np.concatenate(
            [
                (rotation.T @ data.geom_xmat[g].reshape(3, 3) @ (corners * model.geom_size[g]).T).T
                + rotation.T @ (data.geom_xpos[g] - origin)
                for g in pads
            ]
        )
        low, high = points.min(axis=0), points.max(axis=0)
        normal = int(np.argmin(model.geom_size[ref]))
        in_plane = [a for a in range(3) if a != normal]
        if approach_world is not None:
            in_plane = [max(in_plane, key=lambda a: abs(float(rotation[:, a] @ approach_world)))]
        margin = min(_edge_distance(local[a], low[a], high[a]) for a in in_plane)
        if surface_world is not None:
            margin = max(
                margin,
                _surface_margin(
                    surface_world, rotation, origin, low, high, normal, in_plane, local, engagement_depth_m
                ),
            )
        margins.append(float(margin))
    return margins[0], margins[1]


def _edge_distance(value: float, low: float, high: float) -> float:
    return min(value - low, high - value)


def _surface_margin(
    surface_world: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    normal: int,
    in_plane: list[int],
    contact_local: np.ndarray,
    depth_m: float,
) -> float:
    """The surface measure of `pad_margins_m` for one finger (pad frame given by rotation, origin)."""
    local = (surface_world - origin) @ rotation
    # The face the contacts press on: the side of the pad box their centroid lies on.
    side = 1.0 if contact_local[normal] >= 0.5 * (low[normal] + high[normal]) else -1.0
    face = high[normal] if side > 0 else low[normal]
    gap = side * (local[:, normal] - face)
    near = (gap <= depth_m) & (gap >= -(high[normal] - low[normal]))
    for a in in_plane:
        near &= (local[:, a] >= low[a]) & (local[:, a] <= high[a])
    engaged = local[near]
    if len(engaged) == 0:
        return 0.0
    centre = engaged.mean(axis=0)
    return min(
        max(_edge_distance(centre[a], low[a], high[a]), 0.5 * float(engaged[:, a].max() - engaged[:, a].min()))
        for a in in_plane
    )
