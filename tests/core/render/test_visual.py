"""graspstudio.core.render.visual: body meshes and poses, ray cast, approach pose, marker mesh, live collision check."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh
from helpers import bar_candidate

from graspstudio.core.render.visual import (
    GraspProbe,
    approach_pose,
    body_meshes,
    body_poses,
    body_poses_in,
    gripper_marker_mesh,
    object_contacts,
    object_T_gripper_arrays,
    ray_cast,
    world_T_body,
)
from graspstudio.core.sim.trial import start_trial
from graspstudio.core.transforms import Pose, quat_from_axis_angle, transform_points


def test_body_meshes_cover_the_gripper_geoms_in_world(bar_scene):
    # Each body's mesh, posed by the body's world pose, must sit where MuJoCo has the geoms.
    data = bar_scene.new_data()
    mujoco.mj_forward(bar_scene.model, data)
    meshes = body_meshes(bar_scene)
    assert {m.name for m in meshes} == {"palm", "right_finger", "left_finger"}
    assert all(m.body != bar_scene.object_body for m in meshes)
    for mesh in meshes:
        world = transform_points(world_T_body(data, mesh.body), mesh.vertices)
        geoms = np.flatnonzero(bar_scene.model.geom_bodyid == mesh.body)
        centre = np.mean([data.geom_xpos[g] for g in geoms], axis=0)
        assert np.allclose(world.mean(axis=0), centre, atol=1e-6)
    with_object = body_meshes(bar_scene, include_object=True)
    obj = [m for m in with_object if m.body == bar_scene.object_body]
    assert len(obj) == 1 and len(obj[0].faces) == 12  # the visual mesh (a box), not the collision parts


def test_body_poses_in_gref_at_rest(bar_scene):
    data = bar_scene.new_data()
    mujoco.mj_forward(bar_scene.model, data)
    bodies = [bar_scene.model.body("palm").id, bar_scene.g_ref_body]
    positions, quats = body_poses_in(data, bar_scene.g_ref_body, bodies)
    assert np.allclose(positions[1], 0.0) and np.allclose(quats[1], [1, 0, 0, 0])
    assert positions[0][2] < 0  # the palm is behind the TCP (along -approach)
    world_pos, world_quat = body_poses(data, bodies)
    assert world_pos.shape == (2, 3) and world_quat.shape == (2, 4)


def test_ray_cast_hits_the_nearest_face_with_its_outward_normal():
    box = trimesh.creation.box(extents=[0.06, 0.02, 0.02])
    hit = ray_cast(box, [0.0, 0.0, 1.0], [0.0, 0.0, -2.0])
    assert hit is not None
    assert np.allclose(hit.point, [0.0, 0.0, 0.01]) and np.allclose(hit.normal, [0.0, 0.0, 1.0])
    assert hit.distance == pytest.approx(0.99)
    side = ray_cast(box, [1.0, 0.005, 0.0], [-1.0, 0.0, 0.0])
    assert np.allclose(side.point, [0.03, 0.005, 0.0]) and np.allclose(side.normal, [1.0, 0.0, 0.0])
    assert ray_cast(box, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]) is None  # pointing away
    assert ray_cast(box, [0.0, 0.5, 1.0], [0.0, 0.0, -1.0]) is None  # beside it
    assert ray_cast(box, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]) is None


def test_approach_pose_puts_the_tcp_on_the_point_approaching_inwards():
    pose = approach_pose([0.0, 0.0, 0.01], [0.0, 0.0, 1.0], closing_hint=[0.0, 1.0, 0.3], depth_m=0.005)
    rotation = pose.matrix[:3, :3]
    assert np.allclose(rotation[:, 2], [0.0, 0.0, -1.0])  # approach = inward normal
    assert np.allclose(rotation[:, 0], [0.0, 1.0, 0.0])  # closing axis: the hint made perpendicular
    assert np.allclose(pose.pos, [0.0, 0.0, 0.005])  # 5 mm deeper than the surface point
    assert np.isclose(np.linalg.det(rotation), 1.0)
    parallel = approach_pose([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], closing_hint=[1.0, 0.0, 0.0])
    assert abs(parallel.matrix[:3, 0] @ [1.0, 0.0, 0.0]) < 1e-9  # fallback: some perpendicular


def test_marker_mesh_and_vectorised_inverse(bar_scene):
    vertices, faces = gripper_marker_mesh(bar_scene.gripper.finger_geometry)
    fingers = bar_scene.gripper.finger_geometry
    assert vertices.dtype == np.float32 and faces.dtype == np.uint32
    assert vertices[:, 2].max() == pytest.approx(0.0, abs=1e-7)  # fingertips at the TCP
    assert vertices[:, 0].max() > 0.5 * fingers.max_opening_m  # fingers outside the opening
    poses = [Pose.from_arrays([0.01, 0.02, -0.03], quat_from_axis_angle(np.array([0.3, 1.0, 0.2]), 0.7)), Pose()]
    positions, quats = object_T_gripper_arrays(poses)
    for pose, p, q in zip(poses, positions, quats, strict=True):
        assert np.allclose(Pose.from_arrays(p, q).matrix, pose.inverse().matrix, atol=1e-12)
    empty = object_T_gripper_arrays([])
    assert empty[0].shape == (0, 3) and empty[1].shape == (0, 4)


def test_probe_matches_the_trial_precheck(bar_scene):
    probe = GraspProbe(bar_scene)
    centred = bar_candidate([0.0, 0.0, -0.015])
    free = probe.trial_start_check(centred.gripper_T_object)
    assert not free.colliding and free.penetration_m == 0.0
    # Closed to 15 mm on the 20 mm bar: 2.5 mm into each side -> colliding, both fingers touch.
    squeezed = probe.check(centred.gripper_T_object, 0.015)
    assert squeezed.colliding and squeezed.penetration_m == pytest.approx(0.0025, abs=1e-4)
    assert squeezed.touching == (True, True)
    assert not probe.check(centred.gripper_T_object, 0.03).in_contact
    # A pose through the bar: the probe and start_trial agree on the collision.
    through = bar_candidate([0.0, 0.0425, -0.015])
    check = probe.trial_start_check(through.gripper_T_object)
    state = start_trial(bar_scene, through)
    assert check.colliding == (state.outcome == "collision")


def test_contacts_during_a_trial(bar_scene):
    from graspstudio.core.sim.trial import step_trial

    state = start_trial(bar_scene, bar_candidate([0.0, 0.0, -0.015]))
    points, depth = object_contacts(bar_scene, state.data)
    assert len(points) == 0 and len(depth) == 0
    while state.record_start_tick is None:
        step_trial(state)
    points, depth = object_contacts(bar_scene, state.data)
    assert len(points) >= 2 and points.shape[1] == 3
