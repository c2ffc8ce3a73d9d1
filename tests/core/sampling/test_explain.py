"""Empty and thin samplings explain themselves (core/sampling/explain.py): rules, nearest misses, what to change."""

from __future__ import annotations

import math

import numpy as np
import trimesh

from graspstudio.core.config import ObjectConfig, SamplerConfig
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.sampling.explain import explain_lines, rules_line
from graspstudio.core.sampling.sampler import sample_candidates

FINGERS = ParallelJawGripper().finger_geometry


def _prepared(tmp_path, mesh: trimesh.Trimesh, name: str, friction: float = 1.0):
    path = tmp_path / f"{name}.stl"
    path.write_bytes(mesh.export(file_type="stl"))
    return prepare_object(path, ObjectConfig(cache_dir=str(tmp_path), friction=friction))


def _rhombic_prism() -> trimesh.Trimesh:
    """A 20 mm thick rhombus prism with its 104° corners on ±x (40 mm apart): the faces there are 38° off x."""
    a, b = 0.020, 0.020 * math.tan(math.radians(52))
    corners = [(a, 0.0), (0.0, b), (-a, 0.0), (0.0, -b)]
    return trimesh.convex.convex_hull(np.array([[x, y, z] for x, y in corners for z in (-0.01, 0.01)]))


def test_rule_counts_are_reported(tmp_path):
    result = sample_candidates(_prepared(tmp_path, _rhombic_prism(), "rhomb", friction=0.5), FINGERS, SamplerConfig())
    line = rules_line(result.stats)
    assert f"corner_pinch {result.stats['corner_pinch']}" in line
    assert f"min_bite {result.stats['min_bite']}" in line
    assert "collision" in line  # the other rejections follow


def test_an_object_wider_than_the_gripper_says_why_and_what_to_change(tmp_path):
    crate = _prepared(tmp_path, trimesh.creation.box(extents=[0.15, 0.15, 0.15]), "crate")
    result = sample_candidates(crate, FINGERS, SamplerConfig())
    report = result.report
    assert result.candidates == () and report.thin
    assert report.rounds == 1 and report.stopped == "too_wide"  # more uniform rounds would say it again
    lines = explain_lines(report)
    assert lines[0] == result.message
    assert any(line.startswith("rejected hand poses by rule:") for line in lines)
    misses = [line for line in lines if line.startswith("nearest misses: ")]
    assert len(misses) == 1 and "mm between the fingers" in misses[0]
    advice = [line for line in lines if line.startswith("to try:")]
    assert any("wider opening" in line for line in advice)
    assert any("--mode both" in line for line in advice)
    # What is left on a crate are hands that graze an edge with their tips.
    assert {miss.rule for miss in report.near_misses} <= {"min_bite", "steep_contact", "corner_pinch"}


def test_a_plentiful_result_is_not_explained_and_stops_at_enough(tmp_path):
    bar = _prepared(tmp_path, trimesh.creation.box(extents=[0.02, 0.02, 0.1]), "bar")
    result = sample_candidates(bar, FINGERS, SamplerConfig(max_candidates=60))
    report = result.report
    assert len(result.candidates) == 60 and not report.thin
    assert report.stopped == "enough_candidates" and report.near_misses == () and report.advice == ()
    lines = explain_lines(report)
    assert len(lines) == 2 and "coverage" in lines[0]
    summary = report.to_dict()
    assert summary["candidates"] == 60 and 0.0 < summary["coverage"] <= 1.0
    assert summary["rejections"] == result.stats
