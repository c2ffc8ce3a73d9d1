"""A run: validate candidates into a run folder (candidates.jsonl as they finish, then grasps.xml and
summary.json). The CLI commands `validate` and `run` and the studio's "Validate all" all call this.

With `robustness.trials` K > 0 in the config (or the disturbance test asked for grasps that lack it), a
robustness stage follows validation (core/run/robustness.py): re-trials are journalled to robustness.jsonl
as they finish, the figures are added to the grasps' lines of candidates.jsonl (rewritten atomically,
same line order), to grasps.xml (attributes) and to summary.json. `add_robustness` does the same for
an existing run folder (`graspstudio robustness RUN_DIR`). Both end the same way,
`finalise_run_folder`: grasps.xml, then summary.json.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from graspstudio.core.config import Config, config_from_dict, without_robustness
from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import Candidate, read_candidates
from graspstudio.core.formats.fileio import (
    JsonlAppender,
    atomic_copy,
    fsync_directory,
    read_jsonl,
    truncate_partial_jsonl,
    write_json,
    write_jsonl,
)
from graspstudio.core.formats.grasp_file import Grasp, GraspSet, now_iso, software_versions, write_grasps
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.run.claim import OBJECT_DIR, lock_run_folder
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec, SerialExecutor
from graspstudio.core.run.robustness import (
    ROBUSTNESS_JSONL,
    RobustnessFigure,
    RobustnessStage,
    check_robustness_config,
    disturbance_summary,
    grasp_attributes,
    needs_robustness_stage,
    robustness_stage,
    robustness_summary,
    update_candidate_records,
)
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.vocabulary import OUTCOMES, Outcome

CANDIDATES_JSONL = "candidates.jsonl"
GRASPS_XML = "grasps.xml"
SUMMARY_JSON = "summary.json"
RUN_JSON = "run.json"
CANDIDATES_JSON = "candidates.json"


def default_run_dir(object_name: str, gripper_name: str, root: str | Path = "out") -> Path:
    """`out/<object>__<gripper>/`, the default run folder."""
    return Path(root) / f"{object_name}__{Path(gripper_name).stem}"


@dataclass(frozen=True)
class RunFolder:
    """The files of one run (docs/design.md §9)."""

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

    @property
    def robustness_jsonl(self) -> Path:
        """Robustness re-trials (and nominal disturbance re-runs), appended as each finishes."""
        return self.path / ROBUSTNESS_JSONL

    @property
    def run_json(self) -> Path:
        """What the run was made from: object path, gripper, config (so a run folder can be replayed)."""
        return self.path / RUN_JSON

    @property
    def candidates_json(self) -> Path:
        """The candidates a `run` sampled (a candidate file), so a resumed run validates the same ones."""
        return self.path / CANDIDATES_JSON

    def write_run_info(self, spec: SceneSpec, prepared: PreparedObject) -> None:
        """Record the object path and hash, gripper and config of the run (atomic)."""
        write_json(self.run_json, _run_info(spec, prepared, self))

    def read_run_info(self) -> SceneSpec:
        """The SceneSpec a run folder was made from."""
        try:
            info = json.loads(self.run_json.read_text())
            object_path = Path(info["object_path"])
            if not object_path.is_absolute():  # the run's own copy of its mesh, inside the folder
                object_path = self.path.resolve() / object_path
            return SceneSpec(
                object_path=str(object_path), gripper=info["gripper"], config=config_from_dict(info["config"])
            )
        except FileNotFoundError:
            raise InputError("not a run folder (no run.json)", path=self.path) from None
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"run.json is malformed ({exc})", path=self.run_json) from None

    @property
    def object_dir(self) -> Path:
        """The run's own copy of its mesh file (the run folder does not depend on the input staying put)."""
        return self.path / OBJECT_DIR

    def keep_object(self, source: str | Path) -> Path:
        """Copy the mesh file into the folder (atomic; kept when already the same file); returns the copy."""
        source = Path(source)
        target = self.object_dir / source.name
        if target.resolve() == source.resolve():
            return target
        self.object_dir.mkdir(exist_ok=True)
        atomic_copy(source, target)
        return target

    def finished_results(self) -> dict[int, TrialResult]:
        """Results already in candidates.jsonl (a half-written last line is dropped)."""
        if not self.candidates_jsonl.exists():
            return {}
        try:
            return {int(r["id"]): TrialResult.from_dict(r) for r in read_jsonl(self.candidates_jsonl)}
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(
                f"a line of candidates.jsonl is not a trial result ({exc})", path=self.candidates_jsonl
            ) from None


def _run_info(spec: SceneSpec, prepared: PreparedObject, folder: RunFolder | None = None) -> dict[str, Any]:
    object_path = Path(spec.object_path).resolve()
    if folder is not None and object_path.is_relative_to(folder.path.resolve()):
        object_path = object_path.relative_to(folder.path.resolve())  # the folder's own copy: stays valid if moved
    return {
        "object_path": str(object_path),
        "object_sha256": prepared.sha256,
        "gripper": spec.gripper,
        "protocol": spec.config.trial.protocol,
        "config": spec.config.to_dict(),
        "object": object_info(prepared),
    }


def object_info(prepared: PreparedObject) -> dict[str, Any]:
    """What preparation made of the object (run.json and summary.json): mass, how it was found, parts and
    how far the collision hulls reach outside the mesh."""
    return {
        "mass_kg": prepared.mass_kg,
        "mass_source": prepared.mass_source,
        "collision_parts": len(prepared.parts),
        "hull_distance_m": prepared.hull_distance_m,
    }


def check_resume(
    folder: RunFolder, *, spec: SceneSpec, prepared: PreparedObject, candidates: Sequence[Candidate]
) -> dict[int, TrialResult]:
    """The results a folder holds for these candidates, after checking (without changing any file) that
    the folder is this run: same object, gripper and config in run.json, and every line of candidates.jsonl
    a candidate of this run with its exact pose and mode, each id once."""
    if not folder.run_json.exists():
        raise InputError("cannot resume: not a run folder (no run.json)", path=folder.path)
    try:
        info = json.loads(folder.run_json.read_text())
    except ValueError as exc:
        raise InputError(f"run.json is malformed ({exc})", path=folder.run_json) from None
    expected = _run_info(spec, prepared, folder)
    for key in ("object_sha256", "gripper", "config"):
        if info.get(key) != expected[key]:
            raise InputError(
                f"cannot resume: this run folder was made with a different {key.split('_')[0]} "
                "(use another --out, or --overwrite to start over)",
                path=folder.path,
            )
    if not folder.candidates_jsonl.exists():
        return {}
    by_id = {c.id: c for c in candidates}
    done: dict[int, TrialResult] = {}
    for line, record in enumerate(read_jsonl(folder.candidates_jsonl), start=1):
        where = f"cannot resume: candidates.jsonl line {line}"
        try:
            candidate = Candidate.from_record(record, where=where)
            result = TrialResult.from_dict(record)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where} is not a trial result ({exc})", path=folder.path) from None
        mine = by_id.get(candidate.id)
        if mine is None:
            raise InputError(f"{where}: id {candidate.id} is not a candidate of this run", path=folder.path)
        if candidate.id in done:
            raise InputError(f"{where}: id {candidate.id} appears twice", path=folder.path)
        if (candidate.mode, candidate.gripper_T_object) != (mine.mode, mine.gripper_T_object):
            raise InputError(
                f"{where}: id {candidate.id} was simulated with another pose or mode than this run's candidate "
                "(the folder mixes two runs; use --overwrite to start over)",
                path=folder.path,
            )
        done[candidate.id] = result
    return done


def open_run_folder(
    folder: RunFolder, *, spec: SceneSpec, prepared: PreparedObject, candidates: Sequence[Candidate], resume: bool
) -> dict[int, TrialResult]:
    """Start a run folder afresh, or (resume) check it belongs to this run and return the results it holds.

    The caller holds the folder's lock. Resuming writes nothing until every check has passed."""
    if resume and folder.run_json.exists():
        done = check_resume(folder, spec=spec, prepared=prepared, candidates=candidates)
        truncate_partial_jsonl(folder.candidates_jsonl)  # only a killed run's half-written last line
        return done
    folder.path.mkdir(parents=True, exist_ok=True)
    for stale in (folder.grasps_xml, folder.summary_json, folder.robustness_jsonl):
        stale.unlink(missing_ok=True)
    folder.write_run_info(spec, prepared)
    folder.candidates_jsonl.write_bytes(b"")
    fsync_directory(folder.path)
    return {}


def candidate_record(candidate: Candidate, result: TrialResult) -> dict[str, Any]:
    """One line of candidates.jsonl: the candidate and its result."""
    return {**candidate.to_dict(), **result.to_dict()}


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
    robustness_progress: ProgressCallback | None = None,
    sampler_stats: dict[str, int] | None = None,
) -> RunReport:
    """Validate `candidates`, appending each result to candidates.jsonl; then (robustness.trials > 0) the
    robustness stage; then write grasps.xml and summary.json.

    With `resume`, candidates already in candidates.jsonl are not run again (a half-written last line,
    from a killed process, is cut off first), nor are re-trials already in robustness.jsonl.
    `sampler_stats` (the sampler's rejection counts, when this run sampled) go into summary.json.
    """
    with lock_run_folder(folder.path):
        return _validate_locked(
            spec=spec,
            prepared=prepared,
            candidates=candidates,
            folder=folder,
            executor=executor,
            stage_wall_s=stage_wall_s,
            progress=progress,
            resume=resume,
            workers=workers,
            note=note,
            robustness_progress=robustness_progress,
            sampler_stats=sampler_stats,
        )


def _validate_locked(
    *,
    spec: SceneSpec,
    prepared: PreparedObject,
    candidates: Sequence[Candidate],
    folder: RunFolder,
    executor: Executor | None,
    stage_wall_s: dict[str, float] | None,
    progress: ProgressCallback | None,
    resume: bool,
    workers: int,
    note: str,
    robustness_progress: ProgressCallback | None,
    sampler_stats: dict[str, int] | None,
) -> RunReport:
    stage_wall_s = dict(stage_wall_s or {})
    done = open_run_folder(folder, spec=spec, prepared=prepared, candidates=candidates, resume=resume)
    resumed = len(done)
    todo = [c for c in candidates if c.id not in done]
    by_id = {c.id: c for c in candidates}
    begin = time.perf_counter()
    executor = executor or SerialExecutor()
    finished = len(candidates) - len(todo)
    with JsonlAppender(folder.candidates_jsonl) as journal:  # fsynced each second and at the end of the stage
        for result in executor.run(spec, todo):
            journal.append(candidate_record(by_id[result.candidate_id], result))
            done[result.candidate_id] = result
            finished += 1
            if progress is not None:
                progress(finished, len(candidates), result)
    _in_id_order(folder.candidates_jsonl)
    stage_wall_s["validate"] = stage_wall_s.get("validate", 0.0) + time.perf_counter() - begin
    stage = _robustness_stage(spec, folder, candidates, done, executor, robustness_progress)

    def summary_of(results: Sequence[TrialResult]) -> dict[str, Any]:
        summary = summarize(
            results,
            stage_wall_s=stage_wall_s,
            object_name=prepared.name,
            gripper_name=spec.gripper,
            workers=workers,
            note=note,
        )
        summary["resumed_candidates"] = resumed
        summary["object_preparation"] = object_info(prepared)
        if sampler_stats is not None:
            summary["sampler_rejections"] = dict(sampler_stats)
        return summary

    return finalise_run_folder(
        folder,
        spec=spec,
        prepared=prepared,
        candidates=candidates,
        results_by_id=done,
        stage=stage,
        stage_wall_s=stage_wall_s,
        summary_of=summary_of,
    )


def _in_id_order(path: Path) -> None:
    """Once a stage is complete, its journal (appended in completion order) is rewritten by candidate id,
    atomically: two identical runs give identical files whatever the workers did."""
    records = read_jsonl(path, strict=True)
    ordered = sorted(records, key=lambda r: int(r["id"]))
    if ordered != list(records):
        write_jsonl(path, ordered)


def finalise_run_folder(
    folder: RunFolder,
    *,
    spec: SceneSpec,
    prepared: PreparedObject,
    candidates: Sequence[Candidate],
    results_by_id: dict[int, TrialResult],
    stage: RobustnessStage | None,
    stage_wall_s: dict[str, float],
    summary_of: Callable[[Sequence[TrialResult]], dict[str, Any]],
) -> RunReport:
    """The one ending of a run folder (validation and `add_robustness`): grasps.xml from the results and
    the stage's robustness figures, then summary.json: `summary_of(results)` with the stage wall times
    (robustness and write added) and the robustness and disturbance blocks. Both files atomic."""
    if stage is not None:
        stage_wall_s["robustness"] = stage.wall_s
    results = [results_by_id[c.id] for c in candidates]  # candidate order, whatever order they finished in
    begin = time.perf_counter()
    grasps = grasps_from_results(
        candidates,
        results,
        robustness=stage.figures if stage else None,
        min_robustness=spec.config.robustness.min_robustness,
    )
    write_grasp_set(folder.grasps_xml, prepared=prepared, gripper_name=spec.gripper, config=spec.config, grasps=grasps)
    stage_wall_s["write"] = time.perf_counter() - begin
    summary = summary_of(results)
    summary["stage_wall_s"] = stage_wall_s
    _add_robustness_summary(summary, spec.config, results, stage, grasps)
    write_json(folder.summary_json, summary)
    return RunReport(folder=folder, results=results, grasps=grasps, summary=summary, stage_wall_s=stage_wall_s)


def _robustness_stage(
    spec: SceneSpec,
    folder: RunFolder,
    candidates: Sequence[Candidate],
    done: dict[int, TrialResult],
    executor: Executor,
    progress: ProgressCallback | None,
) -> RobustnessStage | None:
    """Run the robustness stage when the config asks for it; update `done` and candidates.jsonl."""
    if not needs_robustness_stage(spec.config, done):
        return None
    stage = robustness_stage(
        executor=executor,
        spec=spec,
        journal=folder.robustness_jsonl,
        candidates=candidates,
        results=done,
        progress=progress,
    )
    done.update(stage.results)
    if stage.updated_ids:
        records = update_candidate_records(read_jsonl(folder.candidates_jsonl, strict=True), stage)
        write_jsonl(folder.candidates_jsonl, records)
    return stage


def _add_robustness_summary(
    summary: dict[str, Any],
    config: Config,
    results: Sequence[TrialResult],
    stage: RobustnessStage | None,
    grasps: Sequence[Grasp],
) -> None:
    """summary.json's `robustness` block (when re-trials ran) and `disturbance` block (when tested)."""
    if stage is not None and config.robustness.trials > 0:
        summary["robustness"] = robustness_summary(
            stage.figures,
            config.robustness,
            stage=stage,
            grasps_written=len(grasps),
            validate_wall_s=summary["stage_wall_s"].get("validate"),
        )
    disturbance = disturbance_summary(results)
    if disturbance is not None:
        if stage is not None and stage.disturbance_mismatches:
            disturbance["rerun_mismatches"] = sorted(stage.disturbance_mismatches)
        summary["disturbance"] = disturbance


def add_robustness(
    folder: RunFolder,
    *,
    config: Config,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
) -> RunReport:
    """Add robustness (and, with trial.disturb, disturbance) figures to a finished run folder.

    `config` is the run's config (run.json) with the robustness section and trial.disturb as wanted;
    the rest must be the run's own. Re-trials already in robustness.jsonl are not run again. Rewrites
    candidates.jsonl, run.json, grasps.xml and summary.json, each atomically.
    """
    check_robustness_config(config.robustness)
    folder.read_run_info()  # a folder that is not a run is refused before it is locked (locking makes it)
    with lock_run_folder(folder.path):
        return _add_robustness_locked(folder, config=config, executor=executor, progress=progress)


def _add_robustness_locked(
    folder: RunFolder, *, config: Config, executor: Executor | None, progress: ProgressCallback | None
) -> RunReport:
    run_spec = folder.read_run_info()
    if without_robustness(run_spec.config) != without_robustness(config):
        raise InputError("add_robustness may change only the robustness section and trial.disturb of the run's config")
    spec = SceneSpec(object_path=run_spec.object_path, gripper=run_spec.gripper, config=config)
    prepared = prepare_object(spec.object_path, config.object)
    info = json.loads(folder.run_json.read_text())
    if info.get("object_sha256") not in (None, prepared.sha256):
        raise InputError(
            "the object file changed since this run (its sha256 differs from run.json)", path=spec.object_path
        )
    if not folder.candidates_jsonl.exists():
        raise InputError("no candidates.jsonl (not a run folder?)", path=folder.path)
    records = read_jsonl(folder.candidates_jsonl)
    if records.dropped:
        raise InputError(
            "the run did not finish (candidates.jsonl ends mid-line): finish it with `graspstudio run ... --resume`",
            path=folder.path,
        )
    try:
        candidates = [Candidate.from_record(r) for r in records]
        done = {int(r["id"]): TrialResult.from_dict(r) for r in records}
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise InputError(
            f"a line of candidates.jsonl is not a trial result ({exc})", path=folder.candidates_jsonl
        ) from None
    if folder.candidates_json.exists():
        missing = {c.id for c in read_candidates(folder.candidates_json)} - set(done)
        if missing:
            raise InputError(
                f"the run did not finish ({len(missing)} candidates have no result): finish it with `graspstudio run ... --resume`",
                path=folder.path,
            )
    previous = json.loads(folder.summary_json.read_text()) if folder.summary_json.exists() else None
    executor = executor or SerialExecutor()
    stage = _robustness_stage(spec, folder, candidates, done, executor, progress)
    folder.write_run_info(spec, prepared)
    if previous is not None:
        previous.pop("robustness", None)
        previous.pop("disturbance", None)

    def summary_of(results: Sequence[TrialResult]) -> dict[str, Any]:
        if previous is not None:
            return previous
        return summarize(results, stage_wall_s={}, object_name=prepared.name, gripper_name=spec.gripper, workers=1)

    return finalise_run_folder(
        folder,
        spec=spec,
        prepared=prepared,
        candidates=candidates,
        results_by_id=done,
        stage=stage,
        stage_wall_s=dict(previous.get("stage_wall_s", {})) if previous is not None else {},
        summary_of=summary_of,
    )
