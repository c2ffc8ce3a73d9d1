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
from graspstudio.core.sampling.cloud import ReferenceCloud, open_component_faces, reference_cloud
from graspstudio.core.sampling.coverage import NEAR_FRACTION, coverage, samples_near
from graspstudio.core.sampling.dedupe import dedupe, farthest_order
from graspstudio.core.sampling.explain import THIN_RESULT, NearMiss, SamplerReport, advise
from graspstudio.core.sampling.hand import Hand, HandPoses, NearMissPose, add_count, hand_geometry
from graspstudio.core.sampling.inner import sample_inner
from graspstudio.core.sampling.outer import NEAR_MISS_RULES, sample_outer
from graspstudio.core.transforms import Pose, matrix_to_quat
from graspstudio.core.vocabulary import SAMPLING_MODES, Candidate, Mode, SamplingMode

SOURCE = "sampler"


@dataclass(frozen=True)
class SampleResult:
    """What the sampler produced: candidates, the number of surface samples, rejection counts, a message and
    the report (rounds, coverage and, for an empty or thin result, why)."""

    candidates: tuple[Candidate, ...]
    num_points: int
    """Surface points sampled over all rounds (the grasp sites)."""
    stats: dict[str, int] = field(default_factory=dict)
    """Rejections per reason: collision, no_material, too_wide, min_bite, steep_contact, corner_pinch (per
    hand pose tried, in that order of the rules);
    no_hole, hole_too_narrow (per surface sample or inner hand), not_along_hole, no_walls (inner hands);
    duplicate, over_cap (per grasp)."""
    message: str = ""
    """Empty when there are candidates; otherwise a one-line explanation."""
    report: SamplerReport | None = None
    """Rounds, coverage, and for an empty or thin result the nearest misses and what to change."""


def sample_candidates(
    obj: PreparedObject,
    fingers: FingerGeometry,
    config: SamplerConfig,
    *,
    mode: SamplingMode | str = SamplingMode.OUTER,
    threads: int = 1,
) -> SampleResult:
    """Sample GPD-style outer and/or inner grasp candidates on the object's mesh, in rounds of `num_samples`
    surface samples until there are `max_candidates`, `coverage_target` of the surface is covered or
    `max_rounds` are spent; the hands are judged in `threads` threads (the same candidates as one: a run
    gives it the cores its idle workers have)."""
    if mode not in SAMPLING_MODES:
        raise ConfigError(f"sampler mode must be one of {', '.join(SAMPLING_MODES)}, got {mode!r}")
    mode = SamplingMode(mode)
    hand = hand_geometry(fingers, config, object_friction=obj.friction)
    seeds = np.random.SeedSequence(config.seed).spawn(3)
    round_seeds = seeds[2].spawn(config.max_rounds)
    mesh = obj.mesh
    cloud_points = int(np.clip(obj.mesh.area / config.cloud_spacing_m**2, 1000, 20000))
    cloud = reference_cloud(obj, cloud_points, seed=np.random.default_rng(seeds[1]))
    open_faces = open_component_faces(mesh)
    stats: dict[str, int] = {}
    per_mode: dict[Mode, HandPoses] = {}
    too_wide_sites: list[np.ndarray] = []
    misses: list[tuple[Mode, NearMissPose]] = []
    finished = _Finished([], np.zeros((0, 2, 3)), {})
    rounds, num_points, covered, stopped = 0, 0, 0.0, "budget"
    for index in range(config.max_rounds):
        seed = seeds[0] if index == 0 else round_seeds[index]
        points, normals, two_sided = _round_samples(
            mesh, cloud, open_faces, finished.contacts.reshape(-1, 3), config.num_samples, index, seed
        )
        rounds, num_points = index + 1, num_points + len(points)
        if mode in (SamplingMode.OUTER, SamplingMode.BOTH):
            found = sample_outer(points, normals, cloud, hand, config, stats, threads=threads, two_sided=two_sided)
            _extend(per_mode.setdefault(Mode.OUTER, HandPoses()), found.hands)
            too_wide_sites.append(found.too_wide_sites)
            misses.extend((Mode.OUTER, miss) for miss in found.near_misses)
        if mode in (SamplingMode.INNER, SamplingMode.BOTH):
            inner_hands = sample_inner(points, normals, cloud, mesh, hand, config, stats, threads=threads)
            _extend(per_mode.setdefault(Mode.INNER, HandPoses()), inner_hands)
        finished = _finish(per_mode, config)
        covered = coverage(cloud, finished.contacts.reshape(-1, 3), config.coverage_radius_m)
        if not finished.candidates and mode != SamplingMode.INNER and np.concatenate(too_wide_sites).all():
            # Wider than the opening at every sample so far: more uniform rounds would only say it again.
            stopped = "too_wide"
            break
        if finished.deduplicated >= config.max_candidates:
            stopped = "enough_candidates"
            break
        if covered >= config.coverage_target:
            stopped = "surface_covered"
            break
    for key, value in finished.counts.items():
        stats[key] = stats.get(key, 0) + value
    candidates = finished.candidates
    wide = np.concatenate(too_wide_sites) if too_wide_sites else np.zeros(0, dtype=bool)
    message = ""
    if not candidates:
        message = empty_message(mode, hand, stats, wide, config.max_candidates)
    stats = {k: int(v) for k, v in sorted(stats.items()) if v}
    report = _report(
        mode=mode,
        hand=hand,
        config=config,
        stats=stats,
        count=len(candidates),
        rounds=rounds,
        num_points=num_points,
        stopped=stopped,
        covered=covered,
        message=message,
        too_wide_fraction=float(wide.mean()) if len(wide) else 0.0,
        misses=misses,
        two_sided_faces=int(open_faces.sum()) if open_faces is not None else 0,
    )
    return SampleResult(
        candidates=tuple(candidates), num_points=int(num_points), stats=stats, message=message, report=report
    )


def _round_samples(
    mesh: trimesh.Trimesh,
    cloud: ReferenceCloud,
    open_faces: np.ndarray | None,
    contacts: np.ndarray,
    count: int,
    index: int,
    seed: np.random.SeedSequence,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One round's surface samples (points, exact face normals, two-sided flags): the first round uniform
    over the surface; later ones half near the contacts found so far (cloud face samples), half uniform."""
    rng = np.random.default_rng(seed)
    near = samples_near(cloud, contacts, int(NEAR_FRACTION * count) if index else 0, rng)
    points, faces = trimesh.sample.sample_surface(mesh, count - len(near), seed=rng)
    points = np.concatenate([np.asarray(points, dtype=np.float64), cloud.surface_tree.data[near]])
    normals = np.concatenate([np.asarray(mesh.face_normals)[faces], cloud.surface_normals[near]])
    two_sided = None
    if open_faces is not None and cloud.two_sided is not None:
        two_sided = np.concatenate([open_faces[faces], cloud.two_sided[near]])
    return np.array(points, dtype=np.float64), np.array(normals, dtype=np.float64), two_sided


def _extend(into: HandPoses, more: HandPoses) -> None:
    """Append the hand poses of `more` to `into`."""
    for name in ("rotations", "positions", "openings", "antipodal", "contacts"):
        getattr(into, name).extend(getattr(more, name))


def _report(
    *,
    mode: SamplingMode,
    hand: Hand,
    config: SamplerConfig,
    stats: dict[str, int],
    count: int,
    rounds: int,
    num_points: int,
    stopped: str,
    covered: float,
    message: str,
    too_wide_fraction: float,
    misses: list[tuple[Mode, NearMissPose]],
    two_sided_faces: int,
) -> SamplerReport:
    """The report; its headline, near misses and advice only for an empty or thin result."""
    enough = min(THIN_RESULT, config.max_candidates)
    headline, near, advice = "", (), ()
    if count < enough:
        headline = message or (
            f"only {count} candidates: fewer than {enough} after {rounds} round(s) of "
            f"{config.num_samples} surface samples"
        )
        near = _nearest(misses)
        advice = advise(
            mode=mode.value,
            stats=stats,
            opening_m=hand.opening,
            too_wide_fraction=too_wide_fraction,
            num_samples=config.num_samples,
            stopped=stopped,
            near_misses=near,
        )
    return SamplerReport(
        candidates=count,
        rounds=rounds,
        surface_samples=num_points,
        stopped=stopped,
        coverage=covered,
        coverage_radius_m=config.coverage_radius_m,
        rejections=dict(stats),
        headline=headline,
        near_misses=near,
        advice=advice,
        two_sided_faces=two_sided_faces,
    )


def _nearest(misses: list[tuple[Mode, NearMissPose]], per_rule: int = 2) -> tuple[NearMiss, ...]:
    """The closest misses of each first-failed rule (fewest rules failed, then smallest shortfall, then the
    first found), as candidate poses."""
    out: list[NearMiss] = []
    for rule in NEAR_MISS_RULES:
        of_rule = [(mode, miss) for mode, miss in misses if miss.rule == rule]
        of_rule.sort(key=lambda item: (item[1].failed, item[1].shortfall_m or 0.0))
        for mode, miss in of_rule[:per_rule]:
            rot_t = miss.rotation.T  # object_T_gripper -> gripper_T_object
            pose = Pose.from_arrays(-rot_t @ miss.position, matrix_to_quat(rot_t[None])[0])
            out.append(NearMiss(rule, mode.value, pose, miss.width_m, miss.shortfall_m, miss.failed))
    return tuple(out)


@dataclass
class _Finished:
    """The candidates of the hand poses so far, their jaw contacts (n, 2, 3), the duplicate and cap counts,
    and how many there were after duplicate removal (before the cap)."""

    candidates: list[Candidate]
    contacts: np.ndarray
    counts: dict[str, int]
    deduplicated: int = 0


def _finish(per_mode: dict[Mode, HandPoses], config: SamplerConfig) -> _Finished:
    """Remove near-duplicates per mode, keep an even spread of at most max_candidates, build Candidates."""
    counts: dict[str, int] = {}
    rots, poss, opens, antis, modes, touches = [], [], [], [], [], []
    for mode, raw in per_mode.items():
        if not raw.rotations:
            continue
        r = np.concatenate(raw.rotations)
        if len(r) == 0:
            continue
        p = np.concatenate(raw.positions)
        o = np.concatenate(raw.openings)
        a = np.concatenate(raw.antipodal)
        c = np.concatenate(raw.contacts)
        # Among duplicates keep the antipodal one (stable: generation order otherwise).
        order = np.argsort(~a, kind="stable")
        keep = order[dedupe(r[order], p[order], config.duplicate_distance_m, math.radians(config.duplicate_angle_deg))]
        keep.sort()
        add_count(counts, "duplicate", np.array([len(r) - len(keep)]))
        rots.append(r[keep])
        poss.append(p[keep])
        opens.append(o[keep])
        antis.append(a[keep])
        touches.append(c[keep])
        modes.append(np.full(len(keep), mode.value))
    if not rots:
        return _Finished([], np.zeros((0, 2, 3)), counts)
    r, p, o, a, md, c = (np.concatenate(v) for v in (rots, poss, opens, antis, modes, touches))
    deduplicated = len(r)
    if len(r) > config.max_candidates:
        chosen = np.sort(farthest_order(r, p, md, config.max_candidates))
        add_count(counts, "over_cap", np.array([len(r) - len(chosen)]))
        r, p, o, a, md, c = r[chosen], p[chosen], o[chosen], a[chosen], md[chosen], c[chosen]
    # object_T_gripper (r, p) -> gripper_T_object (the candidate convention).
    rot_t = np.swapaxes(r, 1, 2)
    pos = -np.einsum("nij,nj->ni", rot_t, p)
    quats = matrix_to_quat(rot_t)
    candidates = [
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
    return _Finished(candidates, c, counts, deduplicated)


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
