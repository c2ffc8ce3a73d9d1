"""Surface coverage of a candidate set, and the next round's samples, denser where grasps were found.

Coverage is measured on the reference cloud's face samples (area weighted, ~`cloud_spacing_m` apart): the
fraction of them with a candidate's jaw contact within `coverage_radius_m`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspstudio.core.sampling.cloud import ReferenceCloud

NEAR_FRACTION = 0.5
"""Share of a later round's samples drawn near the contacts found so far (the rest uniform on the surface)."""
NEAR_RADIUS_M = 0.01
"""A sample drawn near a contact lies within this distance of it (on the surface)."""


def coverage(cloud: ReferenceCloud, contacts: np.ndarray, radius_m: float) -> float:
    """Fraction of the surface (the cloud's face samples) within radius_m of a contact (contacts (n, 3))."""
    probes = cloud.surface_tree.data
    if len(contacts) == 0 or len(probes) == 0:
        return 0.0
    distance, _ = cKDTree(contacts).query(probes, distance_upper_bound=radius_m)
    return float(np.mean(np.isfinite(distance)))


def samples_near(cloud: ReferenceCloud, contacts: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of `count` face samples of the cloud, each within NEAR_RADIUS_M of a contact drawn at random."""
    if count <= 0 or len(contacts) == 0:
        return np.zeros(0, dtype=np.int64)
    centres = contacts[rng.integers(0, len(contacts), size=count)]
    neighbours = cloud.surface_tree.query_ball_point(centres, r=NEAR_RADIUS_M)
    chosen = [int(nb[rng.integers(0, len(nb))]) for nb in neighbours if len(nb)]
    return np.asarray(chosen, dtype=np.int64)
