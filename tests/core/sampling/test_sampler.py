"""The GPD-style candidate sampler: contract, geometry, determinism, and physics checks in the real trial."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
import trimesh
from helpers import bundled

from graspstudio import assets
from graspstudio.core.config import Config, ObjectConfig, SamplerConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper, ParallelJawParams
from graspstudio.core.sampling import inner, outer
from graspstudio.core.sampling.dedupe import dedupe, symmetric_angle
from graspstudio.core.sampling.sampler import SampleResult, sample_candidates
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial, start_trial
from graspstudio.core.transforms import transform_points

BUNDLED = assets.BUNDLED_OBJECTS
FINGERS = ParallelJawGripper().finger_geometry
# Fingers thin enough (10 x 10 mm closed) for the hex nut's 18 mm hole; the default 20 mm wide fingers
# cannot enter it at all.
SMALL_GRIPPER = ParallelJawGripper(ParallelJawParams(finger_width_m=0.010, finger_thickness_m=0.005), name="small_jaw")


@pytest.fixture(scope="module")
def objects():
    """All bundled objects, prepared once (CoACD results come from the disk cache)."""
    return {name: prepare_object(bundled(name), ObjectConfig()) for name in BUNDLED}


@pytest.fixture(scope="module")
def scenes(objects):
    """A trial scene per bundled object with the default gripper."""
    return {name: build_scene(obj, ParallelJawGripper(), Config()) for name, obj in objects.items()}


def _fractions(scene, candidates) -> tuple[float, float, Counter]:
    """(good-or-discovery fraction, good fraction, outcome counts) of running every candidate's trial."""
    outcomes = Counter(run_trial(scene, c).outcome for c in candidates)
    n = max(1, len(candidates))
    return (outcomes["good"] + outcomes["discovery"]) / n, outcomes["good"] / n, outcomes


# --- contract ------------------------------------------------------------------------------------


def test_result_contract(objects):
    result = sample_candidates(objects["bar"], FINGERS, SamplerConfig(max_candidates=25))
    assert isinstance(result, SampleResult)
    assert result.num_points == SamplerConfig().num_samples
    assert result.message == ""
    assert len(result.candidates) == 25  # capped
    assert [c.id for c in result.candidates] == list(range(25))
    assert result.stats["over_cap"] > 0 and all(isinstance(v, int) and v > 0 for v in result.stats.values())
    for c in result.candidates:
        assert c.mode == "outer" and c.source == "sampler" and isinstance(c.antipodal, bool)
        assert 0.0 < c.opening_m <= FINGERS.max_opening_m
        assert math.isclose(float(np.linalg.norm(c.gripper_T_object.quat)), 1.0, rel_tol=1e-9)


def test_unknown_mode_is_a_config_error(objects):
    with pytest.raises(ConfigError, match="mode"):
        sample_candidates(objects["bar"], FINGERS, SamplerConfig(), mode="sideways")


def test_openings_match_the_bar(objects):
    """Axis-aligned grasps on the 60 x 20 x 20 bar open to its width along the closing axis."""
    result = sample_candidates(objects["bar"], FINGERS, SamplerConfig())
    extents = np.array([0.060, 0.020, 0.020])
    checked = 0
    for c in result.candidates:
        closing = c.object_T_gripper.matrix[:3, 0]
        axis = int(np.argmax(np.abs(closing)))
        if abs(closing[axis]) > 0.999:
            assert c.opening_m == pytest.approx(extents[axis], abs=0.0015)
            checked += 1
    assert checked >= 20


def test_bar_outer_candidates_cover_all_four_long_faces(objects):
    """Contact points (TCP ± opening/2 along the closing axis) land on +y, -y, +z and -z faces."""
    result = sample_candidates(objects["bar"], FINGERS, SamplerConfig(max_candidates=60))
    half = np.array([0.030, 0.010, 0.010])
    faces = set()
    for c in result.candidates:
        m = c.object_T_gripper.matrix
        for sign in (1.0, -1.0):
            p = m[:3, 3] + sign * 0.5 * c.opening_m * m[:3, 0]
            for axis in (1, 2):
                if abs(abs(p[axis]) - half[axis]) < 0.0015 and abs(m[axis, 0]) > math.cos(math.radians(25)):
                    faces.add(("xyz"[axis], 1 if p[axis] > 0 else -1))
    assert faces >= {("y", 1), ("y", -1), ("z", 1), ("z", -1)}, faces


# --- determinism ---------------------------------------------------------------------------------


def test_same_seed_same_candidates_other_seed_others(objects):
    obj = objects["hex_nut"]

    def run(seed: int) -> list[dict]:
        config = SamplerConfig(num_samples=80, max_candidates=50, seed=seed)
        return [c.to_dict() for c in sample_candidates(obj, FINGERS, config, mode="both").candidates]

    first, again, other = run(0), run(0), run(1)
    assert first and first == again
    assert other != first


# --- geometry ------------------------------------------------------------------------------------


def test_a_half_turn_about_the_approach_is_a_duplicate():
    turned = np.diag([-1.0, -1.0, 1.0])  # 180 deg about the approach (+z): the same two-finger grasp
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    other = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    assert symmetric_angle(np.eye(3), turned) == pytest.approx(0.0, abs=1e-7)
    assert symmetric_angle(np.eye(3), other) == pytest.approx(math.radians(30.0))
    kept = dedupe(np.stack([np.eye(3), turned, other]), np.zeros((3, 3)), 0.003, math.radians(10.0))
    assert list(kept) == [0, 2]


def test_object_wider_than_the_gripper_gives_no_candidates(tmp_path):
    path = tmp_path / "cube150.stl"
    path.write_bytes(trimesh.creation.box(extents=[0.15, 0.15, 0.15]).export(file_type="stl"))
    obj = prepare_object(path, ObjectConfig(cache_dir=str(tmp_path)))
    for mode in ("outer", "both"):
        result = sample_candidates(obj, FINGERS, SamplerConfig(), mode=mode)
        assert result.candidates == ()
        assert result.message == (
            "0 candidates: the object is wider than the gripper's maximum opening (85 mm) at every sampled point"
        )


def test_both_on_hex_nut_yields_both_modes(objects):
    result = sample_candidates(objects["hex_nut"], SMALL_GRIPPER.finger_geometry, SamplerConfig(), mode="both")
    modes = Counter(c.mode for c in result.candidates)
    assert modes["outer"] > 0 and modes["inner"] > 0, modes
    # With the default 20 mm wide fingers the 18 mm hole is too narrow: outer candidates only.
    default = sample_candidates(objects["hex_nut"], FINGERS, SamplerConfig(), mode="both")
    assert {c.mode for c in default.candidates} == {"outer"}
    assert default.stats.get("hole_too_narrow", 0) > 0


def test_candidates_pass_the_initial_penetration_check(objects, scenes):
    """>= 95% of candidates (both modes, every bundled object) start with <= 1 mm penetration."""
    for name in BUNDLED:
        result = sample_candidates(objects[name], FINGERS, SamplerConfig(max_candidates=150), mode="both")
        assert result.candidates, name
        collisions = sum(start_trial(scenes[name], c).outcome == "collision" for c in result.candidates)
        assert collisions <= 0.05 * len(result.candidates), (name, collisions, len(result.candidates))


# --- physics -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["bar", "cylinder"])
def test_outer_candidates_mostly_hold(objects, scenes, name):
    result = sample_candidates(objects[name], FINGERS, SamplerConfig(max_candidates=32))
    assert len(result.candidates) == 32
    grasped, _, outcomes = _fractions(scenes[name], result.candidates)
    assert grasped >= 0.5, (name, grasped, outcomes)


def test_inner_candidates_on_the_ring_sit_in_the_hole_and_hold(objects, scenes):
    ring = objects["ring"]
    result = sample_candidates(ring, FINGERS, SamplerConfig(num_samples=300, max_candidates=40), mode="inner")
    assert len(result.candidates) >= 10, result.stats
    t, w, length = FINGERS.finger_thickness_m, 0.5 * FINGERS.finger_width_m, FINGERS.finger_length_m
    # The closed finger pair's four long edges, from the palm to the tips, in g_ref.
    z = np.linspace(-length, 0.0, 91)
    edges = np.concatenate(
        [np.stack([np.full_like(z, sx * t), np.full_like(z, sy * w), z], axis=1) for sx in (-1, 1) for sy in (-1, 1)]
    )
    tips = edges[edges[:, 2] == 0.0]
    for c in result.candidates:
        assert c.mode == "inner"
        object_T_gripper = c.object_T_gripper.matrix
        tip_radius = np.linalg.norm(transform_points(object_T_gripper, tips)[:, :2], axis=1)
        assert tip_radius.max() < 0.015, (c.id, tip_radius)
        points = transform_points(object_T_gripper, edges)
        inside = np.abs(points[:, 2]) <= 0.005  # within the ring's 10 mm thickness
        assert inside.any(), c.id
        assert np.linalg.norm(points[inside, :2], axis=1).max() < 0.015, c.id
        assert 0.015 < c.opening_m <= 0.030
    _, good, outcomes = _fractions(scenes["ring"], result.candidates)
    assert good >= 0.3, (good, outcomes)


def test_threads_give_the_same_candidates_and_counts(objects, monkeypatch):
    """A run samples in as many threads as it has waiting workers: chunk by chunk, in chunk order, so the
    candidates, the rejection counts (and their order) and the message are those of one thread."""
    chunked: list[tuple[str, int, int]] = []

    def spying(module):
        original = module.map_chunks

        def map_chunks(function, chunks, *, threads=1):
            chunked.append((module.__name__.rsplit(".", 1)[-1], len(chunks), threads))
            return original(function, chunks, threads=threads)

        monkeypatch.setattr(module, "map_chunks", map_chunks)

    spying(outer)
    spying(inner)
    config = SamplerConfig(max_candidates=200)
    for name, fingers in (("bar", FINGERS), ("hex_nut", SMALL_GRIPPER.finger_geometry)):
        one = sample_candidates(objects[name], fingers, config, mode="both")
        two = sample_candidates(objects[name], fingers, config, mode="both", threads=2)
        assert one.candidates and one.candidates == two.candidates, name
        assert list(one.stats.items()) == list(two.stats.items()) and one.message == two.message
    assert {(module, threads) for module, chunks, threads in chunked if chunks > 1} == {
        ("outer", 1),
        ("outer", 2),
        ("inner", 1),
        ("inner", 2),
    }


# --- grasp-quality rules: min bite, corner pinch ----------------------------------------------------


def _prepared(tmp_path, mesh: trimesh.Trimesh, name: str, **object_kw):
    path = tmp_path / f"{name}.stl"
    mesh.export(path)
    return prepare_object(path, ObjectConfig(cache_dir=str(tmp_path), **object_kw))


def _frustum() -> trimesh.Trimesh:
    """A 60 mm tall frustum, Ø40 mm at z = 0 narrowing to Ø24 mm at the top (sides 7.6° off vertical)."""
    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    bottom = np.column_stack([ring * 0.020, np.zeros(64)])
    top = np.column_stack([ring * 0.012, np.full(64, 0.060)])
    return trimesh.convex.convex_hull(np.vstack([bottom, top]))


def test_min_bite_rejects_grasps_that_touch_only_at_the_fingertips(tmp_path):
    # Taken from its narrow end, the frustum is widest at the fingertips: the pads touch it only there
    # (the palm stops on the top face with the tips 45 mm down, 15 mm above the base).
    obj = _prepared(tmp_path, _frustum(), "frustum")

    def from_the_top(config: SamplerConfig) -> tuple[int, SampleResult]:
        result = sample_candidates(obj, FINGERS, config)
        approach_z = [c.object_T_gripper.matrix[2, 2] for c in result.candidates]
        return sum(z < -math.cos(math.radians(15)) for z in approach_z), result

    kept, result = from_the_top(SamplerConfig())
    assert kept == 0
    assert result.stats["min_bite"] > 0
    # Controls: without the rule, or with the contact widened to 3 mm (points the rigid pad never
    # touches), such grasps are sampled.
    assert from_the_top(SamplerConfig(min_bite_m=0.0))[0] > 0
    assert from_the_top(SamplerConfig(contact_band_m=0.003))[0] > 0


def _rhombic_prism() -> trimesh.Trimesh:
    """A 20 mm thick rhombus prism with its 104° corners on ±x (40 mm apart): the faces there are 38° off x."""
    a, b = 0.020, 0.020 * math.tan(math.radians(52))
    corners = [(a, 0.0), (0.0, b), (-a, 0.0), (0.0, -b)]
    return trimesh.convex.convex_hull(np.array([[x, y, z] for x, y in corners for z in (-0.01, 0.01)]))


def _closing_along_x(result: SampleResult) -> int:
    return sum(abs(c.object_T_gripper.matrix[0, 0]) > math.cos(math.radians(2)) for c in result.candidates)


def test_corner_pinch_outside_the_friction_cone_is_rejected(tmp_path):
    # Closing corner to corner along x, each pad meets an edge whose faces are 38° off the closing axis:
    # inside the 40° steep-contact limit, outside the cone of μ_pair = √(1.0·0.5) = 0.71 (35.3°).
    low = sample_candidates(_prepared(tmp_path, _rhombic_prism(), "rhomb", friction=0.5), FINGERS, SamplerConfig())
    assert _closing_along_x(low) == 0
    assert low.stats["corner_pinch"] > 0
    # At μ_pair = 1.0 (a 45° cone) the same corners hold by friction and are sampled.
    high = sample_candidates(_prepared(tmp_path, _rhombic_prism(), "rhomb", friction=1.0), FINGERS, SamplerConfig())
    assert _closing_along_x(high) > 0
    assert high.stats.get("corner_pinch", 0) < low.stats["corner_pinch"]
