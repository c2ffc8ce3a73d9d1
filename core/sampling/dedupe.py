"""Near-duplicate hand poses and an even spread: a symmetric orientation distance (a half turn about the
approach counts as the same hand), greedy suppression in priority order, and farthest-point selection.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree


def symmetric_angle(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Rotation angle between hand orientations, a 180 deg turn about the approach counting as the same."""
    prod = ra * rb  # (..., 3, 3) elementwise; column sums give the diagonal of ra^T rb
    diag = prod.sum(axis=-2)
    trace = diag.sum(axis=-1)
    flipped = -diag[..., 0] - diag[..., 1] + diag[..., 2]
    cos = (np.maximum(trace, flipped) - 1.0) * 0.5
    return np.arccos(np.clip(cos, -1.0, 1.0))


def dedupe(rot: np.ndarray, pos: np.ndarray, distance: float, angle: float) -> np.ndarray:
    """Indices kept by greedy suppression of poses closer than distance and angle (input order = priority)."""
    n = len(rot)
    if n < 2 or distance <= 0:
        return np.arange(n)
    # Collapse near-identical poses first (same cell of a grid finer than the tolerances), so that
    # dense clusters do not explode the pair list; the first of each cell (priority order) stays.
    step = np.array([0.5 * distance / math.sqrt(3.0)] * 3)
    x_axis = rot[:, :, 0] * np.where(_canonical_sign(rot[:, :, 0]), 1.0, -1.0)[:, None]  # 180 deg about z
    cells = np.concatenate(
        [np.floor(pos / step), np.floor(rot[:, :, 2] / (0.25 * angle)), np.floor(x_axis / (0.25 * angle))], axis=1
    ).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    first = np.sort(first)
    kept = first[_dedupe_exact(rot[first], pos[first], distance, angle)]
    return kept


def _canonical_sign(v: np.ndarray) -> np.ndarray:
    """True where v's largest-magnitude component is positive (picks one of v, -v)."""
    return np.take_along_axis(v, np.abs(v).argmax(axis=1)[:, None], axis=1)[:, 0] > 0


def _dedupe_exact(rot: np.ndarray, pos: np.ndarray, distance: float, angle: float) -> np.ndarray:
    """Greedy suppression over all pose pairs within distance and angle (input order = priority)."""
    n = len(rot)
    pairs = cKDTree(pos).query_pairs(distance, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n)
    dup = symmetric_angle(rot[pairs[:, 0]], rot[pairs[:, 1]]) <= angle
    pairs = pairs[dup]
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    starts = np.searchsorted(pairs[:, 0], np.arange(n + 1))
    removed = np.zeros(n, dtype=bool)
    for i in range(n):  # greedy over candidates (not points): a few thousand iterations at most
        if not removed[i] and starts[i] < starts[i + 1]:
            nb = pairs[starts[i] : starts[i + 1], 1]
            removed[nb[nb > i]] = True
    return np.nonzero(~removed)[0]


def farthest_order(rot: np.ndarray, pos: np.ndarray, modes: np.ndarray, count: int) -> np.ndarray:
    """Farthest-point selection of `count` poses (10 mm ~ 22.5 deg; other modes count as far apart)."""
    n = len(rot)
    scale_m, scale_rad = 0.01, math.radians(22.5)
    chosen = np.empty(count, dtype=np.int64)
    best = np.full(n, np.inf)
    current = 0
    for k in range(count):
        chosen[k] = current
        d = np.linalg.norm(pos - pos[current], axis=1) / scale_m + symmetric_angle(rot, rot[current][None]) / scale_rad
        d = d + np.where(modes != modes[current], 1e6, 0.0)
        best = np.minimum(best, d)
        best[current] = -1.0
        current = int(np.argmax(best))
    return chosen
