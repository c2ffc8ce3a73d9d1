"""The label audit of a run folder (docs/design.md §7): how far its labels agree with three other judges.

(a) `analytic`: the flat-pad friction model of core/evaluation/analytic.py, on every simulated candidate
    (a discovery at the pose it settled into: that is what its label is about);
(b) `half_timestep`: the same trials at half the timestep (twice the steps per tick, so the control
    schedule is the same), on a seeded sample;
(c) `perturbed`: one re-trial per sampled candidate with the gripper pose, friction and mass perturbed
    (core/run/retrials.py draw_retrial with the run's robustness noise and the audit's seed; a discovery
    perturbed about its settled pose, as its robustness re-trials are).

The label compared is *held* (good or discovery) against *not held* (bad, fall, no_contact, unstable);
`collision` candidates were never simulated and are left out. Re-trials go through the run's executor
and the one stepping function. Written: audit/audit.json, audit/report.md (confusion tables and the
disagreeing candidate ids) and the `audit` section of summary.json.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import atomic_write_text, write_json
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.analytic import analytic_verdicts
from graspstudio.core.run.claim import lock_run_folder
from graspstudio.core.run.executors import Executor, SceneSpec, SerialExecutor
from graspstudio.core.run.folder import AUDIT_DIR, RunFolder
from graspstudio.core.run.retrials import draw_retrial, retrial_base
from graspstudio.core.sim.contact import pair_friction
from graspstudio.core.vocabulary import GRASP_OUTCOMES, Candidate, Outcome, TrialResult

CHECKS = ("analytic", "half_timestep", "perturbed")


def is_held(outcome: str) -> bool:
    """The audit's label: held (good or discovery) or not."""
    return outcome in GRASP_OUTCOMES


@dataclass(frozen=True)
class CheckResult:
    """One check's agreement with the run's labels."""

    name: str
    run_held: tuple[bool, ...]
    check_held: tuple[bool, ...]
    ids: tuple[int, ...]
    notes: dict[int, str]
    """Per disagreeing candidate: what the check said (its outcome, or the analytic reason)."""
    wall_s: float
    excluded: int = 0
    """Candidates the check could not judge (re-trials that start in collision)."""

    @property
    def confusion(self) -> dict[str, int]:
        """Counts of (run label, check label) pairs."""
        pairs = list(zip(self.run_held, self.check_held, strict=True))
        return {
            "held_held": sum(r and c for r, c in pairs),
            "held_not": sum(r and not c for r, c in pairs),
            "not_held": sum(c and not r for r, c in pairs),
            "not_not": sum(not r and not c for r, c in pairs),
        }

    @property
    def disagreeing(self) -> list[int]:
        """Candidate ids whose label the check does not reproduce."""
        return [i for i, r, c in zip(self.ids, self.run_held, self.check_held, strict=True) if r != c]

    @property
    def agreement(self) -> float | None:
        """Fraction of candidates where the check gives the run's label."""
        return (len(self.ids) - len(self.disagreeing)) / len(self.ids) if self.ids else None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (audit.json and summary.json)."""
        return {
            "candidates": len(self.ids),
            "agreement": self.agreement,
            "confusion": self.confusion,
            "disagreeing_ids": self.disagreeing,
            "excluded_collision": self.excluded,
            "wall_s": round(self.wall_s, 4),
        }


def _load_run(folder: RunFolder) -> tuple[SceneSpec, list[Candidate], dict[int, TrialResult]]:
    """The run's spec, candidates and results; InputError when the folder is not a finished run."""
    if not folder.path.is_dir():
        raise InputError("not a run folder (no such directory)", path=folder.path)
    spec = folder.read_spec()
    if not folder.candidates_jsonl.exists():
        raise InputError("not a run folder (no candidates.jsonl)", path=folder.path)
    records = folder.read_records()
    return spec, [r.candidate for r in records], {r.candidate.id: r.result for r in records}


def audit_sample(ids: Sequence[int], size: int, seed: int) -> list[int]:
    """A seeded sample of `size` candidate ids (all when fewer), sorted; the same for the same inputs."""
    ids = sorted(ids)
    if size >= len(ids):
        return ids
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), len(ids)]))
    return sorted(int(i) for i in rng.choice(ids, size=size, replace=False))


def half_timestep_config(config: Config) -> Config:
    """The run's config at half the timestep, with twice the physics steps per tick (same schedule)."""
    physics = dataclasses.replace(config.physics, timestep_s=config.physics.timestep_s / 2)
    trial = dataclasses.replace(config.trial, record_every_steps=config.trial.record_every_steps * 2)
    return config.replace(physics=physics, trial=trial)


def grip_force_n(gripper: object, default: float) -> float:
    """The gripper's squeeze force per pad when it declares one (parallel jaw), else `default`."""
    params = getattr(gripper, "params", None)
    return float(getattr(params, "grip_force_n", default))


def audit_run(
    folder: RunFolder,
    *,
    executor: Executor | None = None,
    sample: int | None = None,
    prepared: PreparedObject | None = None,
) -> dict[str, Any]:
    """Audit a finished run folder: write audit/audit.json, audit/report.md and summary.json's `audit`, with
    the folder's lock held (exclusive: no audit beside a run that is still writing it)."""
    if not folder.path.is_dir():
        raise InputError("not a run folder (no such directory)", path=folder.path)
    folder.read_info()  # a folder that is not a run is refused before it is locked
    with lock_run_folder(folder.path):
        return _audit_locked(folder, executor=executor, sample=sample, prepared=prepared)


def _audit_locked(
    folder: RunFolder, *, executor: Executor | None, sample: int | None, prepared: PreparedObject | None
) -> dict[str, Any]:
    started = time.perf_counter()
    spec, candidates, results = _load_run(folder)
    config = spec.config
    audit_config = config.audit
    size = audit_config.sample if sample is None else int(sample)
    executor = executor or SerialExecutor()
    gripper = load_gripper(spec.gripper)
    prepared = prepared or prepare_object(spec.object_path, config.object)
    by_id = {c.id: c for c in candidates}
    simulated = [c.id for c in candidates if c.id in results and results[c.id].outcome != Outcome.COLLISION]
    run_label = {i: is_held(results[i].outcome) for i in simulated}
    mu = pair_friction(gripper.finger_geometry.pad_friction, config.object.friction)
    force = grip_force_n(gripper, audit_config.grip_force_n)
    checks: dict[str, CheckResult] = {}
    # A discovery's label is about the pose it settled into: judge that one (the base of its re-trials).
    judged = {i: retrial_base(by_id[i], results[i]) or by_id[i] for i in simulated}
    chosen = audit_sample(simulated, size, audit_config.seed)
    half_spec = SceneSpec(object_path=spec.object_path, gripper=spec.gripper, config=half_timestep_config(config))
    noise = dataclasses.replace(config.robustness, seed=audit_config.seed)
    requests = [draw_retrial(judged[i], 0, noise).request() for i in chosen]

    def half_timestep_check() -> CheckResult:
        begin = time.perf_counter()
        half = {r.candidate_id: str(r.outcome) for r in executor.run(half_spec, [by_id[i] for i in chosen])}
        return _check("half_timestep", run_label, half, begin)

    def perturbed_check() -> CheckResult:
        begin = time.perf_counter()
        perturbed = {key[0]: str(result.outcome) for key, result in executor.run_requests(spec, requests)}
        return _check("perturbed", run_label, perturbed, begin)

    # Both re-trial checks go to the executor's workers at once (threads wait for them) while this process
    # runs the analytic check, which needs no trial: a pool's cores do not idle through the audit.
    with ThreadPoolExecutor(max_workers=2) as waiting:
        half_future, perturbed_future = waiting.submit(half_timestep_check), waiting.submit(perturbed_check)
        begin = time.perf_counter()
        verdicts = analytic_verdicts(
            prepared,
            gripper.finger_geometry,
            [judged[i] for i in simulated],
            mu=mu,
            grip_force_n=force,
            contact_band_m=config.sampler.contact_band_m,
        )
        reasons = {v.candidate_id: v.reason or "held" for v in verdicts}
        held = {v.candidate_id: v.held for v in verdicts}
        checks["analytic"] = _check("analytic", run_label, reasons, begin, held=held)
        checks["half_timestep"], checks["perturbed"] = half_future.result(), perturbed_future.result()

    model = {
        "mu_pair": mu,
        "grip_force_n": force,
        "contact_band_m": config.sampler.contact_band_m,
        "sample": len(chosen),
        "seed": audit_config.seed,
        "half_timestep_s": half_spec.config.physics.timestep_s,
        "perturbation": {
            "pose_noise_m": noise.pose_noise_m,
            "pose_noise_deg": noise.pose_noise_deg,
            "param_noise_fraction": noise.param_noise_fraction,
        },
    }
    audit = {"label": "held = good or discovery", "model": model, **{k: v.to_dict() for k, v in checks.items()}}
    out = folder.own(folder.path / AUDIT_DIR)
    out.mkdir(parents=True, exist_ok=True)
    detail = {
        **audit,
        "notes": {k: {str(i): v.notes[i] for i in v.disagreeing} for k, v in checks.items()},
        "sampled_ids": chosen,
    }
    write_json(folder.own(out / "audit.json"), detail)
    atomic_write_text(folder.own(out / "report.md"), report_markdown(prepared.name, spec.gripper, audit, checks))
    summary = folder.read_summary()
    if summary is not None:
        summary.audit = audit
        summary.stage_wall_s["audit"] = round(time.perf_counter() - started, 4)
        folder.write_summary(summary)
    return audit


def _check(
    name: str,
    run_label: dict[int, bool],
    said: dict[int, str],
    begin: float,
    *,
    held: dict[int, bool] | None = None,
) -> CheckResult:
    """A check's result from what it said per candidate (an outcome, or with `held` the analytic reason).

    A re-trial that ends in `collision` (the perturbed pose starts in the part) was never simulated: it
    is left out of the comparison and counted in `excluded`."""
    if held is None:
        held = {i: is_held(o) for i, o in said.items() if o != Outcome.COLLISION}
    ids = tuple(sorted(held))
    return CheckResult(
        name=name,
        run_held=tuple(run_label[i] for i in ids),
        check_held=tuple(held[i] for i in ids),
        ids=ids,
        notes={i: f"run {'held' if run_label[i] else 'not held'}, check {said[i]}" for i in ids},
        wall_s=time.perf_counter() - begin,
        excluded=len(said) - len(ids),
    )


_TITLES = {
    "analytic": "(a) analytic flat-pad friction check (every simulated candidate)",
    "half_timestep": "(b) re-trials at half the timestep (seeded sample)",
    "perturbed": "(c) pose / friction / mass perturbed re-trials (seeded sample)",
}


def report_markdown(object_name: str, gripper: str, audit: dict[str, Any], checks: dict[str, CheckResult]) -> str:
    """audit/report.md: per check, the agreement, the confusion table and the disagreeing ids."""
    model = audit["model"]
    lines = [
        f"# Label audit: {object_name} with {gripper}",
        "",
        f"Label: {audit['label']}. Pair friction μ = {model['mu_pair']:.3f}, grip force {model['grip_force_n']:g} N "
        f"per pad; re-trial sample {model['sample']} (seed {model['seed']}), half timestep "
        f"{model['half_timestep_s'] * 1e3:g} ms.",
        "",
    ]
    for name, check in checks.items():
        c = check.confusion
        agreement = "-" if check.agreement is None else f"{100 * check.agreement:.1f}%"
        lines += [
            f"## {_TITLES[name]}",
            "",
            f"Agreement: {agreement} of {len(check.ids)} candidates ({check.wall_s:.2f} s"
            + (f"; {check.excluded} re-trials left out: they start in collision" if check.excluded else "")
            + ").",
            "",
            "| run \\ check | held | not held |",
            "|---|---|---|",
            f"| held | {c['held_held']} | {c['held_not']} |",
            f"| not held | {c['not_held']} | {c['not_not']} |",
            "",
        ]
        if check.disagreeing:
            lines.append("Disagreeing candidates (id: the run's label, what the check said):")
            lines.append("")
            lines += [f"- {i}: {check.notes[i]}" for i in check.disagreeing]
        else:
            lines.append("Disagreeing candidates: none.")
        lines.append("")
    return "\n".join(lines)


def audit_dir(folder: RunFolder) -> Path:
    """Where a run folder's audit files go."""
    return folder.path / AUDIT_DIR
