"""Centering split in two: the lateral offset and the depth of the centre of mass in each grasp's frame.

The paper's figure (docs/design.md §10) is the distance from the centre of mass to the closing line (through
the TCP along g_ref +x): `Centering` in core/geometry/similarity.py. That distance mixes two things a reader
wants apart, √(lateral² + depth²) with the centre of mass in g_ref:

- **lateral offset** |y|: across the finger width, off the middle of the pads (a grasp near the part's end);
- **depth** −z: along the approach, how far behind the fingertips (towards the palm) the centre of mass lies.
  A deep grasp of a long part has a large depth with no lateral offset at all; on the bundled bar the
  depth is most of the figure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspstudio.core.geometry.similarity import GraspPoses, _rotate


@dataclass(frozen=True, eq=False)
class CenteringParts:
    """Per grasp: the centre of mass's lateral offset (m, ≥ 0) and depth behind the TCP (m, signed)."""

    lateral_m: np.ndarray
    depth_m: np.ndarray

    def stats(self) -> dict[str, float | None]:
        """Mean and median of each part, in mm (None when there are no grasps)."""
        out: dict[str, float | None] = {}
        for name, values in (("lateral", self.lateral_m), ("depth", self.depth_m)):
            mm = np.asarray(values, dtype=float) * 1000.0
            out[f"{name}_mean_mm"] = float(mm.mean()) if len(mm) else None
            out[f"{name}_median_mm"] = float(np.median(mm)) if len(mm) else None
        return out


def centering_parts(grasps: GraspPoses, com_m: np.ndarray) -> CenteringParts:
    """The centre of mass in each grasp's g_ref: |y| (lateral) and −z (depth behind the fingertips)."""
    if len(grasps) == 0:
        return CenteringParts(np.zeros(0), np.zeros(0))
    offset = np.asarray(com_m, dtype=float).reshape(1, 3) - grasps.positions
    across = _rotate(grasps.quats, np.array([0.0, 1.0, 0.0]))
    lateral = np.abs(np.sum(offset * across, axis=1))
    depth = -np.sum(offset * grasps.approach_axes, axis=1)
    return CenteringParts(lateral, depth)


__all__ = ["CenteringParts", "centering_parts"]
