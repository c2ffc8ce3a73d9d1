"""A run folder (docs/design.md §9): its files, run.json (what the run was made from), the run's own copy of
its mesh, and how a run opens it: afresh, or resumed after checking the folder is this run's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from graspstudio.core.config import config_from_dict
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import atomic_copy, fsync_directory, read_jsonl, truncate_partial_jsonl, write_json
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.run.claim import OBJECT_DIR
from graspstudio.core.run.executors import SceneSpec
from graspstudio.core.run.robustness import ROBUSTNESS_JSONL
from graspstudio.core.run.summary import object_info
from graspstudio.core.vocabulary import Candidate, TrialResult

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
