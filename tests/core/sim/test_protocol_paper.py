"""`--protocol paper` reproduces the labels graspstudio gave before protocol presets (outcomes and steps
bit for bit, scores and settled poses to 1e-12), and
the default protocol's discoveries re-validate from their stored settled pose (docs/design.md §5-§6)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import bundled

from graspstudio.core.formats.tables import load_config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.run.executors import SceneSpec, SerialExecutor
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.run.pipeline import validate_into_folder
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import Candidate, Outcome

# Candidates and their results from `graspstudio run OBJ --num 60 --seed 3 --mode both` made with the
# code before protocol presets (commit 6f3f51a), a spread of outcomes per object; both objects are single
# convex parts, so the reference does not depend on the decomposition settings.
REFERENCE = json.loads((Path(__file__).resolve().parents[2] / "data" / "paper_reference.json").read_text())


@pytest.mark.parametrize("name", sorted(REFERENCE["objects"]))
def test_paper_protocol_reproduces_the_labels_from_before_presets(name):
    config = load_config(None, ["trial.protocol=paper"])
    scene = build_scene(prepare_object(bundled(name), config.object), ParallelJawGripper(), config)
    data = scene.new_data()
    for record in REFERENCE["objects"][name]:
        result = label_candidate(scene, Candidate.from_record(record), data=data).to_dict()
        for key in ("outcome", "steps"):
            assert result.get(key) == record.get(key), (name, record["id"], key)
        # The figures to a few ulps: numpy picks its SIMD kernels (arccos, sums) by CPU, which moves
        # the last bit between machines (the reference was made on one with AVX-512).
        for key in ("score", "score_second_half"):
            assert result.get(key) == pytest.approx(record.get(key), rel=1e-12, abs=1e-15), (name, record["id"], key)
        settled, expected = result.get("settled_gripper_T_object"), record.get("settled_gripper_T_object")
        assert (settled is None) == (expected is None), (name, record["id"])
        if settled is not None:
            for part in ("pos", "quat"):
                assert settled[part] == pytest.approx(expected[part], rel=1e-12, abs=1e-15), (name, record["id"], part)


def test_every_discovery_of_a_bundled_run_revalidates_as_good_from_its_stored_pose(tmp_path):
    # A 0.6 kg bar: the bundled 24 g one is held still by nearly every sampled pose (no discoveries);
    # at 0.6 kg the diagonal grips turn during the lift and settle.
    config = load_config(None, ["sampler.max_candidates=40", "sampler.seed=3", "object.mass_kg=0.6"])
    spec = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=config)
    scene = spec.build()
    candidates = sample_candidates(scene.object, scene.gripper.finger_geometry, config.sampler, mode="both").candidates
    folder = RunFolder(tmp_path / "run")
    validate_into_folder(
        spec=spec, prepared=scene.object, candidates=candidates, folder=folder, executor=SerialExecutor(scene)
    )
    records = [json.loads(line) for line in folder.candidates_jsonl.read_text().splitlines()]
    discoveries = [r for r in records if r["outcome"] == Outcome.DISCOVERY]
    assert discoveries, "the diagonal grips of the 0.6 kg bar should give discoveries"
    for record in discoveries:
        assert record["revalidation_outcome"] == Outcome.GOOD
        settled = Candidate.from_dict(
            {"id": record["id"], "mode": record["mode"], "gripper_T_object": record["settled_gripper_T_object"]}
        )
        rerun = run_trial(scene, settled)
        assert rerun.outcome == Outcome.GOOD, (record["id"], rerun.reason)
    # Rejected discoveries are bad with the reason, and grasps.xml keeps both poses of every grasp.
    for record in records:
        if record.get("revalidation_outcome") not in (None, Outcome.GOOD):
            assert record["outcome"] == Outcome.BAD and "did not settle into a stable grasp" in record["reason"]
    text = folder.grasps_xml.read_text()
    assert 'protocol="default"' in text
    assert text.count("<commanded_gripper_T_object") == text.count("<settled_gripper_T_object") == text.count("<grasp ")


def test_protocol_flag_is_recorded_in_run_json_and_grasps_xml(tmp_path):
    from cli_helpers import assert_one_line_error, graspstudio

    from graspstudio.core.formats.grasp_file import read_grasps

    out = tmp_path / "paper"
    proc = graspstudio("run", bundled("bar"), "--num", "6", "--workers", "1", "--protocol", "paper", "--out", out)
    assert proc.returncode == 0, proc.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["protocol"] == "paper" and info["config"]["trial"]["protocol"] == "paper"
    grasp_set = read_grasps(out / "grasps.xml")
    assert grasp_set.protocol == "paper"
    assert all(g.commanded_gripper_T_object is not None for g in grasp_set.grasps)
    bad = graspstudio("run", bundled("bar"), "--num", "6", "--set", "trial.protocol=papr", "--out", tmp_path / "x")
    assert_one_line_error(bad, "trial.protocol")
