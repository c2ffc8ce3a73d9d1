"""An analytic flat-pad friction model of a grasp (the label audit's first check, docs/design.md §7).

For each candidate the two pads are swept along the closing axis over dense surface samples of the
mesh (about 1.5 mm apart) that lie within the pad's area: from the open pad towards the part for outer
grasps, from the closed fingers towards the walls for inner ones. Each pad stops at the first surface
it meets; the samples within `contact_band_m` of that first contact are its contact patch (what a rigid
pad touches under a 1 mm penetration). Ray casting gave the same patches but took up to 18 s for 100
candidates on the ring's long thin triangles; the samples take well under a second. With μ the pad/object pair friction (core/sim/contact.py) and F the grip force per
pad, the grasp is predicted **held** when all of:

1. both pads touch the part;
2. friction cone: each pad's patch has a surface normal within atan(μ) of the closing axis (a pad that
   meets only an edge or a corner outside the cone squeezes the part out), and some line from a point
   of one patch to a point of the other lies within atan(μ) of the closing axis (the antipodal
   condition for flat pads, whose contact normals are the closing axis: contacts offset beyond it make
   a squeeze couple that turns the part);
3. weight: m·g ≤ 2·μ·F (gravity along the approach, +z of g_ref, as in the trial's lift);
4. torsion: the gravity torque about the grasp line (through the two patch centroids) is within the
   patches' torsional capacity μ·F·(ρ_right + ρ_left), ρ = the mean distance of a patch's points from
   its centroid (uniform pressure over the patch; a point contact has none).

It ignores dynamics (closing, settling, the lift's acceleration), the pads' compliance and the
rotation about other axes: the audit reports how often the simulation agrees with it, not a truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.vocabulary import Candidate, Mode

GRAVITY_M_S2 = 9.81
SURFACE_SPACING_M = 0.0015
"""Mean spacing of the surface samples the pads are swept against (1,000 to 20,000 points)."""
_SEED = 0  # the surface samples are fixed: the same run audits the same way


@dataclass(frozen=True)
class AnalyticVerdict:
    """The analytic model's prediction for one candidate and why."""

    candidate_id: int
    held: bool
    reason: str
    """Empty when held; otherwise the first condition that fails."""


def analytic_verdicts(
    obj: PreparedObject,
    fingers: FingerGeometry,
    candidates: Sequence[Candidate],
    *,
    mu: float,
    grip_force_n: float,
    contact_band_m: float,
) -> list[AnalyticVerdict]:
    """The flat-pad model's held/not-held prediction for every candidate (see the module docstring)."""
    if not candidates:
        return []
    count = int(np.clip(float(obj.mesh.area) / SURFACE_SPACING_M**2, 1000, 20000))
    samples, faces = trimesh.sample.sample_surface(obj.mesh, count, seed=np.random.default_rng(_SEED))
    samples = np.asarray(samples, dtype=np.float64)
    face_normals = np.asarray(obj.mesh.face_normals, dtype=np.float64)[faces]
    weight = obj.mass_kg * GRAVITY_M_S2
    cos_cone = float(np.cos(np.arctan(mu)))
    verdicts = []
    for candidate in candidates:
        gripper_T_object = candidate.gripper_T_object.matrix
        rot, pos = gripper_T_object[:3, :3], gripper_T_object[:3, 3]
        com = rot @ obj.com_m + pos  # in g_ref
        points = samples @ rot.T + pos  # surface samples in g_ref
        normals = face_normals @ rot.T
        footprint = (np.abs(points[:, 1]) <= 0.5 * fingers.finger_width_m) & (points[:, 2] <= 0.0)
        footprint &= points[:, 2] >= -fingers.finger_length_m
        x = points[:, 0]
        inner = candidate.mode == Mode.INNER
        if inner:
            # Closed fingers opening outwards: each meets the nearest wall beyond its outer face.
            right = footprint & (x >= fingers.finger_thickness_m)
            left = footprint & (x <= -fingers.finger_thickness_m)
        else:
            # Open pads closing inwards: each meets the material farthest out on its side.
            right = left = footprint & (np.abs(x) <= 0.5 * fingers.max_opening_m)
        patches = []
        reason = ""
        for side, mask in enumerate((right, left)):
            if not mask.any():
                reason = "a pad meets no surface"
                break
            nearest_wall = (side == 0) == inner  # inner right / outer left: the smallest x
            extreme = x[mask].min() if nearest_wall else x[mask].max()
            touch = mask & (np.abs(x - extreme) <= contact_band_m)
            # The surface must face the pad: outer +x on the right, inner walls face back at the finger.
            sign = (1.0 if side == 0 else -1.0) * (-1.0 if inner else 1.0)
            patches.append((points[touch], sign * normals[touch, 0]))
        cone_deg = np.degrees(np.arctan(mu))
        if not reason and not all(np.any(facing >= cos_cone) for _, facing in patches):
            reason = f"contact normals outside the friction cone (atan μ = {cone_deg:.1f}°)"
        if not reason:
            # Some line from the right patch to the left one within the cone: the pressure can shift within
            # each patch, so overlapping patches of a thin plate hold even when their centroids do not face.
            # Both modes: the right pad's patch (outer: the part's +x side; inner: the +x wall) against the
            # left's, each right point with its nearest left point across the closing axis (KD-tree on y, z).
            right, left = (p for p, _ in patches)
            lateral, nearest = cKDTree(left[:, 1:]).query(right[:, 1:], k=1)
            separation = right[:, 0] - left[nearest, 0]
            if not np.any((separation > 0) & (lateral <= mu * separation + 1e-9)):
                reason = f"no grasp line between the contacts inside the friction cone (atan μ = {cone_deg:.1f}°)"
        if not reason and weight > 2.0 * mu * grip_force_n:
            reason = f"weight {weight:.2f} N above the friction limit 2·μ·F = {2 * mu * grip_force_n:.2f} N"
        if not reason:
            centroids = [p.mean(axis=0) for p, _ in patches]
            axis = centroids[0] - centroids[1]
            length = float(np.linalg.norm(axis))
            axis = axis / length if length > 1e-9 else np.array([1.0, 0.0, 0.0])
            torque = abs(float(axis @ np.cross(com - centroids[1], np.array([0.0, 0.0, weight]))))
            rho = sum(float(np.linalg.norm(p - c, axis=1).mean()) for (p, _), c in zip(patches, centroids, strict=True))
            capacity = mu * grip_force_n * rho
            if torque > capacity:
                reason = f"gravity torque {torque * 1e3:.1f} mN·m about the grasp line above {capacity * 1e3:.1f} mN·m"
        verdicts.append(AnalyticVerdict(candidate_id=candidate.id, held=not reason, reason=reason))
    return verdicts
