"""The reference cloud (core/sampling/cloud.py): which faces of an open mesh count both ways."""

from __future__ import annotations

import numpy as np
import trimesh

from graspstudio.core.sampling.cloud import open_component_faces


def test_a_watertight_mesh_has_no_two_sided_faces():
    assert open_component_faces(trimesh.creation.box(extents=[0.02, 0.03, 0.04])) is None


def test_only_the_open_component_of_a_mesh_is_two_sided():
    closed = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    lidless = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    lidless.apply_translation([0.05, 0.0, 0.0])
    lidless.update_faces(lidless.face_normals[:, 2] < 0.5)  # the top face gone: an open box
    mesh = trimesh.util.concatenate([closed, lidless])
    two_sided = open_component_faces(mesh)
    assert two_sided is not None
    assert not two_sided[: len(closed.faces)].any()
    assert two_sided[len(closed.faces) :].all()
    assert np.count_nonzero(two_sided) == len(lidless.faces) == 10
