"""Label robustness: the stage that runs perturbed re-trials of each validated grasp (retrials.py), so a
`good` label is one that survives the gap between the simulation and a real cell, and its figures.

For every `good` or `discovery` grasp, K re-trials (`robustness.trials`) each perturb the gripper pose,
the contact friction and the object's mass (retrials.py), and run through the same `run_trial` and the
same executors as validation (the disturbance test is not repeated in re-trials). The pose perturbed is
the one grasps.xml stores, what a robot commands: the candidate pose of a validated grasp, the settled
pose of a discovered one. A grasp's **robustness** is the fraction of its re-trials whose outcome is
`good` or `discovery`. Trial k is the same whatever K is: raising K adds trials, it does not redo the
first ones.

Run folders: each re-trial is appended to `robustness.jsonl` as it finishes (its perturbation, the
perturbed pose and its full result), so a killed stage loses only the trials in flight and the next
`run --resume` or `graspstudio robustness RUN_DIR` does not redo the others. Records are only reused
when they were made with the same noise settings, seed, configuration and grasp pose (a fingerprint
and the base pose are stored in each line). The per-grasp figures (`robustness`, `robustness_trials`,
`robustness_outcomes`) are then added to that grasp's line of `candidates.jsonl`.

With `robustness.adaptive` (`--robustness auto`) a grasp's re-trials run in fixed batches and stop once
the Wilson interval of its robustness clears `min_robustness` (core/run/adaptive.py); its figure then
also holds the interval and the verdict (`robustness_low`, `robustness_high`, `robustness_verdict`).

The figure and what is made from the figures (candidates.jsonl keys, grasps.xml attributes, summary.json
blocks) are in core/run/robustness_figures.py.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from graspstudio.core.config import Config, RobustnessConfig, without_robustness
from graspstudio.core.formats.fileio import JsonlAppender, read_jsonl, truncate_partial_jsonl, write_jsonl
from graspstudio.core.run import adaptive
from graspstudio.core.run.executors import Executor, ProgressCallback, SceneSpec
from graspstudio.core.run.retrials import Retrial, draw_retrial, retrial_base
from graspstudio.core.run.robustness_figures import RobustnessFigure
from graspstudio.core.sim.perturbation import TrialRequest
from graspstudio.core.vocabulary import GRASP_OUTCOMES, Candidate, TrialResult

DEFAULT_TRIALS = 8
"""K when robustness is asked for without a number (graspstudio robustness RUN_DIR)."""
DISTURB_TRIAL = "disturb"
"""`trial` of a journal line that holds a nominal re-run with the disturbance test (not a re-trial)."""

# ------------------------------------------------------------------------------------ run folders


def _fingerprint(payload: Any) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def retrial_fingerprint(config: Config) -> str:
    """What re-trial results depend on besides the grasp pose: noise, seed, the trial's configuration.
    (Not K: trial k is the same for every K.)"""
    r = config.robustness
    noise = {
        "seed": r.seed,
        "pose_noise_m": r.pose_noise_m,
        "pose_noise_deg": r.pose_noise_deg,
        "param_noise_fraction": r.param_noise_fraction,
    }
    return _fingerprint({"noise": noise, "config": without_robustness(config)})


def disturbance_fingerprint(config: Config) -> str:
    """What a nominal re-run with the disturbance test depends on besides the candidate."""
    return _fingerprint({"disturb": True, "config": without_robustness(config)})


@dataclass
class RobustnessStage:
    """What `robustness_stage` did and found."""

    figures: dict[int, RobustnessFigure]
    results: dict[int, TrialResult]
    """The candidates' results, with disturbance figures added where the stage ran the test."""
    retrials_run: int = 0
    retrials_reused: int = 0
    disturbance_run: int = 0
    wall_s: float = 0.0
    retrial_wall_s: float = 0.0
    """Sum of the re-trials' own wall times (all of them, reused ones included)."""
    updated_ids: set[int] = field(default_factory=set)
    """Candidates whose candidates.jsonl line changes."""
    disturbance_mismatches: list[int] = field(default_factory=list)
    """Grasps whose nominal re-run (for the disturbance test) did not reproduce the stored result: another
    machine or MuJoCo version made the run. Their disturbance figure is still added."""


def needs_robustness_stage(config: Config, results: Mapping[int, TrialResult]) -> bool:
    """Re-trials are asked for, or the disturbance test is on and some grasp has no disturbance figure."""
    if config.robustness.trials > 0:
        return True
    return config.trial.disturb and any(r.is_grasp and r.disturbance_passed is None for r in results.values())


def _journal_records(path: Path, keep: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
    """The journal's usable lines; a half-written last line is cut off, stale lines are dropped from the file."""
    if not path.exists():
        return []
    truncate_partial_jsonl(path)
    records = list(read_jsonl(path))
    kept = [r for r in records if keep(r)]
    if len(kept) != len(records):
        write_jsonl(path, kept)
    return kept


def robustness_stage(
    *,
    executor: Executor,
    spec: SceneSpec,
    journal: Path,
    candidates: Sequence[Candidate],
    results: Mapping[int, TrialResult],
    progress: ProgressCallback | None = None,
) -> RobustnessStage:
    """Re-trials (and missing disturbance tests) of every grasp among `results`, journalled to `journal`.

    Lines already in the journal with the same fingerprint and base pose are reused, not run again.
    """
    begin = time.perf_counter()
    config: Config = spec.config
    retrial_fp, disturb_fp = retrial_fingerprint(config), disturbance_fingerprint(config)
    bases: dict[int, Candidate] = {}
    for candidate in candidates:
        result = results.get(candidate.id)
        base = retrial_base(candidate, result) if result is not None else None
        if base is not None:
            bases[base.id] = base
    by_id = {c.id: c for c in candidates}

    def usable(record: dict[str, Any]) -> bool:
        return _reusable(record, bases, retrial_fp=retrial_fp, disturb_fp=disturb_fp)

    done: dict[tuple[int, Any], TrialResult] = {}
    for record in _journal_records(journal, usable):
        done[(int(record["id"]), record["trial"])] = TrialResult.from_dict(record)
    from_journal = set(done)

    retrials: dict[tuple[int, Any], Retrial] = {}
    requests_run: list[TrialRequest] = []
    appenders: list[JsonlAppender] = []  # one, opened by the first round that runs anything

    def run(requests: list[TrialRequest]) -> None:
        """Run `requests` through the executor, journalling each result as it finishes."""
        if not requests:
            return
        journal.parent.mkdir(parents=True, exist_ok=True)
        if not appenders:
            appenders.append(JsonlAppender(journal))
        first = len(requests_run)
        requests_run.extend(requests)
        for number, (key, result) in enumerate(executor.run_requests(spec, requests), start=first + 1):
            cid, k = key
            record: dict[str, Any] = {"trial": k}
            if k == DISTURB_TRIAL:
                record["fingerprint"] = disturb_fp
            else:
                retrial = retrials[key]
                record.update(
                    fingerprint=retrial_fp,
                    base_gripper_T_object=bases[cid].gripper_T_object.to_dict(),
                    gripper_T_object=retrial.candidate.gripper_T_object.to_dict(),
                    offset_m=retrial.offset_m,
                    offset_deg=retrial.offset_deg,
                    **retrial.perturbation.to_dict(),
                )
            appenders[0].append({**result.to_dict(), **record})
            done[key] = result
            if progress is not None:
                progress(number, len(requests_run), result)

    def missing(cid: int, indices: Iterable[int]) -> list[TrialRequest]:
        out = []
        for k in indices:
            if (cid, k) not in done:
                retrial = draw_retrial(bases[cid], k, config.robustness)
                retrials[retrial.key] = retrial
                out.append(retrial.request())
        return out

    disturb_requests = [
        # The nominal trial again, from the candidate pose, with the pushes after the hold.
        TrialRequest(key=(cid, DISTURB_TRIAL), candidate=by_id[cid], disturb=True)
        for cid in bases
        if config.trial.disturb and results[cid].disturbance_passed is None and (cid, DISTURB_TRIAL) not in done
    ]
    used = _schedule_retrials(list(bases), done, missing, run, disturb_requests, config.robustness)
    if appenders:
        appenders[0].close()
        # The journal was appended in completion order; once complete it is kept in (id, trial) order,
        # so two identical runs give identical files whatever the workers did.
        write_jsonl(journal, sorted(read_jsonl(journal, strict=True), key=_journal_order))
    stage = _stage_from(bases, done, used, results, config)
    stage.retrials_run = sum(1 for r in requests_run if r.key[1] != DISTURB_TRIAL)
    stage.disturbance_run = len(requests_run) - stage.retrials_run
    stage.retrials_reused = sum(1 for cid, n in used.items() for k in range(n) if (cid, k) in from_journal)
    stage.wall_s = time.perf_counter() - begin
    return stage


def _stage_from(
    bases: Mapping[int, Candidate],
    done: Mapping[tuple[int, Any], TrialResult],
    used: Mapping[int, int],
    results: Mapping[int, TrialResult],
    config: Config,
) -> RobustnessStage:
    """The stage's figures from the re-trials behind each grasp, and the results with their disturbance tests."""
    figures: dict[int, RobustnessFigure] = {}
    updated = dict(results)
    stage = RobustnessStage(figures=figures, results=updated)
    for cid in bases:
        if config.robustness.trials:
            outcomes = [done[(cid, k)] for k in range(used[cid])]
            figures[cid] = RobustnessFigure.from_outcomes((r.outcome for r in outcomes), config.robustness)
            stage.retrial_wall_s += sum(r.wall_time_s for r in outcomes)
            stage.updated_ids.add(cid)
        nominal = done.get((cid, DISTURB_TRIAL))
        if nominal is not None and updated[cid].disturbance_passed is None:
            if _main_fields(nominal) != _main_fields(updated[cid]):
                stage.disturbance_mismatches.append(cid)
            updated[cid] = dataclasses.replace(
                updated[cid],
                disturbance_passed=nominal.disturbance_passed,
                disturbance_failed=nominal.disturbance_failed,
                disturbance_drift_m=nominal.disturbance_drift_m,
            )
            stage.updated_ids.add(cid)
    return stage


def _reusable(record: dict[str, Any], bases: Mapping[int, Candidate], *, retrial_fp: str, disturb_fp: str) -> bool:
    """A journal line made with this configuration for one of this run's grasps (from its current base pose)."""
    cid = record.get("id")
    if record.get("trial") == DISTURB_TRIAL:
        return record.get("fingerprint") == disturb_fp and cid in bases
    base = bases.get(cid)
    return (
        base is not None
        and record.get("fingerprint") == retrial_fp
        and isinstance(record.get("trial"), int)
        and record.get("base_gripper_T_object") == base.gripper_T_object.to_dict()
    )


def _journal_order(record: dict[str, Any]) -> tuple[int, int, int]:
    trial = record.get("trial")
    return (int(record["id"]), 1, 0) if trial == DISTURB_TRIAL else (int(record["id"]), 0, int(trial))


def _schedule_retrials(
    grasp_ids: list[int],
    done: Mapping[tuple[int, Any], TrialResult],
    missing: Callable[[int, Iterable[int]], list[TrialRequest]],
    run: Callable[[list[TrialRequest]], None],
    disturb_requests: list[TrialRequest],
    config: RobustnessConfig,
) -> dict[int, int]:
    """Run the re-trials (fixed K: all at once; adaptive: round by round, a batch per undecided grasp) and
    the disturbance re-runs; return the number of re-trials behind each grasp's figure."""
    if not config.adaptive:
        run([r for cid in grasp_ids for r in missing(cid, range(config.trials))] + disturb_requests)
        return {cid: config.trials for cid in grasp_ids}
    used = {cid: 0 for cid in grasp_ids}
    open_ids = grasp_ids
    while True:
        requests: list[TrialRequest] = []
        still_open = []
        for cid in open_ids:
            # Judge every whole batch already at hand; ask for the first batch that is not.
            while True:
                batch = adaptive.next_batch(used[cid], config)
                wanted = missing(cid, batch)
                if wanted:
                    requests += wanted
                    still_open.append(cid)
                    break
                used[cid] = batch.stop
                survived = sum(done[(cid, k)].outcome in GRASP_OUTCOMES for k in range(used[cid]))
                if adaptive.verdict(survived, used[cid], config) is not None:
                    break
        open_ids = still_open
        requests += disturb_requests  # the disturbance re-runs go with the first round
        disturb_requests = []
        if not requests:
            return used
        run(requests)


_NOT_MAIN = ("wall_time_s", "steps", "reason", "disturbance_passed", "disturbance_failed", "disturbance_drift_m")


def _main_fields(result: TrialResult) -> dict[str, Any]:
    """The fields the disturbance test leaves as they were."""
    return {k: v for k, v in result.to_dict().items() if k not in _NOT_MAIN}


def journal_retrials(journal: Path, candidate_id: int) -> list[dict[str, Any]]:
    """A grasp's re-trial lines (perturbation, perturbed pose, result) from robustness.jsonl, by trial index
    (for viewers: the studio's "perturbed trials" of a grasp)."""
    if not journal.exists():
        return []
    lines = [r for r in read_jsonl(journal) if r.get("id") == candidate_id and isinstance(r.get("trial"), int)]
    return sorted(lines, key=lambda r: r["trial"])
