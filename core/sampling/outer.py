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
from dataclasses import dataclass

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
    NearMissPose,
    add_count,
    map_chunks,
    merge_counts,
    slab_coords,
)


@dataclass
class OuterSearch:
    """What the outer search found: accepted hands, the samples too wide in every pose, near misses."""

    hands: HandPoses
    too_wide_sites: np.ndarray
    """Per sample: some pose was too wide and none was accepted."""
    near_misses: list[NearMissPose]


def sample_outer(
    points: np.ndarray,
    face_normals: np.ndarray,
    cloud: ReferenceCloud,
    hand: Hand,
    config: SamplerConfig,
    stats: dict[str, int],
    *,
    threads: int = 1,
    two_sided: np.ndarray | None = None,
) -> OuterSearch:
    """Outer hands at every sample in two families of orientations (turned about the curvature axis, and
    straddling the surface along it); also which samples were too wide in every pose, and near misses.
    Chunks of samples are judged in `threads` threads (the same hands and counts as one). Samples marked
    `two_sided` (an open component's, whose outside is unknown) are also approached from their other side."""
    sites = np.arange(len(points))
    if two_sided is not None and two_sided.any():
        sites = np.concatenate([sites, np.nonzero(two_sided)[0]])
    sign = np.ones(len(sites))
    sign[len(points) :] = -1.0
    site_points, site_normals = points[sites], face_normals[sites] * sign[:, None]
    normal, axis = local_frames(
        site_points, site_normals, cloud, config.neighbour_radius_m, fallback_axes=principal_axes(cloud.points)
    )
    angles = -0.5 * np.pi + np.pi * np.arange(config.num_orientations) / config.num_orientations
    # Hand axes per (sample, orientation): approach = -normal turned about the curvature axis (GPD).
    binormal = np.cross(axis, normal)
    cos, sin = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    a = axis[:, None, :]
    x_axis = binormal[:, None, :] * cos + np.cross(a, binormal[:, None, :]) * sin
    z_axis = -normal[:, None, :] * cos + np.cross(a, -normal[:, None, :]) * sin
    y_axis = np.cross(z_axis, x_axis)
    about_axis = np.stack([x_axis, y_axis, z_axis], axis=-1)  # (S, O, 3, 3): columns = hand axes in object coords
    first = _search(site_points, about_axis, cloud, hand, config, stats, threads=threads, back_off=False)
    # Straddling the surface (GPD's hand turned a quarter about its binormal): approach in the tangent plane,
    # both ways, closing across the surface, so one finger passes on each side of a wall or a rim. The first
    # turn approaches along the curvature axis (a cylinder's generator: a cup's rim from above); further turns
    # about the normal find a curved wall's meridian where the axis is ill-defined (a sphere's: a bowl).
    # Each turn's two hands share their y axis and so one slab of cloud points. The flipped copy of a
    # two-sided sample straddles it the same way (a half turn about the approach), so only the samples count.
    num = len(points)
    turns = np.pi * np.arange(config.num_straddle_turns) / max(1, config.num_straddle_turns)
    z_turned = [np.cos(t) * axis[:num] + np.sin(t) * binormal[:num] for t in turns]
    z_wall = np.concatenate([np.stack([z, -z], axis=1) for z in z_turned]) if len(turns) else np.zeros((0, 2, 3))
    x_wall = np.broadcast_to(np.tile(normal[:num], (len(turns), 1))[:, None, :], z_wall.shape)
    across = np.stack([x_wall, np.cross(z_wall, x_wall), z_wall], axis=-1)
    second = _search(
        np.tile(points, (len(turns), 1)), across, cloud, hand, config, stats, threads=threads, back_off=True
    )
    second = (second[0], second[1].reshape(-1, num).any(axis=0), second[2].reshape(-1, num).any(axis=0), second[3])
    hands = HandPoses()
    for found in (first, second):
        for name in ("rotations", "positions", "openings", "antipodal", "contacts"):
            getattr(hands, name).extend(getattr(found[0], name))
    wide = np.bincount(sites, weights=first[1], minlength=num) > 0
    held = np.bincount(sites, weights=first[2], minlength=num) > 0
    too_wide = (wide | second[1]) & ~(held | second[2])
    return OuterSearch(hands=hands, too_wide_sites=too_wide, near_misses=first[3] + second[3])


def _search(
    points: np.ndarray,
    rot: np.ndarray,
    cloud: ReferenceCloud,
    hand: Hand,
    config: SamplerConfig,
    stats: dict[str, int],
    *,
    threads: int,
    back_off: bool,
) -> tuple[HandPoses, np.ndarray, np.ndarray, list[NearMissPose]]:
    """One family of orientations `rot` (S, O, 3, 3; all O of a sample share the y axis): the accepted hands,
    per sample whether some pose was too wide and whether one was accepted, and near misses.

    With `back_off` a centred hand that fails a grasp-quality rule at its deepest free depth is tried again
    shallower, step by step (re-centred each time): a thin wall that curves away from the fingers (a bowl's
    rim) is held by the top of the pads, not at the full depth where the wall has already turned."""
    num_p = config.num_placements
    # Lateral placements: the hand shifted along its closing axis, sample point between the fingers.
    offsets = (np.arange(num_p) - 0.5 * (num_p - 1)) * (hand.opening / (num_p + 1)) if num_p > 1 else np.zeros(1)
    raw = HandPoses()
    num_s, num_o, num_p = rot.shape[0], rot.shape[1], len(offsets)
    too_wide = np.zeros((num_s, num_o, num_p), dtype=bool)
    viable = np.zeros(num_s, dtype=bool)
    half_y = hand.palm_half_y + hand.margin
    core_y = hand.half_width + hand.margin
    chunk = max(1, CHUNK_ELEMENTS // max(1, num_o * num_p * len(cloud.points) // 2))

    # Pass 1, every hand: deepen, find the material between the fingers and centre on it.
    def first_pass(start: int) -> tuple[tuple[np.ndarray, ...], np.ndarray, dict[str, int]]:
        sl = slice(start, min(num_s, start + chunk))
        x, y, z, _, _, k_core = slab_coords(cloud, points[sl], rot[sl], half_y, core_y)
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
        return raw, too_wide.any(axis=(1, 2)), viable, []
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
    def second_pass(span: tuple[int, int]) -> tuple:
        lo, hi = span
        sites = np.unique(site[lo:hi])
        local = np.searchsorted(sites, site[lo:hi])
        x, y, z, nx, nx_left, _ = slab_coords(cloud, points[sites], rot[sites], half_y, core_y)
        rows = local * num_o + orient[lo:hi]
        sh = shift[lo:hi]
        xr, yr, zr, nr = x[rows], y[rows], z[rows], nx[rows]
        nl = None if nx_left is None else nx_left[rows]
        second = outer_eval(xr - sh.astype(np.float32)[:, None], yr, zr, nr, hand, nx_left=nl)
        ok = second["accept"].copy()
        final = {key: second[key].copy() for key in ("depth", "width", "antipodal")}
        final_shift = sh.copy()
        contacts = _contacts(second, xr - sh.astype(np.float32)[:, None], yr, zr)
        if back_off:
            retry = ~ok & second["start_free"] & second["material"]
            for level in range(1, int(round(hand.max_depth / hand.step)) + 1):
                idx = np.nonzero(retry)[0]
                cap = second["depth"][idx] - level * hand.step
                idx, cap = idx[cap >= -1e-9], cap[cap >= -1e-9].astype(np.float32)
                if not len(idx):
                    break
                centre = outer_eval(
                    xr[idx] - sh[idx].astype(np.float32)[:, None], yr[idx], zr[idx], None, hand, full=False, cap=cap
                )
                moved = sh[idx] + 0.5 * (centre["x_lo"] + centre["x_hi"]) * centre["material"]
                x_moved = xr[idx] - moved.astype(np.float32)[:, None]
                nl_idx = None if nl is None else nl[idx]
                again = outer_eval(x_moved, yr[idx], zr[idx], nr[idx], hand, nx_left=nl_idx, cap=cap)
                good = again["accept"]
                rescued = idx[good]
                ok[rescued] = True
                retry[rescued] = False
                final_shift[rescued] = moved[good]
                for key, values in final.items():
                    values[rescued] = again[key][good]
                contacts[rescued] = _contacts(again, x_moved, yr[idx], zr[idx])[good]
        counts: dict[str, int] = {}
        _count_second(counts, second, ok)
        # An edge pinch (steep contacts) is what is left where the part is wider than the opening.
        wide = site[lo:hi][~ok & (second["too_wide"] | (second["material"] & ~second["facing"]))]
        rr = rot[site[lo:hi][ok], orient[lo:hi][ok]]
        origin = points[site[lo:hi][ok]] + rr[:, :, 0] * final_shift[ok][:, None]
        pos = origin + rr[:, :, 2] * final["depth"][ok][:, None]
        contact = origin[:, None, :] + np.einsum("nij,nkj->nki", rr, contacts[ok])
        misses = _near_misses(second, ~ok, rot[site[lo:hi], orient[lo:hi]], points[site[lo:hi]], sh, hand)
        opening = final["width"][ok].astype(float)
        return wide, site[lo:hi][ok], rr, pos, opening, final["antipodal"][ok], contact, misses, counts

    bounds = np.searchsorted(site, np.arange(0, num_s + chunk, chunk))
    spans = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True) if lo != hi]
    seconds = map_chunks(second_pass, spans, threads=threads)
    merge_counts(stats, (chunk_result[-1] for chunk_result in seconds))
    misses: list[NearMissPose] = []
    for wide, held, rr, pos, opening, antipodal, contact, chunk_misses, _ in seconds:
        too_wide[wide] = True
        viable[held] = True
        raw.rotations.append(rr)
        raw.positions.append(pos)
        raw.openings.append(opening)
        raw.antipodal.append(antipodal)
        raw.contacts.append(contact)
        misses.extend(chunk_misses)
    return raw, too_wide.any(axis=(1, 2)), viable, misses


def _contacts(judged: dict[str, np.ndarray], xs: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(n, 2, 3) hand-coordinate contact of each jaw (right, left): its extreme material, at the mean y and z
    of the points its pad touches (the hand's origin at the sample, shifted; depth 0)."""
    out = np.zeros((len(xs), 2, 3))
    for jaw, (touch, extreme) in enumerate(((judged["touch_r"], judged["x_hi"]), (judged["touch_l"], judged["x_lo"]))):
        count = np.maximum(touch.sum(axis=-1), 1)
        out[:, jaw, 0] = extreme
        out[:, jaw, 1] = np.where(touch, y, 0.0).sum(axis=-1) / count
        out[:, jaw, 2] = np.where(touch, z, 0.0).sum(axis=-1) / count
    return out


NEAR_MISS_RULES = ("too_wide", "min_bite", "steep_contact", "corner_pinch")
"""The rules a centred, collision-free hand with material between its fingers can fail (a near miss fails few)."""
NEAR_MISSES_PER_CHUNK = 4


def _near_misses(
    judged: dict[str, np.ndarray],
    rejected: np.ndarray,
    rot: np.ndarray,
    origins: np.ndarray,
    shift: np.ndarray,
    hand: Hand,
) -> list[NearMissPose]:
    """Rejected hands by the first rule they failed, those that failed fewest rules and then by the least first
    (a few per rule)."""
    passed = {
        "too_wide": judged["fits"],
        "min_bite": judged["bite"],
        "steep_contact": judged["facing"],
        "corner_pinch": judged["pinch_free"],
    }
    base = rejected & judged["start_free"] & judged["material"]
    failures = sum((~passed[rule]).astype(np.int32) for rule in NEAR_MISS_RULES)
    shortfall = {
        "too_wide": judged["width"] - (hand.opening - 2.0 * hand.margin),
        "min_bite": hand.min_bite - judged["bite_reach"],
    }
    out = []
    earlier = np.zeros_like(base)
    for rule in NEAR_MISS_RULES:
        first_failed = base & ~passed[rule] & ~earlier
        earlier |= ~passed[rule]
        idx = np.nonzero(first_failed)[0]
        key = shortfall[rule][idx] if rule in shortfall else np.zeros(len(idx))
        idx = idx[np.lexsort((key, failures[idx]))]
        for i in idx[:NEAR_MISSES_PER_CHUNK]:
            r = rot[i]
            tcp = origins[i] + r[:, 0] * shift[i] + r[:, 2] * float(judged["depth"][i])
            miss = float(shortfall[rule][i]) if rule in shortfall else None
            out.append(NearMissPose(rule, r.copy(), tcp, float(judged["width"][i]), miss, int(failures[i])))
    return out


def outer_eval(
    xs: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    nx: np.ndarray | None,
    h: Hand,
    *,
    full: bool = True,
    palm_points: tuple[np.ndarray, ...] | None = None,
    nx_left: np.ndarray | None = None,
    cap: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Deepen open hands (points in hand coords at depth 0, broadcast (..., n_points)) and judge the grasp.

    With full=False only the depth and the extent of the material between the fingers are computed
    (enough to centre the hand); the centred pose then gets the full evaluation. `palm_points`
    (x, y, z) are further points that only the palm can meet. `nx` is the normals' x as the right jaw
    meets them, `nx_left` as the left jaw does (default -nx; the same |nx| on two-sided surfaces).
    `cap` (per hand) limits the depth: a hand free at some depth is free at every shallower one.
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
    if cap is not None:
        depth = np.minimum(depth, cap)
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
    behind = depth[..., None] - z
    bite_reach = np.minimum(np.where(touch_r, behind, 0.0).max(axis=-1), np.where(touch_l, behind, 0.0).max(axis=-1))
    if nx_left is None:
        nx_left = -nx
    cone_r = nx >= h.cos_friction  # NaN normals (edge and part points) never count
    cone_l = nx_left >= h.cos_friction
    antipodal = ((jaw_r & cone_r).sum(axis=-1) >= MIN_JAW_POINTS) & ((jaw_l & cone_l).sum(axis=-1) >= MIN_JAW_POINTS)
    # A jaw that only meets surfaces steeper than max_contact_angle squeezes the part out (edge pinch).
    facing = (jaw_r & (nx >= h.cos_contact)).any(axis=-1) & (jaw_l & (nx_left >= h.cos_contact)).any(axis=-1)
    # Corner pinch: a pad that touches no patch of surface facing it within the pair's friction cone
    # meets an edge or a corner only.
    pinch_free = ((touch_r & (nx >= h.cos_pair)).sum(axis=-1) >= MIN_JAW_POINTS) & (
        (touch_l & (nx_left >= h.cos_pair)).sum(axis=-1) >= MIN_JAW_POINTS
    )
    out.update(
        touch_r=touch_r,
        touch_l=touch_l,
        bite_reach=bite_reach,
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
