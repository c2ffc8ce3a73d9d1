"""GPD-style grasp candidate sampler on the object's CAD mesh (DESIGN §7).

The method of GPD (atenpas/gpd) adapted to an exact mesh instead of a noisy cloud:

1. area-weighted surface samples with exact face normals, plus a dense seeded reference cloud
   (KD-tree) of the surface;
2. a local frame per sample from its neighbours' normals (M = sum n n^T: largest eigenvector = normal,
   smallest = curvature axis);
3. outer grasps: hands approaching into the surface, turned about the curvature axis over
   [-pi/2, pi/2), shifted laterally along the closing axis, deepened in steps while the fingers and
   the palm stay free; kept when object material lies between the fingers, then centred on it;
4. inner grasps: closed fingers put between two facing walls of a hole or cavity (found by a ray
   along the surface normal), approached along the hole, deepened the same way;
5. near-duplicates removed, an even spread kept (farthest-point order), ids assigned.

All collision tests are "cloud points inside a (margin-grown) box", vectorised over points and hand
poses. Deepening is computed in closed form: moving a box along its own z axis, the first point it
meets is the footprint point with the smallest z, so no per-step loop is needed; the result is
rounded down to whole `deepen_step_m` steps like GPD's stepwise deepening.

Hand coordinates are the g_ref frame (+z approach, +x closing axis, +y finger width, TCP at the
closed fingertips). The output `gripper_T_object` is the object pose in g_ref (DESIGN §2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.config import SamplerConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.geometry.transforms import Pose, matrix_to_quat
from graspstudio.core.vocabulary import SAMPLING_MODES

SOURCE = "sampler"
MIN_JAW_POINTS = 3
"""Antipodal flag: contact points needed inside the friction cone on each jaw (GPD's antipodal test)."""
FLAT_EIGENVALUE = 1e-3
"""Below this (normalised) middle eigenvalue the neighbourhood is flat and its curvature axis undefined."""
_CHUNK_ELEMENTS = 300_000  # hand poses x cloud points evaluated at once (bounds memory)
_EDGE_ANGLE_RAD = math.radians(20.0)  # mesh edges sharper than this get extra cloud points
_PART_OUTSIDE_M = 2e-4  # collision-part surface further outside the mesh than this joins the cloud


@dataclass(frozen=True)
class SampleResult:
    """What the sampler produced: candidates, the number of surface samples, rejection counts, a message."""

    candidates: tuple[Candidate, ...]
    num_points: int
    """Surface points sampled (the grasp sites, `num_samples`)."""
    stats: dict[str, int] = field(default_factory=dict)
    """Rejections per reason: collision, no_material, too_wide, shallow, steep_contact (per hand pose tried);
    no_hole, hole_too_narrow (per surface sample or inner hand), not_along_hole, no_walls (inner hands);
    duplicate, over_cap (per grasp)."""
    message: str = ""
    """Empty when there are candidates; otherwise a one-line explanation."""


@dataclass(frozen=True)
class _Hand:
    """Finger/palm dimensions and the sampler's margins, in metres."""

    opening: float
    length: float
    half_width: float
    thickness: float
    palm_half_x: float
    palm_half_y: float
    palm_depth: float
    margin: float
    step: float
    max_depth: float
    min_bite: float
    band: float
    cos_friction: float
    cos_contact: float


@dataclass(frozen=True)
class _Cloud:
    """Reference cloud: points (n, 3), outward normals (n, 3; NaN where not a face sample), KD-tree of face samples."""

    points: np.ndarray
    normals: np.ndarray
    surface_tree: cKDTree
    surface_normals: np.ndarray


@dataclass
class _Raw:
    """Accepted hand poses before duplicate removal (object_T_gripper rotation and TCP position)."""

    rotations: list[np.ndarray] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    openings: list[np.ndarray] = field(default_factory=list)
    antipodal: list[np.ndarray] = field(default_factory=list)


# ----------------------------------------------------------------------------------------------
# Entry point, cloud and local frames
# ----------------------------------------------------------------------------------------------


def sample_candidates(obj: PreparedObject, fingers: FingerGeometry, config: SamplerConfig, *,
                      mode: str = "outer") -> SampleResult:
    """Sample GPD-style outer and/or inner grasp candidates on the object's mesh."""
    if mode not in SAMPLING_MODES:
        raise ConfigError(f"sampler mode must be one of {', '.join(SAMPLING_MODES)}, got {mode!r}")
    _check_config(config)
    hand = _hand(fingers, config)
    seeds = np.random.SeedSequence(config.seed).spawn(3)
    mesh = obj.mesh
    sample_points, sample_faces = trimesh.sample.sample_surface(mesh, config.num_samples,
                                                                seed=np.random.default_rng(seeds[0]))
    sample_points = np.array(sample_points, dtype=np.float64)
    sample_normals = np.array(np.asarray(mesh.face_normals)[sample_faces], dtype=np.float64)
    cloud_points = int(np.clip(obj.mesh.area / config.cloud_spacing_m**2, 1000, 20000))
    cloud = _reference_cloud(obj, cloud_points, seed=np.random.default_rng(seeds[1]))
    stats: dict[str, int] = {}
    per_mode: dict[str, _Raw] = {}
    too_wide_sites = np.zeros(len(sample_points), dtype=bool)
    if mode in ("outer", "both"):
        per_mode["outer"], too_wide_sites = _sample_outer(sample_points, sample_normals, cloud, hand, config, stats)
    if mode in ("inner", "both"):
        per_mode["inner"] = _sample_inner(sample_points, sample_normals, cloud, mesh, hand, config, stats)
    candidates = _finish(per_mode, config, stats)
    message = ""
    if not candidates:
        message = _empty_message(mode, hand, stats, too_wide_sites, config.max_candidates)
    return SampleResult(candidates=tuple(candidates), num_points=int(len(sample_points)),
                        stats={k: int(v) for k, v in sorted(stats.items()) if v}, message=message)


def _reference_cloud(obj: PreparedObject, count: int, *, seed: np.random.Generator | int = 0) -> _Cloud:
    """Dense collision cloud: face samples (with normals), points along sharp edges, bulging collision parts."""
    mesh = obj.mesh
    rng = np.random.default_rng(seed)
    points, faces = trimesh.sample.sample_surface(mesh, count, seed=rng)
    normals = np.asarray(mesh.face_normals)[faces]
    spacing = math.sqrt(float(mesh.area) / max(count, 1))
    extra = [_edge_points(mesh, spacing)]
    tree = cKDTree(points)
    # MuJoCo collides the convex parts, which may bulge ~1 mm out of the mesh (into holes): add that skin.
    for vertices, _ in obj.parts:
        try:
            hull = trimesh.convex.convex_hull(np.asarray(vertices))
        except Exception:  # a degenerate part: the mesh samples cover it
            continue
        n = max(16, int(round(hull.area / spacing**2)))
        part_points, _ = trimesh.sample.sample_surface(hull, n, seed=rng)
        _, nearest = tree.query(part_points)
        outside = np.einsum("ij,ij->i", part_points - points[nearest], normals[nearest]) > _PART_OUTSIDE_M
        extra.append(part_points[outside])
    extra_points = np.concatenate(extra)
    # Plain float64 arrays (trimesh's tracked arrays cost a hook per numpy call).
    all_points = np.array(np.concatenate([points, extra_points]), dtype=np.float64)
    all_normals = np.array(np.concatenate([normals, np.full_like(extra_points, np.nan)]), dtype=np.float64)
    return _Cloud(points=all_points, normals=all_normals, surface_tree=tree,
                  surface_normals=np.array(normals, dtype=np.float64))


def _local_frames(points: np.ndarray, face_normals: np.ndarray, cloud: _Cloud, radius_m: float, *,
                 same_surface: bool = False, fallback_axes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """GPD local frames: (normals, curvature axes), each (n, 3), from the neighbours' normals within radius_m."""
    neighbours = cloud.surface_tree.query_ball_point(points, r=radius_m)
    counts = np.array([len(nb) for nb in neighbours], dtype=np.int64)
    owner = np.repeat(np.arange(len(points)), counts)
    flat_index = np.concatenate([np.asarray(nb, dtype=np.int64) for nb in neighbours]) if counts.sum() else \
        np.zeros(0, dtype=np.int64)
    nb_normals = cloud.surface_normals[flat_index]
    weights = np.ones(len(flat_index))
    if same_surface:
        # Only normals of the same surface (within 60 deg): a hole wall's axis without the rim faces.
        weights = (np.einsum("ij,ij->i", nb_normals, face_normals[owner]) > 0.5).astype(float)
    outer = np.einsum("i,ij,ik->ijk", weights, nb_normals, nb_normals).reshape(-1, 9)
    m = np.zeros((len(points), 9))
    np.add.at(m, owner, outer)
    m = m.reshape(-1, 3, 3) + np.einsum("ij,ik->ijk", face_normals, face_normals)  # the sample's own normal
    eigvals, eigvecs = np.linalg.eigh(m)  # ascending
    normal = eigvecs[:, :, 2]
    normal *= np.where(np.einsum("ij,ij->i", normal, face_normals) < 0, -1.0, 1.0)[:, None]
    axis = eigvecs[:, :, 0]
    # A flat neighbourhood has no curvature axis (any in-plane direction is an eigenvector): take the
    # object's longest principal direction in the tangent plane instead, so hands line up with the part.
    flat = eigvals[:, 1] / np.maximum(eigvals.sum(axis=1), 1e-12) < FLAT_EIGENVALUE
    if fallback_axes is not None and flat.any():
        axis[flat] = _tangent_axis(normal[flat], fallback_axes)
    axis -= np.einsum("ij,ij->i", axis, normal)[:, None] * normal
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return normal, axis


# ----------------------------------------------------------------------------------------------
# Outer grasps
# ----------------------------------------------------------------------------------------------


def _sample_outer(points: np.ndarray, face_normals: np.ndarray, cloud: _Cloud, hand: _Hand, config: SamplerConfig,
                  stats: dict[str, int]) -> tuple[_Raw, np.ndarray]:
    """Outer hands at every sample; also which samples were too wide for the gripper in every pose."""
    normal, axis = _local_frames(points, face_normals, cloud, config.neighbour_radius_m,
                                fallback_axes=_principal_axes(cloud.points))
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
    raw = _Raw()
    num_s, num_o, num_p = rot.shape[0], rot.shape[1], len(offsets)
    too_wide = np.zeros((num_s, num_o, num_p), dtype=bool)
    half_y = hand.palm_half_y + hand.margin
    core_y = hand.half_width + hand.margin
    chunk = max(1, _CHUNK_ELEMENTS // max(1, num_o * num_p * len(cloud.points) // 2))
    # Pass 1, every hand: deepen, find the material between the fingers and centre on it.
    found: list[tuple[np.ndarray, ...]] = []
    for start in range(0, num_s, chunk):
        sl = slice(start, min(num_s, start + chunk))
        x, y, z, _, k_core = _slab_coords(cloud, points[sl], rot[sl], half_y, core_y)
        # Only where the material is matters here (to centre on it): every other point is enough;
        # the points beyond the fingers' width are only tested against the palm.
        off32 = offsets.astype(np.float32)[None, :, None]
        first = _outer_eval(x[:, None, :k_core:2] - off32, y[:, None, :k_core:2], z[:, None, :k_core:2], None, hand,
                            full=False, palm_points=(x[:, None, k_core::2] - off32, y[:, None, k_core::2],
                                                     z[:, None, k_core::2]))
        has = first["material"]
        _count(stats, first, has)
        too_wide[sl] = (first["too_wide"] & ~has).reshape(-1, num_o, num_p)
        rows, cols = np.nonzero(has)
        shift = offsets[cols] + 0.5 * (first["x_lo"] + first["x_hi"])[rows, cols]
        found.append((rows // num_o + start, rows % num_o, shift, first["depth"][rows, cols].astype(float)))
    if not found or not sum(len(f[0]) for f in found):
        return raw, too_wide.any(axis=(1, 2))
    site, orient, shift, depth = (np.concatenate(v) for v in zip(*found))
    r = rot[site, orient]
    tcp = points[site] + r[:, :, 0] * shift[:, None] + r[:, :, 2] * depth[:, None]
    # Most hands of neighbouring samples centre onto the same grasp: judge each grasp once.
    # Deeper hands first: of a group of duplicates the deepest is the likeliest to bite.
    order = np.argsort(-depth, kind="stable")
    keep = np.sort(order[_dedupe(r[order], tcp[order], config.duplicate_distance_m,
                                 math.radians(config.duplicate_angle_deg))])
    _add(stats, "duplicate", np.array([len(site) - len(keep)]))
    site, orient, shift = site[keep], orient[keep], shift[keep]
    viable = np.zeros(num_s, dtype=bool)
    # Pass 2, the centred hands: deepen again and judge width, bite and the antipodal flag.
    bounds = np.searchsorted(site, np.arange(0, num_s + chunk, chunk))
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        if lo == hi:
            continue
        sites = np.unique(site[lo:hi])
        local = np.searchsorted(sites, site[lo:hi])
        x, y, z, nx, _ = _slab_coords(cloud, points[sites], rot[sites], half_y, core_y)
        rows = local * num_o + orient[lo:hi]
        sh = shift[lo:hi]
        second = _outer_eval(x[rows] - sh.astype(np.float32)[:, None], y[rows], z[rows], nx[rows], hand)
        ok = second["accept"]
        _count_second(stats, second, ok)
        # An edge pinch (steep contacts) is what is left where the part is wider than the opening.
        too_wide[site[lo:hi][~ok & (second["too_wide"] | (second["material"] & ~second["facing"]))]] = True
        viable[site[lo:hi][ok]] = True
        rr = rot[site[lo:hi][ok], orient[lo:hi][ok]]
        pos = points[site[lo:hi][ok]] + rr[:, :, 0] * sh[ok][:, None] + rr[:, :, 2] * second["depth"][ok][:, None]
        raw.rotations.append(rr)
        raw.positions.append(pos)
        raw.openings.append(second["width"][ok].astype(float))
        raw.antipodal.append(second["antipodal"][ok])
    site_too_wide = too_wide.any(axis=(1, 2)) & ~viable
    return raw, site_too_wide


def _outer_eval(xs: np.ndarray, y: np.ndarray, z: np.ndarray, nx: np.ndarray | None, h: _Hand, *,
                full: bool = True, palm_points: tuple[np.ndarray, ...] | None = None) -> dict[str, np.ndarray]:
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
    out = {"start_free": start_free, "material": material, "fits": fits, "depth": depth, "x_lo": x_lo,
           "x_hi": x_hi, "width": width, "too_wide": fingers_blocked | (material & ~fits)}
    if not full:
        return out
    # Each jaw's contacts: the points within `band` of the extreme material on its side.
    jaw_r = region & (xs >= x_hi[..., None] - h.band)
    jaw_l = region & (xs <= x_lo[..., None] + h.band)
    deep = z <= (depth - h.min_bite)[..., None]
    bite = (jaw_r & deep).any(axis=-1) & (jaw_l & deep).any(axis=-1)
    cone_r = nx >= h.cos_friction  # NaN normals (edge and part points) never count
    cone_l = -nx >= h.cos_friction
    antipodal = ((jaw_r & cone_r).sum(axis=-1) >= MIN_JAW_POINTS) & ((jaw_l & cone_l).sum(axis=-1) >= MIN_JAW_POINTS)
    # A jaw that only meets surfaces steeper than max_contact_angle squeezes the part out (edge pinch).
    facing = (jaw_r & (nx >= h.cos_contact)).any(axis=-1) & (jaw_l & (-nx >= h.cos_contact)).any(axis=-1)
    out.update(bite=bite, facing=facing, antipodal=antipodal, accept=material & fits & bite & facing)
    return out


def _count(stats: dict[str, int], first: dict[str, np.ndarray], has: np.ndarray) -> None:
    """Rejections of the first (uncentred) evaluation."""
    rejected = ~has
    too_wide = rejected & first["too_wide"]
    _add(stats, "too_wide", too_wide)
    _add(stats, "collision", rejected & ~too_wide & ~first["start_free"])
    _add(stats, "no_material", rejected & ~too_wide & first["start_free"])


def _count_second(stats: dict[str, int], second: dict[str, np.ndarray], ok: np.ndarray) -> None:
    """Rejections of the centred evaluation."""
    rejected = ~ok
    too_wide = rejected & second["too_wide"]
    _add(stats, "too_wide", too_wide)
    rest = rejected & ~too_wide
    _add(stats, "collision", rest & ~second["start_free"])
    rest &= second["start_free"]
    _add(stats, "no_material", rest & ~second["material"])
    rest &= second["material"]
    _add(stats, "shallow", rest & ~second["bite"])
    _add(stats, "steep_contact", rest & second["bite"] & ~second["facing"])


# ----------------------------------------------------------------------------------------------
# Inner grasps
# ----------------------------------------------------------------------------------------------


def _sample_inner(points: np.ndarray, face_normals: np.ndarray, cloud: _Cloud, mesh: trimesh.Trimesh, hand: _Hand,
                  config: SamplerConfig, stats: dict[str, int]) -> _Raw:
    """Inner hands: closed fingers between two facing walls found by a ray along the surface normal."""
    raw = _Raw()
    hit_ok, distance = _facing_walls(mesh, points, face_normals, hand.opening)
    narrow = hit_ok & (distance <= 2.0 * (hand.thickness + hand.margin))
    _add(stats, "no_hole", ~hit_ok)
    _add(stats, "hole_too_narrow", narrow)
    sites = np.nonzero(hit_ok & ~narrow)[0]
    if len(sites) == 0:
        return raw
    x_axis = face_normals[sites]
    centre = points[sites] + 0.5 * distance[sites, None] * x_axis
    _, axis = _local_frames(points[sites], face_normals[sites], cloud, config.neighbour_radius_m, same_surface=True)
    # Approach directions perpendicular to the closing axis, starting from the hole's axis (the wall's
    # curvature axis), both ways round: a through hole can be entered from either side.
    u = axis - np.einsum("ij,ij->i", axis, x_axis)[:, None] * x_axis
    u = _unit_or_perpendicular(u, x_axis)
    w = np.cross(x_axis, u)
    num_dirs = 2 * config.num_orientations
    phi = -np.pi + 2.0 * np.pi * np.arange(num_dirs) / num_dirs
    z_axis = u[:, None, :] * np.cos(phi)[None, :, None] + w[:, None, :] * np.sin(phi)[None, :, None]
    x_rep = np.broadcast_to(x_axis[:, None, :], z_axis.shape)
    y_axis = np.cross(z_axis, x_rep)
    rot = np.stack([x_rep, y_axis, z_axis], axis=-1).reshape(-1, 3, 3)
    origin = np.repeat(centre, num_dirs, axis=0)
    # Whole sites per chunk: the approach directions of one site are compared with each other.
    chunk = num_dirs * max(1, _CHUNK_ELEMENTS // max(1, num_dirs * len(cloud.points)))
    for start in range(0, len(rot), chunk):
        sl = slice(start, min(len(rot), start + chunk))
        r, o = rot[sl], origin[sl]
        x, y, z, nx = _to_hand(cloud, r, o)
        first = _inner_eval(x, y, z, nx, hand)
        walls = first["walls"]
        # Approach along the hole: of a site's directions keep those with the most free depth (a
        # tilted hand only clears the rim by its tips, and the walls then push it out).
        free = np.where(walls, first["depth"], -1.0).reshape(-1, num_dirs)
        along = (free >= free.max(axis=1, keepdims=True) - 1e-9).reshape(-1) & walls
        shift = 0.5 * (first["x_right"] + first["x_left"])
        rows = np.nonzero(along)[0]
        second = _inner_eval(x[rows] - shift[rows, None].astype(np.float32), y[rows], z[rows], nx[rows], hand)
        ok = second["accept"]
        _add(stats, "collision", ~walls & ~first["start_free"])
        _add(stats, "no_walls", ~walls & first["start_free"])
        _add(stats, "not_along_hole", walls & ~along)
        _add(stats, "collision", ~ok & ~second["start_free"])
        _add(stats, "no_walls", ~ok & second["start_free"] & ~second["walls"])
        _add(stats, "too_wide", ~ok & second["walls"] & ~second["fits"])
        _add(stats, "hole_too_narrow", ~ok & second["walls"] & second["fits"] & ~second["roomy"])
        rest = ~ok & second["walls"] & second["fits"] & second["roomy"]
        _add(stats, "shallow", rest & ~second["bite"])
        _add(stats, "steep_contact", rest & second["bite"] & ~second["facing"])
        rows = rows[ok]
        rr = r[rows]
        tcp = o[rows] + rr[:, :, 0] * shift[rows, None] + rr[:, :, 2] * second["depth"][ok][:, None]
        raw.rotations.append(rr)
        raw.positions.append(tcp)
        raw.openings.append(second["width"][ok])
        raw.antipodal.append(second["antipodal"][ok])
    return raw


def _inner_eval(xs: np.ndarray, y: np.ndarray, z: np.ndarray, nx: np.ndarray, h: _Hand) -> dict[str, np.ndarray]:
    """Deepen closed fingers (points in hand coords, origin between the walls) and judge the walls."""
    m = h.margin
    reach = z >= -h.length - m
    # Footprint of the closed finger pair grown by m with rounded corners (a point within m of it).
    out_y = np.maximum(np.abs(y) - h.half_width, 0.0) ** 2
    column = reach & (np.maximum(np.abs(xs) - h.thickness, 0.0) ** 2 + out_y <= m * m)
    d_fingers = _masked_min(column, z - m)
    palm = (np.abs(y) <= h.palm_half_y + m) & (np.abs(xs) <= h.palm_half_x + m) & (z >= -h.length - h.palm_depth - m)
    d_palm = _masked_min(palm, z + h.length - m)
    free = np.minimum(d_fingers, d_palm)
    start_free = free >= 0.0
    depth = np.minimum(np.floor(np.maximum(free, 0.0) / h.step + 1e-6) * h.step, h.max_depth).astype(xs.dtype)
    zr = z - depth[..., None]
    region = (np.abs(y) <= h.half_width) & (zr >= -h.length) & (zr <= 0.0) & start_free[..., None]
    right = region & (xs > 0.0)
    left = region & (xs < 0.0)
    x_right = _masked_min(right, xs)
    x_left = -_masked_min(left, -xs)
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
    # The fingers must reach past the wall contacts, not just graze the rim with their tips.
    deep = zr <= -h.min_bite
    bite = (jaw_r & deep).any(axis=-1) & (jaw_l & deep).any(axis=-1)
    walls &= support
    accept = walls & fits & roomy & bite & facing
    return {
        "start_free": start_free, "walls": walls, "fits": fits, "roomy": roomy, "bite": bite, "facing": facing,
        "accept": accept,
        "depth": depth,
        "x_right": x_right, "x_left": x_left, "width": width, "antipodal": antipodal,
    }


def _facing_walls(mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray,
                  max_distance: float) -> tuple[np.ndarray, np.ndarray]:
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


# ----------------------------------------------------------------------------------------------
# Duplicates, spread, output
# ----------------------------------------------------------------------------------------------


def _finish(per_mode: dict[str, _Raw], config: SamplerConfig, stats: dict[str, int]) -> list[Candidate]:
    """Remove near-duplicates per mode, keep an even spread of at most max_candidates, build Candidates."""
    rots, poss, opens, antis, modes = [], [], [], [], []
    for mode, raw in per_mode.items():
        if not raw.rotations:
            continue
        r = np.concatenate(raw.rotations)
        if len(r) == 0:
            continue
        p = np.concatenate(raw.positions)
        o = np.concatenate(raw.openings)
        a = np.concatenate(raw.antipodal)
        # Among duplicates keep the antipodal one (stable: generation order otherwise).
        order = np.argsort(~a, kind="stable")
        keep = order[_dedupe(r[order], p[order], config.duplicate_distance_m, math.radians(config.duplicate_angle_deg))]
        keep.sort()
        _add(stats, "duplicate", np.array([len(r) - len(keep)]))
        rots.append(r[keep]); poss.append(p[keep]); opens.append(o[keep]); antis.append(a[keep])
        modes.append(np.full(len(keep), mode))
    if not rots:
        return []
    r, p, o, a, md = (np.concatenate(v) for v in (rots, poss, opens, antis, modes))
    if len(r) > config.max_candidates:
        chosen = np.sort(_farthest_order(r, p, md, config.max_candidates))
        _add(stats, "over_cap", np.array([len(r) - len(chosen)]))
        r, p, o, a, md = r[chosen], p[chosen], o[chosen], a[chosen], md[chosen]
    # object_T_gripper -> gripper_T_object (the candidate convention).
    object_T_gripper = np.zeros((len(r), 4, 4))
    object_T_gripper[:, :3, :3] = r
    object_T_gripper[:, :3, 3] = p
    object_T_gripper[:, 3, 3] = 1.0
    rot_t = np.swapaxes(r, 1, 2)
    pos = -np.einsum("nij,nj->ni", rot_t, p)
    quats = matrix_to_quat(rot_t)
    return [
        Candidate(id=i, mode=str(md[i]), gripper_T_object=Pose.from_arrays(pos[i], quats[i]),
                  opening_m=float(o[i]), antipodal=bool(a[i]), source=SOURCE)
        for i in range(len(r))
    ]


def _symmetric_angle(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Rotation angle between hand orientations, a 180 deg turn about the approach counting as the same."""
    prod = ra * rb  # (..., 3, 3) elementwise; column sums give the diagonal of ra^T rb
    diag = prod.sum(axis=-2)
    trace = diag.sum(axis=-1)
    flipped = -diag[..., 0] - diag[..., 1] + diag[..., 2]
    cos = (np.maximum(trace, flipped) - 1.0) * 0.5
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _dedupe(rot: np.ndarray, pos: np.ndarray, distance: float, angle: float) -> np.ndarray:
    """Indices kept by greedy suppression of poses closer than distance and angle (input order = priority)."""
    n = len(rot)
    if n < 2 or distance <= 0:
        return np.arange(n)
    # Collapse near-identical poses first (same cell of a grid finer than the tolerances), so that
    # dense clusters do not explode the pair list; the first of each cell (priority order) stays.
    step = np.array([0.5 * distance / math.sqrt(3.0)] * 3)
    x_axis = rot[:, :, 0] * np.where(_canonical_sign(rot[:, :, 0]), 1.0, -1.0)[:, None]  # 180 deg about z
    cells = np.concatenate([np.floor(pos / step), np.floor(rot[:, :, 2] / (0.25 * angle)),
                            np.floor(x_axis / (0.25 * angle))], axis=1).astype(np.int64)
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
    dup = _symmetric_angle(rot[pairs[:, 0]], rot[pairs[:, 1]]) <= angle
    pairs = pairs[dup]
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    starts = np.searchsorted(pairs[:, 0], np.arange(n + 1))
    removed = np.zeros(n, dtype=bool)
    for i in range(n):  # greedy over candidates (not points): a few thousand iterations at most
        if not removed[i] and starts[i] < starts[i + 1]:
            nb = pairs[starts[i]:starts[i + 1], 1]
            removed[nb[nb > i]] = True
    return np.nonzero(~removed)[0]


def _farthest_order(rot: np.ndarray, pos: np.ndarray, modes: np.ndarray, count: int) -> np.ndarray:
    """Farthest-point selection of `count` poses (10 mm ~ 22.5 deg; other modes count as far apart)."""
    n = len(rot)
    scale_m, scale_rad = 0.01, math.radians(22.5)
    chosen = np.empty(count, dtype=np.int64)
    best = np.full(n, np.inf)
    current = 0
    for k in range(count):
        chosen[k] = current
        d = np.linalg.norm(pos - pos[current], axis=1) / scale_m + _symmetric_angle(rot, rot[current][None]) / scale_rad
        d = d + np.where(modes != modes[current], 1e6, 0.0)
        best = np.minimum(best, d)
        best[current] = -1.0
        current = int(np.argmax(best))
    return chosen


def _empty_message(mode: str, h: _Hand, stats: dict[str, int], too_wide_sites: np.ndarray, cap: int) -> str:
    """One line saying why there are no candidates."""
    opening_mm = f"{round(h.opening * 1e3, 1):g}"
    if cap == 0:
        return "0 candidates: max_candidates is 0"
    if mode != "inner" and len(too_wide_sites) and too_wide_sites.all():
        return f"0 candidates: the object is wider than the gripper's maximum opening ({opening_mm} mm) at every sampled point"
    if mode == "inner":
        return (f"0 candidates: no hole or cavity whose facing walls fit the closed fingers and lie within the "
                f"maximum opening ({opening_mm} mm)")
    counts = ", ".join(f"{k} {v}" for k, v in sorted(stats.items(), key=lambda kv: -kv[1]) if v)
    return f"0 candidates: no collision-free hand with object material between the fingers (rejected: {counts or 'none'})"


# ----------------------------------------------------------------------------------------------
# Small helpers
# ----------------------------------------------------------------------------------------------


def _check_config(c: SamplerConfig) -> None:
    problems = []
    if c.num_samples < 1:
        problems.append(f"num_samples must be >= 1, got {c.num_samples}")
    if c.num_orientations < 1:
        problems.append(f"num_orientations must be >= 1, got {c.num_orientations}")
    if c.num_placements < 1:
        problems.append(f"num_placements must be >= 1, got {c.num_placements}")
    if not c.deepen_step_m > 0:
        problems.append(f"deepen_step_m must be > 0, got {c.deepen_step_m}")
    if not c.neighbour_radius_m > 0:
        problems.append(f"neighbour_radius_m must be > 0, got {c.neighbour_radius_m}")
    if not 0 < c.friction_angle_deg < 90:
        problems.append(f"friction_angle_deg must be in (0, 90), got {c.friction_angle_deg}")
    if not 0 < c.max_contact_angle_deg <= 90:
        problems.append(f"max_contact_angle_deg must be in (0, 90], got {c.max_contact_angle_deg}")
    if c.max_candidates < 0:
        problems.append(f"max_candidates must be >= 0, got {c.max_candidates}")
    if not c.cloud_spacing_m > 0:
        problems.append(f"cloud_spacing_m must be > 0, got {c.cloud_spacing_m}")
    if c.clearance_m < 0 or c.min_bite_m < 0 or c.antipodal_band_m <= 0:
        problems.append("clearance_m, min_bite_m must be >= 0 and antipodal_band_m > 0")
    if problems:
        raise ConfigError("sampler: " + "; ".join(problems))


def _hand(f: FingerGeometry, c: SamplerConfig) -> _Hand:
    step = float(c.deepen_step_m)
    return _Hand(
        opening=float(f.max_opening_m),
        length=float(f.finger_length_m),
        half_width=0.5 * float(f.finger_width_m),
        thickness=float(f.finger_thickness_m),
        palm_half_x=0.5 * max(float(f.palm_width_m), float(f.max_opening_m) + 2.0 * float(f.finger_thickness_m)),
        palm_half_y=0.5 * max(float(f.palm_breadth_m), float(f.finger_width_m)),
        palm_depth=float(f.palm_depth_m),
        margin=float(c.clearance_m),
        step=step,
        max_depth=math.floor(f.finger_length_m / step + 1e-9) * step,
        min_bite=float(c.min_bite_m),
        band=float(c.antipodal_band_m),
        cos_friction=math.cos(math.radians(c.friction_angle_deg)),
        cos_contact=math.cos(math.radians(c.max_contact_angle_deg)),
    )


def _slab_coords(cloud: _Cloud, origins: np.ndarray, rot: np.ndarray, half_y: float,
                 core_y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Hand coordinates (x, y, z), normal·x of the cloud points within |y| <= half_y as (S*O, k) float32, and k_core.

    rot (S, O, 3, 3): all orientations of one sample share the y axis (they turn about it), so the
    slab of points a hand there can touch is picked once per sample, sorted by |y|; columns from
    k_core on are beyond core_y (only the palm can meet them). Padding has y = inf.
    """
    num_s, num_o = rot.shape[:2]
    y_dir = rot[:, 0, :, 1]
    abs_y = np.abs(cloud.points @ y_dir.T - np.einsum("sk,sk->s", origins, y_dir)[None, :]).T
    keep = abs_y <= half_y
    k = max(1, int(keep.sum(axis=1).max()))
    # Points within the fingers' width first: columns [:k_core] hold every point a finger can touch.
    core = abs_y <= core_y
    bucket = np.where(core, 0, np.where(keep, 1, 2)).astype(np.int8)
    idx = np.argsort(bucket, axis=1, kind="stable")[:, :k]  # radix sort on int8: cheap
    valid = np.take_along_axis(keep, idx, axis=1)
    k_core = max(1, int(core.sum(axis=1).max()))
    # (S, k, 3) offsets of a few cm: float32 keeps them to ~1e-9 m.
    rel = (cloud.points[idx] - origins[:, None, :]).astype(np.float32)
    rot32 = rot.astype(np.float32)
    # (S, O, 3, k): one small matrix product per sample, components contiguous.
    local = np.matmul(rot32.transpose(0, 1, 3, 2), rel.transpose(0, 2, 1)[:, None])
    nx = np.matmul(rot32[..., 0][:, :, None, :], cloud.normals[idx].astype(np.float32).transpose(0, 2, 1)[:, None])
    x = local[:, :, 0].reshape(num_s * num_o, k)
    y = local[:, :, 1]
    y[~np.broadcast_to(valid[:, None, :], y.shape)] = np.inf
    z = local[:, :, 2].reshape(num_s * num_o, k)
    return x, y.reshape(num_s * num_o, k), z, nx.reshape(num_s * num_o, k), k_core


def _to_hand(cloud: _Cloud, rot: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cloud coordinates (x, y, z) and normal·x in each hand frame (rot (n, 3, 3) columns = axes, origin (n, 3))."""
    n = len(rot)
    # One GEMM for all frames: (axes^T @ points^T) - (axes^T @ origin), rows (frame, axis).
    axes_t = np.ascontiguousarray(rot.transpose(0, 2, 1)).reshape(3 * n, 3)
    g = (axes_t @ np.ascontiguousarray(cloud.points.T)).reshape(n, 3, -1)
    g -= np.einsum("nk,nkj->nj", origin, rot)[:, :, None]
    y, z = g[:, 1], g[:, 2]
    nx = rot[:, :, 0] @ np.ascontiguousarray(cloud.normals.T)
    xk, yk, zk, nxk = (v.astype(np.float32) for v in (g[:, 0], y, z, nx))
    return xk, yk, zk, nxk


def _masked_min(mask: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Minimum of values where mask holds, +inf where it never does (reduces the last axis)."""
    return np.where(mask, values, np.inf).min(axis=-1)


def _add(stats: dict[str, int], key: str, mask: np.ndarray) -> None:
    value = int(np.sum(mask))
    if value:
        stats[key] = stats.get(key, 0) + value


def _edge_points(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points every `spacing` along the mesh's sharp edges (where random face samples are sparsest)."""
    angles = np.asarray(mesh.face_adjacency_angles)
    edges = np.asarray(mesh.face_adjacency_edges)[angles > _EDGE_ANGLE_RAD]
    if len(edges) == 0:
        return np.zeros((0, 3))
    a = np.asarray(mesh.vertices)[edges[:, 0]]
    b = np.asarray(mesh.vertices)[edges[:, 1]]
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(np.int64))
    owner = np.repeat(np.arange(len(edges)), n + 1)
    first = np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
    t = (np.arange(owner.size) - first) / np.repeat(n, n + 1)
    return a[owner] + (b - a)[owner] * t[:, None]


def _principal_axes(points: np.ndarray) -> np.ndarray:
    """Principal directions of a point set, longest first (rows)."""
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    return vecs[:, ::-1].T


def _tangent_axis(normals: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Per normal: the first of `axes` with a clear projection onto the tangent plane, projected."""
    out = np.zeros_like(normals)
    done = np.zeros(len(normals), dtype=bool)
    for axis in axes:  # three axes at most
        proj = axis[None, :] - (normals @ axis)[:, None] * normals
        norm = np.linalg.norm(proj, axis=1)
        use = ~done & (norm > 0.3)
        out[use] = proj[use] / norm[use, None]
        done |= use
    if not done.all():
        out[~done] = _unit_or_perpendicular(np.zeros((int((~done).sum()), 3)), normals[~done])
    return out


def _unit_or_perpendicular(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Normalise v (n, 3); where v is ~zero, any unit vector perpendicular to n instead."""
    norm = np.linalg.norm(v, axis=1)
    out = v / np.maximum(norm, 1e-12)[:, None]
    bad = norm < 1e-6
    if bad.any():
        helper = np.where(np.abs(n[bad, 0:1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
        p = np.cross(n[bad], helper)
        out[bad] = p / np.linalg.norm(p, axis=1, keepdims=True)
    return out
