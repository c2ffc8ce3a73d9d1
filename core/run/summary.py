"""What a run writes from its results: the grasps (grasps.xml) and summary.json (`RunSummary`: counts, stage
times, the object block; the robustness and disturbance blocks are made in core/run/robustness_figures.py, the
audit block in core/run/audit.py). The run folder (folder.py) reads and writes both files.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

from graspstudio.core.config import Config
from graspstudio.core.formats.grasp_file import now_iso, software_versions
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.run.robustness_figures import RobustnessFigure, grasp_attributes
from graspstudio.core.vocabulary import OUTCOMES, Candidate, Grasp, GraspSet, Outcome, TrialResult


def object_info(prepared: PreparedObject) -> dict[str, Any]:
    """What preparation made of the object (run.json and summary.json): mass, how it was found, parts and
    how far the collision hulls reach outside the mesh."""
    return {
        "mass_kg": prepared.mass_kg,
        "mass_source": prepared.mass_source,
        "collision_parts": len(prepared.parts),
        "hull_distance_m": prepared.hull_distance_m,
    }


def grasps_from_results(
    candidates: Sequence[Candidate],
    results: Sequence[TrialResult],
    *,
    robustness: dict[int, RobustnessFigure] | None = None,
    min_robustness: float = 0.0,
) -> list[Grasp]:
    """`good` candidates as validated grasps (candidate pose), `discovery` ones as discovered (settled pose).

    `robustness` (candidate id -> RobustnessFigure) adds the robustness attributes, and grasps whose
    figure is below `min_robustness` are left out; disturbance results become attributes too."""
    robustness = robustness or {}
    grasps: list[Grasp] = []
    for candidate, result in zip(candidates, results, strict=True):
        if result.outcome == Outcome.GOOD:
            pose, kind = candidate.gripper_T_object, "validated"
        elif result.outcome == Outcome.DISCOVERY and result.settled_gripper_T_object is not None:
            pose, kind = result.settled_gripper_T_object, "discovered"
        else:
            continue
        figure = robustness.get(candidate.id)
        if figure is not None and figure.robustness < min_robustness:
            continue
        grasps.append(
            Grasp(
                id=len(grasps),
                kind=kind,
                mode=candidate.mode,
                gripper_T_object=pose,
                score=result.score,
                score_second_half=result.score_second_half,
                candidate_id=candidate.id,
                opening_m=candidate.opening_m,
                settled_gripper_T_object=result.settled_gripper_T_object,
                commanded_gripper_T_object=candidate.gripper_T_object,
                extra=grasp_attributes(result, figure),
            )
        )
    return grasps


def grasp_set(*, prepared: PreparedObject, gripper_name: str, config: Config, grasps: Iterable[Grasp]) -> GraspSet:
    """The grasps.xml of an object: its grasps, the gripper, the config, the software and the protocol."""
    return GraspSet(
        object_file=prepared.source_path.name,
        object_sha256=prepared.sha256,
        gripper=gripper_name,
        grasps=tuple(grasps),
        config=config.to_dict(),
        software=software_versions(),
        created=now_iso(),
        protocol=config.trial.protocol,
    )


@dataclass
class RunSummary:
    """summary.json: counts per outcome, stage wall times, time per candidate and per validated grasp, and the
    blocks later stages add (the object's preparation, the sampler's rejections, robustness, disturbance,
    audit). Absent blocks are left out of the file."""

    object: str
    gripper: str
    workers: int
    candidates: int
    outcomes: dict[str, int]
    validated: int
    discovered: int
    stage_wall_s: dict[str, float]
    time_per_candidate_s: float | None
    time_per_validated_grasp_s: float | None
    physics_steps: int
    steps_per_s_per_worker: float | None
    note: str = ""
    resumed_candidates: int | None = None
    """Candidates a resumed run found done in candidates.jsonl."""
    object_preparation: dict[str, Any] | None = None
    """What preparation made of the object (`object_info`)."""
    sampler_rejections: dict[str, int] | None = None
    """The sampler's rejections by rule (when the run sampled; kept on resume)."""
    sampler: dict[str, Any] | None = None
    """The sampler's report (when the run sampled; kept on resume): rounds, surface samples, why the rounds
    stopped, `coverage` (fraction of the surface with a candidate's jaw contact within `coverage_radius_m`),
    and for an empty or thin result its headline, nearest misses and advice (core/sampling/explain.py)."""
    robustness: dict[str, Any] | None = None
    disturbance: dict[str, Any] | None = None
    audit: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    """Keys of a summary.json this version does not know (kept as they were when it is rewritten)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (blocks that are None left out)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        for name in _OPTIONAL_BLOCKS:
            if out[name] is None:
                del out[name]
        return {**out, **self.extra}

    @staticmethod
    def from_dict(data: dict[str, Any]) -> RunSummary:
        """A summary from its JSON form (KeyError or TypeError when it is not one)."""
        names = {f.name for f in dataclasses.fields(RunSummary)} - {"extra"}
        known = {k: v for k, v in data.items() if k in names}
        return RunSummary(**known, extra={k: v for k, v in data.items() if k not in names})


_OPTIONAL_BLOCKS = (
    "resumed_candidates",
    "object_preparation",
    "sampler_rejections",
    "sampler",
    "robustness",
    "disturbance",
    "audit",
)


def summarize(
    results: Sequence[TrialResult],
    *,
    stage_wall_s: dict[str, float],
    object_name: str,
    gripper_name: str,
    workers: int,
    note: str = "",
) -> RunSummary:
    """The summary of a run's results: counts per outcome, stage wall times, time per candidate and per
    validated grasp."""
    counts = Counter(r.outcome for r in results)
    n = len(results)
    validated = counts.get(Outcome.GOOD, 0)
    discovered = counts.get(Outcome.DISCOVERY, 0)
    busy_s = stage_wall_s.get("sample", 0.0) + stage_wall_s.get("validate", 0.0)
    steps = sum(r.steps for r in results)
    trial_wall = sum(r.wall_time_s for r in results)
    return RunSummary(
        object=object_name,
        gripper=gripper_name,
        workers=workers,
        candidates=n,
        outcomes={outcome: counts.get(outcome, 0) for outcome in OUTCOMES},
        validated=validated,
        discovered=discovered,
        stage_wall_s=stage_wall_s,
        time_per_candidate_s=busy_s / n if n else None,
        time_per_validated_grasp_s=busy_s / validated if validated else None,
        physics_steps=steps,
        steps_per_s_per_worker=steps / trial_wall if trial_wall > 0 else None,
        note=note,
    )
