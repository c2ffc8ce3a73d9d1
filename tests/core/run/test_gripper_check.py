"""`grippers check`: the figures of a gripper and the verdict "fit for labelling"."""

from __future__ import annotations

import json

import pytest

from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.gripper_check import VERDICT_FIT, check_gripper, write_check_report

WEAK_TOML = 'type = "parallel_jaw"\nname = "weak"\ngrip_force_n = 0.5\n'


def test_the_builtin_parallel_jaw_is_fit_for_labelling(tmp_path):
    result = check_gripper(load_gripper("parallel_jaw"))
    assert result.fit and result.verdict == VERDICT_FIT, result.failures
    assert result.opening_m == pytest.approx(0.085)
    # The squeeze is the servo's force limit (20 N per finger), measured through the contacts.
    assert result.squeeze_n == pytest.approx((20.0, 20.0), rel=0.02)
    assert result.heaviest_held_kg >= 0.5
    assert 0.0 < result.closing_time_s < 0.5
    assert result.pad_penetration_m < 5e-4 and result.gref_offset_m < 1e-3
    md, js = write_check_report(result, tmp_path)
    assert json.loads(js.read_text())["verdict"] == VERDICT_FIT
    assert "fit for labelling" in md.read_text()


def test_a_weak_gripper_fails_and_says_why(tmp_path):
    path = tmp_path / "weak.toml"
    path.write_text(WEAK_TOML)
    result = check_gripper(load_gripper(str(path)))
    assert not result.fit
    assert result.squeeze_n == pytest.approx((0.5, 0.5), rel=0.05)
    assert result.heaviest_held_kg == 0.0
    assert result.verdict.startswith("not fit for labelling: holds no reference box")
    assert "squeeze 0.50 N per finger" in result.verdict and "0.1 kg: fall" in result.verdict
