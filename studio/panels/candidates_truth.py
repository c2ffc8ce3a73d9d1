"""The candidates panel against the authored ground truth: similarity S (core's) of every candidate to
its nearest authored grasp, which the markers can be coloured by and the details state, and the run's
held grasps compared with the ground truth as coverage and precision (the counts line shows them).

`GroundTruthSimilarity` is a part of `CandidatesPanel` (panels/candidates.py): it owns the ground truth's
poses and the comparison, and writes S into the panel's candidate set."""

from __future__ import annotations

from typing import Callable

import numpy as np

from graspstudio.core.geometry.similarity import GraspPoses, SetSimilarity, best_similarity, compare_sets
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Outcome
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import CandidateSet, category_code


class GroundTruthSimilarity:
    """Keeps the set's `similarity` and `comparison` in step with the ground truth `poses`.

    `candidate_set()` is the set the panel shows; `refresh()` redraws the panel after a change.
    """

    def __init__(
        self, *, context: StudioContext, candidate_set: Callable[[], CandidateSet], refresh: Callable[[], None]
    ) -> None:
        self.context = context
        self.candidate_set = candidate_set
        self.refresh = refresh
        self.poses = GraspPoses(np.zeros((0, 3)), np.zeros((0, 4)))
        """The authored grasps, object_T_gripper."""
        self.comparison: SetSimilarity | None = None
        """The run's held grasps against the ground truth (None without one, or without candidates)."""

    def set_ground_truth(self, object_T_gripper: list[Pose]) -> None:
        """The authored ground truth changed: similarity S of every candidate, coverage and precision."""
        with self.context.lock:
            self.poses = GraspPoses.from_poses(object_T_gripper)
            self.compare()
            self.refresh()

    def compare(self) -> None:
        """S per candidate (core's similarity) and the run's held grasps against the ground truth."""
        candidate_set = self.candidate_set()
        if len(self.poses) == 0 or len(candidate_set) == 0:
            candidate_set.similarity[:] = np.nan
            self.comparison = None
            return
        candidate_set.similarity[:] = best_similarity(self.poses, candidate_set.grasp_poses())
        grasp_codes = [category_code(o) for o in Outcome if o.is_grasp]  # what the run's grasps.xml holds
        held = np.flatnonzero(np.isin(candidate_set.codes, grasp_codes))
        self.comparison = compare_sets(self.poses, candidate_set.grasp_poses(held))

    def summary(self) -> str | None:
        """Coverage and precision against the ground truth, for the counts line (None: no comparison)."""
        comparison = self.comparison
        if comparison is None:
            return None
        precision = "-" if comparison.precision is None else f"{comparison.precision:.2f}"
        n_system = comparison.matrix.shape[1]
        return (
            f"vs ground truth ({len(self.poses)} grasps, {n_system} good or discovery): "
            f"coverage **{comparison.coverage:.2f}**, precision **{precision}**"
        )
