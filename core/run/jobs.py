"""Jobs: the main job for one (object, gripper) pair — prepare, sample, validate into a run folder —
and many of them in a batch. The CLI commands `run` and `batch` are thin faces over these.
"""

from __future__ import annotations

import dataclasses
import json
import time
import tomllib
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.formats.candidates import Candidate, read_candidates, write_candidates
from graspstudio.core.formats.fileio import write_json
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.pipeline import RunFolder, RunReport, default_run_dir, validate_into_folder
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.vocabulary import SamplingMode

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
    """A job prepared and sampled (or its candidates reloaded), ready to validate."""

    job: Job
    folder: RunFolder
    prepared: PreparedObject
    spec: SceneSpec
    candidates: list[Candidate]
    message: str
    stage_wall_s: dict[str, float]
    lines: list[str] = field(default_factory=list)
    """What preparing and sampling had to say, logged when validation begins (a prefetched job's lines
    would otherwise interleave with the current job's)."""


def stage_job(job: Job, *, folder: RunFolder, resume: bool = False) -> StagedJob:
    """Prepare the object and sample its candidates (resuming: reload the sampled ones); writes candidates.json.

    Touches nothing but this job's run folder, so it may run (in a thread) while another job validates."""
    stage_wall_s: dict[str, float] = {}
    lines: list[str] = []
    gripper = load_gripper(job.gripper)
    begin = time.perf_counter()
    prepared = prepare_object(job.object_path, job.config.object)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    lines += [f"  {line}" for line in prepared.report]
    spec = SceneSpec(object_path=str(Path(job.object_path).resolve()), gripper=job.gripper, config=job.config)
    message = ""
    if resume and folder.candidates_json.exists():
        candidates = read_candidates(folder.candidates_json)
        lines.append(f"resuming {folder.path}: {len(candidates)} candidates from {folder.candidates_json.name}")
    else:
        begin = time.perf_counter()
        sampled = sample_candidates(prepared, gripper.finger_geometry, job.config.sampler, mode=job.mode)
        stage_wall_s["sample"] = time.perf_counter() - begin
        candidates = list(sampled.candidates)
        message = sampled.message
        lines.append(f"sampled {len(candidates)} candidates ({job.mode}) in {stage_wall_s['sample']:.2f} s")
        if message:
            lines.append(message)
        folder.path.mkdir(parents=True, exist_ok=True)
        write_candidates(folder.candidates_json, candidates)
    return StagedJob(job, folder, prepared, spec, candidates, message, stage_wall_s, lines)


def validate_job(
    staged: StagedJob,
    *,
    executor: Executor,
    workers: int,
    resume: bool = False,
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
) -> RunReport:
    """Validate a staged job into its run folder (then the robustness stage, grasps.xml, summary.json)."""
    for line in staged.lines:
        log(line)
    return validate_into_folder(
        spec=staged.spec,
        prepared=staged.prepared,
        candidates=staged.candidates,
        folder=staged.folder,
        executor=executor,
        stage_wall_s=staged.stage_wall_s,
        progress=progress,
        resume=resume,
        workers=workers,
        note=staged.message,
        robustness_progress=robustness_progress,
    )


def run_job(
    job: Job,
    *,
    folder: RunFolder,
    executor: Executor,
    workers: int,
    resume: bool = False,
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
) -> RunReport:
    """Prepare, sample (or, resuming, reload the sampled candidates), validate, write the run folder.

    The workers are started first, so that spawning them and importing the engine overlap preparation
    and sampling in this process. With `config.robustness.trials` > 0 the robustness stage follows
    validation (see core/robustness.py)."""
    executor.start()
    staged = stage_job(job, folder=folder, resume=resume)
    executor.start(staged.spec)  # the workers compile the scene while this process writes candidates.json
    return validate_job(
        staged,
        executor=executor,
        workers=workers,
        resume=resume,
        progress=progress,
        log=log,
        robustness_progress=robustness_progress,
    )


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
        manifest = tomllib.loads(source.read_text())
    except FileNotFoundError:
        raise InputError("batch folder or manifest not found", path=source) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"manifest is not valid TOML ({exc})", path=source) from None
    entries = manifest.get("objects")
    if not isinstance(entries, list) or not entries:
        raise InputError("manifest needs at least one [[objects]] table", path=source)
    jobs = []
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            raise InputError(f"[[objects]] #{index + 1} needs a path", path=source)
        unknown = set(entry) - {"path", "units", "mode", "grippers", "mass_kg", "density_kg_m3", "friction"}
        if unknown:
            raise InputError(f"[[objects]] #{index + 1}: unknown key(s) {', '.join(sorted(unknown))}", path=source)
        object_changes = {k: entry[k] for k in ("units", "mass_kg", "density_kg_m3", "friction") if k in entry}
        entry_config = config.replace(object=dataclasses.replace(config.object, **object_changes))
        for gripper in entry.get("grippers", grippers):
            jobs.append(
                Job(
                    object_path=(source.parent / entry["path"]).resolve(),
                    gripper=str(gripper),
                    config=entry_config,
                    mode=str(entry.get("mode", mode)),
                )
            )
    return jobs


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
    log: Log = print,
    progress_for: Callable[[Job], ProgressCallback | None] = lambda job: None,
    prefetch: bool | None = None,
) -> dict[str, Any]:
    """Run every job into `root/<object>__<gripper>/`; with `resume`, finished folders are skipped and
    interrupted ones continued. Writes and returns the combined `root/summary.json`.

    With `prefetch` (default: when `workers` > 1, so one worker stays one core) the next object is prepared
    and sampled in a thread of this process, which otherwise only writes results, while the current one
    validates: the workers do not wait between objects. Each job's results are those of running it alone:
    staging touches only its own run folder (a job sharing the current one's folder is not prefetched)."""
    prefetch = workers > 1 if prefetch is None else prefetch
    begin = time.perf_counter()
    folders = [RunFolder(default_run_dir(Path(job.object_path).stem, job.gripper, root)) for job in jobs]
    todo = [i for i, folder in enumerate(folders) if not (resume and is_complete(folder))]
    executor.start()
    staged: dict[int, Future[StagedJob]] = {}
    runs = []
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="graspstudio-stage") as stager:

        def stage(index: int) -> Future[StagedJob]:
            if index not in staged:
                staged[index] = stager.submit(stage_job, jobs[index], folder=folders[index], resume=resume)
            return staged[index]

        for index, (job, folder) in enumerate(zip(jobs, folders, strict=True)):
            log(f"[{index + 1}/{len(jobs)}] {Path(job.object_path).name} with {job.gripper} -> {folder.path}")
            if index not in todo:
                log("  already complete")
                runs.append({"folder": str(folder.path), **json.loads(folder.summary_json.read_text())})
                continue
            current = stage(index).result()
            following = [i for i in todo if i > index]
            if prefetch and following and folders[following[0]] != folder:
                stage(following[0])  # staged while this one validates
            executor.start(current.spec)
            summary = validate_job(
                current, executor=executor, workers=workers, resume=resume, progress=progress_for(job), log=log
            ).summary
            staged.pop(index)
            runs.append({"folder": str(folder.path), **summary})
    total = {
        "runs": len(runs),
        "candidates": sum(r["candidates"] for r in runs),
        "validated": sum(r["validated"] for r in runs),
        "discovered": sum(r["discovered"] for r in runs),
    }
    busy = sum(r["stage_wall_s"].get("sample", 0.0) + r["stage_wall_s"].get("validate", 0.0) for r in runs)
    total["time_per_validated_grasp_s"] = busy / total["validated"] if total["validated"] else None
    total["wall_s"] = time.perf_counter() - begin  # the whole batch, staging overlapped with validation
    total["wall_per_validated_grasp_s"] = total["wall_s"] / total["validated"] if total["validated"] else None
    combined = {"total": total, "runs": runs}
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "summary.json", combined)
    return combined
