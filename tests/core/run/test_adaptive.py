"""`--robustness auto`: Wilson-interval stopping, the same figures on any number of workers and on Ray.

Under the paper protocol: these test the re-trial machinery, not the label rules.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from conftest import PAPER
from helpers import bar_candidate, bundled, trial_fields

from graspstudio.core.config import Config, RobustnessConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.run import adaptive
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor
from graspstudio.core.run.robustness import journal_retrials, robustness_stage
from graspstudio.core.run.robustness_figures import grasp_attributes, robustness_summary
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import GRASP_OUTCOMES

CENTRED = bar_candidate([0.0, 0.0, -0.015], id=0)  # robust: certified after the first clean batches
NEAR_EDGE = bar_candidate([0.0, 0.035, 0.008], id=3)  # good, just: fails often when perturbed
TILTED_25 = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=2)  # discovery
BAR_SPEC = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=PAPER)
AUTO = RobustnessConfig(trials=12, adaptive=True, batch_trials=4, min_robustness=0.5, seed=3)
AUTO_08 = dataclasses.replace(AUTO, trials=16, min_robustness=0.8)  # 16 clean re-trials to certify


def _stage(executor, scene, candidates, config, journal):
    results = {c.id: run_trial(scene, c) for c in candidates}
    spec = dataclasses.replace(BAR_SPEC, config=PAPER.replace(robustness=config))
    return robustness_stage(executor=executor, spec=spec, journal=journal, candidates=candidates, results=results)


def _journal(journal, ids):
    return {(line["id"], line["trial"]): trial_fields(line) for cid in ids for line in journal_retrials(journal, cid)}


@pytest.mark.parametrize(
    "successes, trials, low, high",
    # Reference values: Wilson score interval, z = 1.959964 (e.g. statsmodels proportion_confint method="wilson").
    [(4, 4, 0.510109, 1.0), (0, 4, 0.0, 0.489891), (16, 16, 0.806392, 1.0), (5, 10, 0.236593, 0.763407)],
)
def test_wilson_interval_matches_reference_values(successes, trials, low, high):
    got = adaptive.wilson_interval(successes, trials, 0.95)
    assert got == pytest.approx((low, high), abs=1e-6)


def test_verdicts_stop_as_soon_as_the_interval_clears_the_threshold():
    config = dataclasses.replace(AUTO, trials=32, min_robustness=0.8)
    assert adaptive.verdict(15, 15, config) is None  # 15 clean re-trials: lower bound 0.796, go on
    assert adaptive.verdict(16, 16, config) == adaptive.ABOVE
    assert adaptive.verdict(0, 4, config) == adaptive.BELOW
    assert adaptive.verdict(25, 32, config) == adaptive.UNDECIDED  # the cap, the interval still holds 0.8
    assert list(adaptive.next_batch(28, dataclasses.replace(config, trials=30))) == [28, 29]


def test_auto_needs_a_threshold_to_decide_against():
    with pytest.raises(ConfigError, match="--min-robustness") as info:
        Config(robustness=dataclasses.replace(AUTO, min_robustness=0.0))
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="batch_trials"):
        Config(robustness=dataclasses.replace(AUTO, trials=2))


def test_auto_stops_each_grasp_at_a_batch_boundary_when_decided(tmp_path, paper_bar_scene):
    stage = _stage(SerialExecutor(paper_bar_scene), paper_bar_scene, [CENTRED, NEAR_EDGE], AUTO, tmp_path / "r.jsonl")
    for cid, figure in stage.figures.items():
        assert figure.trials % AUTO.batch_trials == 0 and figure.trials <= AUTO.trials
        survived = sum(o in GRASP_OUTCOMES for o in figure.outcomes)
        assert figure.robustness == survived / figure.trials
        assert figure.interval == adaptive.wilson_interval(survived, figure.trials, AUTO.confidence)
        # It stopped at the first batch boundary whose interval was decided, not later.
        for n in range(AUTO.batch_trials, figure.trials, AUTO.batch_trials):
            partial = sum(o in GRASP_OUTCOMES for o in figure.outcomes[:n])
            assert adaptive.verdict(partial, n, AUTO) is None, (cid, n)
        assert figure.verdict == (adaptive.verdict(survived, figure.trials, AUTO) or adaptive.UNDECIDED)
        assert len(journal_retrials(tmp_path / "r.jsonl", cid)) == figure.trials
    assert stage.figures[CENTRED.id].verdict == adaptive.ABOVE
    assert stage.figures[CENTRED.id].trials == AUTO.batch_trials  # 4 clean re-trials: lower bound 0.51 > 0.5
    assert stage.retrials_run == sum(f.trials for f in stage.figures.values())
    attributes = grasp_attributes(run_trial(paper_bar_scene, CENTRED), stage.figures[CENTRED.id])
    assert attributes["robustness_verdict"] == "above" and float(attributes["robustness_low"]) > 0.5
    block = robustness_summary(stage.figures, AUTO, stage=stage)
    assert block["adaptive"] and block["trials_used"] == stage.retrials_run
    assert sum(block["verdicts"].values()) == len(stage.figures)


def test_auto_gives_the_same_figures_with_one_and_two_workers(tmp_path, paper_bar_scene):
    candidates = [CENTRED, NEAR_EDGE, TILTED_25]
    serial = _stage(SerialExecutor(), paper_bar_scene, candidates, AUTO_08, tmp_path / "serial.jsonl")
    with ProcessExecutor(2, chunk_size=1) as executor:  # chunks of one: finishing order varies most
        parallel = _stage(executor, paper_bar_scene, candidates, AUTO_08, tmp_path / "parallel.jsonl")
    assert serial.figures == parallel.figures
    assert _journal(tmp_path / "serial.jsonl", serial.figures) == _journal(tmp_path / "parallel.jsonl", serial.figures)
    assert len({f.trials for f in serial.figures.values()}) > 1  # grasps stopped at different counts


def test_auto_gives_the_same_figures_on_ray(tmp_path, paper_bar_scene):
    ray = pytest.importorskip("ray", reason="Ray is not installed: pip install 'graspstudio[ray]'")
    from graspstudio.core.run.ray_executor import RayExecutor

    candidates = [CENTRED, NEAR_EDGE]
    serial = _stage(SerialExecutor(), paper_bar_scene, candidates, AUTO_08, tmp_path / "serial.jsonl")
    joined = ray.is_initialized()
    if not joined:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        with RayExecutor(chunk_size=1) as executor:
            on_ray = _stage(executor, paper_bar_scene, candidates, AUTO_08, tmp_path / "ray.jsonl")
    finally:
        if not joined:
            ray.shutdown()
    assert on_ray.figures == serial.figures
    assert _journal(tmp_path / "ray.jsonl", serial.figures) == _journal(tmp_path / "serial.jsonl", serial.figures)


def test_auto_resumes_from_the_journal_to_the_same_figures(tmp_path, paper_bar_scene):
    journal = tmp_path / "r.jsonl"
    first = _stage(SerialExecutor(paper_bar_scene), paper_bar_scene, [CENTRED, NEAR_EDGE], AUTO, journal)
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[: len(lines) // 2]))  # a stage killed half way
    again = _stage(SerialExecutor(paper_bar_scene), paper_bar_scene, [CENTRED, NEAR_EDGE], AUTO, journal)
    assert again.figures == first.figures
    assert again.retrials_reused == len(lines) // 2 and again.retrials_run == len(lines) - len(lines) // 2
    assert not math.isnan(again.figures[NEAR_EDGE.id].robustness)
