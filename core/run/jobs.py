"""Jobs: the main job for one (object, gripper) pair — prepare, sample, validate into a run folder —
and many of them in a batch. The CLI commands `run` and `batch` are thin faces over these.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, GraspStudioError, InputError, one_line
from graspstudio.core.evaluation.audit import audit_run
from graspstudio.core.formats.candidates import Candidate, read_candidates, write_candidates
from graspstudio.core.formats.fileio import read_input_text, write_json
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS, load_mesh
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.claim import (
    RunLock,
    check_output_folder,
    claim_run_folder,
    clear_run_outputs,
    holds_run,
    precheck_run_folder,
)
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.folder import RunFolder, check_resume, default_run_dir
from graspstudio.core.run.forkserver import available_cores
from graspstudio.core.run.pipeline import RunReport, validate_into_folder
from graspstudio.core.sampling.sampler import rules_line, sample_candidates
from graspstudio.core.vocabulary import SAMPLING_MODES, SamplingMode

Log = Callable[[str], None]


@dataclass(frozen=True)
class Job:
    """One (object, gripper) pair to sample and validate."""

    object_path: Path
    gripper: str
    config: Config
    mode: str = SamplingMode.OUTER


@dataclass
class StagedJob:
    """A job prepared and sampled (or, resuming, its candidates reloaded and checked), ready to validate.

    It holds its run folder's lock from staging to the end of validation (`validate_job` releases it)."""

    job: Job
    folder: RunFolder
    lock: RunLock
    prepared: PreparedObject
    spec: SceneSpec
    candidates: list[Candidate]
    message: str
    resuming: bool
    stage_wall_s: dict[str, float]
    sampler_stats: dict[str, int] | None = None
    lines: list[str] = field(default_factory=list)
    """What preparing and sampling had to say, logged when validation begins (a prefetched job's lines
    would otherwise interleave with the current job's)."""


def stage_job(
    job: Job,
    *,
    folder: RunFolder,
    resume: bool = False,
    overwrite: bool = False,
    executor: Executor | None = None,
    sampler_threads: int = 1,
) -> StagedJob:
    """Prepare the object, claim the run folder and sample its candidates (resuming: reload them and check
    the folder is this job's run, before writing anything); writes candidates.json. Once the scene is
    known, before sampling, `executor.start(spec)` has the workers compile it while this process samples
    (in `sampler_threads` threads: the cores that the waiting workers leave idle; the same candidates).

    Touches nothing but this job's run folder, so it may run (in a thread) while another job validates."""
    stage_wall_s: dict[str, float] = {}
    lines: list[str] = []
    gripper = load_gripper(job.gripper)
    check_output_folder(folder.path)
    begin = time.perf_counter()
    prepared = prepare_object(job.object_path, job.config.object, protocol=job.config.trial.protocol)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    lines += [f"  {line}" for line in prepared.report]
    lock = claim_run_folder(folder.path, resume=resume, overwrite=overwrite)
    try:
        resuming = resume and holds_run(folder.path)
        message = ""
        sampler_stats = None
        if resuming:
            if not folder.run_json.exists() or not folder.candidates_json.exists():
                raise InputError(
                    "cannot resume: the folder has no run.json or candidates.json (it was not made by `run`); "
                    "use --overwrite to start over",
                    path=folder.path,
                )
            candidates = read_candidates(folder.candidates_json)
            object_copy = folder.object_dir / Path(job.object_path).name
            spec = SceneSpec(
                object_path=str(object_copy if object_copy.exists() else Path(job.object_path).resolve()),
                gripper=job.gripper,
                config=job.config,
            )
            check_resume(folder, spec=spec, prepared=prepared, candidates=candidates)  # before any write
            if executor is not None:
                executor.start(spec, prepared=prepared)
            lines.append(f"resuming {folder.path}: {len(candidates)} candidates from {folder.candidates_json.name}")
        else:
            clear_run_outputs(folder.path)  # claim_run_folder refused a run unless --overwrite
            spec = SceneSpec(
                object_path=str(folder.keep_object(job.object_path)), gripper=job.gripper, config=job.config
            )
            if executor is not None:
                executor.start(spec, prepared=prepared)
            begin = time.perf_counter()
            sampled = sample_candidates(
                prepared, gripper.finger_geometry, job.config.sampler, mode=job.mode, threads=sampler_threads
            )
            stage_wall_s["sample"] = time.perf_counter() - begin
            candidates = list(sampled.candidates)
            message = sampled.message
            sampler_stats = dict(sampled.stats)
            lines.append(f"sampled {len(candidates)} candidates ({job.mode}) in {stage_wall_s['sample']:.2f} s")
            lines.append(f"  {rules_line(sampler_stats)}")
            if message:
                lines.append(message)
            write_candidates(folder.candidates_json, candidates)
    except BaseException:
        lock.release()
        raise
    return StagedJob(
        job, folder, lock, prepared, spec, candidates, message, resuming, stage_wall_s, sampler_stats, lines
    )


def validate_job(
    staged: StagedJob,
    *,
    executor: Executor,
    workers: int,
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
    audit_sample: int | None = None,
) -> RunReport:
    """Validate a staged job into its run folder (then the robustness stage, grasps.xml, summary.json) and
    audit its labels (core/evaluation/audit.py; `audit_sample` re-trials, default `audit.run_sample`)."""
    with staged.lock:
        for line in staged.lines:
            log(line)
        report = validate_into_folder(
            spec=staged.spec,
            prepared=staged.prepared,
            candidates=staged.candidates,
            folder=staged.folder,
            executor=executor,
            stage_wall_s=staged.stage_wall_s,
            progress=progress,
            resume=staged.resuming,
            workers=workers,
            note=staged.message,
            robustness_progress=robustness_progress,
            sampler_stats=staged.sampler_stats,
        )
        if report.results:
            # A plain run re-runs at most 10 % of its candidates (20 % more trials at most): runs stay fast.
            sample = audit_sample
            if sample is None:
                sample = min(staged.job.config.audit.run_sample, math.ceil(0.1 * len(report.results)))
            report.summary["audit"] = audit_run(
                staged.folder, executor=executor, sample=sample, prepared=staged.prepared
            )
        return report


def run_job(
    job: Job,
    *,
    folder: RunFolder,
    executor: Executor,
    workers: int,
    resume: bool = False,
    overwrite: bool = False,
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
    audit_sample: int | None = None,
) -> RunReport:
    """Prepare, sample (or, resuming, reload the sampled candidates), validate, write the run folder, audit.

    The folder is locked for the whole job; one that holds a run is refused unless `resume` (which
    checks, before writing anything, that the folder is this job's run) or `overwrite`. The workers
    compile the scene (from this process's prepared object) while this process samples.
    With `config.robustness.trials` > 0 the robustness stage follows validation (see core/run/robustness.py).
    The workers start before the object is prepared, so their start-up overlaps preparation."""
    executor.start()  # the workers start while this process prepares the object (and compile while it samples)
    staged = stage_job(
        job,
        folder=folder,
        resume=resume,
        overwrite=overwrite,
        executor=executor,
        sampler_threads=threads_for_sampling(workers),
    )
    return validate_job(
        staged,
        executor=executor,
        workers=workers,
        progress=progress,
        log=log,
        robustness_progress=robustness_progress,
        audit_sample=audit_sample,
    )


def threads_for_sampling(workers: int) -> int:
    """Threads for sampling while `workers` wait for the candidates: one per worker, at most every core."""
    return max(1, min(workers, available_cores()))


def jobs_from_source(source: Path, *, grippers: list[str], config: Config, mode: str = SamplingMode.OUTER) -> list[Job]:
    """Jobs from a folder of meshes (every mesh × every gripper) or a TOML manifest.

    Manifest: `[[objects]]` tables with `path` (relative to the manifest), and optionally `units`,
    `mode`, `grippers` (else the --gripper list) and `mass_kg` / `density_kg_m3` / `friction`.
    """
    if source.is_dir():
        meshes = sorted(p for p in source.iterdir() if p.suffix.lower().lstrip(".") in MESH_EXTENSIONS + CAD_EXTENSIONS)
        if not meshes:
            raise InputError("no mesh files in this folder", path=source)
        return [Job(object_path=m, gripper=g, config=config, mode=mode) for m in meshes for g in grippers]
    try:
        manifest = tomllib.loads(
            read_input_text(source, expected="a TOML manifest", missing="batch folder or manifest not found")
        )
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"manifest is not valid TOML ({exc})", path=source) from None
    entries = manifest.get("objects")
    if not isinstance(entries, list) or not entries:
        raise InputError("manifest needs at least one [[objects]] table", path=source)
    jobs = []
    for index, entry in enumerate(entries):
        where = f"[[objects]] #{index + 1}"
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            raise InputError(f"{where} needs a path (a string)", path=source)
        unknown = set(entry) - {"path", "units", "mode", "grippers", "mass_kg", "density_kg_m3", "friction"}
        if unknown:
            raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}", path=source)
        object_changes = {k: entry[k] for k in ("units", "mass_kg", "density_kg_m3", "friction") if k in entry}
        try:  # the same type and range checks as a config file's [object] section
            entry_config = config_from_dict({"object": object_changes}, base=config, source=f"{source}: {where}")
        except ConfigError as exc:
            raise InputError(exc.problem) from None
        entry_mode = entry.get("mode", mode)
        if entry_mode not in SAMPLING_MODES:
            raise InputError(
                f"{where}: mode = {entry_mode!r} is not allowed: must be one of {', '.join(SAMPLING_MODES)}",
                path=source,
            )
        entry_grippers = entry.get("grippers", grippers)
        if isinstance(entry_grippers, str):
            entry_grippers = [entry_grippers]  # `grippers = "parallel_jaw"`: one gripper, not one per character
        if (
            not isinstance(entry_grippers, list)
            or not entry_grippers
            or not all(isinstance(g, str) and g for g in entry_grippers)
        ):
            raise InputError(
                f"{where}: grippers = {entry_grippers!r} must be a gripper name or a list of them", path=source
            )
        for gripper in entry_grippers:
            jobs.append(
                Job(
                    object_path=(source.parent / entry["path"]).resolve(),
                    gripper=gripper,
                    config=entry_config,
                    mode=str(entry_mode),
                )
            )
    return jobs


def check_jobs(jobs: list[Job], *, root: Path, resume: bool, overwrite: bool) -> None:
    """Every job's inputs and run folder checked before the first one runs (one InputError line each):
    the mesh reads and its units fit, the gripper loads, the run folder can be used."""
    seen: dict[Path, Job] = {}
    for job in jobs:
        load_mesh(job.object_path, job.config.object.units)
        load_gripper(job.gripper)
        folder = job_folder(job, root)
        if folder.path in seen:
            raise InputError(
                f"two jobs would share the run folder {folder.path} ({seen[folder.path].object_path} and {job.object_path})"
            )
        seen[folder.path] = job
        if not (resume and is_complete(folder)):
            precheck_run_folder(folder.path, resume=resume, overwrite=overwrite)


def job_folder(job: Job, root: Path) -> RunFolder:
    """`root/<object>__<gripper>/`."""
    return RunFolder(default_run_dir(Path(job.object_path).stem, job.gripper, root))


def is_complete(folder: RunFolder) -> bool:
    """A run folder whose every sampled candidate has a result and whose summary was written."""
    if not (folder.summary_json.exists() and folder.candidates_json.exists()):
        return False
    try:
        summary = json.loads(folder.summary_json.read_text())
    except ValueError:
        return False
    return summary.get("candidates") == len(read_candidates(folder.candidates_json))


def run_batch(
    jobs: list[Job],
    *,
    root: Path,
    executor: Executor,
    workers: int,
    resume: bool = False,
    overwrite: bool = False,
    keep_going: bool = False,
    log: Log = print,
    progress_for: Callable[[Job], ProgressCallback | None] = lambda job: None,
    prefetch: bool | None = None,
) -> dict[str, Any]:
    """Run every job into `root/<object>__<gripper>/`; with `resume`, finished folders are skipped and
    interrupted ones continued. Every job is checked first (`check_jobs`). With `keep_going`, a job
    that fails at run time is listed under `failures` with its reason and the rest run. Writes and
    returns the combined `root/summary.json` (also when a job failed).

    With `prefetch` (default: when `workers` > 1, so one worker stays one core) the next object is prepared
    and sampled in a thread of this process, which otherwise only writes results, while the current one
    validates: the workers do not wait between objects. Each job's results are those of running it alone:
    staging touches only its own run folder."""
    check_jobs(jobs, root=root, resume=resume, overwrite=overwrite)
    prefetch = workers > 1 if prefetch is None else prefetch
    begin = time.perf_counter()
    folders = [job_folder(job, root) for job in jobs]
    todo = [i for i, folder in enumerate(folders) if not (resume and is_complete(folder))]
    runs: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    staged: dict[int, Future[StagedJob]] = {}
    stager = ThreadPoolExecutor(max_workers=1, thread_name_prefix="graspstudio-stage")

    def stage(index: int, *, threads: int) -> Future[StagedJob]:
        if index not in staged:
            staged[index] = stager.submit(
                stage_job,
                jobs[index],
                folder=folders[index],
                resume=resume,
                overwrite=overwrite,
                executor=executor,
                sampler_threads=threads,
            )
        return staged[index]

    try:
        executor.start()  # here, not in the stager's thread (a Ray connection is made in this one)
        for index, (job, folder) in enumerate(zip(jobs, folders, strict=True)):
            log(f"[{index + 1}/{len(jobs)}] {Path(job.object_path).name} with {job.gripper} -> {folder.path}")
            if index not in todo:
                log("  already complete")
                runs.append({"folder": str(folder.path), **json.loads(folder.summary_json.read_text())})
                continue
            try:
                current = stage(index, threads=threads_for_sampling(workers)).result()  # the workers wait for it
                following = [i for i in todo if i > index]
                if prefetch and following:
                    stage(following[0], threads=1)  # staged while this one validates (its scene compiled after it)
                summary = validate_job(
                    current, executor=executor, workers=workers, progress=progress_for(job), log=log
                ).summary
            except (GraspStudioError, OSError) as exc:
                failure = {
                    "folder": str(folder.path),
                    "object": str(job.object_path),
                    "gripper": job.gripper,
                    "error": one_line(exc),
                }
                failures.append(failure)
                if not keep_going:
                    raise
                log(f"  failed: {failure['error']}")
                continue
            finally:
                staged.pop(index, None)
            runs.append({"folder": str(folder.path), **summary})
    finally:
        stager.shutdown(wait=True)
        for future in staged.values():  # a prefetched job that will not run now: let its folder go
            if future.exception() is None:
                future.result().lock.release()
        _write_combined(root, runs, failures, planned=len(jobs), wall_s=time.perf_counter() - begin)
    return _combined(runs, failures, planned=len(jobs), wall_s=time.perf_counter() - begin)


def _combined(
    runs: list[dict[str, Any]], failures: list[dict[str, Any]], *, planned: int, wall_s: float
) -> dict[str, Any]:
    total = {
        "runs": len(runs),
        "planned": planned,
        "failed": len(failures),
        "candidates": sum(r["candidates"] for r in runs),
        "validated": sum(r["validated"] for r in runs),
        "discovered": sum(r["discovered"] for r in runs),
    }
    busy = sum(r["stage_wall_s"].get("sample", 0.0) + r["stage_wall_s"].get("validate", 0.0) for r in runs)
    total["time_per_validated_grasp_s"] = busy / total["validated"] if total["validated"] else None
    total["wall_s"] = wall_s  # the whole batch, staging overlapped with validation
    total["wall_per_validated_grasp_s"] = wall_s / total["validated"] if total["validated"] else None
    return {"total": total, "runs": runs, "failures": failures}


def _write_combined(
    root: Path, runs: list[dict[str, Any]], failures: list[dict[str, Any]], *, planned: int, wall_s: float
) -> None:
    if not runs and not failures:
        return
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "summary.json", _combined(runs, failures, planned=planned, wall_s=wall_s))
