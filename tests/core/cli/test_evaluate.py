"""`graspstudio evaluate`, `compare`, `export` and `validate --candidates` with other systems' formats
(the real console script): another system's grasps are imported, validated by our engine, evaluated
and compared with ours; malformed inputs give one-line errors with exit code 2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, graspstudio
from helpers import bar_candidate, bundled

from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import write_grasps
from graspstudio.core.interop.imported import BASE_TO_TCP
from graspstudio.core.vocabulary import Grasp, GraspSet

OUTCOMES = ["good", "bad", "collision"]


def bar_candidates():
    return [
        bar_candidate([0.0, 0.0, -0.015], id=0),
        bar_candidate([0.0, 0.0395, -0.015], id=1),  # 0.5 mm of the bar's end between the pads: bad
        bar_candidate([0.0425, 0.0, -0.015], id=2),
    ]


def write_mgg(path, candidates, gripper="franka_panda"):
    """An MGG-style JSON for the bar: the Franka hand pose in the object frame, [x, y, z, qw, qx, qy, qz]."""
    hand_T_tcp = BASE_TO_TCP[gripper]
    rows = []
    for c in candidates:
        object_T_hand = c.object_T_gripper @ hand_T_tcp.inverse()
        rows.append([*object_T_hand.pos, *object_T_hand.quat])
    path.write_text(
        json.dumps(
            {
                "gripper": gripper,
                "object_id": "bar",
                "pose": rows,
                "dofs": [[0.04, 0.04]] * len(rows),
                "result": [1, 1, 0],
                "runtime": 7.5,
            }
        )
    )
    return path


@pytest.fixture(scope="module")
def mgg_run(tmp_path_factory):
    """MGG JSON -> validate (our engine) -> run folder; plus a hand-made ground truth."""
    root = tmp_path_factory.mktemp("mgg")
    mgg = write_mgg(root / "bar_franka_panda.json", bar_candidates())
    run = root / "run_mgg"
    proc = graspstudio("validate", bundled("bar"), "--candidates", mgg, "--out", run)
    assert proc.returncode == 0, proc.stderr
    gt = root / "gt.xml"
    write_grasps(
        gt,
        GraspSet(
            "bar.stl", "0" * 64, "parallel_jaw", (Grasp(0, "manual", "outer", bar_candidates()[0].gripper_T_object),)
        ),
    )
    return root, mgg, run, gt


def test_mgg_json_imports_validates_and_evaluates_end_to_end(mgg_run):
    root, _, run, gt = mgg_run
    assert [r["outcome"] for r in read_jsonl(run / "candidates.jsonl")] == OUTCOMES
    assert [r["source"] for r in read_jsonl(run / "candidates.jsonl")] == ["mgg:franka_panda"] * 3
    proc = graspstudio("evaluate", run, "--ground-truth", gt)
    assert proc.returncode == 0, proc.stderr
    assert "coverage" in proc.stdout and "time per validated grasp" in proc.stdout
    out = run / "evaluation"
    data = json.loads((out / "evaluation.json").read_text())
    assert data["object"]["found_by"] == "run.json"
    assert data["counts"]["good"] == 1 and data["counts"]["bad"] == 1 and data["counts"]["collision"] == 1
    assert data["grasps"] == 1
    # The ground truth is the good candidate itself: found exactly (to float error through the Franka offset).
    assert data["similarity"]["coverage"] == pytest.approx(1.0, abs=1e-9)
    assert data["similarity"]["best_matches"][0]["system_id"] == 0
    assert 0.0 < data["similarity"]["precision"] <= 1.0
    assert data["centering"]["count"] == 1
    assert data["centering"]["mean_mm"] == pytest.approx(15.0, abs=1.0)  # the bar's centre is 15 mm behind the TCP
    report = (out / "report.md").read_text()
    assert "Best-matching pairs" in report
    for png in ("scores", "outcomes", "centering", "similarity", "grasps"):
        assert (out / f"{png}.png").read_bytes()[:4] == b"\x89PNG"


def test_export_isaac_grasp_revalidates_and_npz_holds_every_candidate(mgg_run):
    from graspstudio.core.cli import main

    root, mgg, run, gt = mgg_run
    yaml_path = root / "bar.yaml"
    assert main(["export", str(run), "--format", "isaac_grasp", "--out", str(yaml_path)]) == 0
    assert "format: isaac_grasp" in yaml_path.read_text()
    rerun = root / "run_isaac"
    proc = graspstudio("validate", bundled("bar"), "--candidates", yaml_path, "--out", rerun)
    assert proc.returncode == 0, proc.stderr
    # The validated grasp is good again; the discovered (settled) one now holds from the start.
    assert [r["outcome"] for r in read_jsonl(rerun / "candidates.jsonl")][0] == "good"

    npz = root / "bar.npz"
    assert main(["export", str(run), "--format", "npz", "--out", str(npz)]) == 0
    with np.load(npz, allow_pickle=False) as data:
        assert data["object_T_gripper"].shape == (3, 4, 4)
        assert list(data["outcome"]) == OUTCOMES and list(data["success"]) == [True, False, False]
        expected = np.array([c.object_T_gripper.matrix for c in bar_candidates()])
        assert np.max(np.abs(data["object_T_gripper"] - expected)) < 1e-9

    assert (
        main(
            [
                "compare",
                str(run),
                str(rerun),
                str(mgg),
                "--ground-truth",
                str(gt),
                "--object",
                str(bundled("bar")),
                "--names",
                "ours,isaac,mgg",
                "--out",
                str(root / "cmp"),
            ]
        )
        == 0
    )
    table = (root / "cmp" / "comparison.md").read_text()
    for name in ("| ours |", "| isaac |", "| mgg |", "coverage", "s / grasp"):
        assert name in table
    systems = json.loads((root / "cmp" / "comparison.json").read_text())["systems"]
    assert systems[2]["grasps"] == 2 and systems[2]["time_per_validated_grasp_s"] == pytest.approx(7.5 / 2)
    for png in ("scores", "outcomes", "centering", "similarity"):
        assert (root / "cmp" / f"{png}.png").exists()


BAD_FILES = {
    "bad.yaml": "format: isaac_grasp\ngrasps: [unclosed\n",
    "wrong.yaml": "format: isaac_grasp\nformat_version: 1.0\ngripper_frame: g_ref\ngrasps:\n  g0:\n"
    "    position: [0, 0]\n    orientation: {w: 1, xyz: [0, 0, 0]}\n",
    "bad_mgg.json": '{"gripper": "franka_panda", "pose": [[0, 0, 0, 2, 0, 0, 0]]}',
    "unknown_mgg.json": '{"gripper": "shadow_hand", "pose": [[0, 0, 0, 1, 0, 0, 0]]}',
    "bad.json": '{"pose": [[0, 0, 0',
    "bad.xml": "<grasps><grasp id=",
}
FRAGMENTS = {
    "bad.yaml": "not valid YAML",
    "wrong.yaml": "position must be 3",
    "bad_mgg.json": "unit quaternion",
    "unknown_mgg.json": "--base-to-tcp",
    "bad.json": "not valid JSON",
    "bad.xml": "not well-formed XML",
}


def test_malformed_yaml_json_xml_give_one_line_errors_with_exit_code_2(tmp_path):
    # The real console script, once per format family.
    for name in ("bad.yaml", "bad.json", "bad.xml"):
        path = tmp_path / name
        path.write_text(BAD_FILES[name])
        out = tmp_path / "run"
        proc = graspstudio("validate", bundled("bar"), "--candidates", path, "--out", out)
        assert_one_line_error(proc, name, FRAGMENTS[name])
        assert not out.exists()


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_every_malformed_candidate_file_is_one_line(tmp_path, capsys, name):
    from graspstudio.core.cli import main

    path = tmp_path / name
    path.write_text(BAD_FILES[name])
    capsys.readouterr()
    assert main(["validate", str(bundled("bar")), "--candidates", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and name in err and FRAGMENTS[name] in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("case", ["ground_truth", "broken_run", "no_object", "npz_needs_run"])
def test_evaluate_and_export_errors_are_one_line(mgg_run, tmp_path, capsys, case):
    from graspstudio.core.cli import main

    _, _, run, _ = mgg_run
    if case == "ground_truth":
        bad = tmp_path / "gt.yaml"
        bad.write_text(BAD_FILES["bad.yaml"])
        args, fragments = (
            ["evaluate", run, "--ground-truth", bad, "--out", tmp_path / "e"],
            ["gt.yaml", "not valid YAML"],
        )
    elif case == "broken_run":
        (tmp_path / "grasps.xml").write_text(BAD_FILES["bad.xml"])
        args, fragments = ["evaluate", tmp_path], ["grasps.xml", "not well-formed XML"]
    elif case == "no_object":
        (tmp_path / "grasps.xml").write_bytes((run / "grasps.xml").read_bytes())
        args, fragments = ["evaluate", tmp_path], ["pass --object PATH", "bar.stl"]
    else:
        args, fragments = ["export", run / "grasps.xml", "--format", "npz", "--out", tmp_path / "x.npz"], ["run folder"]
    capsys.readouterr()
    assert main([str(a) for a in args]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def test_help_lists_the_new_commands_and_options(capsys):
    from graspstudio.core.cli import build_parser, main

    top = build_parser().format_help()
    for command in ("evaluate", "compare", "export"):
        assert command in top
    for command, options in [
        ("validate", ("--candidates-format", "--base-to-tcp", "isaac_grasp")),
        ("evaluate", ("--ground-truth", "--object", "--asymmetric", "--out")),
        ("compare", ("--ground-truth", "--object", "--names", "--out")),
        ("export", ("--format", "isaac_grasp", "npz", "--out")),
    ]:
        capsys.readouterr()
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        for option in options:
            assert option in text, (command, option)
