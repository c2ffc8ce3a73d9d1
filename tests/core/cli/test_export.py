"""`graspstudio export` in every format, names by candidate id, and re-labelling an ACRONYM file."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import yaml
from cli_helpers import graspstudio
from helpers import bar_candidate, bundled

from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.formats.grasp_file import read_grasps


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A run on the bundled bar whose grasps are not the first candidates (ids and positions differ)."""
    folder = tmp_path_factory.mktemp("export")
    candidates = folder / "candidates.json"
    write_candidates(
        candidates,
        [
            bar_candidate([0.0425, 0.0, -0.015], id=3),  # collision
            bar_candidate([0.0, 0.0, 0.05], id=7),  # no contact
            bar_candidate([0.0, 0.0, -0.015], id=11),  # good
            bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=12),  # discovery
        ],
    )
    out = folder / "run"
    proc = graspstudio("validate", bundled("bar"), "--candidates", candidates, "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_isaac_grasp_names_are_candidate_ids(run, tmp_path):
    out = tmp_path / "grasps.yaml"
    assert graspstudio("export", run, "--format", "isaac_grasp", "--out", out).returncode == 0
    names = set(yaml.safe_load(out.read_text())["grasps"])
    expected = {f"grasp_{g.candidate_id}" for g in read_grasps(run / "grasps.xml").grasps}
    assert names == expected == {"grasp_11", "grasp_12"}


def test_npz_and_acronym_and_graspgen_carry_candidate_ids(run, tmp_path):
    ids = [r["id"] for r in read_jsonl(run / "candidates.jsonl")]
    for fmt, name in (("npz", "c.npz"), ("acronym", "c.h5"), ("graspgen", "c.json")):
        proc = graspstudio("export", run, "--format", fmt, "--out", tmp_path / name)
        assert proc.returncode == 0, proc.stderr
    with np.load(tmp_path / "c.npz") as data:
        assert list(data["ids"]) == ids and "robustness_low" in data and "load_test" in data
    with h5py.File(tmp_path / "c.h5") as f:
        assert list(f["grasps/ids"][()]) == ids
        assert list(f["grasps/qualities/flex/object_in_gripper"][()]) == [0, 0, 1, 1]
        assert f["object/file"][()].decode() == "bar.stl" and f["object/scale"][()] == 1.0
    document = json.loads((tmp_path / "c.json").read_text())
    assert document["graspstudio"]["ids"] == ids and document["grasps"]["object_in_gripper"] == [
        False,
        False,
        True,
        True,
    ]


def test_relabelling_an_acronym_file_gives_the_agreement_table(run, tmp_path):
    theirs = tmp_path / "theirs.h5"
    assert graspstudio("export", run, "--format", "acronym", "--out", theirs).returncode == 0
    with h5py.File(theirs, "a") as f:  # their labeller disagrees on candidate 7 (index 1): "held"
        labels = f["grasps/qualities/flex/object_in_gripper"]
        labels[1] = 1
    relabel = tmp_path / "relabel"
    proc = graspstudio("validate", bundled("bar"), "--candidates", theirs, "--out", relabel)
    assert proc.returncode == 0, proc.stderr
    ours = {r["id"]: r["outcome"] for r in read_jsonl(relabel / "candidates.jsonl")}
    assert ours == {r["id"]: r["outcome"] for r in read_jsonl(run / "candidates.jsonl")}  # same ids, outcomes
    proc = graspstudio("compare", relabel, theirs, "--object", bundled("bar"), "--out", tmp_path / "cmp")
    assert proc.returncode == 0, proc.stderr
    assert "agreement theirs vs relabel: 4 matched, agreement 75.0%" in proc.stdout
    agreement = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["agreement"][0]
    assert (agreement["both_held"], agreement["ours_only"], agreement["theirs_only"], agreement["neither"]) == (
        2,
        0,
        1,
        1,
    )
    assert agreement["by_outcome"]["no_contact"] == [1, 0]
    assert "## Label agreement" in (tmp_path / "cmp" / "comparison.md").read_text()
