"""The label audit's analytic flat-pad model (core/evaluation/analytic.py) and its sample."""

from __future__ import annotations

import math

import numpy as np
import trimesh
from helpers import bar_candidate, bundled

from graspstudio.core.config import ObjectConfig
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.run.analytic import analytic_verdicts
from graspstudio.core.run.audit import audit_sample
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate

FINGERS = ParallelJawGripper().finger_geometry


def _verdicts(obj, candidates, mu=1.0):
    return analytic_verdicts(obj, FINGERS, candidates, mu=mu, grip_force_n=20.0, contact_band_m=0.001)


def test_bar_centred_held_far_off_centre_heavy_turns(tmp_path):
    light = prepare_object(bundled("bar"), ObjectConfig(cache_dir=str(tmp_path)))
    heavy = prepare_object(bundled("bar"), ObjectConfig(cache_dir=str(tmp_path), mass_kg=2.0))
    centred = bar_candidate([0.0, 0.0, -0.02], id=0)
    off = bar_candidate([0.0, 0.025, -0.02], id=1)  # the centre of mass 25 mm along the bar from the grasp line
    assert [v.held for v in _verdicts(light, [centred, off])] == [True, True]
    # 2 kg at 25 mm: 0.49 N·m of gravity torque against μ·F·(ρ_r + ρ_l) of two 20 × 20 mm patches (~0.3 N·m).
    held_c, held_off = _verdicts(heavy, [centred, off])
    assert held_c.held and not held_off.held
    assert "gravity torque" in held_off.reason
    # Weight beyond the friction limit 2·μ·F = 40 N: not held even centred.
    (too_heavy,) = _verdicts(
        prepare_object(bundled("bar"), ObjectConfig(cache_dir=str(tmp_path), mass_kg=5.0)), [centred]
    )
    assert not too_heavy.held and "friction limit" in too_heavy.reason


def test_corner_pinch_outside_the_cone_is_not_held(tmp_path):
    # A rhombus prism with its 104° corners on ±x: closing along x the pads meet edges 38° off the axis.
    a, b = 0.020, 0.020 * math.tan(math.radians(52))
    mesh = trimesh.convex.convex_hull(
        np.array([[x, y, z] for x, y in [(a, 0), (0, b), (-a, 0), (0, -b)] for z in (-0.01, 0.01)])
    )
    path = tmp_path / "rhomb.stl"
    mesh.export(path)
    obj = prepare_object(path, ObjectConfig(cache_dir=str(tmp_path)))
    # Approach along -z of the object (object z = -g_ref z), the prism's top 25 mm behind the tips.
    pinch = Candidate(id=0, mode="outer", gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.02], [0.0, 1.0, 0.0, 0.0]))
    (low,) = _verdicts(obj, [pinch], mu=math.sqrt(0.5))
    assert not low.held and "friction cone" in low.reason
    (high,) = _verdicts(obj, [pinch], mu=1.0)  # a 45° cone holds a 38° edge
    assert high.held


def test_audit_sample_is_seeded_and_sorted():
    ids = list(range(100))
    first = audit_sample(ids, 10, 0)
    assert first == audit_sample(list(reversed(ids)), 10, 0) and first == sorted(first) and len(set(first)) == 10
    assert audit_sample(ids, 10, 1) != first
    assert audit_sample(ids[:5], 10, 0) == ids[:5]
