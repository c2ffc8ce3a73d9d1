"""The gripper/object contact model of each protocol, in one place (docs/design.md §4).

`default` protocol:
- Friction is a pair rule, μ_pair = √(μ_pad · μ_object) (`pair_friction`): both surfaces count, a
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

`paper` protocol: condim 3, the object's own friction, MuJoCo's max rule (against the 1.0 pad any
object friction up to 1.0 gives 1.0): exactly as before presets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from graspstudio.core.errors import ConfigError
from graspstudio.core.vocabulary import PROTOCOLS, Protocol

TORSIONAL_FRICTION_M = 0.002
"""condim 4 torsional coefficient: (3π/16)·μ·a with a ≈ 3.7 mm, μ ≈ 0.9."""
ROLLING_FRICTION_M = 0.0001
PAPER_TORSIONAL_FRICTION_M = 0.005
"""MuJoCo's default, unused with condim 3 (kept so that `paper` models are unchanged)."""
DEFAULT_IMPRATIO = 100.0
"""`default` protocol, physics.impratio unset: friction 100× harder than the normal direction's
impedance. At 10 MuJoCo's soft friction creeps well below the Coulomb limit (a 12.5 g ring held at its
rim turns 6-11° during the hold, 0.5-1.2° at 100, 0.1° at 1000 or with noslip, which costs ~1.8×)."""
PAPER_IMPRATIO = 10.0


def pair_friction(pad_mu: float, object_mu: float) -> float:
    """Sliding friction of a pad/object contact: the geometric mean √(μ_pad · μ_object)."""
    if not (pad_mu >= 0 and object_mu >= 0):
        raise ValueError(f"friction coefficients must be >= 0, got pad {pad_mu!r}, object {object_mu!r}")
    return math.sqrt(pad_mu * object_mu)


def check_protocol(protocol: str) -> Protocol:
    """The Protocol named by `trial.protocol` (a one-line ConfigError otherwise)."""
    try:
        return Protocol(protocol)
    except ValueError:
        raise ConfigError(f"trial.protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}") from None


def impratio(value: float | None, protocol: str) -> float:
    """physics.impratio, or the protocol's default when unset."""
    if value is not None:
        return float(value)
    return PAPER_IMPRATIO if check_protocol(protocol) == Protocol.PAPER else DEFAULT_IMPRATIO


@dataclass(frozen=True)
class ObjectContact:
    """What the object's collision geoms carry (the contact parameters of every gripper/object contact
    under `default`, the object's side of MuJoCo's mix under `paper`)."""

    friction: tuple[float, float, float]
    condim: int
    priority: int


def object_contact(*, protocol: str, pad_mu: float, object_mu: float) -> ObjectContact:
    """The object geoms' contact parameters for a protocol, a gripper pad friction and object friction."""
    mu = float(object_mu)
    if check_protocol(protocol) == Protocol.PAPER:
        return ObjectContact(friction=(mu, PAPER_TORSIONAL_FRICTION_M, ROLLING_FRICTION_M), condim=3, priority=0)
    return ObjectContact(
        friction=(pair_friction(pad_mu, mu), TORSIONAL_FRICTION_M, ROLLING_FRICTION_M), condim=4, priority=1
    )


def check_contact_options(model: mujoco.MjModel) -> None:
    """multiccd must be on: without it flat faces get one contact point and a centred bar spins out."""
    if model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_MULTICCD):
        raise ConfigError("the scene disables multiccd (mjDSBL_MULTICCD); the contact model needs it on")


def pad_margins_m(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pad_geoms: tuple[np.ndarray, np.ndarray],
    object_geom: np.ndarray,
    *,
    approach_world: np.ndarray | None = None,
) -> tuple[float, float]:
    """Per finger: how far the pad contacts' normal-force-weighted centroid lies inside the pad's edges.

    For each box pad, the centroid of its contacts with the object in the pad geom's frame; the margin
    is min(half-size − |centroid|) over the pad's two in-plane axes (the normal is its thinnest axis).
    A finger with several pads uses the pad carrying the most force; no pad contact gives 0. A strip of
    contact w wide along a pad edge has margin w/2. Non-box pads are not judged (inf).

    With `approach_world` (inner grasps) only the in-plane axis nearest the approach direction is
    judged: a flat pad pressed into a concave hole wall meets it at the pad's side edges by geometry,
    what matters is how deep the wall is engaged along the finger."""
    force = np.zeros(6)
    margins = []
    for pads in pad_geoms:
        best_margin, best_force = 0.0, 0.0
        for geom in pads:
            if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
                best_margin, best_force = math.inf, math.inf
                continue
            weighted, total = np.zeros(3), 0.0
            for i in range(data.ncon):
                contact = data.contact[i]
                g1, g2 = contact.geom
                if not ((g1 == geom and object_geom[g2]) or (g2 == geom and object_geom[g1])):
                    continue
                mujoco.mj_contactForce(model, data, i, force)
                weighted += abs(force[0]) * contact.pos
                total += abs(force[0])
            if total <= 0 or total <= best_force:
                continue
            centroid_world = weighted / total
            rotation = data.geom_xmat[geom].reshape(3, 3)
            local = rotation.T @ (centroid_world - data.geom_xpos[geom])
            size = model.geom_size[geom]
            in_plane = [a for a in range(3) if a != int(np.argmin(size))]
            if approach_world is not None:
                in_plane = [max(in_plane, key=lambda a: abs(float(rotation[:, a] @ approach_world)))]
            best_margin = float(min(size[a] - abs(local[a]) for a in in_plane))
            best_force = total
        margins.append(best_margin)
    return margins[0], margins[1]
