"""A run: validate candidates into a run folder (candidates.jsonl as they finish, then grasps.xml and
summary.json). The CLI commands `validate` and `run` and the studio's "Validate all" all call this.

With `robustness.trials` K > 0 in the config (or the disturbance test asked for grasps that lack it), a
robustness stage follows validation (core/run/robustness.py): re-trials are journalled to robustness.jsonl
as they finish, the figures are added to the grasps' lines of candidates.jsonl (rewritten atomically,
same line order), to grasps.xml (attributes) and to summary.json. `add_robustness` does the same for
an existing run folder (`graspstudio robustness RUN_DIR`). Both end the same way,
`finalise_run_folder`: grasps.xml, then summary.json.

The folder's files and the resume check are core/run/folder.py's (every file of the folder is read and
written through `RunFolder`); what grasps.xml and summary.json hold, core/run/summary.py's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from graspstudio.core.config import Config, without_robustness
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.run.claim import lock_run_folder
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec, SerialExecutor
from graspstudio.core.run.folder import RunFolder, RunRecord, open_run_folder
from graspstudio.core.run.robustness import (
    RobustnessStage,
    needs_robustness_stage,
    robustness_stage,
)
from graspstudio.core.run.robustness_figures import disturbance_summary, robustness_summary, update_candidate_records
from graspstudio.core.run.summary import RunSummary, grasp_set, grasps_from_results, object_info, summarize
from graspstudio.core.vocabulary import Candidate, Grasp, TrialResult


@dataclass
class RunReport:
    """What a finished run produced."""

    folder: RunFolder
    results: list[TrialResult]
    grasps: list[Grasp]
    summary: RunSummary
    stage_wall_s: dict[str, float] = field(default_factory=dict)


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
    sampler_report: dict[str, Any] | None = None,
) -> RunReport:
    """Validate `candidates`, appending each result to candidates.jsonl; then (robustness.trials > 0) the
    robustness stage; then write grasps.xml and summary.json.

    With `resume`, candidates already in candidates.jsonl are not run again (a half-written last line,
    from a killed process, is cut off first), nor are re-trials already in robustness.jsonl.
    `sampler_stats` (the sampler's rejection counts, when this run sampled) and `sampler_report` (its rounds,
    coverage and, for a thin result, why) go into summary.json.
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
            sampler_report=sampler_report,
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
    sampler_report: dict[str, Any] | None,
) -> RunReport:
    stage_wall_s = dict(stage_wall_s or {})
    done = open_run_folder(folder, spec=spec, prepared=prepared, candidates=candidates, resume=resume)
    sampling = folder.read_info().sampling  # what this run's sampling said, also when it began in another process
    if sampling is not None:
        sampler_stats = dict(sampling.rejections) if sampler_stats is None else sampler_stats
        note = note or sampling.message
        stage_wall_s.setdefault("sample", sampling.wall_s)
    resumed = len(done)
    todo = [c for c in candidates if c.id not in done]
    by_id = {c.id: c for c in candidates}
    begin = time.perf_counter()
    executor = executor or SerialExecutor()
    finished = len(candidates) - len(todo)
    with folder.journal() as journal:  # fsynced each second and at the end of the stage
        for result in executor.run(spec, todo):
            journal.append(RunRecord(by_id[result.candidate_id], result).to_dict())
            done[result.candidate_id] = result
            finished += 1
            if progress is not None:
                progress(finished, len(candidates), result)
    folder.records_in_id_order()
    stage_wall_s["validate"] = stage_wall_s.get("validate", 0.0) + time.perf_counter() - begin
    stage = _robustness_stage(spec, folder, candidates, done, executor, robustness_progress)

    previous = folder.read_summary() if resume else None
    if sampler_stats is None and previous is not None:
        sampler_stats = previous.sampler_rejections  # a resumed run's sampling happened in its first part
    if sampler_report is None and previous is not None:
        sampler_report = previous.sampler

    def summary_of(results: Sequence[TrialResult]) -> RunSummary:
        summary = summarize(
            results,
            stage_wall_s=stage_wall_s,
            object_name=prepared.name,
            gripper_name=spec.gripper,
            workers=workers,
            note=note,
        )
        summary.resumed_candidates = resumed
        summary.object_preparation = object_info(prepared)
        if sampler_stats is not None:
            summary.sampler_rejections = dict(sampler_stats)
        if sampler_report is not None:
            summary.sampler = dict(sampler_report)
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


def finalise_run_folder(
    folder: RunFolder,
    *,
    spec: SceneSpec,
    prepared: PreparedObject,
    candidates: Sequence[Candidate],
    results_by_id: dict[int, TrialResult],
    stage: RobustnessStage | None,
    stage_wall_s: dict[str, float],
    summary_of: Callable[[Sequence[TrialResult]], RunSummary],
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
    folder.write_grasps(grasp_set(prepared=prepared, gripper_name=spec.gripper, config=spec.config, grasps=grasps))
    stage_wall_s["write"] = time.perf_counter() - begin
    summary = summary_of(results)
    summary.stage_wall_s = stage_wall_s
    _add_robustness_summary(summary, spec.config, results, stage, grasps)
    folder.write_summary(summary)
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
        folder.write_record_dicts(records)
    return stage


def _add_robustness_summary(
    summary: RunSummary,
    config: Config,
    results: Sequence[TrialResult],
    stage: RobustnessStage | None,
    grasps: Sequence[Grasp],
) -> None:
    """summary.json's `robustness` block (when re-trials ran) and `disturbance` block (when tested)."""
    if stage is not None and config.robustness.trials > 0:
        summary.robustness = robustness_summary(
            stage.figures,
            config.robustness,
            stage=stage,
            grasps_written=len(grasps),
            validate_wall_s=summary.stage_wall_s.get("validate"),
        )
    disturbance = disturbance_summary(results)
    if disturbance is not None:
        if stage is not None and stage.disturbance_mismatches:
            disturbance["rerun_mismatches"] = sorted(stage.disturbance_mismatches)
        summary.disturbance = disturbance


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
    folder.read_info()  # a folder that is not a run is refused before it is locked (locking makes it)
    with lock_run_folder(folder.path):
        return _add_robustness_locked(folder, config=config, executor=executor, progress=progress)


def _add_robustness_locked(
    folder: RunFolder, *, config: Config, executor: Executor | None, progress: ProgressCallback | None
) -> RunReport:
    run_spec = folder.read_spec()
    if without_robustness(run_spec.config) != without_robustness(config):
        raise InputError("add_robustness may change only the robustness section and trial.disturb of the run's config")
    spec = SceneSpec(object_path=run_spec.object_path, gripper=run_spec.gripper, config=config)
    prepared = prepare_object(spec.object_path, config.object)
    if folder.read_info().object_sha256 not in ("", prepared.sha256):
        raise InputError(
            "the object file changed since this run (its sha256 differs from run.json)", path=spec.object_path
        )
    if not folder.candidates_jsonl.exists():
        raise InputError("no candidates.jsonl (not a run folder?)", path=folder.path)
    if read_jsonl(folder.candidates_jsonl).dropped:
        raise InputError(
            "the run did not finish (candidates.jsonl ends mid-line): finish it with `graspstudio run ... --resume`",
            path=folder.path,
        )
    records = folder.read_records()
    candidates = [r.candidate for r in records]
    done = {r.candidate.id: r.result for r in records}
    if folder.candidates_json.exists():
        missing = {c.id for c in folder.read_candidates()} - set(done)
        if missing:
            raise InputError(
                f"the run did not finish ({len(missing)} candidates have no result): finish it with `graspstudio run ... --resume`",
                path=folder.path,
            )
    previous = folder.read_summary()
    executor = executor or SerialExecutor()
    stage = _robustness_stage(spec, folder, candidates, done, executor, progress)
    folder.write_info(spec, prepared, sampling=folder.read_info().sampling)
    if previous is not None:
        previous.robustness = previous.disturbance = None

    def summary_of(results: Sequence[TrialResult]) -> RunSummary:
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
        stage_wall_s=dict(previous.stage_wall_s) if previous is not None else {},
        summary_of=summary_of,
    )
