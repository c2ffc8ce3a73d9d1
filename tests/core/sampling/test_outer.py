"""Outer hands on thin walls (core/sampling/outer.py): a wall or a rim straddled, one finger on each side."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest
import trimesh

from graspstudio.core.config import Config, ObjectConfig, SamplerConfig
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial

FINGERS = ParallelJawGripper().finger_geometry
WALL = 0.003
CUP_RADIUS, CUP_HEIGHT = 0.035, 0.080
BOWL_RADIUS, BOWL_HEIGHT = 0.070, 0.060
"""The bowl is a spherical shell cut 10 mm below its equator's centre: Ø139 mm at the rim, wider than the 85 mm
opening everywhere but its foot, so a parallel jaw holds it only by a wall, one finger inside."""


def open_cup() -> trimesh.Trimesh:
    """A revolved cup without a lid: Ø70 mm, 80 mm tall, 3 mm wall and bottom."""
    r, h = CUP_RADIUS, CUP_HEIGHT
    profile = [[0, 0], [r, 0], [r, h], [r - WALL, h], [r - WALL, WALL], [0, WALL]]
    return trimesh.creation.revolve(np.array(profile), sections=64)


def bowl() -> trimesh.Trimesh:
    """A revolved spherical bowl (outer radius 70 mm, 60 mm tall, 3 mm wall), its centre 70 mm above the foot."""
    centre = BOWL_RADIUS
    outer_end = np.arccos((centre - BOWL_HEIGHT) / BOWL_RADIUS)
    inner_end = np.arccos((centre - BOWL_HEIGHT) / (BOWL_RADIUS - WALL))
    outer = [(BOWL_RADIUS * np.sin(t), centre - BOWL_RADIUS * np.cos(t)) for t in np.linspace(0, outer_end, 24)]
    inner = [
        ((BOWL_RADIUS - WALL) * np.sin(t), centre - (BOWL_RADIUS - WALL) * np.cos(t))
        for t in np.linspace(inner_end, 0, 24)
    ]
    inner[-1] = (0.0, WALL)
    profile = np.array(outer + [(r, max(z, WALL)) for r, z in inner])
    return trimesh.creation.revolve(profile, sections=64)


def open_scans_of_the_cup() -> dict[str, trimesh.Trimesh]:
    """The cup as a scan may give it, not watertight: its rim's top face missing, and also with the inner
    sheet's faces inside out (their normals pointing into the wall)."""
    cup = open_cup()
    rimless = cup.copy()
    rimless.update_faces(cup.triangles_center[:, 2] < CUP_HEIGHT - 1e-6)
    rimless.remove_unreferenced_vertices()
    inner = np.linalg.norm(rimless.triangles_center[:, :2], axis=1) < CUP_RADIUS - 0.5 * WALL
    faces = rimless.faces.copy()
    faces[inner] = faces[inner][:, ::-1]
    return {"rimless": rimless, "inside_out": trimesh.Trimesh(rimless.vertices, faces, process=False)}


def finger_centres(candidate) -> np.ndarray:
    """(2, 3) the middle of each finger's pad in object coordinates (the fingers closed to the opening)."""
    m = candidate.object_T_gripper.matrix
    x, z, tcp = m[:3, 0], m[:3, 2], m[:3, 3]
    side = 0.5 * (candidate.opening_m + FINGERS.finger_thickness_m)
    middle = tcp - 0.5 * FINGERS.finger_length_m * z
    return np.array([middle + side * x, middle - side * x])


def straddles_the_cup_rim(candidate) -> bool:
    """From above, closing across the wall near the rim, one finger inside the cup and one outside."""
    m = candidate.object_T_gripper.matrix
    radii = np.linalg.norm(finger_centres(candidate)[:, :2], axis=1)
    from_above = m[2, 2] < -np.cos(np.radians(30))
    near_rim = m[2, 3] > CUP_HEIGHT - FINGERS.finger_length_m
    return bool(from_above and near_rim and radii.min() < CUP_RADIUS - WALL and radii.max() > CUP_RADIUS)


def straddles_the_bowl_wall(candidate) -> bool:
    """One finger inside the bowl (within its inner sphere, below the rim), the other outside its outer sphere."""
    centres = finger_centres(candidate)
    distance = np.linalg.norm(centres - [0.0, 0.0, BOWL_RADIUS], axis=1)
    inside = (distance < BOWL_RADIUS - WALL) & (centres[:, 2] < BOWL_HEIGHT)
    outside = (distance > BOWL_RADIUS) | (centres[:, 2] > BOWL_HEIGHT)
    return bool(inside.any() and outside.any() and candidate.opening_m < 0.02)


def prepared(tmp_path, mesh: trimesh.Trimesh, name: str):
    path = tmp_path / f"{name}.stl"
    path.write_bytes(mesh.export(file_type="stl"))
    return prepare_object(path, ObjectConfig(cache_dir=str(tmp_path)))


def outcomes(obj, candidates) -> Counter:
    scene = build_scene(obj, ParallelJawGripper(), Config())
    return Counter(str(run_trial(scene, c).outcome) for c in candidates)


@pytest.fixture(scope="module")
def cup(tmp_path_factory):
    return prepared(tmp_path_factory.mktemp("cup"), open_cup(), "cup")


@pytest.fixture(scope="module")
def bowl_object(tmp_path_factory):
    return prepared(tmp_path_factory.mktemp("bowl"), bowl(), "bowl")


@pytest.fixture(scope="module")
def cup_sampled(cup):
    return sample_candidates(cup, FINGERS, SamplerConfig())


def test_the_sampler_straddles_an_open_cups_rim_with_one_finger_inside(cup, cup_sampled):
    result = cup_sampled
    rim = [c for c in result.candidates if straddles_the_cup_rim(c)]
    assert len(rim) >= 20, (len(rim), len(result.candidates), result.stats)
    assert all(c.opening_m < 0.01 for c in rim)  # the 3 mm wall between the pads, not the cup
    held = outcomes(cup, rim[:8])
    assert held["good"] >= 0.5 * min(8, len(rim)), held


def test_the_sampler_holds_a_bowl_wider_than_the_gripper_by_its_wall(bowl_object):
    result = sample_candidates(bowl_object, FINGERS, SamplerConfig())
    wall = [c for c in result.candidates if straddles_the_bowl_wall(c)]
    assert len(wall) >= 25, (len(wall), len(result.candidates), result.stats)
    held = outcomes(bowl_object, wall[:8])
    # Held: good, or a discovery (the closing jaws seated it against the wall, more than the seating bound).
    assert held["good"] + held["discovery"] >= 0.5 * min(8, len(wall)), held


def test_without_straddling_hands_few_grasps_take_the_cups_rim(cup, cup_sampled):
    # Control: GPD's hands about the curvature axis alone (and the rounds) find the rim far less often.
    with_straddles = cup_sampled
    without = sample_candidates(cup, FINGERS, SamplerConfig(num_straddle_turns=0))
    count = sum(straddles_the_cup_rim(c) for c in without.candidates)
    assert count <= 0.5 * sum(straddles_the_cup_rim(c) for c in with_straddles.candidates)


@pytest.mark.parametrize("scan", ["rimless", "inside_out"])
def test_the_sampler_straddles_the_rim_of_an_open_scan_of_the_cup(cup, scan):
    # The sampler's own view of the scan (its collision parts are the watertight cup's: CoACD on an open
    # mesh takes minutes and is not what this test is about).
    mesh = open_scans_of_the_cup()[scan]
    assert not mesh.is_watertight
    result = sample_candidates(dataclasses.replace(cup, mesh=mesh), FINGERS, SamplerConfig())
    assert result.report.two_sided_faces == len(mesh.faces)  # one open component: its outside is unknown
    rim = [c for c in result.candidates if straddles_the_cup_rim(c)]
    assert len(rim) >= 8, (len(rim), len(result.candidates), result.stats)
