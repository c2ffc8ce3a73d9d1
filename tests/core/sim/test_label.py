"""A candidate's label (label_candidate): the reference candidates keep their recorded labels, under both
protocols, in both modes, with the parallel jaw and the Menagerie grippers.

The reference (tests/data/labels_reference.json) holds, per case (object, gripper, config overrides), a few
candidates of each (outcome, mode, rule) class of a whole run made before the code was reorganised, with what
that run wrote for them. A change that moves a label on purpose relabels the reference and lists, in its
`history`, which labels moved and why.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import bundled

from graspstudio.core.formats.tables import load_config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.vocabulary import Candidate

REFERENCE = json.loads((Path(__file__).resolve().parents[2] / "data" / "labels_reference.json").read_text())


def _gripper(name: str):
    try:
        return load_gripper(name)
    except Exception as exc:  # the Menagerie files come from test-only packages
        pytest.skip(f"{name} is not available here ({exc})")


@pytest.mark.parametrize("case", REFERENCE["cases"], ids=[c["name"] for c in REFERENCE["cases"]])
def test_the_reference_candidates_keep_their_labels(case):
    config = load_config(None, list(case["overrides"]))
    scene = build_scene(prepare_object(bundled(case["object"]), config.object), _gripper(case["gripper"]), config)
    data = scene.new_data()
    for record in case["candidates"]:
        where = (case["name"], record["id"])
        result = label_candidate(scene, Candidate.from_record(record), data=data).to_dict()
        assert (result["outcome"], result["steps"]) == (record["outcome"], record["steps"]), where
        if "rule" in record:
            assert result["verdict"]["rule"] == record["rule"], where
        else:
            assert "verdict" not in result, where  # `paper` results carry no verdict
        for key in ("score", "score_second_half", "pad_margin_m", "rotation_rad", "slip_m", "load_margin_g"):
            # To a few ulps: numpy picks its SIMD kernels by CPU, which moves the last bit between machines.
            expected = record.get(key)
            if expected is None:
                assert result.get(key) is None, (*where, key)
            else:
                assert result.get(key) == pytest.approx(expected, rel=1e-9, abs=1e-12), (*where, key)
        assert result.get("revalidation_outcome") == record.get("revalidation_outcome"), where
        settled, expected = result.get("settled_gripper_T_object"), record.get("settled_gripper_T_object")
        assert (settled is None) == (expected is None), where
        if settled is not None:
            for part in ("pos", "quat"):
                assert settled[part] == pytest.approx(expected[part], rel=1e-9, abs=1e-12), (*where, part)
