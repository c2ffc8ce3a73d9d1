"""A run folder (docs/design.md §9), the one owner of its files: run.json (`RunInfo`, what the run was made
from), candidates.json (the candidates it validates), candidates.jsonl (`RunRecord`s, appended as each
finishes), summary.json (`RunSummary`), grasps.xml (`GraspSet`), the run's own copy of its mesh, and how a
run opens it: afresh, or resumed after checking the folder is this run's. Every command and the studio read
and write a run's files through `RunFolder`; robustness.jsonl's lines are core/run/robustness.py's.

A run comes into being whole: run.json is written last of the files that start it (the mesh's copy,
candidates.json, an empty candidates.jsonl), so a folder without run.json holds a start that was killed
before it finished, which a resumed run begins again. run.json also keeps what the run's sampling said
(its rejections, its message, its time), so a resumed run's summary.json has every field of an
uninterrupted one. A run's files are opened without following symbolic links: a link in a run folder is
refused, never read or written through.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from graspstudio.core.checks import is_finite_number, value_text
from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.formats.candidates import check_reach, read_candidates, write_candidates
from graspstudio.core.formats.fileio import (
    SYMLINK_PROBLEM,
    JsonlAppender,
    atomic_write_bytes,
    fsync_directory,
    read_input_text,
    read_jsonl,
    truncate_partial_jsonl,
    write_json,
    write_jsonl,
)
from graspstudio.core.formats.grasp_file import read_grasps, write_grasps
from graspstudio.core.formats.parsing import parse_json
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.run.executors import SceneSpec
from graspstudio.core.run.summary import RunSummary, object_info
from graspstudio.core.vocabulary import OUTCOMES, Candidate, GraspSet, TrialResult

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
LOCK_FILE = "run.lock"
"""The run folder's lock (core/run/claim.py)."""
AUDIT_DIR = "audit"
"""The label audit's files (core/run/audit.py)."""
OWN_ENTRIES = (*RUN_FILES, LOCK_FILE, OBJECT_DIR, AUDIT_DIR)
"""Everything in a run folder that graspstudio writes for the run: no command writes over them but through
`RunFolder` (an `--out` aimed at one is refused)."""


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
    sampling: Sampling | None = None
    """What the run's sampling said (None: the run was given its candidates)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        out = {
            "object_path": self.object_path,
            "object_sha256": self.object_sha256,
            "gripper": self.gripper,
            "protocol": self.protocol,
            "config": self.config.to_dict(),
            "object": self.object,
        }
        if self.sampling is not None:
            out["sampling"] = dataclasses.asdict(self.sampling)
        return out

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
                sampling=None if data.get("sampling") is None else Sampling.from_dict(data["sampling"]),
            )
        except ConfigError as exc:
            raise InputError(f"run.json is malformed ({exc.problem})", path=path) from None
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"run.json is malformed ({exc})", path=path) from None

    @staticmethod
    def of(spec: SceneSpec, prepared: PreparedObject, *, folder: Path, sampling: Sampling | None = None) -> RunInfo:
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
            sampling=sampling,
        )


@dataclass(frozen=True)
class Sampling:
    """What a run's sampling said, kept in run.json for the summary.json of a resumed run."""

    mode: str
    rejections: dict[str, int]
    """The sampler's rejections by rule (summary.json's sampler_rejections)."""
    message: str = ""
    """Why the sampler found few or no candidates (summary.json's note)."""
    wall_s: float = 0.0
    """How long it took (summary.json's stage_wall_s.sample)."""
    report: dict[str, Any] | None = None
    """The sampler's report: rounds, coverage, why a thin result is thin (summary.json's `sampler`)."""

    @staticmethod
    def from_dict(data: Any) -> Sampling:
        """From run.json's `sampling` (TypeError or ValueError when it is not one)."""
        if not isinstance(data, dict):
            raise TypeError(f"sampling must be a JSON object, got {type(data).__name__}")
        rejections = data.get("rejections", {})
        if not isinstance(rejections, dict) or not all(_is_count(v) for v in rejections.values()):
            raise ValueError("sampling.rejections must map rules to counts")
        wall_s = data.get("wall_s", 0.0)
        if not _is_number(wall_s):
            raise ValueError(f"sampling.wall_s must be a number, got {value_text(wall_s)}")
        report = data.get("report")
        if report is not None and not isinstance(report, dict):
            raise ValueError(f"sampling.report must be a JSON object, got {value_text(report)}")
        return Sampling(
            mode=str(data.get("mode", "")),
            rejections={str(k): int(v) for k, v in rejections.items()},
            message=str(data.get("message", "")),
            wall_s=float(wall_s),
            report=report,
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


_RESULT_HINTS = typing.get_type_hints(TrialResult)


def _result_problem(record: dict[str, Any]) -> str | None:
    """What is wrong with the result fields of a candidates.jsonl line (numbers that are not, an unknown
    outcome), before TrialResult takes them as they are; None when they are fine."""
    if record.get("outcome") not in OUTCOMES:
        return f"'outcome' must be one of {', '.join(OUTCOMES)}, got {value_text(record.get('outcome'))}"
    for name in ("reason", "revalidation_outcome"):
        if record.get(name) is not None and not isinstance(record[name], str):
            return f"{name!r} must be a string, got {value_text(record[name])}"
    for field in dataclasses.fields(TrialResult):
        key = "id" if field.name == "candidate_id" else field.name
        if key not in record or record[key] is None:
            continue
        hint = _RESULT_HINTS[field.name]
        value = record[key]
        # A result never holds NaN or infinity (TrialResult.to_dict writes null): one that does was edited.
        if hint in (float, float | None) and not is_finite_number(value):
            return f"{key!r} must be a finite number, got {value_text(value)}"
        if hint is int and not (isinstance(value, int) and not isinstance(value, bool)):
            return f"{key!r} must be an integer, got {value_text(value)}"
    return None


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
        candidate = check_reach(Candidate.from_record(record, where=where, path=path), where=where, path=path)
        problem = _result_problem(record)
        if problem is not None:
            raise InputError(f"{where} is not a trial result ({problem})", path=path)
        try:
            return RunRecord(candidate, TrialResult.from_dict(record))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"{where} is not a trial result ({value_text(exc)})", path=path) from None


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

    def own(self, path: Path) -> Path:
        """`path`, one of this folder's files, after checking it is no symbolic link (InputError)."""
        if os.path.islink(path):
            raise InputError(SYMLINK_PROBLEM, path=path)
        return path

    def _read_json(self, path: Path, what: str) -> Any:
        text = read_input_text(path, expected=f"a {what}", missing=f"no {what}", follow_symlinks=False)
        try:
            return parse_json(text, path)
        except InputError as exc:
            raise InputError(f"{what} is malformed ({exc.problem})", path=path) from None

    # -- run.json ---------------------------------------------------------------------------------------

    def write_info(self, spec: SceneSpec, prepared: PreparedObject, *, sampling: Sampling | None = None) -> None:
        """Record the object path and hash, gripper, config and sampling of the run (atomic). Written last
        of the files that start a run: its presence says the run started whole."""
        info = RunInfo.of(spec, prepared, folder=self.path, sampling=sampling)
        write_json(self.own(self.run_json), info.to_dict())

    def read_info(self) -> RunInfo:
        """run.json (InputError when the folder is not a run folder or the file is malformed)."""
        if not os.path.lexists(self.run_json):
            raise InputError("not a run folder (no run.json)", path=self.path)
        return RunInfo.from_dict(self._read_json(self.run_json, "run.json"), path=self.run_json)

    def read_spec(self) -> SceneSpec:
        """The SceneSpec a run folder was made from (its own copy of the mesh, wherever the folder is now)."""
        info = self.read_info()
        object_path = Path(info.object_path)
        if not object_path.is_absolute():
            object_path = self.path.resolve() / object_path
        return SceneSpec(object_path=str(object_path), gripper=info.gripper, config=info.config)

    def keep_object(self, name: str, data: bytes) -> Path:
        """Keep the mesh's bytes (as read once, by whoever prepared them) as the folder's own copy `object/NAME`
        (atomic); returns the copy, which the run's workers read."""
        self.own(self.object_dir)
        self.object_dir.mkdir(exist_ok=True)
        target = self.own(self.object_dir / Path(name).name)
        atomic_write_bytes(target, data)
        return target

    # -- candidates.json --------------------------------------------------------------------------------

    def read_candidates(self) -> list[Candidate]:
        """The candidates the run validates."""
        return read_candidates(self.own(self.candidates_json))

    def write_candidates(self, candidates: Sequence[Candidate]) -> None:
        """Keep the candidates the run validates (atomic)."""
        write_candidates(self.own(self.candidates_json), candidates)

    # -- candidates.jsonl -------------------------------------------------------------------------------

    def read_records(self) -> list[RunRecord]:
        """Every finished candidate with its result, each id once (a half-written last line is dropped)."""
        if not os.path.lexists(self.candidates_jsonl):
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
        return JsonlAppender(self.candidates_jsonl)  # opened without following a link

    def start_journal(self) -> None:
        """An empty candidates.jsonl (a new run's)."""
        write_jsonl(self.own(self.candidates_jsonl), [])

    def write_record_dicts(self, records: Sequence[dict[str, Any]]) -> None:
        """Rewrite candidates.jsonl with these lines (atomic)."""
        write_jsonl(self.own(self.candidates_jsonl), records)

    def records_in_id_order(self) -> None:
        """Once a stage is complete, its journal (appended in completion order) is rewritten by candidate id,
        atomically: two identical runs give identical files whatever the workers did."""
        records = read_jsonl(self.candidates_jsonl, strict=True)
        ordered = sorted(records, key=lambda r: int(r["id"]))
        if ordered != list(records):
            write_jsonl(self.own(self.candidates_jsonl), ordered)

    # -- summary.json and grasps.xml --------------------------------------------------------------------

    def read_summary(self) -> RunSummary | None:
        """summary.json (None when the run has not written it yet)."""
        if not os.path.lexists(self.summary_json):
            return None
        data = self._read_json(self.summary_json, "summary.json")
        try:
            if not isinstance(data, dict):
                raise TypeError(f"must be a JSON object, got {type(data).__name__}")
            summary = RunSummary.from_dict(data)
            if not isinstance(summary.stage_wall_s, dict):
                raise TypeError("stage_wall_s must be a JSON object")
            return summary
        except (TypeError, AttributeError) as exc:
            raise InputError(f"summary.json is malformed ({value_text(exc)})", path=self.summary_json) from None

    def write_summary(self, summary: RunSummary) -> None:
        """Write summary.json (atomic)."""
        write_json(self.own(self.summary_json), summary.to_dict())

    def read_grasps(self) -> GraspSet:
        """grasps.xml (GraspFileError when it is malformed)."""
        if not os.path.lexists(self.grasps_xml):
            raise InputError("not a finished run folder (no grasps.xml)", path=self.path)
        return read_grasps(self.own(self.grasps_xml))

    def write_grasps(self, grasps: GraspSet) -> None:
        """Write grasps.xml (atomic, validated against its schema first)."""
        write_grasps(self.own(self.grasps_xml), grasps)


def check_resume(
    folder: RunFolder, *, spec: SceneSpec, prepared: PreparedObject, candidates: Sequence[Candidate]
) -> dict[int, TrialResult]:
    """The results a folder holds for these candidates, after checking (without changing any file) that
    the folder is this run: same object, gripper and config in run.json, and every line of candidates.jsonl
    a candidate of this run with its exact pose and mode, each id once."""
    if not os.path.lexists(folder.run_json):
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
    journal = read_jsonl(folder.candidates_jsonl) if os.path.lexists(folder.candidates_jsonl) else ()
    for line, data in enumerate(journal, 1):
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
    folder: RunFolder,
    *,
    spec: SceneSpec,
    prepared: PreparedObject,
    candidates: Sequence[Candidate],
    resume: bool,
    sampling: Sampling | None = None,
) -> dict[int, TrialResult]:
    """Start a run folder afresh, or (resume) check it belongs to this run and return the results it holds.

    The caller holds the folder's lock. Resuming writes nothing until every check has passed. A new run's
    run.json is written last (a folder without one holds no run that can be resumed, only a start to redo)."""
    if resume and os.path.lexists(folder.run_json):
        done = check_resume(folder, spec=spec, prepared=prepared, candidates=candidates)
        truncate_partial_jsonl(folder.candidates_jsonl)  # only a killed run's half-written last line
        return done
    folder.path.mkdir(parents=True, exist_ok=True)
    for stale in (folder.run_json, folder.grasps_xml, folder.summary_json, folder.robustness_jsonl):
        folder.own(stale).unlink(missing_ok=True)
    folder.start_journal()
    folder.write_info(spec, prepared, sampling=sampling)
    fsync_directory(folder.path)
    return {}
