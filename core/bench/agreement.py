"""The timestep workload of `graspstudio bench`: do labels hold when the timestep is halved?"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

from graspstudio import assets
from graspstudio.core.config import Config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import DEFAULT_GRIPPER, load_gripper
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.vocabulary import Outcome

BUNDLED = assets.BUNDLED_OBJECTS
Log = Callable[[str], None]


def bench_timestep_agreement(
    *, candidates: int, workers: int, log: Log, config: Config | None = None
) -> dict[str, Any]:
    """Label agreement between timestep 2 ms and 1 ms (same 20 ms tick) per bundled object, default
    protocol: the fraction of candidates whose final label (discovery re-validation included) is the same."""
    config = config or Config()
    fine = config.replace(
        physics=replace(config.physics, timestep_s=config.physics.timestep_s / 2),
        trial=replace(config.trial, record_every_steps=2 * config.trial.record_every_steps),
    )
    fingers = load_gripper(DEFAULT_GRIPPER).finger_geometry
    per_object: dict[str, Any] = {}
    with ProcessExecutor(workers) as executor:
        for name in BUNDLED:
            path = assets.object_path(name)
            prepared = prepare_object(path, config.object)
            sampler = replace(
                config.sampler, max_candidates=candidates, num_samples=max(config.sampler.num_samples, candidates)
            )
            pool = list(sample_candidates(prepared, fingers, sampler, mode="both").candidates)
            labels = []
            for cfg in (config, fine):
                spec = SceneSpec(object_path=str(path), gripper=DEFAULT_GRIPPER, config=cfg)
                labels.append({r.candidate_id: r.outcome for r in executor.run(spec, pool)})
            differ = sorted(i for i in labels[0] if labels[0][i] != labels[1][i])
            # good <-> discovery is a grasp either way (a tilted part that stays or turns flat)
            grasp_differ = [i for i in differ if Outcome(labels[0][i]).is_grasp != Outcome(labels[1][i]).is_grasp]
            agreement = 1.0 - len(differ) / len(pool) if pool else None
            per_object[name] = {
                "candidates": len(pool),
                "agreement": agreement,
                "grasp_agreement": 1.0 - len(grasp_differ) / len(pool) if pool else None,
                "disagreeing_ids": differ,
                "changes": sorted({f"{labels[0][i]}->{labels[1][i]}" for i in differ}),
            }
            log(
                f"  timestep 2 ms vs 1 ms {name:>10}: {agreement:.3f} of {len(pool)} (grasp or not "
                f"{per_object[name]['grasp_agreement']:.3f}; {', '.join(per_object[name]['changes'])})"
            )
    return {
        "objects": per_object,
        "min_agreement": min(v["agreement"] for v in per_object.values()),
        "min_grasp_agreement": min(v["grasp_agreement"] for v in per_object.values()),
    }
