"""A run: validate candidates into a run folder (candidates.jsonl as they finish, then grasps.xml and
summary.json). The CLI commands `validate` and `run` and the studio's "Validate all" all call this.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from core.candidates import Candidate
from core.config import Config
from core.executors import Executor, SceneSpec, SerialExecutor
from core.fileio import append_jsonl, read_jsonl, truncate_partial_jsonl, write_json
from core.grasp_file import Grasp, GraspSet, now_iso, software_versions, write_grasps
from core.objects import PreparedObject
from core.score import DISCOVERY, GOOD, OUTCOMES
from core.trial import TrialResult

CANDIDATES_JSONL = "candidates.jsonl"
GRASPS_XML = "grasps.xml"
SUMMARY_JSON = "summary.json"

ProgressCallback = Callable[[int, int, TrialResult], None]


def default_run_dir(object_name: str, gripper_name: str, root: str | Path = "out") -> Path:
    """`out/<object>__<gripper>/`, the default run folder."""
    return Path(root) / f"{object_name}__{Path(gripper_name).stem}"


@dataclass(frozen=True)
class RunFolder:
    """The files of one run (DESIGN §9)."""

    path: Path

    @property
    def candidates_jsonl(self) -> Path:
        """Every candidate with its outcome, appended as each finishes."""
        return self.path / CANDIDATES_JSONL

    @property
    def grasps_xml(self) -> Path:
        """The validated and discovered grasps."""
        return self.path / GRASPS_XML

    @property
    def summary_json(self) -> Path:
        """Counts, stage times, time per candidate and per validated grasp."""
        return self.path / SUMMARY_JSON

    def finished_results(self) -> dict[int, TrialResult]:
        """Results already in candidates.jsonl (a half-written last line is dropped)."""
        if not self.candidates_jsonl.exists():
            return {}
        return {int(r["id"]): TrialResult.from_dict(r) for r in read_jsonl(self.candidates_jsonl)}


def candidate_record(candidate: Candidate, result: TrialResult) -> dict[str, Any]:
    """One line of candidates.jsonl: the candidate and its result."""
    return {**candidate.to_dict(), **result.to_dict()}


def grasps_from_results(candidates: Sequence[Candidate], results: Sequence[TrialResult]) -> list[Grasp]:
    """`good` candidates as validated grasps (candidate pose), `discovery` ones as discovered (settled pose)."""
    grasps: list[Grasp] = []
    for candidate, result in zip(candidates, results):
        if result.outcome == GOOD:
            pose, kind = candidate.gripper_T_object, "validated"
        elif result.outcome == DISCOVERY and result.settled_gripper_T_object is not None:
            pose, kind = result.settled_gripper_T_object, "discovered"
        else:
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
    )
    write_grasps(path, grasp_set)
    return grasp_set


@dataclass
class RunReport:
    """What a finished run produced."""

    folder: RunFolder
    results: list[TrialResult]
    grasps: list[Grasp]
    summary: dict[str, Any]
    stage_wall_s: dict[str, float] = field(default_factory=dict)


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
    validated = counts.get(GOOD, 0)
    discovered = counts.get(DISCOVERY, 0)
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


def validate_into_folder(
    *,
    spec: SceneSpec,
    prepared: PreparedObject,
    candidates: Sequence[Candidate],
    folder: RunFolder,
    executor: Executor | None = None,
    stage_wall_s: dict[str, float] | None = None,
    progress: ProgressCallback | None = None,
    resume: bool = False,
    workers: int = 1,
    note: str = "",
) -> RunReport:
    """Validate `candidates`, appending each result to candidates.jsonl; then write grasps.xml and summary.json.

    With `resume`, candidates already in candidates.jsonl are not run again (a half-written last line,
    from a killed process, is cut off first).
    """
    stage_wall_s = dict(stage_wall_s or {})
    folder.path.mkdir(parents=True, exist_ok=True)
    done: dict[int, TrialResult] = {}
    if resume and folder.candidates_jsonl.exists():
        truncate_partial_jsonl(folder.candidates_jsonl)
        done = folder.finished_results()
    else:
        folder.candidates_jsonl.unlink(missing_ok=True)
        folder.candidates_jsonl.touch()
    todo = [c for c in candidates if c.id not in done]
    by_id = {c.id: c for c in candidates}
    begin = time.perf_counter()
    executor = executor or SerialExecutor()
    finished = len(candidates) - len(todo)
    for result in executor.run(spec, todo):
        append_jsonl(folder.candidates_jsonl, candidate_record(by_id[result.candidate_id], result))
        done[result.candidate_id] = result
        finished += 1
        if progress is not None:
            progress(finished, len(candidates), result)
    stage_wall_s["validate"] = stage_wall_s.get("validate", 0.0) + time.perf_counter() - begin
    results = [done[c.id] for c in candidates]
    begin = time.perf_counter()
    grasps = grasps_from_results(candidates, results)
    write_grasp_set(folder.grasps_xml, prepared=prepared, gripper_name=spec.gripper, config=spec.config, grasps=grasps)
    stage_wall_s["write"] = time.perf_counter() - begin
    summary = summarize(
        results,
        stage_wall_s=stage_wall_s,
        object_name=prepared.name,
        gripper_name=spec.gripper,
        workers=workers,
        note=note,
    )
    write_json(folder.summary_json, summary)
    return RunReport(folder=folder, results=results, grasps=grasps, summary=summary, stage_wall_s=stage_wall_s)
