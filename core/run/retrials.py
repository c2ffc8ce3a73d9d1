"""Perturbed re-trials of a grasp: the random gripper-pose error and parameter scaling of re-trial k.

A re-trial moves the gripper by a random rigid error δ in its own frame g_ref (a translation with
Gaussian components of σ = `pose_noise_m`, a rotation about the TCP whose rotation vector has Gaussian
components of σ = `pose_noise_deg`; the robot ends up at object_T_gripper · δ, so the trial places the
object at δ⁻¹ · gripper_T_object) and scales the contact friction and the object's mass (and inertia)
by factors drawn uniformly from [1 - f, 1 + f], f = `param_noise_fraction`, independently.

Every re-trial's random numbers come from `numpy.random.SeedSequence([seed, candidate id, trial index])`,
so a re-trial does not depend on the number of workers, on the order trials finish, or on K. With zero
noise a re-trial is exactly the original trial (same pose object, the scene untouched).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from graspstudio.core.config import RobustnessConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.sim.perturbation import IDENTITY, Perturbation, TrialRequest
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Outcome, TrialResult, parse_pose

_LENGTH_UNITS = {"mm": 1e-3, "m": 1.0}
_ANGLE_UNITS = {"deg": 1.0, "rad": 180.0 / math.pi}
_QUANTITY = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-z]+)\s*$")


def parse_pose_noise(text: str) -> tuple[float, float]:
    """`2mm,3deg` -> (0.002 m, 3.0 deg). Units are required: mm|m for the first, deg|rad for the second."""
    usage = f"--pose-noise must be LENGTH,ANGLE with units mm|m and deg|rad, e.g. 2mm,3deg; got {text!r}"
    parts = str(text).split(",")
    if len(parts) != 2:
        raise ConfigError(usage)
    values = []
    for part, units in zip(parts, (_LENGTH_UNITS, _ANGLE_UNITS), strict=True):
        match = _QUANTITY.match(part)
        if match is None or match.group(2) not in units:
            raise ConfigError(usage)
        value = float(match.group(1)) * units[match.group(2)]
        if not math.isfinite(value):
            raise ConfigError(usage)
        values.append(value)
    return values[0], values[1]


@dataclass(frozen=True)
class Retrial:
    """One perturbed re-trial of a grasp: what was changed, and the request an executor runs."""

    candidate_id: int
    index: int
    candidate: Candidate
    """The candidate as this re-trial places it (the perturbed pose, the source candidate's id and mode)."""
    perturbation: Perturbation
    translation_m: tuple[float, float, float]
    """δ's translation, in g_ref."""
    rotation_rad: tuple[float, float, float]
    """δ's rotation vector, in g_ref (about the TCP)."""

    @property
    def key(self) -> tuple[int, int]:
        """(candidate id, trial index): the request key."""
        return self.candidate_id, self.index

    @property
    def offset_m(self) -> float:
        """Length of the gripper's position error."""
        return float(np.linalg.norm(self.translation_m))

    @property
    def offset_deg(self) -> float:
        """Angle of the gripper's orientation error."""
        return float(np.degrees(np.linalg.norm(self.rotation_rad)))

    def request(self) -> TrialRequest:
        """The trial to run (without the disturbance test)."""
        return TrialRequest(key=self.key, candidate=self.candidate, perturbation=self.perturbation, disturb=False)


def retrial_rng(seed: int, candidate_id: int, index: int) -> np.random.Generator:
    """The random numbers of re-trial `index` of candidate `candidate_id`: from these three numbers only."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(candidate_id), int(index)]))


def perturb_pose(gripper_T_object: Pose, translation_m: np.ndarray, rotation_rad: np.ndarray) -> Pose:
    """The object in the frame of a gripper that landed at g_ref · δ (δ = rotation about the TCP, then
    translation, both in g_ref): δ⁻¹ · gripper_T_object."""
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_rotvec(np.asarray(rotation_rad, dtype=float)).as_matrix()
    delta[:3, 3] = translation_m
    inverse = np.eye(4)
    inverse[:3, :3] = delta[:3, :3].T
    inverse[:3, 3] = -delta[:3, :3].T @ delta[:3, 3]
    return Pose.from_matrix(inverse @ gripper_T_object.matrix)


def draw_retrial(base: Candidate, index: int, config: RobustnessConfig) -> Retrial:
    """Re-trial `index` of the grasp `base` (its pose is the one perturbed). Deterministic."""
    rng = retrial_rng(config.seed, base.id, index)
    # Always the same draws in the same order, so one noise set to zero leaves the others as they were.
    translation = rng.standard_normal(3) * config.pose_noise_m
    rotation = rng.standard_normal(3) * math.radians(config.pose_noise_deg)
    friction_u, mass_u = rng.uniform(-1.0, 1.0, 2)
    fraction = config.param_noise_fraction
    perturbation = Perturbation(
        friction_scale=1.0 + fraction * float(friction_u), mass_scale=1.0 + fraction * float(mass_u)
    )
    if translation.any() or rotation.any():
        candidate = dataclasses.replace(
            base, gripper_T_object=perturb_pose(base.gripper_T_object, translation, rotation)
        )
    else:
        candidate = base  # exactly the original trial
    return Retrial(
        candidate_id=base.id,
        index=index,
        candidate=candidate,
        perturbation=IDENTITY if perturbation.is_identity else perturbation,
        translation_m=tuple(float(v) for v in translation),
        rotation_rad=tuple(float(v) for v in rotation),
    )


def retrial_base(candidate: Candidate, result: TrialResult) -> Candidate | None:
    """The grasp whose pose the re-trials perturb: the candidate (good), the settled pose (discovery),
    or None (not a grasp: no robustness figure)."""
    if result.outcome == Outcome.GOOD:
        return candidate
    if result.outcome == Outcome.DISCOVERY and result.settled_gripper_T_object is not None:
        return dataclasses.replace(candidate, gripper_T_object=result.settled_gripper_T_object)
    return None


def retrial_request(record: Mapping[str, Any]) -> TrialRequest:
    """The trial a robustness.jsonl re-trial line describes, ready to replay (e.g. frame by frame in the
    studio: `with perturbed(scene, request.perturbation):` around start_trial/step_trial)."""

    def fail(problem: str) -> ValueError:
        return ValueError(f"robustness.jsonl line of candidate {record.get('id')}: {problem}")

    candidate = Candidate(
        id=int(record["id"]),
        mode=record["mode"],
        gripper_T_object=parse_pose(record["gripper_T_object"], fail=fail, name="gripper_T_object"),
    )
    perturbation = Perturbation(float(record["friction_scale"]), float(record["mass_scale"]))
    return TrialRequest(
        key=(candidate.id, record["trial"]),
        candidate=candidate,
        perturbation=IDENTITY if perturbation.is_identity else perturbation,
        disturb=False,
    )
