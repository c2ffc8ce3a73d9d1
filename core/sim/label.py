"""A candidate's label: its trial, and, where the protocol re-validates discoveries (`default`), the re-run
of a discovery.

A `discovery` (the object moved, then settled) is kept only if its settled pose, re-run as a candidate
through the same `run_trial`, is `good`; otherwise it is `bad` with the reason "did not settle into a
stable grasp" (rules.judge_revalidation). Every executor (serial, process pool, Ray) labels through
`label_candidate`, so batch, resume and Ray runs agree.
"""

from __future__ import annotations

import dataclasses

import mujoco

from graspstudio.core.sim.rules import describe, judge_revalidation
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import Candidate, Outcome, TrialResult


def settled_candidate(candidate: Candidate, result: TrialResult) -> Candidate:
    """The candidate re-placed at the trial's settled pose (what a discovery's re-validation runs)."""
    return dataclasses.replace(candidate, gripper_T_object=result.settled_gripper_T_object)


def label_candidate(scene: Scene, candidate: Candidate, *, data: mujoco.MjData | None = None) -> TrialResult:
    """The trial of `candidate`, then (a discovery, where the protocol asks) the re-run of its settled pose and
    the final label."""
    return revalidate(scene, candidate, run_trial(scene, candidate, data=data), data=data)


def revalidate(
    scene: Scene, candidate: Candidate, result: TrialResult, *, data: mujoco.MjData | None = None
) -> TrialResult:
    """`result` (the trial of `candidate`) as labelled: a discovery re-run from its settled pose where the
    protocol re-validates discoveries."""
    if (
        not scene.protocol.revalidates_discoveries
        or result.verdict is None
        or result.outcome != Outcome.DISCOVERY
        or result.settled_gripper_T_object is None
    ):
        return result
    rerun = run_trial(scene, settled_candidate(candidate, result), data=data)
    verdict = judge_revalidation(result.verdict, rerun.outcome, rerun.reason)
    return dataclasses.replace(
        result,
        outcome=verdict.outcome,
        reason=describe(verdict),
        verdict=verdict,
        revalidation_outcome=rerun.outcome,
        steps=result.steps + rerun.steps,
        wall_time_s=result.wall_time_s + rerun.wall_time_s,
    )
