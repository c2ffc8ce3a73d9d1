"""Evaluation of a run (docs/design.md §10): outcomes, time per grasp, centering, similarity to ground truth.

`evaluate` loads one source (a run folder or another system's grasp file, see sources.py), finds its
object and evaluates it; `compare` does the same for several sources on one object against one ground
truth. The reports are written by report.py.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.errors import InputError
from graspstudio.core.evaluation.centering import CenteringParts, centering_parts
from graspstudio.core.evaluation.sources import (
    ObjectInfo,
    Source,
    find_object,
    load_ground_truth,
    load_object_info,
    load_source,
)
from graspstudio.core.geometry.similarity import Centering, GraspPoses, SetSimilarity, centering, compare_sets
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import OUTCOMES, Outcome


@dataclass(eq=False)
class Evaluation:
    """Everything `graspstudio evaluate` reports about one source."""

    source: Source
    object: ObjectInfo
    counts: dict[str, int]
    candidates: int
    validated: int
    discovered: int
    wall_s: float | None
    """Sampling + validation wall time (what time per grasp divides)."""
    time_per_candidate_s: float | None
    time_per_validated_grasp_s: float | None
    time_per_grasp_s: float | None
    """Wall time per stored grasp (validated + discovered)."""
    scores: np.ndarray
    centering: Centering
    """The paper's figure: distance from the centre of mass to each grasp's closing line."""
    centering_parts: CenteringParts | None = None
    """That distance split into the lateral offset and the depth behind the fingertips."""
    similarity: SetSimilarity | None = None
    ground_truth: Path | None = None
    truth_count: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def grasp_count(self) -> int:
        """Stored grasps of the source."""
        return len(self.source.grasps)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (evaluation.json)."""
        sim = None
        if self.similarity is not None:
            s = self.similarity
            sim = {
                "ground_truth": str(self.ground_truth),
                "truth_grasps": self.truth_count,
                "system_grasps": self.grasp_count,
                "symmetric": s.symmetric,
                "coverage": s.coverage,
                "precision": s.precision,
                "best_matches": [
                    {
                        "truth_id": m.truth_id,
                        "system_id": m.system_id,
                        "similarity": m.similarity,
                        "distance_m": m.distance_m,
                        "angle_deg": None if m.angle_rad is None else math.degrees(m.angle_rad),
                    }
                    for m in s.matches
                ],
            }
        return {
            "name": self.source.name,
            "source": str(self.source.path),
            "kind": self.source.kind,
            "object": {
                "path": str(self.object.path),
                "found_by": self.object.found_by,
                "units": self.object.units,
                "size_m": self.object.size_m,
                "com_m": [float(v) for v in self.object.com_m],
                "sha256": self.object.sha256,
            },
            "counts": self.counts,
            "candidates": self.candidates,
            "validated": self.validated,
            "discovered": self.discovered,
            "grasps": self.grasp_count,
            "wall_s": self.wall_s,
            "time_per_candidate_s": self.time_per_candidate_s,
            "time_per_validated_grasp_s": self.time_per_validated_grasp_s,
            "time_per_grasp_s": self.time_per_grasp_s,
            "centering": {**self.centering.stats(), **self.centering_stats_parts()},
            "similarity": sim,
            "warnings": self.warnings,
        }

    def centering_stats_parts(self) -> dict[str, float | None]:
        """Lateral and depth means and medians (mm)."""
        parts = self.centering_parts or centering_parts(self.source.grasps, self.object.com_m)
        return parts.stats()


def _div(a: float | None, b: int) -> float | None:
    return a / b if a is not None and b else None


def evaluate_source(
    source: Source,
    obj: ObjectInfo,
    *,
    truth: GraspPoses | None = None,
    ground_truth: str | Path | None = None,
    symmetric: bool = True,
) -> Evaluation:
    """Evaluate a loaded source against an object (and ground truth, when given)."""
    warnings: list[str] = []
    if source.object_sha256 and source.object_sha256 != obj.sha256:
        warnings.append(
            f"{obj.path} is not the file the run was made from (sha256 differs from grasps.xml's): "
            "centering may be wrong"
        )
    if source.kind == "run":
        counts = Counter(str(r.get("outcome")) for r in source.records)
        if not counts and source.summary:
            counts = Counter({k: int(v) for k, v in (source.summary.get("outcomes") or {}).items() if v})
        counts_d = {o: counts.get(o, 0) for o in OUTCOMES}
        counts_d.update({k: v for k, v in counts.items() if k not in OUTCOMES})
        candidates = len(source.records) or int((source.summary or {}).get("candidates") or 0)
        validated = counts_d.get(Outcome.GOOD, 0)
        discovered = counts_d.get(Outcome.DISCOVERY, 0)
        summary = source.summary or {}
        stages = summary.get("stage_wall_s") or {}
        wall = None
        if "sample" in stages or "validate" in stages:
            wall = float(stages.get("sample", 0.0)) + float(stages.get("validate", 0.0))
        per_candidate = summary.get("time_per_candidate_s", _div(wall, candidates))
        per_validated = summary.get("time_per_validated_grasp_s", _div(wall, validated))
        scores = np.array([r["score"] for r in source.records if isinstance(r.get("score"), (int, float))], dtype=float)
        if not source.records:
            warnings.append("no candidates.jsonl: no score distribution")
    else:
        counts_d = dict(source.labels)
        candidates = source.entries
        validated = len(source.grasps)
        discovered = 0
        wall = source.wall_time_s
        per_candidate = _div(wall, candidates)
        per_validated = _div(wall, validated)
        scores = np.zeros(0)
    evaluation = Evaluation(
        source=source,
        object=obj,
        counts=counts_d,
        candidates=candidates,
        validated=validated,
        discovered=discovered,
        wall_s=wall,
        time_per_candidate_s=per_candidate,
        time_per_validated_grasp_s=per_validated,
        time_per_grasp_s=_div(wall, len(source.grasps)),
        scores=scores,
        centering=centering(source.grasps, obj.com_m, obj.size_m),
        centering_parts=centering_parts(source.grasps, obj.com_m),
        warnings=warnings,
    )
    if truth is not None:
        evaluation.similarity = compare_sets(truth, source.grasps, symmetric=symmetric)
        evaluation.ground_truth = None if ground_truth is None else Path(ground_truth)
        evaluation.truth_count = len(truth)
    return evaluation


def evaluate(
    path: str | Path,
    *,
    ground_truth: str | Path | None = None,
    object_path: str | Path | None = None,
    units: str | None = None,
    symmetric: bool = True,
    base_to_tcp: Pose | str | None = None,
    name: str | None = None,
    min_load_margin_g: float | None = None,
    min_robustness: float | None = None,
) -> Evaluation:
    """Load a run folder (or grasp file), find its object, and evaluate it (of a run folder, the grasps with at
    least the load margin and robustness asked for)."""
    source = load_source(
        path,
        name=name,
        base_to_tcp=base_to_tcp,
        min_load_margin_g=min_load_margin_g,
        min_robustness=min_robustness,
    )
    truth = None if ground_truth is None else load_ground_truth(ground_truth, base_to_tcp=base_to_tcp)
    mesh_path, found_by = find_object(source, object_path)
    obj = load_object_info(mesh_path, units=units or source.units, found_by=found_by)
    return evaluate_source(source, obj, truth=truth, ground_truth=ground_truth, symmetric=symmetric)


def compare(
    paths: Sequence[str | Path],
    *,
    ground_truth: str | Path | None = None,
    object_path: str | Path | None = None,
    units: str | None = None,
    symmetric: bool = True,
    base_to_tcp: Pose | str | None = None,
    names: Sequence[str] | None = None,
) -> list[Evaluation]:
    """Evaluate several sources on the same object against the same ground truth."""
    if names is not None and len(names) != len(paths):
        raise InputError(f"--names gives {len(names)} names for {len(paths)} runs")
    truth = None if ground_truth is None else load_ground_truth(ground_truth, base_to_tcp=base_to_tcp)
    sources = [
        load_source(p, name=None if names is None else names[i], base_to_tcp=base_to_tcp) for i, p in enumerate(paths)
    ]
    _unique_names(sources)
    objects: dict[tuple[str, str | None], ObjectInfo] = {}
    evaluations = []
    for source in sources:
        mesh_path, found_by = find_object(source, object_path)
        key = (str(Path(mesh_path).resolve()), units or source.units)
        if key not in objects:
            objects[key] = load_object_info(mesh_path, units=units or source.units, found_by=found_by)
        evaluations.append(
            evaluate_source(source, objects[key], truth=truth, ground_truth=ground_truth, symmetric=symmetric)
        )
    return evaluations


def _unique_names(sources: Sequence[Source]) -> None:
    seen: Counter[str] = Counter()
    for s in sources:
        seen[s.name] += 1
        if seen[s.name] > 1:
            s.name = f"{s.name} ({seen[s.name]})"
