"""The trial scene: compiled once, object placed from gripper_T_object, exported as MJCF."""

from __future__ import annotations

import mujoco
import numpy as np
from helpers import bar_candidate

from graspstudio.core.grippers.base import WORLD_T_GRIPPER_REST
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.export import export_scene_xml
from graspstudio.core.sim.scene import OBJECT_BODY
from graspstudio.core.sim.state import max_penetration_m
from graspstudio.core.sim.trial import start_trial, step_trial
from graspstudio.core.transforms import Pose, transform_points


def test_object_is_placed_at_world_T_gripper_times_gripper_T_object(bar_scene):
    data = bar_scene.new_data()
    gripper_T_object = Pose.from_arrays([0.01, -0.02, -0.015], [0.9, 0.1, -0.2, 0.3])
    bar_scene.place_object(data, gripper_T_object, closed=False)
    expected = (WORLD_T_GRIPPER_REST @ gripper_T_object).matrix
    assert np.allclose(data.xpos[bar_scene.object_body], expected[:3, 3])
    assert np.allclose(data.xmat[bar_scene.object_body].reshape(3, 3), expected[:3, :3])
    assert np.allclose(bar_scene.gripper_T_object(data).matrix, gripper_T_object.matrix, atol=1e-9)


def test_collision_parts_sit_where_the_mesh_is(bar_scene, bar_object):
    # MuJoCo recentres mesh geoms; the geoms must still cover the mesh's own bounds in the body frame.
    data = bar_scene.new_data()
    bar_scene.place_object(data, WORLD_T_GRIPPER_REST.inverse(), closed=False)  # object frame = world
    corners = []
    for geom in np.flatnonzero(bar_scene.geom_is_object & (bar_scene.model.geom_contype > 0)):
        mesh = bar_scene.model.geom_dataid[geom]
        start, count = bar_scene.model.mesh_vertadr[mesh], bar_scene.model.mesh_vertnum[mesh]
        local = bar_scene.model.mesh_vert[start : start + count]
        world_T_geom = np.eye(4)
        world_T_geom[:3, :3] = data.geom_xmat[geom].reshape(3, 3)
        world_T_geom[:3, 3] = data.geom_xpos[geom]
        corners.append(transform_points(world_T_geom, local))
    points = np.concatenate(corners)
    assert np.allclose(points.min(axis=0), bar_object.mesh.bounds[0], atol=1e-6)
    assert np.allclose(points.max(axis=0), bar_object.mesh.bounds[1], atol=1e-6)


def test_object_mass_and_inertia_come_from_the_mesh(bar_scene, bar_object):
    body = bar_scene.model.body(OBJECT_BODY)
    assert np.isclose(body.mass[0], bar_object.mass_kg)
    assert np.allclose(sorted(body.inertia), sorted(np.linalg.eigvalsh(bar_object.inertia_kg_m2)), rtol=1e-6)


def test_gripper_collides_only_with_the_object(bar_scene):
    data = bar_scene.new_data()
    bar_scene.place_object(data, bar_candidate([0.0, 0.0, -0.015]).gripper_T_object, closed=True)
    # Closed fingers touch each other and the palm, but those pairs are filtered out.
    geoms = data.contact.geom[: data.ncon]
    assert all(bar_scene.geom_is_object[a] != bar_scene.geom_is_object[b] for a, b in geoms)


def test_one_model_serves_every_candidate(bar_scene):
    model_before = bar_scene.model
    data = bar_scene.new_data()
    for x in (0.0, 0.002, -0.002):
        bar_scene.place_object(data, bar_candidate([x, 0.0, -0.015]).gripper_T_object, closed=False)
    assert bar_scene.model is model_before


def test_exported_scene_loads_in_mujoco(bar_scene, tmp_path):
    path = export_scene_xml(bar_scene, tmp_path / "scene.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nbody == bar_scene.model.nbody and model.ngeom == bar_scene.model.ngeom
    assert np.isclose(model.body(OBJECT_BODY).mass[0], bar_scene.model.body(OBJECT_BODY).mass[0])


def test_the_object_sensors_read_what_the_kinematics_and_the_contact_list_give(ring_scene):
    # The trial reads the object's pose in g_ref and its deepest contact from sensors MuJoCo computes in
    # each step; they must be the figures of the kinematics and the contact list after every tick.
    config = ring_scene.config.sampler
    candidate = sample_candidates(ring_scene.object, ring_scene.gripper.finger_geometry, config).candidates[0]
    state = start_trial(ring_scene, candidate)
    adr = ring_scene.object_pose_adr
    contact_ticks = 0
    while not state.done:
        step_trial(state)
        onset = state.record_start_tick == state.tick - 1  # its kinematics are refreshed after the step
        com, quat = np.empty(3), np.empty(4)
        ring_scene.object_in_gripper(state.data, com, quat)
        sensors = state.data.sensordata
        if not onset:
            assert np.array_equal(sensors[adr : adr + 3], com)
            assert np.array_equal(sensors[adr + 3 : adr + 7], quat)
        contacts = state.data.contact
        is_object = ring_scene.geom_is_object
        listed = [
            -d for (g1, g2), d in zip(contacts.geom, contacts.dist, strict=True) if is_object[g1] != is_object[g2]
        ]
        assert max_penetration_m(ring_scene, state.data) == max([0.0, *listed])
        contact_ticks += state.data.ncon > 0
    assert contact_ticks > 10
