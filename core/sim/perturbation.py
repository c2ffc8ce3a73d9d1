"""Per-trial changes to a compiled scene (friction, object mass) and the trial requests executors run.

A worker's scene (its `MjModel`) is shared by every trial it runs, so `perturbed` changes the model
only for the duration of one trial and puts the original values back afterwards, exactly (the saved
arrays are written back, not divided again). Do not use it on a scene that another thread is stepping
at the same time (the studio's player): that trial would see the perturbed values.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Hashable, Iterator

import mujoco
import numpy as np

from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import Candidate, TrialResult


@dataclass(frozen=True)
class Perturbation:
    """Scale factors applied to the scene for one trial (1.0 = as simulated)."""

    friction_scale: float = 1.0
    """Multiplies the sliding friction of the object's collision geoms and of every geom that can touch
    them (MuJoCo uses the larger of the two geoms' coefficients, so the contact's friction is scaled)."""
    mass_scale: float = 1.0
    """Multiplies the object's mass and its inertia (the density changes, the shape does not); the
    gravity compensation during close/settle uses the model's mass, so it follows."""

    def __post_init__(self) -> None:
        for name in ("friction_scale", "mass_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"Perturbation.{name} must be a finite number > 0, got {value!r}")

    @property
    def is_identity(self) -> bool:
        """No change at all (the scene is then not touched)."""
        return self.friction_scale == 1.0 and self.mass_scale == 1.0

    def to_dict(self) -> dict[str, float]:
        """JSON form."""
        return {"friction_scale": self.friction_scale, "mass_scale": self.mass_scale}


IDENTITY = Perturbation()


def contact_geoms(scene: Scene) -> np.ndarray:
    """Indices of the object's collision geoms and of every geom whose filter lets it touch one of them."""
    model = scene.model
    contype, conaffinity = model.geom_contype, model.geom_conaffinity
    object_geoms = np.flatnonzero(scene.geom_is_object & ((contype | conaffinity) != 0))
    touches = np.zeros(model.ngeom, dtype=bool)
    touches[object_geoms] = True
    for geom in object_geoms:
        touches |= ((contype & conaffinity[geom]) != 0) | ((conaffinity & contype[geom]) != 0)
    return np.flatnonzero(touches)


@contextmanager
def perturbed(scene: Scene, perturbation: Perturbation) -> Iterator[Scene]:
    """The scene with `perturbation` applied to its model; the original values are restored on exit."""
    if perturbation.is_identity:
        yield scene
        return
    model, body = scene.model, scene.object_body
    geoms = contact_geoms(scene)
    friction = model.geom_friction[geoms, 0].copy()
    pair_friction = model.pair_friction[:, :2].copy() if model.npair else None
    mass = float(model.body_mass[body])
    inertia = model.body_inertia[body].copy()
    try:
        model.geom_friction[geoms, 0] = friction * perturbation.friction_scale
        if pair_friction is not None:  # explicit <pair> contacts carry their own friction
            model.pair_friction[:, :2] = pair_friction * perturbation.friction_scale
        model.body_mass[body] = mass * perturbation.mass_scale
        model.body_inertia[body] = inertia * perturbation.mass_scale
        yield scene
    finally:
        model.geom_friction[geoms, 0] = friction
        if pair_friction is not None:
            model.pair_friction[:, :2] = pair_friction
        model.body_mass[body] = mass
        model.body_inertia[body] = inertia


@dataclass(frozen=True)
class TrialRequest:
    """One trial for an executor: a candidate, a perturbation of the scene, the disturbance test on or off
    (None: as the config says); `key` names the result when it comes back (results arrive in any order)."""

    key: Hashable
    candidate: Candidate
    perturbation: Perturbation = IDENTITY
    disturb: bool | None = None


def run_request(scene: Scene, request: TrialRequest, *, data: mujoco.MjData | None = None) -> TrialResult:
    """Run one requested trial through `run_trial` (the one stepping function) under its perturbation."""
    with perturbed(scene, request.perturbation):
        return run_trial(scene, request.candidate, data=data, disturb=request.disturb)
