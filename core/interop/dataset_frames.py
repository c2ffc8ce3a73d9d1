"""The gripper frames of public grasp datasets, and their pose in graspstudio's g_ref (`gref_T_frame`).

- ACRONYM (and Contact-GraspNet, which trains on it) stores Franka hand poses: origin at the hand's
  flange (Menagerie's body `hand`), +z approach, the fingers closing along ±x. Menagerie's `hand` frame
  moves the fingers along ±y, so the ACRONYM frame is the `hand` frame turned +90° about z:
  gref_T_acronym = inv(hand_T_gref) · Rz(+90°), with hand_T_gref from the calibration of the genuine
  hand (about Rz(−90°)·T(0, 0, 0.1114): a 180° turn about the approach and 111.4 mm back along it).
- GraspGen stores the pose of the gripper's base link: for an MJCF/URDF gripper graspstudio's
  `base_body` (gref_T_base = inv(base_T_gref) from the calibration); for a gripper without one
  (parallel_jaw), g_ref itself.
- Otherwise the poses are g_ref's (gref_T_frame = identity), and the file says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FRANKA_GRIPPERS = ("panda_hand",)
"""graspstudio grippers whose ACRONYM export uses ACRONYM's Franka frame."""
_RZ_90 = np.array([[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class DatasetFrame:
    """A gripper frame poses are written about: its name and its pose in g_ref."""

    name: str
    gref_T_frame: np.ndarray

    def object_T_frame(self, object_T_gref: np.ndarray) -> np.ndarray:
        """(N, 4, 4) poses of this frame in the object frame, from g_ref poses."""
        return object_T_gref @ self.gref_T_frame

    def object_T_gref(self, object_T_frame: np.ndarray) -> np.ndarray:
        """(N, 4, 4) g_ref poses in the object frame, from poses of this frame."""
        return object_T_frame @ np.linalg.inv(self.gref_T_frame)


G_REF = DatasetFrame("g_ref", np.eye(4))


def _base_T_gref(gripper_name: str) -> tuple[str, np.ndarray] | None:
    """(base body, base_T_gref) of an MJCF/URDF gripper, None for one without a calibrated base."""
    from graspstudio.core.grippers import load_gripper  # lazy: formats need a gripper only for these frames

    gripper = load_gripper(gripper_name)
    calibration = getattr(gripper, "calibration", None)
    if calibration is None:
        return None
    return gripper.description.base_body, np.array(calibration.base_T_gref, dtype=float)


def acronym_frame(gripper_name: str) -> DatasetFrame:
    """ACRONYM's Franka frame for the Panda hand, g_ref for every other gripper."""
    if gripper_name not in FRANKA_GRIPPERS:
        return G_REF
    base = _base_T_gref(gripper_name)
    assert base is not None  # the Panda hand is an MJCF gripper
    return DatasetFrame("acronym_franka", np.linalg.inv(base[1]) @ _RZ_90)


def base_frame(gripper_name: str) -> DatasetFrame:
    """The gripper's base link (GraspGen's convention), or g_ref when it has none."""
    base = _base_T_gref(gripper_name)
    if base is None:
        return G_REF
    return DatasetFrame(f"base:{base[0]}", np.linalg.inv(base[1]))


__all__ = ["FRANKA_GRIPPERS", "G_REF", "DatasetFrame", "acronym_frame", "base_frame"]
