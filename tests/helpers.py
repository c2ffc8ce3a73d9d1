"""Helpers shared by the tests (plain functions and constants; the pytest fixtures stay in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle
from graspstudio.core.vocabulary import Mode

REPO = Path(__file__).resolve().parents[1]
OBJECTS = REPO / "assets" / "objects"


def bundled(name: str) -> Path:
    """Path of a bundled object."""
    return OBJECTS / f"{name}.stl"


def bar_candidate(pos, yaw_deg: float = 0.0, *, id: int = 0, mode: str = Mode.OUTER) -> Candidate:
    """The bundled bar (long axis object x) turned so that its 20 mm width lies along the closing axis,
    then turned `yaw_deg` more about the approach axis, its centre at `pos` in g_ref."""
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(90.0 + yaw_deg))
    return Candidate(id=id, mode=mode, gripper_T_object=Pose.from_arrays(pos, quat))


UNSETTLED_DISCOVERY = Candidate(
    id=22,
    mode=Mode.OUTER,
    gripper_T_object=Pose.from_arrays(
        [-0.0001964036281291142, -0.014098898083084782, -0.02594705952026482],
        [0.591018455405059, 0.39747315856039184, 0.38819735363680447, 0.5848205607056113],
    ),
)
"""A bar candidate (the sampler's, seed 3, id 22) that the default protocol first finds a discovery (it
turns ~6.5° and settles) whose settled pose, re-run, is still moving at the end of the hold: labelled bad."""
