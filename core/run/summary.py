"""What a run writes from its results: the grasps (grasps.xml) and summary.json's counts, stage times and
object block (the robustness and disturbance blocks are made in core/run/robustness_figures.py).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Sequence

from graspstudio.core.config import Config
from graspstudio.core.formats.grasp_file import now_iso, software_versions, write_grasps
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


def write_grasp_set(
    path: Path, *, prepared: PreparedObject, gripper_name: str, config: Config, grasps: Iterable[Grasp]
) -> GraspSet:
    """Write grasps.xml for an object (atomic) and return what was written."""
    grasp_set = GraspSet(
        object_file=prepared.source_path.name,
        object_sha256=prepared.sha256,
        gripper=gripper_name,
        grasps=tuple(grasps),
        config=config.to_dict(),
        software=software_versions(),
        created=now_iso(),
        protocol=config.trial.protocol,
    )
    write_grasps(path, grasp_set)
    return grasp_set


def summarize(
    results: Sequence[TrialResult],
    *,
    stage_wall_s: dict[str, float],
    object_name: str,
    gripper_name: str,
    workers: int,
    note: str = "",
) -> dict[str, Any]:
    """summary.json: counts per outcome, stage wall times, time per candidate and per validated grasp."""
    counts = Counter(r.outcome for r in results)
    n = len(results)
    validated = counts.get(Outcome.GOOD, 0)
    discovered = counts.get(Outcome.DISCOVERY, 0)
    busy_s = stage_wall_s.get("sample", 0.0) + stage_wall_s.get("validate", 0.0)
    steps = sum(r.steps for r in results)
    trial_wall = sum(r.wall_time_s for r in results)
    return {
        "object": object_name,
        "gripper": gripper_name,
        "workers": workers,
        "candidates": n,
        "outcomes": {outcome: counts.get(outcome, 0) for outcome in OUTCOMES},
        "validated": validated,
        "discovered": discovered,
        "stage_wall_s": stage_wall_s,
        "time_per_candidate_s": busy_s / n if n else None,
        "time_per_validated_grasp_s": busy_s / validated if validated else None,
        "physics_steps": steps,
        "steps_per_s_per_worker": steps / trial_wall if trial_wall > 0 else None,
        "note": note,
    }
