"""Jobs: the main job for one (object, gripper) pair — prepare, sample, validate into a run folder —
and many of them in a batch. The CLI commands `run` and `batch` are thin faces over these.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.evaluation.audit import audit_run
from graspstudio.core.formats.candidates import read_candidates, write_candidates
from graspstudio.core.formats.fileio import write_json
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.pipeline import RunFolder, RunReport, default_run_dir, validate_into_folder
from graspstudio.core.sampling.sampler import rules_line, sample_candidates
from graspstudio.core.vocabulary import SamplingMode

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
    progress: ProgressCallback | None = None,
    log: Log = print,
    robustness_progress: ProgressCallback | None = None,
    audit_sample: int | None = None,
) -> RunReport:
    """Prepare, sample (or, resuming, reload the sampled candidates), validate, write the run folder, audit
    its labels (core/evaluation/audit.py; `audit_sample` re-trials, default `audit.run_sample`).

    With `config.robustness.trials` > 0 the robustness stage follows validation (see core/robustness.py)."""
    stage_wall_s: dict[str, float] = {}
    gripper = load_gripper(job.gripper)
    begin = time.perf_counter()
    prepared = prepare_object(job.object_path, job.config.object)
    stage_wall_s["prepare"] = time.perf_counter() - begin
    for line in prepared.report:
        log(f"  {line}")
    spec = SceneSpec(object_path=str(Path(job.object_path).resolve()), gripper=job.gripper, config=job.config)
    executor.start(spec)  # workers start and compile the scene while this process samples
    message = ""
    sampler_stats = None
    if resume and folder.candidates_json.exists():
        candidates = read_candidates(folder.candidates_json)
        log(f"resuming {folder.path}: {len(candidates)} candidates from {folder.candidates_json.name}")
    else:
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
        folder.path.mkdir(parents=True, exist_ok=True)
        write_candidates(folder.candidates_json, candidates)
    report = validate_into_folder(
        spec=spec,
        prepared=prepared,
        candidates=candidates,
        folder=folder,
        executor=executor,
        stage_wall_s=stage_wall_s,
        progress=progress,
        resume=resume,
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
) -> dict[str, Any]:
    """Run every job into `root/<object>__<gripper>/`; with `resume`, finished folders are skipped and
    interrupted ones continued. Writes and returns the combined `root/summary.json`."""
    runs = []
    for index, job in enumerate(jobs):
        folder = RunFolder(default_run_dir(Path(job.object_path).stem, job.gripper, root))
        log(f"[{index + 1}/{len(jobs)}] {Path(job.object_path).name} with {job.gripper} -> {folder.path}")
        if resume and is_complete(folder):
            log("  already complete")
            summary = json.loads(folder.summary_json.read_text())
        else:
            summary = run_job(
                job,
                folder=folder,
                executor=executor,
                workers=workers,
                resume=resume,
                progress=progress_for(job),
                log=log,
            ).summary
        runs.append({"folder": str(folder.path), **summary})
    total = {
        "runs": len(runs),
        "candidates": sum(r["candidates"] for r in runs),
        "validated": sum(r["validated"] for r in runs),
        "discovered": sum(r["discovered"] for r in runs),
    }
    busy = sum(r["stage_wall_s"].get("sample", 0.0) + r["stage_wall_s"].get("validate", 0.0) for r in runs)
    total["time_per_validated_grasp_s"] = busy / total["validated"] if total["validated"] else None
    combined = {"total": total, "runs": runs}
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / "summary.json", combined)
    return combined
