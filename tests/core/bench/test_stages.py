"""The stages after validation: re-trials and pushes through the process workers are the stepping function's
bit for bit; their engine floor, the rollout comparison and the whole-run and geometry benchmarks run.

Under the paper protocol: these test the re-trial machinery, not the label rules.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh
from conftest import PAPER
from helpers import bar_candidate, bundled, trial_fields

from graspstudio.core.bench.stages import bench_stages, request_floor_s
from graspstudio.core.bench.wholerun import timed_run
from graspstudio.core.config import RobustnessConfig
from graspstudio.core.geometry.decomposition import hull_gap_m, limit_hull_vertices
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec
from graspstudio.core.run.retrials import draw_retrial
from graspstudio.core.sim.perturbation import TrialRequest, run_request
from graspstudio.core.sim.trial import run_trial

CENTRED = bar_candidate([0.0, 0.0, -0.015], id=0)
TILTED_25 = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=2)
SPEC = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=PAPER)


def _requests():
    noise = RobustnessConfig(trials=3, seed=1)
    retrials = [draw_retrial(c, k, noise).request() for c in (CENTRED, TILTED_25) for k in range(3)]
    pushes = [TrialRequest(key=(c.id, "disturb"), candidate=c, disturb=True) for c in (CENTRED, TILTED_25)]
    return retrials + pushes


def test_retrials_and_pushes_through_the_workers_equal_the_stepping_function_bit_for_bit(paper_bar_scene):
    requests = _requests()
    with ProcessExecutor(2, chunk_size=1) as executor:
        pooled = dict(executor.run_requests(SPEC, requests))
    for request in requests:
        direct = trial_fields(run_request(paper_bar_scene, request).to_dict())
        assert trial_fields(pooled[request.key].to_dict()) == direct, request.key  # floats compared exactly
    assert any(pooled[r.key].disturbance_passed is not None for r in requests if r.disturb)


def test_stage_floors_count_every_step_and_the_stage_bench_runs(paper_bar_scene):
    requests = _requests()
    results = [run_request(paper_bar_scene, r) for r in requests]
    assert request_floor_s(paper_bar_scene, requests, results) > 0.0
    candidates = [CENTRED, TILTED_25]
    nominal = [run_trial(paper_bar_scene, c) for c in candidates]
    out = bench_stages(
        SPEC, paper_bar_scene, candidates, nominal, workers=1, repeats=1, trials=2, log=lambda line: None
    )
    assert out["grasps"] == 2
    assert out["retrials"]["requests"] == 4 and out["pushes"]["requests"] == 2
    for stage in ("retrials", "pushes"):
        entry = out[stage]
        assert entry["path"] == "process"
        assert math.isfinite(entry["engine_floor_s"]) and math.isfinite(entry["rollout_over_process"])
        assert 0 < entry["full_length_fraction"] <= 1.0
    assert out["pushes"]["push_floor_s"] is not None  # a difference of two timings: reported, never judged here


def test_hull_vertex_limit_keeps_a_hull_of_that_many_original_vertices():
    obj = prepare_object(bundled("cylinder"))
    ((vertices, _),) = obj.parts
    assert len(vertices) > 16
    ((limited, faces),) = limit_hull_vertices(obj.parts, 16)
    assert len(limited) <= 16
    original = {tuple(v) for v in np.round(vertices, 12)}
    assert all(tuple(v) in original for v in np.round(limited, 12))
    hull = trimesh.Trimesh(limited, faces)
    assert hull.is_watertight and 0.85 * obj.mesh.volume < hull.volume <= obj.mesh.convex_hull.volume + 1e-12
    assert limit_hull_vertices(obj.parts, 0) is obj.parts


def test_hull_gap_is_how_far_a_cut_hull_falls_short_of_a_round_surface():
    """A 128-sided cylinder's hull cut to 16 vertices is an octagonal prism: its flats lie r(1 - cos 22.5°)
    inside the surface; the full hull falls short nowhere."""
    radius = 0.015
    mesh = trimesh.creation.cylinder(radius=radius, height=0.04, sections=128)
    hull = mesh.convex_hull  # what CoACD gives a convex part: its hull, no cap-centre vertices
    parts = ((np.asarray(hull.vertices), np.asarray(hull.faces)),)
    assert hull_gap_m(mesh, parts) < 1e-6
    expected = radius * (1.0 - math.cos(math.pi / 8))
    assert math.isclose(hull_gap_m(mesh, limit_hull_vertices(parts, 16)), expected, rel_tol=0.02)


def test_whole_run_timing_reads_the_runs_summary():
    run = timed_run("bar", candidates=4, workers=1)
    assert math.isfinite(run["wall_s"]) and run["summary"]["candidates"] == 4


def test_a_decomposition_that_fills_the_rings_hole_is_never_the_cheapest_acceptable():
    """Four CoACD parts bridge the ring's hole (hulls mm outside the mesh): however its labels agree on
    a few candidates, the geometry sweep does not accept it; the finest stays acceptable."""
    from graspstudio.core.bench.geometry import FINEST, GeometrySetting, bench_geometry

    coarse = GeometrySetting(max_parts=4)
    figures = bench_geometry(["ring"], candidates=4, log=lambda _: None, settings=(FINEST, coarse))
    limit = figures["max_hull_distance_m"]
    assert figures["settings"][coarse.name]["hull_distance_m"]["ring"] > limit
    assert figures["settings"][FINEST.name]["hull_gap_m"]["ring"] <= limit
    assert figures["settings"][FINEST.name]["hull_distance_m"]["ring"] <= limit
    assert figures["cheapest_acceptable"] == FINEST.name


def test_a_hull_vertex_limit_that_cuts_the_cylinder_short_is_never_the_cheapest_acceptable():
    from graspstudio.core.bench.geometry import FINEST, GeometrySetting, bench_geometry

    cut = GeometrySetting(max_parts=16, max_hull_vertices=16)
    figures = bench_geometry(["cylinder"], candidates=3, log=lambda _: None, settings=(FINEST, cut))
    assert figures["settings"][cut.name]["hull_gap_m"]["cylinder"] > figures["max_hull_distance_m"]
    assert figures["cheapest_acceptable"] == FINEST.name
