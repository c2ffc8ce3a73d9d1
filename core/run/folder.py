"""A run folder (docs/design.md §9), the one owner of its files: run.json (`RunInfo`, what the run was made
from), candidates.json (the candidates it validates), candidates.jsonl (`RunRecord`s, appended as each
finishes), summary.json (`RunSummary`), grasps.xml (`GraspSet`), the run's own copy of its mesh, and how a
run opens it: afresh, or resumed after checking the folder is this run's. Every command and the studio read
and write a run's files through `RunFolder`; robustness.jsonl's lines are core/run/robustness.py's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.formats.candidates import read_candidates, write_candidates
from graspstudio.core.formats.fileio import (
    JsonlAppender,
    atomic_copy,
    fsync_directory,
    read_jsonl,
    truncate_partial_jsonl,
    write_json,
    write_jsonl,
)
from graspstudio.core.formats.grasp_file import read_grasps, write_grasps
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.run.executors import SceneSpec
from graspstudio.core.run.summary import RunSummary, object_info
from graspstudio.core.vocabulary import Candidate, GraspSet, TrialResult

CANDIDATES_JSONL = "candidates.jsonl"
GRASPS_XML = "grasps.xml"
SUMMARY_JSON = "summary.json"
RUN_JSON = "run.json"
CANDIDATES_JSON = "candidates.json"
ROBUSTNESS_JSONL = "robustness.jsonl"
RUN_FILES = (CANDIDATES_JSONL, CANDIDATES_JSON, GRASPS_XML, SUMMARY_JSON, RUN_JSON, ROBUSTNESS_JSONL)
"""The files a run writes; a folder holding any of them holds a run."""
OBJECT_DIR = "object"
"""The run's own copy of its mesh (so the run folder does not depend on where the input lives)."""


def default_run_dir(object_name: str, gripper_name: str, root: str | Path = "out") -> Path:
    """`out/<object>__<gripper>/`, the default run folder."""
    return Path(root) / f"{object_name}__{Path(gripper_name).stem}"


@dataclass(frozen=True)
class RunInfo:
    """run.json: what a run was made from (so a run folder can be replayed, resumed and evaluated)."""

    object_path: str
    """The mesh, relative to the folder when it is the folder's own copy (the folder stays valid if moved)."""
    object_sha256: str
    gripper: str
    protocol: str
    config: Config
    object: dict[str, Any]
    """What preparation made of the object (summary.object_info)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return {
            "object_path": self.object_path,
            "object_sha256": self.object_sha256,
            "gripper": self.gripper,
            "protocol": self.protocol,
            "config": self.config.to_dict(),
            "object": self.object,
        }

    @staticmethod
    def from_dict(data: Any, *, path: Path) -> RunInfo:
        """RunInfo from run.json's contents (one-line InputError naming `path` when it is not one)."""
        try:
            if not isinstance(data, dict):
                raise TypeError(f"must be a JSON object, got {type(data).__name__}")
            return RunInfo(
                object_path=str(data["object_path"]),
                object_sha256=str(data.get("object_sha256", "")),
                gripper=str(data["gripper"]),
                protocol=str(data.get("protocol", "")),
                config=config_from_dict(data["config"], source=str(path)),
                object=dict(data.get("object") or {}),
            )
        except ConfigError as exc:
            raise InputError(f"run.json is malformed ({exc.problem})", path=path) from None
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"run.json is malformed ({exc})", path=path) from None

    @staticmethod
    def of(spec: SceneSpec, prepared: PreparedObject, *, folder: Path) -> RunInfo:
        """The run.json of a run of `spec` on `prepared` in `folder`."""
        object_path = Path(spec.object_path).resolve()
        if object_path.is_relative_to(folder.resolve()):
            object_path = object_path.relative_to(folder.resolve())  # the folder's own copy: stays valid if moved
        return RunInfo(
            object_path=str(object_path),
            object_sha256=prepared.sha256,
            gripper=spec.gripper,
            protocol=spec.config.trial.protocol,
            config=spec.config,
            object=object_info(prepared),
        )


@dataclass(frozen=True)
class RunRecord:
    """One line of candidates.jsonl: a candidate and its result."""

    candidate: Candidate
    result: TrialResult

    def to_dict(self) -> dict[str, Any]:
        """The JSON line: the candidate's fields, then the result's."""
        return {**self.candidate.to_dict(), **self.result.to_dict()}

    @staticmethod
    def from_dict(record: Any, *, where: str, path: Path) -> RunRecord:
        """A record from a parsed line (one-line InputError `where` names when it is not one)."""
        if not isinstance(record, dict):
            raise InputError(f"{where}: not a trial result (a JSON object is needed)", path=path)
        try:
            return RunRecord(Candidate.from_record(record, where=where, path=path), TrialResult.from_dict(record))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where} is not a trial result ({exc})", path=path) from None


@dataclass(frozen=True)
class RunFolder:
    """The files of one run (docs/design.md §9), read and written only through here."""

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
        """The candidates the run validates (a candidate file), so a resumed run validates the same ones."""
        return self.path / CANDIDATES_JSON

    @property
    def object_dir(self) -> Path:
        """The run's own copy of its mesh file (the run folder does not depend on the input staying put)."""
        return self.path / OBJECT_DIR

    def is_run(self) -> bool:
        """The folder holds a run.json (it is a run folder)."""
        return self.run_json.is_file()

    # -- run.json ---------------------------------------------------------------------------------------

    def write_info(self, spec: SceneSpec, prepared: PreparedObject) -> None:
        """Record the object path and hash, gripper and config of the run (atomic)."""
        write_json(self.run_json, RunInfo.of(spec, prepared, folder=self.path).to_dict())

    def read_info(self) -> RunInfo:
        """run.json (InputError when the folder is not a run folder or the file is malformed)."""
        try:
            text = self.run_json.read_text()
        except FileNotFoundError:
            raise InputError("not a run folder (no run.json)", path=self.path) from None
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise InputError(f"run.json is malformed ({exc})", path=self.run_json) from None
        return RunInfo.from_dict(data, path=self.run_json)

    def read_spec(self) -> SceneSpec:
        """The SceneSpec a run folder was made from (its own copy of the mesh, wherever the folder is now)."""
        info = self.read_info()
        object_path = Path(info.object_path)
        if not object_path.is_absolute():
            object_path = self.path.resolve() / object_path
        return SceneSpec(object_path=str(object_path), gripper=info.gripper, config=info.config)

    def keep_object(self, source: str | Path) -> Path:
        """Copy the mesh file into the folder (atomic; kept when already the same file); returns the copy."""
        source = Path(source)
        target = self.object_dir / source.name
        if target.resolve() == source.resolve():
            return target
        self.object_dir.mkdir(exist_ok=True)
        atomic_copy(source, target)
        return target

    # -- candidates.json --------------------------------------------------------------------------------

    def read_candidates(self) -> list[Candidate]:
        """The candidates the run validates."""
        return read_candidates(self.candidates_json)

    def write_candidates(self, candidates: Sequence[Candidate]) -> None:
        """Keep the candidates the run validates (atomic)."""
        write_candidates(self.candidates_json, candidates)

    # -- candidates.jsonl -------------------------------------------------------------------------------

    def read_records(self) -> list[RunRecord]:
        """Every finished candidate with its result, each id once (a half-written last line is dropped)."""
        if not self.candidates_jsonl.exists():
            return []
        records: list[RunRecord] = []
        seen: dict[int, int] = {}
        for line, data in enumerate(read_jsonl(self.candidates_jsonl), start=1):
            record = RunRecord.from_dict(data, where=f"candidates.jsonl line {line}", path=self.candidates_jsonl)
            cid = record.candidate.id
            if cid in seen:
                raise InputError(
                    f"candidates.jsonl line {line}: id {cid} appears twice (also line {seen[cid]})",
                    path=self.candidates_jsonl,
                )
            seen[cid] = line
            records.append(record)
        return records

    def read_record_dicts(self) -> list[dict[str, Any]]:
        """The lines of candidates.jsonl as JSON objects, checked as `read_records` checks them (for exports
        that carry every key a line has)."""
        self.read_records()
        return list(read_jsonl(self.candidates_jsonl)) if self.candidates_jsonl.exists() else []

    def finished_results(self) -> dict[int, TrialResult]:
        """Results already in candidates.jsonl, by candidate id."""
        return {r.candidate.id: r.result for r in self.read_records()}

    def journal(self) -> JsonlAppender:
        """Append results to candidates.jsonl as they finish (a context manager; `append(RunRecord.to_dict())`)."""
        return JsonlAppender(self.candidates_jsonl)

    def write_record_dicts(self, records: Sequence[dict[str, Any]]) -> None:
        """Rewrite candidates.jsonl with these lines (atomic)."""
        write_jsonl(self.candidates_jsonl, records)

    def records_in_id_order(self) -> None:
        """Once a stage is complete, its journal (appended in completion order) is rewritten by candidate id,
        atomically: two identical runs give identical files whatever the workers did."""
        records = read_jsonl(self.candidates_jsonl, strict=True)
        ordered = sorted(records, key=lambda r: int(r["id"]))
        if ordered != list(records):
            write_jsonl(self.candidates_jsonl, ordered)

    # -- summary.json and grasps.xml --------------------------------------------------------------------

    def read_summary(self) -> RunSummary | None:
        """summary.json (None when the run has not written it yet)."""
        try:
            data = json.loads(self.summary_json.read_text())
        except FileNotFoundError:
            return None
        except ValueError as exc:
            raise InputError(f"summary.json is malformed ({exc})", path=self.summary_json) from None
        try:
            return RunSummary.from_dict(data)
        except (TypeError, AttributeError) as exc:
            raise InputError(f"summary.json is malformed ({exc})", path=self.summary_json) from None

    def write_summary(self, summary: RunSummary) -> None:
        """Write summary.json (atomic)."""
        write_json(self.summary_json, summary.to_dict())

    def read_grasps(self) -> GraspSet:
        """grasps.xml (GraspFileError when it is malformed)."""
        if not self.grasps_xml.exists():
            raise InputError("not a finished run folder (no grasps.xml)", path=self.path)
        return read_grasps(self.grasps_xml)

    def write_grasps(self, grasps: GraspSet) -> None:
        """Write grasps.xml (atomic, validated against its schema first)."""
        write_grasps(self.grasps_xml, grasps)


def check_resume(
    folder: RunFolder, *, spec: SceneSpec, prepared: PreparedObject, candidates: Sequence[Candidate]
) -> dict[int, TrialResult]:
    """The results a folder holds for these candidates, after checking (without changing any file) that
    the folder is this run: same object, gripper and config in run.json, and every line of candidates.jsonl
    a candidate of this run with its exact pose and mode, each id once."""
    if not folder.run_json.exists():
        raise InputError("cannot resume: not a run folder (no run.json)", path=folder.path)
    info = folder.read_info()
    expected = RunInfo.of(spec, prepared, folder=folder.path)
    for key in ("object_sha256", "gripper", "config"):
        if getattr(info, key) != getattr(expected, key):
            raise InputError(
                f"cannot resume: this run folder was made with a different {key.split('_')[0]} "
                "(use another --out, or --overwrite to start over)",
                path=folder.path,
            )
    by_id = {c.id: c for c in candidates}
    done: dict[int, TrialResult] = {}
    for line, data in enumerate(read_jsonl(folder.candidates_jsonl) if folder.candidates_jsonl.exists() else (), 1):
        where = f"cannot resume: candidates.jsonl line {line}"
        record = RunRecord.from_dict(data, where=where, path=folder.path)
        candidate = record.candidate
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
        done[candidate.id] = record.result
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
    folder.write_info(spec, prepared)
    folder.candidates_jsonl.write_bytes(b"")
    fsync_directory(folder.path)
    return {}
