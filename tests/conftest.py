"""Shared fixtures: bundled objects, the default gripper, compiled scenes (built once per session)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.config import Config, ObjectConfig
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle

REPO = Path(__file__).resolve().parents[1]
OBJECTS = REPO / "assets" / "objects"


def bundled(name: str) -> Path:
    """Path of a bundled object."""
    return OBJECTS / f"{name}.stl"


@pytest.fixture(scope="session")
def bar_object():
    return prepare_object(bundled("bar"), ObjectConfig())


@pytest.fixture(scope="session")
def ring_object():
    return prepare_object(bundled("ring"), ObjectConfig())


@pytest.fixture(scope="session")
def bar_scene(bar_object):
    return build_scene(bar_object, ParallelJawGripper(), Config())


@pytest.fixture(scope="session")
def ring_scene(ring_object):
    return build_scene(ring_object, ParallelJawGripper(), Config())


def bar_candidate(pos, yaw_deg: float = 0.0, *, id: int = 0, mode: str = "outer") -> Candidate:
    """The bundled bar (long axis object x) turned so that its 20 mm width lies along the closing axis,
    then turned `yaw_deg` more about the approach axis, its centre at `pos` in g_ref."""
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(90.0 + yaw_deg))
    return Candidate(id=id, mode=mode, gripper_T_object=Pose.from_arrays(pos, quat))
