"""Outer grasps (GPD): hands approaching into the surface, deepened while free, kept when object material
lies between the fingers, then centred on it and judged again.

Hands are turned about the sample's curvature axis over [-pi/2, pi/2) and shifted laterally along the
closing axis. All collision tests are "cloud points inside a (margin-grown) box", vectorised over
points and hand poses; deepening is computed in closed form (moving a box along its own z axis, the
first point it meets is the footprint point with the smallest z) and rounded down to whole
`deepen_step_m` steps like GPD's stepwise deepening.
"""

from __future__ import annotations

import math

import numpy as np

from graspstudio.core.config import SamplerConfig
from graspstudio.core.sampling.cloud import ReferenceCloud
from graspstudio.core.sampling.dedupe import dedupe
from graspstudio.core.sampling.frames import local_frames, principal_axes
from graspstudio.core.sampling.hand import (
    CHUNK_ELEMENTS,
    MIN_JAW_POINTS,
    Hand,
    HandPoses,
    add_count,
    map_chunks,
    merge_counts,
    slab_coords,
)


def sample_outer(
    points: np.ndarray,
    face_normals: np.ndarray,
    cloud: ReferenceCloud,
    hand: Hand,
    config: SamplerConfig,
    stats: dict[str, int],
    *,
    threads: int = 1,
) -> tuple[HandPoses, np.ndarray]:
    """Outer hands at every sample; also which samples were too wide for the gripper in every pose.
    Chunks of samples are judged in `threads` threads (the same hands and counts as one)."""
    normal, axis = local_frames(
        points, face_normals, cloud, config.neighbour_radius_m, fallback_axes=principal_axes(cloud.points)
    )
    angles = -0.5 * np.pi + np.pi * np.arange(config.num_orientations) / config.num_orientations
    # Hand axes per (sample, orientation): approach = -normal turned about the curvature axis (GPD).
    binormal = np.cross(axis, normal)
    cos, sin = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    a = axis[:, None, :]
    x_axis = binormal[:, None, :] * cos + np.cross(a, binormal[:, None, :]) * sin
    z_axis = -normal[:, None, :] * cos + np.cross(a, -normal[:, None, :]) * sin
    y_axis = np.cross(z_axis, x_axis)
    rot = np.stack([x_axis, y_axis, z_axis], axis=-1)  # (S, O, 3, 3): columns = hand axes in object coords
    # Lateral placements: the hand shifted along its closing axis, sample point between the fingers.
    num_p = config.num_placements
    offsets = (np.arange(num_p) - 0.5 * (num_p - 1)) * (hand.opening / (num_p + 1)) if num_p > 1 else np.zeros(1)
    raw = HandPoses()
    num_s, num_o, num_p = rot.shape[0], rot.shape[1], len(offsets)
    too_wide = np.zeros((num_s, num_o, num_p), dtype=bool)
    half_y = hand.palm_half_y + hand.margin
    core_y = hand.half_width + hand.margin
    chunk = max(1, CHUNK_ELEMENTS // max(1, num_o * num_p * len(cloud.points) // 2))

    # Pass 1, every hand: deepen, find the material between the fingers and centre on it.
    def first_pass(start: int) -> tuple[tuple[np.ndarray, ...], np.ndarray, dict[str, int]]:
        sl = slice(start, min(num_s, start + chunk))
        x, y, z, _, k_core = slab_coords(cloud, points[sl], rot[sl], half_y, core_y)
        # Only where the material is matters here (to centre on it): every other point is enough;
        # the points beyond the fingers' width are only tested against the palm.
        off32 = offsets.astype(np.float32)[None, :, None]
        first = outer_eval(
            x[:, None, :k_core:2] - off32,
            y[:, None, :k_core:2],
            z[:, None, :k_core:2],
            None,
            hand,
            full=False,
            palm_points=(x[:, None, k_core::2] - off32, y[:, None, k_core::2], z[:, None, k_core::2]),
        )
        has = first["material"]
        counts: dict[str, int] = {}
        _count_first(counts, first, has)
        rows, cols = np.nonzero(has)
        shift = offsets[cols] + 0.5 * (first["x_lo"] + first["x_hi"])[rows, cols]
        hands = (rows // num_o + start, rows % num_o, shift, first["depth"][rows, cols].astype(float))
        return hands, (first["too_wide"] & ~has).reshape(-1, num_o, num_p), counts

    starts = list(range(0, num_s, chunk))
    firsts = map_chunks(first_pass, starts, threads=threads)
    merge_counts(stats, (counts for _, _, counts in firsts))
    found = [hands for hands, _, _ in firsts]
    for start, (_, wide, _) in zip(starts, firsts, strict=True):
        too_wide[start : start + chunk] = wide
    if not found or not sum(len(f[0]) for f in found):
        return raw, too_wide.any(axis=(1, 2))
    site, orient, shift, depth = (np.concatenate(v) for v in zip(*found, strict=True))
    r = rot[site, orient]
    tcp = points[site] + r[:, :, 0] * shift[:, None] + r[:, :, 2] * depth[:, None]
    # Most hands of neighbouring samples centre onto the same grasp: judge each grasp once.
    # Deeper hands first: of a group of duplicates the deepest is the likeliest to bite.
    order = np.argsort(-depth, kind="stable")
    keep = np.sort(
        order[dedupe(r[order], tcp[order], config.duplicate_distance_m, math.radians(config.duplicate_angle_deg))]
    )
    add_count(stats, "duplicate", np.array([len(site) - len(keep)]))
    site, orient, shift = site[keep], orient[keep], shift[keep]

    # Pass 2, the centred hands: deepen again and judge width, bite and the antipodal flag.
    def second_pass(span: tuple[int, int]) -> tuple[np.ndarray, ...]:
        lo, hi = span
        sites = np.unique(site[lo:hi])
        local = np.searchsorted(sites, site[lo:hi])
        x, y, z, nx, _ = slab_coords(cloud, points[sites], rot[sites], half_y, core_y)
        rows = local * num_o + orient[lo:hi]
        sh = shift[lo:hi]
        second = outer_eval(x[rows] - sh.astype(np.float32)[:, None], y[rows], z[rows], nx[rows], hand)
        ok = second["accept"]
        counts: dict[str, int] = {}
        _count_second(counts, second, ok)
        # An edge pinch (steep contacts) is what is left where the part is wider than the opening.
        wide = site[lo:hi][~ok & (second["too_wide"] | (second["material"] & ~second["facing"]))]
        rr = rot[site[lo:hi][ok], orient[lo:hi][ok]]
        pos = points[site[lo:hi][ok]] + rr[:, :, 0] * sh[ok][:, None] + rr[:, :, 2] * second["depth"][ok][:, None]
        opening = second["width"][ok].astype(float)
        return wide, site[lo:hi][ok], rr, pos, opening, second["antipodal"][ok], counts

    bounds = np.searchsorted(site, np.arange(0, num_s + chunk, chunk))
    spans = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True) if lo != hi]
    seconds = map_chunks(second_pass, spans, threads=threads)
    merge_counts(stats, (chunk_result[-1] for chunk_result in seconds))
    viable = np.zeros(num_s, dtype=bool)
    for wide, held, rr, pos, opening, antipodal, _ in seconds:
        too_wide[wide] = True
        viable[held] = True
        raw.rotations.append(rr)
        raw.positions.append(pos)
        raw.openings.append(opening)
        raw.antipodal.append(antipodal)
    site_too_wide = too_wide.any(axis=(1, 2)) & ~viable
    return raw, site_too_wide


def outer_eval(
    xs: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    nx: np.ndarray | None,
    h: Hand,
    *,
    full: bool = True,
    palm_points: tuple[np.ndarray, ...] | None = None,
) -> dict[str, np.ndarray]:
    """Deepen open hands (points in hand coords at depth 0, broadcast (..., n_points)) and judge the grasp.

    With full=False only the depth and the extent of the material between the fingers are computed
    (enough to centre the hand); the centred pose then gets the full evaluation. `palm_points`
    (x, y, z) are further points that only the palm can meet.
    """
    m = h.margin
    half_open = 0.5 * h.opening
    inf = np.float32(np.inf)
    # Per point, independent of the lateral shift: the finger footprint grown by m (rounded corners)
    # reaches it if |x - finger centre| <= t/2 + reach; a finger first touches it after the hand has
    # moved z - m, the palm after z + length - m (points behind the start never meet the hand).
    out_y = np.maximum(np.abs(y) - h.half_width, 0.0)
    reach = 0.5 * h.thickness + np.sqrt(np.maximum(m * m - out_y * out_y, 0.0))
    finger_hit = np.where((z >= -h.length - m) & (out_y <= m), z - m, inf)
    palm_hit = np.where((np.abs(y) <= h.palm_half_y + m) & (z >= -h.length - h.palm_depth - m), z + h.length - m, inf)
    ax = np.abs(xs)
    hit = np.where(np.abs(ax - (half_open + 0.5 * h.thickness)) <= reach, finger_hit, inf)
    right_side = xs > 0
    d_right = np.where(right_side, hit, inf).min(axis=-1)
    d_left = np.where(right_side, inf, hit).min(axis=-1)
    d_palm = np.where(ax <= h.palm_half_x + m, palm_hit, inf).min(axis=-1)
    if palm_points is not None and palm_points[0].shape[-1]:
        px, py, pz = palm_points
        near_palm = (np.abs(py) <= h.palm_half_y + m) & (pz >= -h.length - h.palm_depth - m)
        p_hit = np.where(near_palm, pz + h.length - m, inf)
        d_palm = np.minimum(d_palm, np.where(np.abs(px) <= h.palm_half_x + m, p_hit, inf).min(axis=-1))
    free = np.minimum(np.minimum(d_right, d_left), d_palm)
    depth = np.minimum(np.floor(np.maximum(free, 0.0) / h.step + 1e-6) * h.step, h.max_depth).astype(xs.dtype)
    start_free = free >= 0.0
    # Closing region at that depth: between the inner faces, within the fingers' width and length.
    mid = (depth - 0.5 * h.length)[..., None]
    region = (ax < half_open) & (np.abs(z - mid) <= 0.5 * h.length) & (np.abs(y) <= h.half_width)
    x_lo = np.where(region, xs, inf).min(axis=-1)
    x_hi = np.where(region, xs, -inf).max(axis=-1)
    material = np.isfinite(x_lo) & start_free
    x_lo = np.where(material, x_lo, 0.0)
    x_hi = np.where(material, x_hi, 0.0)
    width = x_hi - x_lo
    fits = width <= h.opening - 2.0 * m
    # Both fingers stopped by material before the palm or full depth: the object widens past the opening.
    fingers_blocked = np.maximum(d_right, d_left) < np.minimum(d_palm, h.max_depth)
    out = {
        "start_free": start_free,
        "material": material,
        "fits": fits,
        "depth": depth,
        "x_lo": x_lo,
        "x_hi": x_hi,
        "width": width,
        "too_wide": fingers_blocked | (material & ~fits),
    }
    if not full:
        return out
    # Each jaw's contacts: the points within `band` of the extreme material on its side.
    jaw_r = region & (xs >= x_hi[..., None] - h.band)
    jaw_l = region & (xs <= x_lo[..., None] + h.band)
    # What each pad touches: the points within contact_band of the extreme material on its side.
    touch_r = region & (xs >= x_hi[..., None] - h.contact_band)
    touch_l = region & (xs <= x_lo[..., None] + h.contact_band)
    # Min bite: the pad contact must reach min_bite behind the fingertip, not just graze the part with it.
    deep = z <= (depth - h.min_bite)[..., None]
    bite = (touch_r & deep).any(axis=-1) & (touch_l & deep).any(axis=-1)
    cone_r = nx >= h.cos_friction  # NaN normals (edge and part points) never count
    cone_l = -nx >= h.cos_friction
    antipodal = ((jaw_r & cone_r).sum(axis=-1) >= MIN_JAW_POINTS) & ((jaw_l & cone_l).sum(axis=-1) >= MIN_JAW_POINTS)
    # A jaw that only meets surfaces steeper than max_contact_angle squeezes the part out (edge pinch).
    facing = (jaw_r & (nx >= h.cos_contact)).any(axis=-1) & (jaw_l & (-nx >= h.cos_contact)).any(axis=-1)
    # Corner pinch: a pad that touches no patch of surface facing it within the pair's friction cone
    # meets an edge or a corner only.
    pinch_free = ((touch_r & (nx >= h.cos_pair)).sum(axis=-1) >= MIN_JAW_POINTS) & (
        (touch_l & (-nx >= h.cos_pair)).sum(axis=-1) >= MIN_JAW_POINTS
    )
    out.update(
        bite=bite,
        facing=facing,
        pinch_free=pinch_free,
        antipodal=antipodal,
        accept=material & fits & bite & facing & pinch_free,
    )
    return out


def _count_first(stats: dict[str, int], first: dict[str, np.ndarray], has: np.ndarray) -> None:
    """Rejections of the first (uncentred) evaluation."""
    rejected = ~has
    too_wide = rejected & first["too_wide"]
    add_count(stats, "too_wide", too_wide)
    add_count(stats, "collision", rejected & ~too_wide & ~first["start_free"])
    add_count(stats, "no_material", rejected & ~too_wide & first["start_free"])


def _count_second(stats: dict[str, int], second: dict[str, np.ndarray], ok: np.ndarray) -> None:
    """Rejections of the centred evaluation."""
    rejected = ~ok
    too_wide = rejected & second["too_wide"]
    add_count(stats, "too_wide", too_wide)
    rest = rejected & ~too_wide
    add_count(stats, "collision", rest & ~second["start_free"])
    rest &= second["start_free"]
    add_count(stats, "no_material", rest & ~second["material"])
    rest &= second["material"]
    add_count(stats, "min_bite", rest & ~second["bite"])
    rest &= second["bite"]
    add_count(stats, "steep_contact", rest & ~second["facing"])
    add_count(stats, "corner_pinch", rest & second["facing"] & ~second["pinch_free"])
