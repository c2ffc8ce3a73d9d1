"""GPD-style grasp candidate sampler on the object's CAD mesh (docs/design.md §7).

The method of GPD (atenpas/gpd) adapted to an exact mesh instead of a noisy cloud, one step per module:

1. area-weighted surface samples with exact face normals, plus a dense seeded reference cloud
   (KD-tree) of the surface (`cloud`);
2. a local frame per sample from its neighbours' normals (M = sum n n^T: largest eigenvector = normal,
   smallest = curvature axis) (`frames`);
3. outer grasps: hands approaching into the surface, turned about the curvature axis, shifted
   laterally, deepened while the fingers and the palm stay free; kept when object material lies
   between the fingers, then centred on it (`outer`, with the hand geometry in `hand`);
4. inner grasps: closed fingers put between two facing walls of a hole or cavity, approached along
   the hole, deepened the same way (`inner`);
5. near-duplicates removed, an even spread kept (farthest-point order) (`dedupe`), ids assigned (here).

Hand coordinates are the g_ref frame (+z approach, +x closing axis, +y finger width, TCP at the
closed fingertips). The output `gripper_T_object` is the object pose in g_ref (docs/design.md §2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from graspstudio.core.config import SamplerConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers.base import FingerGeometry
from graspstudio.core.sampling.cloud import reference_cloud
from graspstudio.core.sampling.dedupe import dedupe, farthest_order
from graspstudio.core.sampling.hand import Hand, HandPoses, add_count, hand_geometry
from graspstudio.core.sampling.inner import sample_inner
from graspstudio.core.sampling.outer import sample_outer
from graspstudio.core.transforms import Pose, matrix_to_quat
from graspstudio.core.vocabulary import SAMPLING_MODES, Candidate, Mode, SamplingMode

SOURCE = "sampler"


@dataclass(frozen=True)
class SampleResult:
    """What the sampler produced: candidates, the number of surface samples, rejection counts, a message."""

    candidates: tuple[Candidate, ...]
    num_points: int
    """Surface points sampled (the grasp sites, `num_samples`)."""
    stats: dict[str, int] = field(default_factory=dict)
    """Rejections per reason: collision, no_material, too_wide, min_bite, steep_contact, corner_pinch (per
    hand pose tried, in that order of the rules);
    no_hole, hole_too_narrow (per surface sample or inner hand), not_along_hole, no_walls (inner hands);
    duplicate, over_cap (per grasp)."""
    message: str = ""
    """Empty when there are candidates; otherwise a one-line explanation."""


def sample_candidates(
    obj: PreparedObject,
    fingers: FingerGeometry,
    config: SamplerConfig,
    *,
    mode: SamplingMode | str = SamplingMode.OUTER,
    threads: int = 1,
) -> SampleResult:
    """Sample GPD-style outer and/or inner grasp candidates on the object's mesh; the hands are judged in
    `threads` threads (the same candidates as one: a run gives it the cores its idle workers have)."""
    if mode not in SAMPLING_MODES:
        raise ConfigError(f"sampler mode must be one of {', '.join(SAMPLING_MODES)}, got {mode!r}")
    mode = SamplingMode(mode)
    hand = hand_geometry(fingers, config, object_friction=obj.friction)
    seeds = np.random.SeedSequence(config.seed).spawn(3)
    mesh = obj.mesh
    sample_points, sample_faces = trimesh.sample.sample_surface(
        mesh, config.num_samples, seed=np.random.default_rng(seeds[0])
    )
    sample_points = np.array(sample_points, dtype=np.float64)
    sample_normals = np.array(np.asarray(mesh.face_normals)[sample_faces], dtype=np.float64)
    cloud_points = int(np.clip(obj.mesh.area / config.cloud_spacing_m**2, 1000, 20000))
    cloud = reference_cloud(obj, cloud_points, seed=np.random.default_rng(seeds[1]))
    stats: dict[str, int] = {}
    per_mode: dict[Mode, HandPoses] = {}
    too_wide_sites = np.zeros(len(sample_points), dtype=bool)
    if mode in (SamplingMode.OUTER, SamplingMode.BOTH):
        per_mode[Mode.OUTER], too_wide_sites = sample_outer(
            sample_points, sample_normals, cloud, hand, config, stats, threads=threads
        )
    if mode in (SamplingMode.INNER, SamplingMode.BOTH):
        per_mode[Mode.INNER] = sample_inner(
            sample_points, sample_normals, cloud, mesh, hand, config, stats, threads=threads
        )
    candidates = _finish(per_mode, config, stats)
    message = ""
    if not candidates:
        message = empty_message(mode, hand, stats, too_wide_sites, config.max_candidates)
    return SampleResult(
        candidates=tuple(candidates),
        num_points=int(len(sample_points)),
        stats={k: int(v) for k, v in sorted(stats.items()) if v},
        message=message,
    )


GRASP_RULES = ("min_bite", "steep_contact", "corner_pinch")
"""The grasp-quality rules of the sampler, in the order they are judged (core/sampling/outer.py, inner.py)."""


def rules_line(stats: dict[str, int]) -> str:
    """One line: how many hand poses each grasp-quality rule removed (and every other rejection)."""
    rules = ", ".join(f"{rule} {stats.get(rule, 0)}" for rule in GRASP_RULES)
    others = ", ".join(f"{k} {v}" for k, v in sorted(stats.items()) if k not in GRASP_RULES)
    return f"rejected hand poses by rule: {rules} (other: {others or 'none'})"


def _finish(per_mode: dict[Mode, HandPoses], config: SamplerConfig, stats: dict[str, int]) -> list[Candidate]:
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
        keep = order[dedupe(r[order], p[order], config.duplicate_distance_m, math.radians(config.duplicate_angle_deg))]
        keep.sort()
        add_count(stats, "duplicate", np.array([len(r) - len(keep)]))
        rots.append(r[keep])
        poss.append(p[keep])
        opens.append(o[keep])
        antis.append(a[keep])
        modes.append(np.full(len(keep), mode.value))
    if not rots:
        return []
    r, p, o, a, md = (np.concatenate(v) for v in (rots, poss, opens, antis, modes))
    if len(r) > config.max_candidates:
        chosen = np.sort(farthest_order(r, p, md, config.max_candidates))
        add_count(stats, "over_cap", np.array([len(r) - len(chosen)]))
        r, p, o, a, md = r[chosen], p[chosen], o[chosen], a[chosen], md[chosen]
    # object_T_gripper (r, p) -> gripper_T_object (the candidate convention).
    rot_t = np.swapaxes(r, 1, 2)
    pos = -np.einsum("nij,nj->ni", rot_t, p)
    quats = matrix_to_quat(rot_t)
    return [
        Candidate(
            id=i,
            mode=Mode(str(md[i])),
            gripper_T_object=Pose.from_arrays(pos[i], quats[i]),
            opening_m=float(o[i]),
            antipodal=bool(a[i]),
            source=SOURCE,
        )
        for i in range(len(r))
    ]


def empty_message(mode: SamplingMode, h: Hand, stats: dict[str, int], too_wide_sites: np.ndarray, cap: int) -> str:
    """One line saying why there are no candidates."""
    opening_mm = f"{round(h.opening * 1e3, 1):g}"
    if cap == 0:
        return "0 candidates: max_candidates is 0"
    if mode != SamplingMode.INNER and len(too_wide_sites) and too_wide_sites.all():
        return f"0 candidates: the object is wider than the gripper's maximum opening ({opening_mm} mm) at every sampled point"
    if mode == SamplingMode.INNER:
        return (
            f"0 candidates: no hole or cavity whose facing walls fit the closed fingers and lie within the "
            f"maximum opening ({opening_mm} mm)"
        )
    counts = ", ".join(f"{k} {v}" for k, v in sorted(stats.items(), key=lambda kv: -kv[1]) if v)
    return (
        f"0 candidates: no collision-free hand with object material between the fingers (rejected: {counts or 'none'})"
    )
