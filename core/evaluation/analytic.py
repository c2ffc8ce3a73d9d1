"""An analytic flat-pad friction model of a grasp (the label audit's first check, docs/design.md §7).

For each candidate the two pads are swept along the closing axis over a grid of lines across their
area (rays cast on the mesh from the open pad towards the part for outer grasps, from the closed
fingers towards the walls for inner ones). Each pad stops at the first surface it meets; the points
within `contact_band_m` of that first contact are its contact patch (what a rigid pad touches under a
1 mm penetration). With μ the pad/object pair friction (core/sim/contact.py) and F the grip force per
pad, the grasp is predicted **held** when all of:

1. both pads touch the part;
2. friction cone: each pad's patch has a surface normal within atan(μ) of the closing axis (a pad that
   meets only an edge or a corner outside the cone squeezes the part out), and the grasp line through
   the two patch centroids lies within atan(μ) of the closing axis (the antipodal condition for flat
   pads, whose contact normals are the closing axis: offset contacts make a squeeze couple that turns
   the part);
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

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.vocabulary import Mode

GRAVITY_M_S2 = 9.81
RAYS_ACROSS = 9
"""Ray lines across the pad width (y of g_ref): 2.2 mm apart on the default 20 mm pad."""
RAYS_ALONG = 15
"""Ray lines along the pad length (z of g_ref): 3 mm apart on the default 45 mm pad."""


@dataclass(frozen=True)
class AnalyticVerdict:
    """The analytic model's prediction for one candidate and why."""

    candidate_id: int
    held: bool
    reason: str
    """Empty when held; otherwise the first condition that fails."""


def _pad_grid(fingers: FingerGeometry) -> np.ndarray:
    """(n, 2) (y, z) points over a pad's area in g_ref, inset by half a cell."""
    half_w = 0.5 * fingers.finger_width_m
    ys = (np.arange(RAYS_ACROSS) + 0.5) / RAYS_ACROSS * 2 * half_w - half_w
    zs = -(np.arange(RAYS_ALONG) + 0.5) / RAYS_ALONG * fingers.finger_length_m
    y, z = np.meshgrid(ys, zs, indexing="ij")
    return np.column_stack([y.ravel(), z.ravel()])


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
    grid = _pad_grid(fingers)
    n_lines = len(grid)
    origins, directions = [], []
    for candidate in candidates:
        object_T_gripper = candidate.object_T_gripper.matrix
        rot, pos = object_T_gripper[:3, :3], object_T_gripper[:3, 3]
        if candidate.mode == Mode.INNER:
            start = fingers.finger_thickness_m  # closed fingers' outer faces, opening outwards
            signs = (1.0, -1.0)
            inward = 1.0
        else:
            start = 0.5 * fingers.max_opening_m  # open pads, closing inwards
            signs = (1.0, -1.0)
            inward = -1.0
        for sign in signs:  # right pad (+x) then left pad (-x)
            local = np.column_stack([np.full(n_lines, sign * start), grid[:, 0], grid[:, 1]])
            origins.append(local @ rot.T + pos)
            directions.append(np.tile(rot[:, 0] * sign * inward, (n_lines, 1)))
    origins_a = np.vstack(origins)
    directions_a = np.vstack(directions)
    locations, ray_index, tri_index = obj.mesh.ray.intersects_location(origins_a, directions_a, multiple_hits=False)
    travel = np.full(len(origins_a), np.inf)
    normal = np.zeros((len(origins_a), 3))
    hit_point = np.zeros((len(origins_a), 3))
    if len(ray_index):
        travel[ray_index] = np.einsum("ij,ij->i", locations - origins_a[ray_index], directions_a[ray_index])
        normal[ray_index] = np.asarray(obj.mesh.face_normals)[tri_index]
        hit_point[ray_index] = locations
    weight = obj.mass_kg * GRAVITY_M_S2
    cos_cone = float(np.cos(np.arctan(mu)))
    verdicts = []
    for k, candidate in enumerate(candidates):
        gripper_T_object = candidate.gripper_T_object.matrix
        rot, pos = gripper_T_object[:3, :3], gripper_T_object[:3, 3]
        com = rot @ obj.com_m + pos  # in g_ref
        patches = []
        reason = ""
        for side in range(2):
            rows = slice((2 * k + side) * n_lines, (2 * k + side + 1) * n_lines)
            t = travel[rows]
            if not np.isfinite(t).any():
                reason = "a pad meets no surface"
                break
            touch = t <= t.min() + contact_band_m
            points = hit_point[rows][touch] @ rot.T + pos  # object -> g_ref
            # The surface must face the pad: its normal against the pad's travel direction.
            travel_dir = rot @ directions_a[rows][0]
            facing = -(normal[rows][touch] @ rot.T) @ travel_dir
            patches.append((points, facing))
        cone_deg = np.degrees(np.arctan(mu))
        if not reason and not all(np.any(facing >= cos_cone) for _, facing in patches):
            reason = f"contact normals outside the friction cone (atan μ = {cone_deg:.1f}°)"
        if not reason:
            line = patches[0][0].mean(axis=0) - patches[1][0].mean(axis=0)
            # Both modes: the right pad's patch (outer: the part's +x side; inner: the +x wall) minus the left's.
            if line[0] < cos_cone * float(np.linalg.norm(line)):
                reason = f"grasp line outside the friction cone (atan μ = {cone_deg:.1f}°)"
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
