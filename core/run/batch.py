"""A batch: many jobs, one run folder each, checked first, run one after another (the next staged while the
current one validates), with a combined summary. `graspstudio batch` is a thin face over `run_batch`.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.errors import GraspStudioError, InputError, one_line
from graspstudio.core.formats.fileio import write_json
from graspstudio.core.geometry.mesh import load_mesh
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.claim import precheck_run_folder
from graspstudio.core.run.executors import Executor, ProgressCallback
from graspstudio.core.run.folder import RunFolder, default_run_dir
from graspstudio.core.run.job import Job, Log, StagedJob, stage_job, threads_for_sampling, validate_job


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
    if not folder.candidates_json.exists():
        return False
    try:
        summary = folder.read_summary()
    except InputError:
        return False
    return summary is not None and summary.candidates == len(folder.read_candidates())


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
                runs.append({"folder": str(folder.path), **folder.read_summary().to_dict()})
                continue
            try:
                current = stage(index, threads=threads_for_sampling(workers)).result()  # the workers wait for it
                following = [i for i in todo if i > index]
                if prefetch and following:
                    stage(following[0], threads=1)  # staged while this one validates (its scene compiled after it)
                summary = validate_job(
                    current, executor=executor, workers=workers, progress=progress_for(job), log=log
                ).summary.to_dict()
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
