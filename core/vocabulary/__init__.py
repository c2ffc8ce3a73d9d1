"""The shared vocabulary: the terms (outcomes, modes, protocols, phases, push directions) and the nouns every
layer passes around (Candidate, TrialResult, Verdict, Grasp, GraspSet).

The bottom layer with `config`, `transforms`, `checks` and `errors`: it imports nothing else of graspstudio,
and everything may import it. Files that carry these nouns are written and read in `core.formats`.
"""

from __future__ import annotations

from graspstudio.core.vocabulary.candidate import CANDIDATE_FIELDS, Candidate, Fail, parse_pose, unit_quat
from graspstudio.core.vocabulary.grasp import (
    AUTHORED_COLLIDING,
    GRASP_ATTRIBUTES,
    RANKINGS,
    Grasp,
    GraspSet,
    grasp_figure,
    select_grasps,
)
from graspstudio.core.vocabulary.result import TrialResult
from graspstudio.core.vocabulary.terms import (
    DISTURB_AXES,
    DISTURB_DIRECTIONS,
    GRASP_KINDS,
    GRASP_OUTCOMES,
    MODES,
    OUTCOMES,
    PROTOCOLS,
    SAMPLING_MODES,
    SCORED_OUTCOMES,
    GraspKind,
    Mode,
    Outcome,
    Phase,
    Protocol,
    SamplingMode,
)
from graspstudio.core.vocabulary.verdict import Verdict

__all__ = [
    "CANDIDATE_FIELDS",
    "DISTURB_AXES",
    "DISTURB_DIRECTIONS",
    "AUTHORED_COLLIDING",
    "GRASP_ATTRIBUTES",
    "GRASP_KINDS",
    "GRASP_OUTCOMES",
    "MODES",
    "OUTCOMES",
    "PROTOCOLS",
    "RANKINGS",
    "SAMPLING_MODES",
    "SCORED_OUTCOMES",
    "Candidate",
    "Fail",
    "Grasp",
    "GraspKind",
    "GraspSet",
    "Mode",
    "Outcome",
    "Phase",
    "Protocol",
    "SamplingMode",
    "TrialResult",
    "Verdict",
    "grasp_figure",
    "parse_pose",
    "select_grasps",
    "unit_quat",
]
