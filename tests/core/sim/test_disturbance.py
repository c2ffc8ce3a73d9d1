"""The load test under the `default` protocol (core/sim/disturbance.py): six pushes that ramp their load, and
the load margin they measure per direction, in real MuJoCo physics on the bundled bar."""

from __future__ import annotations

import pytest
from helpers import bar_candidate, bundled

from graspstudio.core.formats.tables import load_config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.sim.disturbance import RAMP_KNEE_G, ramp_load_g
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Outcome

CENTRED = bar_candidate([0.0, 0.0, -0.015])
OFF_CENTRE = bar_candidate([0.0, 0.025, -0.015])
"""The bar held 25 mm from its centre along its length (g_ref y): its weight turns it about the grasp line."""


def margins(*overrides: str, candidate=CENTRED) -> dict[str, float]:
    config = load_config(None, list(overrides))
    scene = build_scene(prepare_object(bundled("bar"), config.object), ParallelJawGripper(), config)
    result = run_trial(scene, candidate)
    assert result.load_margin_g == min(result.load_margin_by_direction_g)
    return dict(zip(DISTURB_DIRECTIONS, result.load_margin_by_direction_g, strict=True))


def test_the_cap_is_the_margin_when_no_push_breaks_a_bound():
    by_direction = margins()  # the 24 g bar: 2 · 20 N · 0.71 of friction hold ~120 g
    assert set(by_direction.values()) == {10.0}


def test_a_centred_bars_load_margin_falls_with_mass_and_rises_with_object_friction():
    lighter, heavier = min(margins("object.mass_kg=0.6").values()), min(margins("object.mass_kg=1.0").values())
    assert 1.0 < heavier < lighter < 10.0
    slippery = min(margins("object.mass_kg=0.6", "object.friction=0.3").values())
    grippy = min(margins("object.mass_kg=0.6", "object.friction=0.8").values())
    assert slippery < lighter < grippy


def test_an_off_centre_bar_fails_first_where_the_push_adds_to_its_weights_lever():
    # Gravity is +z of g_ref (the approach points down): a +z push adds to the weight's torque about the grasp
    # line, a -z push takes from it, and a push along the bar (y) turns nothing.
    off = margins("object.mass_kg=0.3", candidate=OFF_CENTRE)
    centred = margins("object.mass_kg=0.3")
    assert min(off, key=off.get) == "+z"
    assert off["+z"] < off["-z"] and off["+z"] < centred["+z"]
    assert off["+y"] > off["+z"] and off["-y"] > off["+z"]


def test_the_margin_hardly_depends_on_how_fast_the_push_ramps(tmp_path):
    # A part needs time to slip to its bound once the load passes what it holds; the margin is taken where
    # the motion begins, and the ramp is slow through the loads that decide a label. A 1 kg bar held at
    # 0.32 of friction: the same margins (within 0.3 g) under 0.3 s pushes as under pushes ten times slower.
    fast = margins("object.mass_kg=1.0", "object.friction=0.2")
    slow = margins("object.mass_kg=1.0", "object.friction=0.2", "trial.disturb_duration_s=3.0")
    for direction in DISTURB_DIRECTIONS:
        if slow[direction] < RAMP_KNEE_G:
            assert fast[direction] == pytest.approx(slow[direction], abs=0.3), direction


def test_a_grasp_below_the_required_margin_is_bad_by_its_weakest_push():
    config = load_config(None, ["object.mass_kg=1.0", "rules.min_load_margin_g=3.0"])
    scene = build_scene(prepare_object(bundled("bar"), config.object), ParallelJawGripper(), config)
    result = run_trial(scene, CENTRED)
    weakest = DISTURB_DIRECTIONS[result.load_margin_by_direction_g.index(result.load_margin_g)]
    assert result.outcome == Outcome.BAD and result.load_margin_g < 3.0
    assert result.verdict.value == result.load_margin_g and result.verdict.bound == 3.0
    assert weakest in result.disturbance_failed and weakest in result.verdict.detail
    assert set(result.disturbance_failed) == {
        d for d, m in zip(DISTURB_DIRECTIONS, result.load_margin_by_direction_g, strict=True) if m < 3.0
    }


def test_the_ramp_rises_slowly_to_its_knee_then_to_its_cap():
    loads = [ramp_load_g(10.0, done, 15) for done in range(16)]
    assert loads[0] == 0.0 and loads[-1] == pytest.approx(10.0) and loads == sorted(loads)
    assert loads[10] == pytest.approx(RAMP_KNEE_G)  # two thirds of the push to the knee
    assert ramp_load_g(1.5, 10, 15) == pytest.approx(1.5)  # a cap below the knee is the knee
