"""Cheaper contacts, same labels: physics steps per second of each bundled object against its collision
geometry (CoACD part limit, hull vertex limit), and how far each setting's labels agree with the finest.

The candidates are sampled once per object on its true mesh and validated under every setting, serially
in this process; steps/s is the engine's (the trials' steps replayed by `mujoco.rollout`) in CPU seconds,
which a machine shared with other work does not disturb much. The finest setting is the default CoACD
decomposition with every hull vertex kept; a setting is acceptable when its labels (trial outcomes)
agree with the finest on at least `AGREEMENT` of the candidates over all objects, and its hulls neither
reach farther outside any mesh nor fall farther short of it than `object.max_hull_distance_m`. Candidates are sampled in both modes: fewer
parts fill a hole (a ring's, a nut's), which outer grasps never touch and inner grasps do; fewer hull
vertices cut a round part's surface (16 on the bundled cylinder: 1.14 mm short), whatever the labels.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from graspstudio import assets
from graspstudio.core.bench.floor import engine_floor_s
from graspstudio.core.config import Config
from graspstudio.core.geometry.decomposition import hull_distance_m, hull_gap_m, limit_hull_vertices
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import DEFAULT_GRIPPER, load_gripper
from graspstudio.core.run.executors import SceneSpec, SerialExecutor
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.vocabulary import SamplingMode

Log = Callable[[str], None]
AGREEMENT = 0.99


@dataclass(frozen=True)
class GeometrySetting:
    """A collision-geometry setting: CoACD's part limit and a hull vertex limit (0 = none)."""

    max_parts: int
    max_hull_vertices: int = 0

    @property
    def name(self) -> str:
        """E.g. `parts16_vall`, `parts8_v16`."""
        return f"parts{self.max_parts}_v{self.max_hull_vertices or 'all'}"


FINEST = GeometrySetting(max_parts=16)
SETTINGS = (
    FINEST,
    GeometrySetting(16, 32),
    GeometrySetting(16, 16),
    GeometrySetting(8),
    GeometrySetting(4),
)


def bench_geometry(
    objects: Sequence[str],
    *,
    candidates: int,
    log: Log,
    config: Config | None = None,
    settings: Sequence[GeometrySetting] = SETTINGS,
) -> dict[str, Any]:
    """Steps/s and label agreement with FINEST per object and setting; the cheapest acceptable setting."""
    config = config or Config()
    gripper = load_gripper(DEFAULT_GRIPPER)
    outcomes: dict[str, dict[str, list[str]]] = {s.name: {} for s in settings}
    rates: dict[str, dict[str, float]] = {s.name: {} for s in settings}
    parts: dict[str, dict[str, list[int]]] = {s.name: {} for s in settings}
    outside: dict[str, dict[str, float]] = {s.name: {} for s in settings}
    short: dict[str, dict[str, float]] = {s.name: {} for s in settings}
    for name in objects:
        path = assets.object_path(name)
        finest = prepare_object(path, dataclasses.replace(config.object, max_hull_vertices=0))
        sampler = dataclasses.replace(
            config.sampler, max_candidates=candidates, num_samples=max(config.sampler.num_samples, candidates)
        )
        cands = list(sample_candidates(finest, gripper.finger_geometry, sampler, mode=SamplingMode.BOTH).candidates)
        for setting in settings:
            object_config = dataclasses.replace(config.object, coacd_max_parts=setting.max_parts, max_hull_vertices=0)
            prepared = prepare_object(path, object_config)
            if setting.max_hull_vertices:  # the limit itself, without preparation's fallback to all vertices
                cut = limit_hull_vertices(prepared.parts, setting.max_hull_vertices)
                prepared = dataclasses.replace(prepared, parts=cut, hull_distance_m=hull_distance_m(prepared.mesh, cut))
            scene = build_scene(prepared, gripper, config)
            spec = SceneSpec(object_path=str(path), gripper=DEFAULT_GRIPPER, config=config)
            results = sorted(SerialExecutor(scene).run(spec, cands), key=lambda r: r.candidate_id)
            cpu_s = engine_floor_s(scene, cands, results, clock=time.thread_time)
            outcomes[setting.name][name] = [str(r.outcome) for r in results]
            rates[setting.name][name] = sum(r.steps for r in results) / cpu_s if cpu_s else 0.0
            parts[setting.name][name] = [len(v) for v, _ in prepared.parts]
            outside[setting.name][name] = prepared.hull_distance_m
            short[setting.name][name] = hull_gap_m(prepared.mesh, prepared.parts)
    table = {}
    for setting in settings:
        agree = {name: _agreement(outcomes[setting.name][name], outcomes[FINEST.name][name]) for name in objects}
        total = sum(len(outcomes[FINEST.name][n]) for n in objects)
        overall = sum(agree[n] * len(outcomes[FINEST.name][n]) for n in objects) / total if total else 1.0
        speed = {n: rates[setting.name][n] / rates[FINEST.name][n] for n in objects if rates[FINEST.name][n]}
        table[setting.name] = {
            "max_parts": setting.max_parts,
            "max_hull_vertices": setting.max_hull_vertices,
            "hull_vertices": parts[setting.name],
            "hull_distance_m": outside[setting.name],
            "hull_gap_m": short[setting.name],
            "steps_per_s": rates[setting.name],
            "speed_vs_finest": speed,
            "mean_speed_vs_finest": sum(speed.values()) / len(speed) if speed else None,
            "agreement": agree,
            "overall_agreement": overall,
        }
        log(
            f"  geometry {setting.name:>14}: agreement {100 * overall:6.2f}%, speed x{table[setting.name]['mean_speed_vs_finest']:.2f}, "
            + " ".join(f"{n} {rates[setting.name][n]:.0f}/s" for n in objects)
        )
    limit_m = config.object.max_hull_distance_m
    acceptable = [
        s
        for s in settings
        if table[s.name]["overall_agreement"] >= AGREEMENT
        and max([*outside[s.name].values(), *short[s.name].values()], default=0.0) <= limit_m
    ]
    cheapest = max(acceptable, key=lambda s: table[s.name]["mean_speed_vs_finest"] or 0.0)
    return {
        "candidates_per_object": candidates,
        "finest": FINEST.name,
        "settings": table,
        "agreement_needed": AGREEMENT,
        "max_hull_distance_m": limit_m,
        "cheapest_acceptable": cheapest.name,
    }


def _agreement(a: Sequence[str], b: Sequence[str]) -> float:
    return sum(x == y for x, y in zip(a, b, strict=True)) / len(a) if a else 1.0
