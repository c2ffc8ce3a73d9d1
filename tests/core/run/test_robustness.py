"""Label robustness in real MuJoCo physics: perturbed re-trials and the disturbance test."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import bar_candidate, bundled, trial_fields

from graspstudio.core.config import Config, ObjectConfig, RobustnessConfig, TrialConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor
from graspstudio.core.run.folder import ROBUSTNESS_JSONL
from graspstudio.core.run.retrials import draw_retrial, parse_pose_noise, retrial_request
from graspstudio.core.run.robustness import journal_retrials, robustness_stage
from graspstudio.core.sim.perturbation import (
    IDENTITY,
    Perturbation,
    TrialRequest,
    contact_geoms,
    perturbed,
    run_request,
)
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial, trial_result
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS

CENTRED = bar_candidate([0.0, 0.0, -0.015], id=0)
EDGE_2MM = bar_candidate([0.0, 0.038, 0.008], id=1)  # the ~2 mm corner sliver of test_trial.py (bad)
NEAR_EDGE = bar_candidate([0.0, 0.035, 0.008], id=3)  # good, just: a little closer to the corner
TILTED_25 = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=2)  # discovery
BAR_SPEC = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=Config())


def _strip(result):
    return trial_fields(result.to_dict())


def _stage(executor, scene, candidates, config: RobustnessConfig, journal):
    """The production robustness stage over the nominal results of `candidates`."""
    results = {c.id: run_trial(scene, c) for c in candidates}
    spec = dataclasses.replace(BAR_SPEC, config=Config().replace(robustness=config))
    return robustness_stage(executor=executor, spec=spec, journal=journal, candidates=candidates, results=results)


def _journal_results(journal):
    """Re-trial results in the journal, by (candidate id, trial), without wall times."""
    lines = {
        (r["id"], r["trial"]): r
        for r in journal_retrials(journal, CENTRED.id) + journal_retrials(journal, TILTED_25.id)
    }
    return {key: trial_fields(r) for key, r in lines.items()}


def test_centred_grasp_is_robust_and_a_grasp_near_the_edge_is_not(tmp_path, paper_bar_scene):
    # paper: NEAR_EDGE is a (marginal) grasp there; the default protocol's pad rule makes it bad.
    bar_scene = paper_bar_scene
    config = RobustnessConfig(trials=20)  # default noise: 2 mm, 3 deg, ±30 % friction and mass
    candidates = [CENTRED, NEAR_EDGE, EDGE_2MM]
    stage = _stage(SerialExecutor(bar_scene), bar_scene, candidates, config, tmp_path / ROBUSTNESS_JSONL)
    figures = stage.figures
    assert figures[CENTRED.id].robustness >= 0.9, figures[CENTRED.id]
    assert figures[NEAR_EDGE.id].robustness <= 0.5, figures[NEAR_EDGE.id]
    assert EDGE_2MM.id not in figures  # not a grasp: no re-trials, no figure
    assert figures[CENTRED.id].trials == 20 and len(figures[CENTRED.id].outcomes) == 20
    assert stage.retrials_run == 40 and len(journal_retrials(tmp_path / ROBUSTNESS_JSONL, CENTRED.id)) == 20


def test_zero_noise_gives_robustness_one_and_reproduces_the_trial_exactly(tmp_path, bar_scene):
    config = RobustnessConfig(trials=3, pose_noise_m=0.0, pose_noise_deg=0.0, param_noise_fraction=0.0)
    retrial = draw_retrial(CENTRED, 0, config)
    assert retrial.candidate is CENTRED and retrial.perturbation is IDENTITY
    journal = tmp_path / ROBUSTNESS_JSONL
    stage = _stage(SerialExecutor(bar_scene), bar_scene, [CENTRED], config, journal)
    assert stage.figures[CENTRED.id].robustness == 1.0
    nominal = _strip(run_trial(bar_scene, CENTRED))
    assert nominal["outcome"] == "good"
    lines = journal_retrials(journal, CENTRED.id)
    assert len(lines) == 3
    assert all({k: line[k] for k in nominal} == nominal for line in lines)  # score included, bit for bit


def test_a_perturbation_changes_the_trial_and_is_undone_exactly(bar_scene):
    model = bar_scene.model
    before = [model.geom_friction.copy(), model.body_mass.copy(), model.body_inertia.copy()]
    geoms = contact_geoms(bar_scene)
    assert bar_scene.geom_is_object[geoms].any() and not bar_scene.geom_is_object[geoms].all()  # object and pads
    with perturbed(bar_scene, Perturbation(friction_scale=0.5, mass_scale=2.0)):
        assert np.allclose(model.geom_friction[geoms, 0], 0.5 * before[0][geoms, 0])
        assert model.body_mass[bar_scene.object_body] == 2.0 * before[1][bar_scene.object_body]
        assert bar_scene.object_weight_n == pytest.approx(2.0 * before[1][bar_scene.object_body] * 9.81)
    assert all(
        np.array_equal(a, b)
        for a, b in zip(before, [model.geom_friction, model.body_mass, model.body_inertia], strict=True)
    )
    # A slippery, heavy bar is a different trial; afterwards the plain trial is exactly as before.
    plain = _strip(run_trial(bar_scene, TILTED_25))
    shaken = run_request(bar_scene, TrialRequest(key=0, candidate=TILTED_25, perturbation=Perturbation(0.3, 1.3)))
    assert _strip(shaken) != plain
    assert _strip(run_trial(bar_scene, TILTED_25)) == plain


def test_retrials_are_seeded_and_do_not_depend_on_k():
    config = RobustnessConfig(trials=8, seed=5)
    first = [draw_retrial(CENTRED, k, config) for k in range(8)]
    again = [draw_retrial(CENTRED, k, dataclasses.replace(config, trials=3)) for k in range(3)]
    assert first[:3] == again
    assert len({r.candidate.gripper_T_object for r in first}) == 8
    other_seed = draw_retrial(CENTRED, 0, dataclasses.replace(config, seed=6))
    assert other_seed.candidate.gripper_T_object != first[0].candidate.gripper_T_object
    other_grasp = draw_retrial(dataclasses.replace(CENTRED, id=7), 0, config)
    assert other_grasp.translation_m != first[0].translation_m
    offsets = np.array([draw_retrial(CENTRED, k, config).translation_m for k in range(200)])
    assert 0.0015 < offsets.std() < 0.0025  # σ = 2 mm per axis
    scales = [draw_retrial(CENTRED, k, config).perturbation.friction_scale for k in range(200)]
    assert 0.7 <= min(scales) < 0.75 and 1.25 < max(scales) <= 1.3


def test_same_seed_gives_identical_figures_with_one_and_two_workers(tmp_path, bar_scene):
    config = RobustnessConfig(trials=4, seed=3)
    candidates = [CENTRED, EDGE_2MM, TILTED_25]
    serial = _stage(SerialExecutor(), bar_scene, candidates, config, tmp_path / "serial.jsonl")
    with ProcessExecutor(2, chunk_size=3) as executor:
        parallel = _stage(executor, bar_scene, candidates, config, tmp_path / "parallel.jsonl")
    assert serial.figures == parallel.figures and set(serial.figures) == {CENTRED.id, TILTED_25.id}
    assert _journal_results(tmp_path / "serial.jsonl") == _journal_results(tmp_path / "parallel.jsonl")


@pytest.fixture(scope="module")
def dense_bar_scene():
    # A 1.6 kg bar: heavy enough that m·g matters against the default gripper's 2 x 20 N grip.
    # paper protocol: the pushes are a figure of their own there (under `default` they are in the label).
    paper = Config().replace(trial=TrialConfig(protocol="paper"))
    return build_scene(prepare_object(bundled("bar"), ObjectConfig(mass_kg=1.6)), ParallelJawGripper(), paper)


def test_disturbance_fails_a_sliver_grasp_and_passes_a_centred_one(dense_bar_scene):
    centred = run_trial(dense_bar_scene, CENTRED, disturb=True)
    assert centred.outcome == "good", centred.reason
    assert centred.disturbance_passed is True and centred.disturbance_failed == ()
    assert max(centred.disturbance_drift_m) < 0.002
    # Only the bar's top 2 mm is between the fingertips: it survives the lift and hold (good), but a push
    # along the closing axis levers it out of the fingers.
    sliver = run_trial(dense_bar_scene, bar_candidate([0.0, 0.0, 0.008]), disturb=True)
    assert sliver.outcome == "good", sliver.reason
    assert sliver.disturbance_passed is False
    assert {"+x", "-x"} <= set(sliver.disturbance_failed) and set(sliver.disturbance_failed) <= set(DISTURB_DIRECTIONS)
    failed = [d for d, drift in zip(DISTURB_DIRECTIONS, sliver.disturbance_drift_m, strict=True) if drift > 0.03]
    assert failed == list(sliver.disturbance_failed)


def test_a_push_that_mujoco_resets_fails_and_the_next_starts_from_the_hold(bar_scene):
    # A NaN velocity in the second push: MuJoCo resets the data (a bad-qvel warning, a finite qpos).
    # That push fails as unstable (infinite drift); the others run as in an undisturbed trial.
    clean = run_trial(bar_scene, CENTRED)
    assert clean.outcome == "good" and clean.disturbance_failed == (), clean.reason
    state = start_trial(bar_scene, CENTRED)
    while state.disturbance is None or state.tick < state.schedule.push_end(0) + 1:
        step_trial(state)
    state.data.qvel[:] = np.nan
    while not state.done:
        step_trial(state)
    result = trial_result(state)
    assert result.disturbance_failed == ("-x",)
    drift = dict(zip(DISTURB_DIRECTIONS, result.disturbance_drift_m, strict=True))
    assert drift.pop("-x") == np.inf
    assert drift == {d: v for d, v in zip(DISTURB_DIRECTIONS, clean.disturbance_drift_m, strict=True) if d != "-x"}
    assert result.outcome == "bad" and result.verdict.rule == Rule.PUSH


def test_disturbance_changes_no_outcome_or_score(dense_bar_scene, paper_bar_scene):
    # paper protocol: the pushes are a figure beside the label (under `default` they are in it).
    bar_scene = paper_bar_scene
    for scene, candidate in (
        (dense_bar_scene, bar_candidate([0.0, 0.0, 0.008])),
        (bar_scene, TILTED_25),
        (bar_scene, EDGE_2MM),
    ):
        plain = _strip(run_trial(scene, candidate))
        pushed = _strip(run_trial(scene, candidate, disturb=True))
        for key in ("steps", "disturbance_passed", "disturbance_failed", "disturbance_drift_m", "max_penetration_m"):
            plain.pop(key, None), pushed.pop(key, None)
        assert pushed == plain
    # Not a grasp (the sliver at the bar's end is `bad`): no pushes, nothing added.
    assert run_trial(bar_scene, EDGE_2MM, disturb=True).disturbance_passed is None


def test_robustness_stage_resumes_without_redoing_retrials(tmp_path, bar_scene):
    class Counting(SerialExecutor):
        requests = 0

        def run_requests(self, spec, requests):
            Counting.requests += len(requests)
            yield from super().run_requests(spec, requests)

    candidates = [CENTRED, EDGE_2MM, TILTED_25]
    results = {c.id: run_trial(bar_scene, c) for c in candidates}
    assert [results[c.id].outcome for c in candidates] == ["good", "bad", "discovery"]
    spec = dataclasses.replace(BAR_SPEC, config=Config().replace(robustness=RobustnessConfig(trials=3)))
    journal = tmp_path / ROBUSTNESS_JSONL

    def stage(spec):
        return robustness_stage(
            executor=Counting(bar_scene), spec=spec, journal=journal, candidates=candidates, results=results
        )

    reference = stage(spec)
    assert Counting.requests == 6 and set(reference.figures) == {CENTRED.id, TILTED_25.id}  # grasps only
    lines = journal.read_bytes().splitlines(keepends=True)
    journal.write_bytes(b"".join(lines[:-2]) + lines[-1][:40])  # killed: two lost, one half-written
    Counting.requests = 0
    resumed = stage(spec)
    assert Counting.requests == 2 and resumed.retrials_reused == 4
    assert resumed.figures == reference.figures
    Counting.requests = 0
    more = stage(dataclasses.replace(spec, config=spec.config.replace(robustness=RobustnessConfig(trials=5))))
    assert Counting.requests == 4  # trials 3 and 4 of each grasp; 0..2 are the same whatever K is
    assert all(more.figures[cid].outcomes[:3] == reference.figures[cid].outcomes for cid in reference.figures)
    Counting.requests = 0
    stage(dataclasses.replace(spec, config=spec.config.replace(robustness=RobustnessConfig(trials=3, seed=1))))
    assert Counting.requests == 6  # other noise: nothing reusable


@pytest.mark.parametrize(
    "text, expected",
    [
        ("2mm,3deg", (0.002, 3.0)),
        ("0.002m,0.05rad", (0.002, np.degrees(0.05))),
        ("0mm,0deg", (0.0, 0.0)),
        (" 1.5mm , 2deg ", (0.0015, 2.0)),
    ],
)
def test_pose_noise_parses_with_units(text, expected):
    assert parse_pose_noise(text) == pytest.approx(expected)


@pytest.mark.parametrize(
    "text", ["2,3", "2mm", "2mm,3deg,1", "3deg,2mm", "2cm,3deg", "-2mm,3deg", "2mm,3", "nanmm,3deg", ""]
)
def test_bad_pose_noise_is_a_one_line_config_error(text):
    with pytest.raises(ConfigError, match="--pose-noise must be LENGTH,ANGLE") as info:
        parse_pose_noise(text)
    assert "\n" not in str(info.value)


def test_ray_gives_the_same_figures(tmp_path, bar_scene):
    ray = pytest.importorskip("ray", reason="Ray is not installed: pip install 'graspstudio[ray]'")
    from graspstudio.core.run.ray_executor import RayExecutor

    config = RobustnessConfig(trials=3, seed=3)
    candidates = [CENTRED, TILTED_25]
    serial = _stage(SerialExecutor(), bar_scene, candidates, config, tmp_path / "serial.jsonl")
    joined = ray.is_initialized()
    with RayExecutor(num_cpus=2, chunk_size=2) as executor:
        on_ray = _stage(executor, bar_scene, candidates, config, tmp_path / "ray.jsonl")
    assert ray.is_initialized() == joined  # a local Ray it started is shut down again
    assert on_ray.figures == serial.figures
    assert _journal_results(tmp_path / "ray.jsonl") == _journal_results(tmp_path / "serial.jsonl")


def test_a_journalled_retrial_replays_to_the_same_result(tmp_path, bar_scene):
    spec = dataclasses.replace(BAR_SPEC, config=Config().replace(robustness=RobustnessConfig(trials=2)))
    journal = tmp_path / ROBUSTNESS_JSONL
    results = {TILTED_25.id: run_trial(bar_scene, TILTED_25)}
    robustness_stage(
        executor=SerialExecutor(bar_scene), spec=spec, journal=journal, candidates=[TILTED_25], results=results
    )
    lines = journal_retrials(journal, TILTED_25.id)
    assert [line["trial"] for line in lines] == [0, 1]
    for line in lines:
        replayed = _strip(run_request(bar_scene, retrial_request(line)))
        stored = {k: line[k] for k in replayed}
        assert replayed == stored
