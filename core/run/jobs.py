"""Jobs: the main job for one (object, gripper) pair — prepare, sample, validate into a run folder —
and many of them in a batch. The CLI commands `run` and `batch` are thin faces over these.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, GraspStudioError, InputError, one_line
from graspstudio.core.evaluation.audit import audit_run
from graspstudio.core.formats.candidates import read_candidates, write_candidates
from graspstudio.core.formats.fileio import read_input_text, write_json
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS, load_mesh
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.claim import (
    check_output_folder,
    claim_run_folder,
    clear_run_outputs,
    holds_run,
    precheck_run_folder,
)
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.pipeline import RunFolder, RunReport, check_resume, default_run_dir, validate_into_folder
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
    """Prepare, sample (or, resuming, reload the sampled candidates), validate, write the run folder, audit
    its labels (core/evaluation/audit.py; `audit_sample` re-trials, default `audit.run_sample`).

    The folder is locked for the whole job; one that holds a run is refused unless `resume` (which
    checks, before writing anything, that the folder is this job's run) or `overwrite`.
    With `config.robustness.trials` > 0 the robustness stage follows validation (see core/robustness.py)."""
    stage_wall_s: dict[str, float] = {}
    gripper = load_gripper(job.gripper)
    check_output_folder(folder.path)
    begin = time.perf_counter()
    prepared = prepare_object(job.object_path, job.config.object)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    for line in prepared.report:
        log(f"  {line}")
    with claim_run_folder(folder.path, resume=resume, overwrite=overwrite):
        resuming = resume and holds_run(folder.path)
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
            log(f"resuming {folder.path}: {len(candidates)} candidates from {folder.candidates_json.name}")
            executor.start(spec, prepared=prepared)
            message = ""
            sampler_stats = None
        else:
            clear_run_outputs(folder.path)  # claim_run_folder refused a run unless --overwrite
            spec = SceneSpec(
                object_path=str(folder.keep_object(job.object_path)), gripper=job.gripper, config=job.config
            )
            executor.start(spec, prepared=prepared)  # workers start and compile the scene while this process samples
            begin = time.perf_counter()
            sampled = sample_candidates(prepared, gripper.finger_geometry, job.config.sampler, mode=job.mode)
            stage_wall_s["sample"] = time.perf_counter() - begin
            candidates = list(sampled.candidates)
            message = sampled.message
            sampler_stats = dict(sampled.stats)
            log(f"sampled {len(candidates)} candidates ({job.mode}) in {stage_wall_s['sample']:.2f} s")
            log(f"  {rules_line(sampler_stats)}")
            if message:
                log(message)
            write_candidates(folder.candidates_json, candidates)
        report = validate_into_folder(
            spec=spec,
            prepared=prepared,
            candidates=candidates,
            folder=folder,
            executor=executor,
            stage_wall_s=stage_wall_s,
            progress=progress,
            resume=resuming,
            workers=workers,
            note=message,
            robustness_progress=robustness_progress,
            sampler_stats=sampler_stats,
        )
        if report.results:
            # A plain run re-runs at most 10 % of its candidates (20 % more trials at most): runs stay fast.
            sample = audit_sample
            if sample is None:
                sample = min(job.config.audit.run_sample, math.ceil(0.1 * len(report.results)))
            report.summary["audit"] = audit_run(folder, executor=executor, sample=sample, prepared=prepared)
        return report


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
) -> dict[str, Any]:
    """Run every job into `root/<object>__<gripper>/`; with `resume`, finished folders are skipped and
    interrupted ones continued. Every job is checked first (`check_jobs`). With `keep_going`, a job
    that fails at run time is listed under `failures` with its reason and the rest run. Writes and
    returns the combined `root/summary.json` (also when a job failed)."""
    check_jobs(jobs, root=root, resume=resume, overwrite=overwrite)
    runs: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    try:
        for index, job in enumerate(jobs):
            folder = job_folder(job, root)
            log(f"[{index + 1}/{len(jobs)}] {Path(job.object_path).name} with {job.gripper} -> {folder.path}")
            if resume and is_complete(folder):
                log("  already complete")
                runs.append({"folder": str(folder.path), **json.loads(folder.summary_json.read_text())})
                continue
            try:
                summary = run_job(
                    job,
                    folder=folder,
                    executor=executor,
                    workers=workers,
                    resume=resume,
                    overwrite=overwrite,
                    progress=progress_for(job),
                    log=log,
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
            runs.append({"folder": str(folder.path), **summary})
    finally:
        _write_combined(root, runs, failures, planned=len(jobs))
    return _combined(runs, failures, planned=len(jobs))


def _combined(runs: list[dict[str, Any]], failures: list[dict[str, Any]], *, planned: int) -> dict[str, Any]:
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
    return {"total": total, "runs": runs, "failures": failures}


def _write_combined(root: Path, runs: list[dict[str, Any]], failures: list[dict[str, Any]], *, planned: int) -> None:
    if not runs and not failures:
        return
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "summary.json", _combined(runs, failures, planned=planned))
