"""Inner grasps: closed fingers put between two facing walls of a hole or cavity (found by a ray along
the surface normal), approached along the hole, deepened like outer hands, then opened onto the walls.
"""

from __future__ import annotations

import numpy as np
import trimesh

from graspstudio.core.config import SamplerConfig
from graspstudio.core.sampling.cloud import ReferenceCloud
from graspstudio.core.sampling.frames import local_frames, unit_or_perpendicular
from graspstudio.core.sampling.hand import (
    CHUNK_ELEMENTS,
    MIN_JAW_POINTS,
    Hand,
    HandPoses,
    add_count,
    hand_coords,
    map_chunks,
    masked_min,
    merge_counts,
)


def sample_inner(
    points: np.ndarray,
    face_normals: np.ndarray,
    cloud: ReferenceCloud,
    mesh: trimesh.Trimesh,
    hand: Hand,
    config: SamplerConfig,
    stats: dict[str, int],
    *,
    threads: int = 1,
) -> HandPoses:
    """Inner hands: closed fingers between two facing walls found by a ray along the surface normal.
    Chunks of hands are judged in `threads` threads (the same hands and counts as one)."""
    raw = HandPoses()
    hit_ok, distance = facing_walls(mesh, points, face_normals, hand.opening)
    narrow = hit_ok & (distance <= 2.0 * (hand.thickness + hand.margin))
    add_count(stats, "no_hole", ~hit_ok)
    add_count(stats, "hole_too_narrow", narrow)
    sites = np.nonzero(hit_ok & ~narrow)[0]
    if len(sites) == 0:
        return raw
    x_axis = face_normals[sites]
    centre = points[sites] + 0.5 * distance[sites, None] * x_axis
    _, axis = local_frames(points[sites], face_normals[sites], cloud, config.neighbour_radius_m, same_surface=True)
    # Approach directions perpendicular to the closing axis, starting from the hole's axis (the wall's
    # curvature axis), both ways round: a through hole can be entered from either side.
    u = axis - np.einsum("ij,ij->i", axis, x_axis)[:, None] * x_axis
    u = unit_or_perpendicular(u, x_axis)
    w = np.cross(x_axis, u)
    num_dirs = 2 * config.num_orientations
    phi = -np.pi + 2.0 * np.pi * np.arange(num_dirs) / num_dirs
    z_axis = u[:, None, :] * np.cos(phi)[None, :, None] + w[:, None, :] * np.sin(phi)[None, :, None]
    x_rep = np.broadcast_to(x_axis[:, None, :], z_axis.shape)
    y_axis = np.cross(z_axis, x_rep)
    rot = np.stack([x_rep, y_axis, z_axis], axis=-1).reshape(-1, 3, 3)
    origin = np.repeat(centre, num_dirs, axis=0)
    # Whole sites per chunk: the approach directions of one site are compared with each other.
    chunk = num_dirs * max(1, CHUNK_ELEMENTS // max(1, num_dirs * len(cloud.points)))

    def judge(start: int) -> tuple[np.ndarray, ...]:
        sl = slice(start, min(len(rot), start + chunk))
        r, o = rot[sl], origin[sl]
        x, y, z, nx = hand_coords(cloud, r, o)
        first = inner_eval(x, y, z, nx, hand)
        walls = first["walls"]
        # Approach along the hole: of a site's directions keep those with the most free depth (a
        # tilted hand only clears the rim by its tips, and the walls then push it out).
        free = np.where(walls, first["depth"], -1.0).reshape(-1, num_dirs)
        along = (free >= free.max(axis=1, keepdims=True) - 1e-9).reshape(-1) & walls
        shift = 0.5 * (first["x_right"] + first["x_left"])
        rows = np.nonzero(along)[0]
        second = inner_eval(x[rows] - shift[rows, None].astype(np.float32), y[rows], z[rows], nx[rows], hand)
        ok = second["accept"]
        counts: dict[str, int] = {}
        add_count(counts, "collision", ~walls & ~first["start_free"])
        add_count(counts, "no_walls", ~walls & first["start_free"])
        add_count(counts, "not_along_hole", walls & ~along)
        add_count(counts, "collision", ~ok & ~second["start_free"])
        add_count(counts, "no_walls", ~ok & second["start_free"] & ~second["walls"])
        add_count(counts, "too_wide", ~ok & second["walls"] & ~second["fits"])
        add_count(counts, "hole_too_narrow", ~ok & second["walls"] & second["fits"] & ~second["roomy"])
        rest = ~ok & second["walls"] & second["fits"] & second["roomy"]
        add_count(counts, "min_bite", rest & ~second["bite"])
        rest &= second["bite"]
        add_count(counts, "steep_contact", rest & ~second["facing"])
        contacts = np.zeros((int(ok.sum()), 2, 3))
        for jaw, (touch, wall) in enumerate(
            ((second["touch_r"], second["x_right"]), (second["touch_l"], second["x_left"]))
        ):
            touch, count = touch[ok], np.maximum(touch[ok].sum(axis=-1), 1)
            contacts[:, jaw, 0] = wall[ok]
            contacts[:, jaw, 1] = np.where(touch, y[rows][ok], 0.0).sum(axis=-1) / count
            contacts[:, jaw, 2] = np.where(touch, z[rows][ok], 0.0).sum(axis=-1) / count
        rows = rows[ok]
        rr = r[rows]
        tcp = o[rows] + rr[:, :, 0] * shift[rows, None] + rr[:, :, 2] * second["depth"][ok][:, None]
        contacts[:, :, 0] += shift[rows, None]
        contact = o[rows][:, None, :] + np.einsum("nij,nkj->nki", rr, contacts)
        return rr, tcp, second["width"][ok], second["antipodal"][ok], contact, counts

    judged = map_chunks(judge, list(range(0, len(rot), chunk)), threads=threads)
    merge_counts(stats, (chunk_result[-1] for chunk_result in judged))
    for rr, tcp, opening, antipodal, contact, _ in judged:
        raw.rotations.append(rr)
        raw.positions.append(tcp)
        raw.openings.append(opening)
        raw.antipodal.append(antipodal)
        raw.contacts.append(contact)
    return raw


def inner_eval(xs: np.ndarray, y: np.ndarray, z: np.ndarray, nx: np.ndarray, h: Hand) -> dict[str, np.ndarray]:
    """Deepen closed fingers (points in hand coords, origin between the walls) and judge the walls."""
    m = h.margin
    reach = z >= -h.length - m
    # Footprint of the closed finger pair grown by m with rounded corners (a point within m of it).
    out_y = np.maximum(np.abs(y) - h.half_width, 0.0) ** 2
    column = reach & (np.maximum(np.abs(xs) - h.thickness, 0.0) ** 2 + out_y <= m * m)
    d_fingers = masked_min(column, z - m)
    palm = (np.abs(y) <= h.palm_half_y + m) & (np.abs(xs) <= h.palm_half_x + m) & (z >= -h.length - h.palm_depth - m)
    d_palm = masked_min(palm, z + h.length - m)
    free = np.minimum(d_fingers, d_palm)
    start_free = free >= 0.0
    depth = np.minimum(np.floor(np.maximum(free, 0.0) / h.step + 1e-6) * h.step, h.max_depth).astype(xs.dtype)
    zr = z - depth[..., None]
    region = (np.abs(y) <= h.half_width) & (zr >= -h.length) & (zr <= 0.0) & start_free[..., None]
    right = region & (xs > 0.0)
    left = region & (xs < 0.0)
    x_right = masked_min(right, xs)
    x_left = -masked_min(left, -xs)
    walls = np.isfinite(x_right) & np.isfinite(x_left)
    x_right = np.where(walls, x_right, 0.0)
    x_left = np.where(walls, x_left, 0.0)
    width = x_right - x_left
    fits = width <= h.opening
    roomy = width > 2.0 * (h.thickness + m)
    jaw_r = right & (xs <= x_right[..., None] + h.band)
    jaw_l = left & (xs >= x_left[..., None] - h.band)
    with np.errstate(invalid="ignore"):
        # The fingers open outwards: the right wall must face -x, the left wall +x.
        cone_r = -nx >= h.cos_friction
        cone_l = nx >= h.cos_friction
    support = (jaw_r.sum(axis=-1) >= MIN_JAW_POINTS) & (jaw_l.sum(axis=-1) >= MIN_JAW_POINTS)
    facing = (jaw_r & (-nx >= h.cos_contact)).any(axis=-1) & (jaw_l & (nx >= h.cos_contact)).any(axis=-1)
    antipodal = ((jaw_r & cone_r).sum(axis=-1) >= MIN_JAW_POINTS) & ((jaw_l & cone_l).sum(axis=-1) >= MIN_JAW_POINTS)
    # What each finger's outer face touches: the wall points within contact_band of the nearest wall.
    touch_r = right & (xs <= x_right[..., None] + h.contact_band)
    touch_l = left & (xs >= x_left[..., None] - h.contact_band)
    # The fingers must reach past the wall contacts, not just graze the rim with their tips.
    deep = zr <= -h.min_bite
    bite = (touch_r & deep).any(axis=-1) & (touch_l & deep).any(axis=-1)
    # No corner-pinch rule inside a hole: the wall is concave and wraps round the finger, so a flat
    # finger meets it at its two side edges with normals symmetric about the closing axis (41.8° off it
    # in the ring's 30 mm hole with a 20 mm finger). Their sum pushes along the closing axis and the part
    # cannot pivot out between them, whatever each normal's angle to the friction cone: the outer rule
    # (a pad on a convex corner, which can roll off it) does not apply.
    pinch_free = np.ones_like(bite)
    walls &= support
    accept = walls & fits & roomy & bite & facing
    return {
        "start_free": start_free,
        "walls": walls,
        "fits": fits,
        "roomy": roomy,
        "bite": bite,
        "facing": facing,
        "pinch_free": pinch_free,
        "accept": accept,
        "touch_r": touch_r,
        "touch_l": touch_l,
        "depth": depth,
        "x_right": x_right,
        "x_left": x_left,
        "width": width,
        "antipodal": antipodal,
    }


def facing_walls(
    mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray, max_distance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: whether the ray along its normal meets a facing wall within max_distance, and how far."""
    distance = np.full(len(points), np.inf)
    locations, ray_index, tri_index = mesh.ray.intersects_location(points, normals, multiple_hits=True)
    if len(ray_index):
        d = np.einsum("ij,ij->i", locations - points[ray_index], normals[ray_index])
        # The nearest hit beyond the sample's own face; it must face back (the ray re-enters material).
        ahead = d > 1e-6
        d, ray_index, tri_index = d[ahead], ray_index[ahead], tri_index[ahead]
        order = np.lexsort((d, ray_index))
        d, ray_index, tri_index = d[order], ray_index[order], tri_index[order]
        first = np.ones(len(d), dtype=bool)
        first[1:] = ray_index[1:] != ray_index[:-1]
        d, ray_index, tri_index = d[first], ray_index[first], tri_index[first]
        facing = np.einsum("ij,ij->i", np.asarray(mesh.face_normals)[tri_index], normals[ray_index]) < -0.5
        distance[ray_index[facing]] = d[facing]
    return distance <= max_distance, distance
