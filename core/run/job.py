"""The main job for one (object, gripper) pair: prepare, sample (or, resuming, reload), validate into a run
folder, audit. `graspstudio run` is a thin face over `run_job`; a batch stages and validates jobs one after
another (batch.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import read_input
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.audit import audit_run
from graspstudio.core.run.claim import (
    RunLock,
    check_output_folder,
    claim_run_folder,
    clear_run_outputs,
    started_whole,
)
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.folder import RunFolder, Sampling, check_resume, open_run_folder
from graspstudio.core.run.forkserver import available_cores
from graspstudio.core.run.mesh_input import MAX_MESH_BYTES, MeshInput
from graspstudio.core.run.pipeline import RunReport, validate_into_folder
from graspstudio.core.sampling.explain import explain_lines
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.vocabulary import Candidate, SamplingMode

Log = Callable[[str], None]


@dataclass(frozen=True)
class Job:
    """One (object, gripper) pair to validate: the candidates given, or (None) those the sampler finds."""

    object_path: Path
    gripper: str
    config: Config
    mode: str = SamplingMode.OUTER
    candidates: tuple[Candidate, ...] | None = None
    """Candidates to validate as they are (`graspstudio validate`); None: sample them (`graspstudio run`)."""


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
    sampler_report: dict[str, Any] | None = None
    """The sampler's report (`SamplerReport.to_dict()`: rounds, coverage, and why a thin result is thin)."""


def stage_job(
    job: Job,
    *,
    folder: RunFolder,
    resume: bool = False,
    overwrite: bool = False,
    executor: Executor | None = None,
    sampler_threads: int = 1,
    prepared: PreparedObject | None = None,
    mesh: MeshInput | None = None,
) -> StagedJob:
    """Prepare the object, claim the run folder and sample its candidates (or take the job's own; resuming:
    reload them and check the folder is this job's run, before writing anything); starts the run folder whole:
    the mesh's copy, candidates.json, an empty candidates.jsonl, and run.json last.
    Once the scene is known, before sampling, `executor.start(spec)` has the workers compile it while this
    process samples (in `sampler_threads` threads: the cores that the waiting workers leave idle; the same
    candidates). `mesh`: the mesh's bytes, read once (read here when not given); `prepared`: the object the
    caller prepared from them (not prepared again). The run folder's copy of the mesh, which the workers
    read, is written from the same bytes.

    Touches nothing but this job's run folder, so it may run (in a thread) while another job validates."""
    stage_wall_s: dict[str, float] = {}
    lines: list[str] = []
    gripper = load_gripper(job.gripper)
    check_output_folder(folder.path)
    if mesh is None:
        mesh = MeshInput.read(job.object_path)
    if prepared is None:
        begin = time.perf_counter()
        prepared = mesh.prepare(job.config.object)
        stage_wall_s["prepare"] = time.perf_counter() - begin
        lines += [f"  {line}" for line in prepared.report]
    elif prepared.sha256 != mesh.sha256:
        raise ValueError("stage_job: `prepared` was not prepared from `mesh`")
    restart = resume and folder.path.is_dir() and not started_whole(folder.path)
    lock = claim_run_folder(folder.path, resume=resume, overwrite=overwrite)
    try:
        resuming = resume and started_whole(folder.path)
        sampler_report = None
        if resuming:
            spec, candidates, sampling = _reload(job, folder, mesh, prepared)
            sampler_report = None if sampling is None else sampling.report
            stage_wall_s.update({"sample": sampling.wall_s} if sampling is not None else {})
            if executor is not None:
                executor.start(spec, prepared=prepared)
            lines.append(f"resuming {folder.path}: {len(candidates)} candidates from {folder.candidates_json.name}")
        else:
            if restart:
                lines.append(f"{folder.path}: its run was killed before it had started whole; starting it again")
            clear_run_outputs(folder.path)  # claim_run_folder refused a run unless --overwrite
            spec = SceneSpec(
                object_path=str(folder.keep_object(mesh.name, mesh.data)), gripper=job.gripper, config=job.config
            )
            if executor is not None:
                executor.start(spec, prepared=prepared)
            sampling = None
            if job.candidates is not None:
                candidates = list(job.candidates)
            else:
                begin = time.perf_counter()
                sampled = sample_candidates(
                    prepared, gripper.finger_geometry, job.config.sampler, mode=job.mode, threads=sampler_threads
                )
                stage_wall_s["sample"] = time.perf_counter() - begin
                candidates = list(sampled.candidates)
                sampler_report = None if sampled.report is None else sampled.report.to_dict()
                sampling = Sampling(
                    mode=str(job.mode),
                    rejections={k: int(v) for k, v in sampled.stats.items()},
                    message=sampled.message,
                    wall_s=stage_wall_s["sample"],
                    report=sampler_report,
                )
                lines.append(f"sampled {len(candidates)} candidates ({job.mode}) in {stage_wall_s['sample']:.2f} s")
                if sampled.report is not None:
                    lines += [f"  {line}" for line in explain_lines(sampled.report)]
            folder.write_candidates(candidates)
            # Last: run.json, the mark of a run that started whole.
            open_run_folder(
                folder, spec=spec, prepared=prepared, candidates=candidates, resume=False, sampling=sampling
            )
    except BaseException:
        lock.release()
        raise
    return StagedJob(
        job,
        folder,
        lock,
        prepared,
        spec,
        candidates,
        sampling.message if sampling is not None else "",
        resuming,
        stage_wall_s,
        None if sampling is None else dict(sampling.rejections),
        lines,
        sampler_report=sampler_report,
    )


def _reload(
    job: Job, folder: RunFolder, mesh: MeshInput, prepared: PreparedObject
) -> tuple[SceneSpec, list[Candidate], Sampling | None]:
    """A started run's spec, candidates and sampling, after checking (writing nothing) that it is this job's."""
    if not folder.candidates_json.exists():
        raise InputError(
            "cannot resume: the folder has no candidates.json (it was not made by `run`); use --overwrite to start over",
            path=folder.path,
        )
    candidates = folder.read_candidates()
    object_copy = folder.object_dir / mesh.name
    spec = SceneSpec(
        object_path=str(object_copy if object_copy.exists() else Path(job.object_path).resolve()),
        gripper=job.gripper,
        config=job.config,
    )
    check_resume(folder, spec=spec, prepared=prepared, candidates=candidates)  # before any write
    if object_copy.exists():
        copy = read_input(
            folder.own(object_copy), expected="a mesh file", max_bytes=MAX_MESH_BYTES, follow_symlinks=False
        )
        if copy != mesh.data:  # the workers read the copy: it must be the mesh the labels are about
            raise InputError(
                "cannot resume: the run folder's copy of the mesh differs from its run.json "
                "(use --overwrite to start over)",
                path=object_copy,
            )
    return spec, candidates, folder.read_info().sampling


def validate_job(
    staged: StagedJob,
    *,
    executor: Executor,
    workers: int,
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
    audit_sample: int | None = None,
    audit: bool = True,
) -> RunReport:
    """Validate a staged job into its run folder (then the robustness stage, grasps.xml, summary.json) and
    (with `audit`) audit its labels (core/run/audit.py; `audit_sample` re-trials, default `audit.run_sample`)."""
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
            resume=True,  # the folder holds this run's start (staged), or its resumed run
            workers=workers,
            note=staged.message,
            robustness_progress=robustness_progress,
            sampler_stats=staged.sampler_stats,
            sampler_report=staged.sampler_report,
        )
        if audit and report.results:
            # A plain run re-runs at most 10 % of its candidates (20 % more trials at most): runs stay fast.
            sample = audit_sample
            if sample is None:
                sample = min(staged.job.config.audit.run_sample, math.ceil(0.1 * len(report.results)))
            report.summary.audit = audit_run(staged.folder, executor=executor, sample=sample, prepared=staged.prepared)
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
