"""The sampler's hand: finger/palm dimensions with its margins, cloud points in hand coordinates, and
the accepted hand poses and rejection counts the outer and inner searches collect.

Hand coordinates are the g_ref frame (+z approach, +x closing axis, +y finger width, TCP at the
closed fingertips; docs/design.md §2).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence, TypeVar

import numpy as np

from graspstudio.core.config import SamplerConfig
from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.sampling.cloud import ReferenceCloud
from graspstudio.core.sim.contact import pair_friction
from graspstudio.core.transforms import Pose

T = TypeVar("T")
R = TypeVar("R")

MIN_JAW_POINTS = 3
"""Antipodal flag: contact points needed inside the friction cone on each jaw (GPD's antipodal test)."""
CHUNK_ELEMENTS = 300_000
"""Hand poses x cloud points evaluated at once (bounds memory)."""


@dataclass(frozen=True)
class Hand:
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
    contact_band: float
    """Points within this distance of a jaw's extreme material are the ones its pad touches."""
    cos_pair: float
    """cos of the pad/object pair's friction-cone half-angle atan(μ_pair)."""


@dataclass
class HandPoses:
    """Accepted hand poses before duplicate removal (object_T_gripper rotation and TCP position), with the
    two jaws' contact points (n, 2, 3) in object coordinates (for the surface coverage)."""

    rotations: list[np.ndarray] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    openings: list[np.ndarray] = field(default_factory=list)
    antipodal: list[np.ndarray] = field(default_factory=list)
    contacts: list[np.ndarray] = field(default_factory=list)


@dataclass(frozen=True)
class NearMissPose:
    """A centred, collision-free hand with material between its fingers that failed few of the rules."""

    rule: str
    """The first rule it failed, in the order they are judged."""
    rotation: np.ndarray
    """object_T_gripper rotation (3, 3)."""
    position: np.ndarray
    """object_T_gripper TCP position (3,)."""
    width_m: float
    """Extent of the material between the fingers along the closing axis."""
    shortfall_m: float | None
    """By how much it missed, where the rule measures a length (too_wide: the width over the opening less
    the margins; min_bite: the bite short of min_bite_m); None otherwise."""
    failed: int = 1
    """How many rules it failed (the nearest misses fail one)."""


def hand_geometry(f: FingerGeometry, c: SamplerConfig, *, object_friction: float = 1.0) -> Hand:
    """The sampler's hand from the gripper's finger geometry, the sampler's margins and the contact's
    friction (the pair rule of core/sim/contact.py on the pads' and the object's coefficients)."""
    step = float(c.deepen_step_m)
    mu = pair_friction(float(f.pad_friction), float(object_friction))
    return Hand(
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
        contact_band=float(c.contact_band_m),
        cos_pair=math.cos(math.atan(mu)),
    )


def slab_coords(
    cloud: ReferenceCloud, origins: np.ndarray, rot: np.ndarray, half_y: float, core_y: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, int]:
    """Hand coordinates (x, y, z), normal·x as the right and the left jaw meet it (the left None when the cloud
    has no two-sided points: then -normal·x) of the cloud points within |y| <= half_y as (S*O, k) float32,
    and k_core.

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
    nx = nx.reshape(num_s * num_o, k)
    nx_left = None
    if cloud.two_sided is not None:
        # A two-sided point (an open scan's surface, whose normal's sign is unknown) faces both jaws.
        two = np.broadcast_to(cloud.two_sided[idx][:, None, :], (num_s, num_o, k)).reshape(num_s * num_o, k)
        nx_left = np.where(two, np.abs(nx), -nx)
        nx = np.where(two, np.abs(nx), nx)
    return x, y.reshape(num_s * num_o, k), z, nx, nx_left, k_core


def hand_coords(cloud: ReferenceCloud, rot: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, ...]:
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


def masked_min(mask: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Minimum of values where mask holds, +inf where it never does (reduces the last axis)."""
    return np.where(mask, values, np.inf).min(axis=-1)


def map_chunks(function: Callable[[T], R], chunks: Sequence[T], *, threads: int = 1) -> list[R]:
    """`function` of every chunk, in chunk order; with `threads` > 1 in that many threads: numpy releases
    the GIL in the array work, so the sampler uses the cores that a waiting worker pool leaves idle."""
    if threads <= 1 or len(chunks) < 2:
        return [function(chunk) for chunk in chunks]
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="graspstudio-sampler") as pool:
        return list(pool.map(function, chunks))


def merge_counts(stats: dict[str, int], counts: Iterable[dict[str, int]]) -> None:
    """Add per-chunk rejection counts to `stats`, chunk by chunk (the keys in the order one loop gives)."""
    for chunk_counts in counts:
        for key, value in chunk_counts.items():
            stats[key] = stats.get(key, 0) + value


def add_count(stats: dict[str, int], key: str, mask: np.ndarray) -> None:
    """Add the number of true entries of `mask` to `stats[key]` (rejection counts; zero counts stay absent)."""
    value = int(np.sum(mask))
    if value:
        stats[key] = stats.get(key, 0) + value


def points_between_fingers(points: np.ndarray, gripper_T_object: Pose, fingers: FingerGeometry) -> int:
    """How many object points (object frame, (n, 3)) lie in the fingers' closing region at that pose: between
    the open pads' inner faces, within the fingers' width and length (g_ref frame). None is a grasp that
    closes on nothing (outcome `no_contact`)."""
    matrix = gripper_T_object.matrix
    local = np.asarray(points, dtype=float) @ matrix[:3, :3].T + matrix[:3, 3]
    inside = (
        (np.abs(local[:, 0]) < 0.5 * fingers.max_opening_m)
        & (np.abs(local[:, 1]) <= 0.5 * fingers.finger_width_m)
        & (local[:, 2] >= -fingers.finger_length_m)
        & (local[:, 2] <= 0.0)
    )
    return int(np.count_nonzero(inside))
