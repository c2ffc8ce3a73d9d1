"""The candidates panel against the authored ground truth: similarity S (core's) of every candidate to
its nearest authored grasp, which the markers can be coloured by and the details state, and the run's
held grasps compared with the ground truth as coverage and precision (the counts line shows them).

`GroundTruthSimilarity` is a part of `CandidatesPanel` (panels/candidates.py)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from graspstudio.core.geometry.similarity import GraspPoses, SetSimilarity, best_similarity, compare_sets
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Outcome
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import CandidateSet, category_code


class GroundTruthSimilarity:
    """Keeps `set.similarity` and `truth_comparison` in step with the ground truth `truth`."""

    context: StudioContext
    set: CandidateSet
    truth: GraspPoses
    truth_comparison: SetSimilarity | None
    refresh: Callable[[], None]
    """CandidateMarkers.refresh."""

    def set_ground_truth(self, object_T_gripper: list[Pose]) -> None:
        """The authored ground truth changed: similarity S of every candidate, coverage and precision."""
        with self.context.lock:
            self.truth = GraspPoses.from_poses(object_T_gripper)
            self._compare_truth()
            self.refresh()

    def _compare_truth(self) -> None:
        """S per candidate (core's similarity) and the run's held grasps against the ground truth."""
        if len(self.truth) == 0 or len(self.set) == 0:
            self.set.similarity[:] = np.nan
            self.truth_comparison = None
            return
        self.set.similarity[:] = best_similarity(self.truth, self.set.grasp_poses())
        grasp_codes = [category_code(o) for o in Outcome if o.is_grasp]  # what the run's grasps.xml holds
        held = np.flatnonzero(np.isin(self.set.codes, grasp_codes))
        self.truth_comparison = compare_sets(self.truth, self.set.grasp_poses(held))
