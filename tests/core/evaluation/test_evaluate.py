"""Evaluation of a run folder (core.evaluation: sources, evaluate, report) on a hand-made run: counts, times, centering, similarity, report."""

from __future__ import annotations

import json
import math

import pytest
from helpers import bar_candidate, bundled

from graspstudio.core.errors import InputError
from graspstudio.core.evaluation.evaluate import compare, evaluate
from graspstudio.core.evaluation.report import PLOTS, comparison_rows, write_comparison, write_report
from graspstudio.core.formats.fileio import append_jsonl, write_json
from graspstudio.core.formats.grasp_file import write_grasps
from graspstudio.core.geometry.mesh import content_sha256
from graspstudio.core.run.summary import RunSummary
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Grasp, GraspSet

SHIFT_Y = 0.004  # the first grasp's closing line passes this far (plus its depth) from the bar's centre


def make_run(folder, *, run_json=True, object_path=None):
    """A run folder as the pipeline writes it, without simulating: 4 candidates, 1 good, 1 discovery."""
    folder.mkdir(parents=True, exist_ok=True)
    good = bar_candidate([0.0, SHIFT_Y, -0.015], id=0)
    turned = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=1)
    settled = bar_candidate([0.0, 0.0, -0.015], yaw_deg=2.0, id=1).gripper_T_object
    other = [bar_candidate([0.0425, 0.0, -0.015], id=2), bar_candidate([0.0, 0.0, -0.05], id=3)]
    outcomes = [("good", 0.95), ("discovery", 0.6), ("collision", None), ("no_contact", None)]
    for candidate, (outcome, score) in zip([good, turned, *other], outcomes, strict=True):
        record = {**candidate.to_dict(), "outcome": outcome, "score": score, "score_second_half": score}
        if candidate.id == 1:
            record["settled_gripper_T_object"] = settled.to_dict()
        append_jsonl(folder / "candidates.jsonl", record)
    grasps = (
        Grasp(0, "validated", "outer", good.gripper_T_object, score=0.95, candidate_id=0, opening_m=0.02),
        Grasp(1, "discovered", "outer", settled, score=0.6, candidate_id=1, settled_gripper_T_object=settled),
    )
    write_grasps(
        folder / "grasps.xml",
        GraspSet("bar.stl", content_sha256(bundled("bar")), "parallel_jaw", grasps, config={"object": {"units": "m"}}),
    )
    summary = RunSummary(
        object="bar",
        gripper="parallel_jaw",
        workers=1,
        candidates=4,
        outcomes={"good": 1, "discovery": 1, "collision": 1, "no_contact": 1},
        validated=1,
        discovered=1,
        stage_wall_s={"sample": 0.5, "validate": 1.5, "write": 0.1},
        time_per_candidate_s=0.5,
        time_per_validated_grasp_s=2.0,
        physics_steps=0,
        steps_per_s_per_worker=None,
    )
    write_json(folder / "summary.json", summary.to_dict())
    if run_json:
        write_json(
            folder / "run.json",
            {"object_path": str(object_path or bundled("bar")), "gripper": "parallel_jaw", "config": {}},
        )
    return folder


def ground_truth(path, gripper_T_object):
    write_grasps(
        path,
        GraspSet(
            "bar.stl",
            "0" * 64,
            "parallel_jaw",
            tuple(Grasp(i, "manual", "outer", p) for i, p in enumerate(gripper_T_object)),
        ),
    )
    return path


def test_evaluate_counts_times_and_centering(tmp_path):
    e = evaluate(make_run(tmp_path / "run"))
    assert e.object.found_by == "run.json" and e.object.size_m == pytest.approx(0.06)
    assert e.counts["good"] == 1 and e.counts["discovery"] == 1 and e.counts["collision"] == 1
    assert e.counts["no_contact"] == 1 and e.counts["fall"] == 0
    assert (e.candidates, e.validated, e.discovered, e.grasp_count) == (4, 1, 1, 2)
    assert e.wall_s == pytest.approx(2.0)
    assert e.time_per_validated_grasp_s == 2.0 and e.time_per_candidate_s == 0.5
    assert e.time_per_grasp_s == pytest.approx(1.0)
    assert list(e.scores) == [0.95, 0.6]
    # The bar's centre sits at (0, SHIFT_Y, -0.015) in g_ref: off the closing line (g_ref x) by hypot(y, z).
    assert e.centering.distances_m[0] == pytest.approx(math.hypot(SHIFT_Y, 0.015), abs=1e-9)
    assert e.centering.distances_m[1] == pytest.approx(0.015, abs=1e-9)
    assert e.centering.relative[1] == pytest.approx(0.015 / 0.06, rel=1e-6)
    # Split: the first grasp is SHIFT_Y off across the pads, both are 15 mm deep behind the fingertips.
    assert e.centering_parts.lateral_m == pytest.approx([SHIFT_Y, 0.0], abs=1e-9)
    assert e.centering_parts.depth_m == pytest.approx([0.015, 0.015], abs=1e-9)
    stats = e.to_dict()["centering"]
    assert stats["lateral_mean_mm"] == pytest.approx(SHIFT_Y * 500, abs=1e-6)
    assert stats["depth_median_mm"] == pytest.approx(15.0, abs=1e-6)
    assert e.similarity is None and e.warnings == []


def test_evaluate_against_ground_truth(tmp_path):
    run = make_run(tmp_path / "run")
    good = bar_candidate([0.0, SHIFT_Y, -0.015]).gripper_T_object
    far = Pose((0.0, 0.2, 0.0))  # 20 cm away (S = 0.3·⟨q⟩² only)
    gt = ground_truth(tmp_path / "gt.xml", [good, far])
    e = evaluate(run, ground_truth=gt)
    s = e.similarity
    assert e.truth_count == 2
    assert s.matches[0].system_id == 0 and s.matches[0].similarity == pytest.approx(1.0)
    assert s.matrix.shape == (2, 2)
    assert s.coverage == pytest.approx((1.0 + s.matrix[1].max()) / 2)
    assert s.precision == pytest.approx((1.0 + s.matrix[:, 1].max()) / 2)
    data = e.to_dict()
    assert data["similarity"]["coverage"] == s.coverage
    assert data["centering"]["count"] == 2
    json.dumps(data)  # JSON-ready


def test_object_lookup_order(tmp_path):
    # --object wins over run.json (and a different file is flagged).
    e = evaluate(make_run(tmp_path / "a"), object_path=bundled("cylinder"))
    assert e.object.found_by == "--object" and e.object.path == bundled("cylinder")
    assert any("sha256" in w for w in e.warnings)
    # Without run.json and without --object: a clear error naming what to pass.
    with pytest.raises(InputError, match=r"pass --object PATH \(the run was made from 'bar.stl'\)"):
        evaluate(make_run(tmp_path / "b", run_json=False))
    with pytest.raises(InputError, match="does not exist; pass --object"):
        evaluate(make_run(tmp_path / "c", object_path=tmp_path / "gone.stl"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a run folder"):
        evaluate(tmp_path / "empty")
    with pytest.raises(InputError, match="no such run folder"):
        evaluate(tmp_path / "missing")


def test_report_and_comparison_files(tmp_path):
    run = make_run(tmp_path / "run")
    gt = ground_truth(tmp_path / "gt.xml", [bar_candidate([0.0, 0.0, -0.015]).gripper_T_object])
    e = evaluate(run, ground_truth=gt)
    report = write_report(e, tmp_path / "ev")
    text = report.read_text()
    for needle in ("## Outcomes", "## Centering", "coverage", "Best-matching pairs", "grasps.png"):
        assert needle in text
    for file in PLOTS.values():
        assert (tmp_path / "ev" / file).read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "ev" / "evaluation.json").read_text())["grasps"] == 2

    mgg = tmp_path / "other.json"
    rows = []
    for g in e.source.grasps.positions:
        rows.append([*g, 1.0, 0.0, 0.0, 0.0])
    mgg.write_text(json.dumps({"gripper": "g_ref", "pose": rows, "result": [1, 0], "runtime": 4.0}))
    evaluations = compare([run, mgg], ground_truth=gt, object_path=bundled("bar"), names=["ours", "mgg"])
    header, table = comparison_rows(evaluations)
    assert [r[0] for r in table] == ["ours", "mgg"]
    assert table[0][header.index("s / grasp")] == "2.0000"
    assert table[1][header.index("grasps")] == "1"  # the entry MGG marks as failed is not a grasp of MGG's
    assert table[1][header.index("s / grasp")] == "4.0000"
    out = write_comparison(evaluations, tmp_path / "cmp")
    assert "| ours |" in out.read_text()
    assert (tmp_path / "cmp" / "similarity.png").exists()
    with pytest.raises(InputError, match="--names"):
        compare([run], names=["a", "b"])


def test_grasps_png_puts_each_grasps_contact_points_on_the_surface(tmp_path):
    import numpy as np
    import trimesh

    from graspstudio.core.evaluation.plots import OUTCOME_COLOURS, contact_points, plot_grasps
    from graspstudio.core.geometry.similarity import GraspPoses

    box = trimesh.creation.box(extents=[0.04, 0.02, 0.02])
    # From above (approach -z), the fingertips (g_ref) 15 mm below the box's centre: the box between the pads.
    down = Pose((0.0, 0.0, -0.015), (0.0, 1.0, 0.0, 0.0))
    beside = Pose((0.0, 0.5, -0.015), (0.0, 1.0, 0.0, 0.0))  # nowhere near: no contact point
    grasps = GraspPoses.from_poses([down, beside], [7, 8])
    points, normals, owner = contact_points(box, grasps)
    assert list(owner) == [0, 0]
    assert sorted(np.round(points[:, 0], 6)) == [-0.02, 0.02]  # on the two end faces, where the pads touch
    assert np.allclose(np.abs(normals[:, 0]), 1.0)
    path = tmp_path / "grasps.png"
    plot_grasps(path, box, np.zeros(3), grasps, ["good", "fall"], title="box")
    import imageio.v3 as iio

    image = iio.imread(path)[..., :3].reshape(-1, 3).astype(int)
    green = np.array([int(OUTCOME_COLOURS["good"][i : i + 2], 16) for i in (1, 3, 5)])
    assert (np.abs(image - green).sum(axis=1) < 30).sum() > 20  # the good grasp's points are drawn
