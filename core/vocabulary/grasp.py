"""A stored grasp and a grasp set: the contents of a grasps.xml (the file itself is core/formats/grasp_file.py)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary.terms import GRASP_KINDS, MODES

GRASP_ATTRIBUTES = ("id", "kind", "mode", "score", "score_second_half", "candidate_id", "opening_m")
"""A grasp's own attributes in grasps.xml (an extra attribute may not take one of these names)."""
AUTHORED_COLLIDING = "colliding"
"""The extra attribute ("true") of a manual grasp authored where the gripper collides with the object as a trial
starts: untrustworthy until tested."""
_XML_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")  # an attribute name without a namespace prefix


@dataclass(frozen=True)
class Grasp:
    """One stored grasp; `gripper_T_object` is what a robot commands (for a discovered grasp, the settled pose)."""

    id: int
    kind: str
    mode: str
    gripper_T_object: Pose
    score: float | None = None
    score_second_half: float | None = None
    candidate_id: int | None = None
    opening_m: float | None = None
    settled_gripper_T_object: Pose | None = None
    """The achieved pose: the object in g_ref after settling (for a discovered grasp, equal to gripper_T_object)."""
    commanded_gripper_T_object: Pose | None = None
    """The commanded pose: the candidate pose the trial started from."""
    extra: dict[str, str] = field(default_factory=dict)
    """Additional attributes (e.g. robustness), written as XML attributes and read back as strings."""

    def __post_init__(self) -> None:
        if self.kind not in GRASP_KINDS:
            raise ValueError(f"grasp {self.id}: kind must be one of {GRASP_KINDS}, got {self.kind!r}")
        if self.mode not in MODES:
            raise ValueError(f"grasp {self.id}: mode must be one of {MODES}, got {self.mode!r}")
        for key, value in self.extra.items():
            if key in GRASP_ATTRIBUTES or not isinstance(key, str) or not _XML_NAME.match(key):
                raise ValueError(f"grasp {self.id}: {key!r} cannot be an extra attribute name")
            if not isinstance(value, str):
                raise ValueError(f"grasp {self.id}: extra attribute {key!r} must be a string, got {value!r}")

    @property
    def authored_colliding(self) -> bool:
        """A manual grasp authored in collision (its `colliding` extra attribute)."""
        return self.extra.get(AUTHORED_COLLIDING) == "true"

    @property
    def object_T_gripper(self) -> Pose:
        """The gripper (g_ref) pose in object coordinates."""
        return self.gripper_T_object.inverse()


@dataclass(frozen=True)
class GraspSet:
    """The contents of one grasps.xml: an object, a gripper, its grasps and how they were made."""

    object_file: str
    object_sha256: str
    gripper: str
    grasps: tuple[Grasp, ...] = ()
    config: dict[str, dict[str, Any]] = field(default_factory=dict)
    """The full config, sections -> key -> value (Config.to_dict())."""
    software: dict[str, str] = field(default_factory=dict)
    """Package name -> version (see software_versions())."""
    units: str = "m"
    frame: str = "g_ref"
    quaternion_order: str = "wxyz"
    created: str = ""
    """ISO 8601 time the set was made (see now_iso()), or empty."""
    protocol: str | None = None
    """The trial protocol that labelled the grasps (trial.protocol); None for files from before presets."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "grasps", tuple(self.grasps))


RANKINGS: tuple[str, ...] = ("margin", "robustness", "score", "id")
"""What grasps can be ranked by: the load margin, the robustness, the trial score (best first), or the id."""


def grasp_figure(grasp: Grasp, name: str) -> float | None:
    """A grasp's robustness or load margin (`name`: "robustness", "load_margin_g") from its attributes, or None."""
    text = grasp.extra.get(name)
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def select_grasps(
    grasps: tuple[Grasp, ...] | list[Grasp],
    *,
    min_load_margin_g: float | None = None,
    min_robustness: float | None = None,
    rank_by: str = "id",
) -> list[Grasp]:
    """The grasps with at least the load margin and the robustness asked for (a grasp without the figure is
    left out when it is asked for), ranked by `rank_by` (RANKINGS; best first, ties by id)."""
    if rank_by not in RANKINGS:
        raise ValueError(f"rank_by must be one of {', '.join(RANKINGS)}, got {rank_by!r}")
    kept = []
    for grasp in grasps:
        margin, robustness = grasp_figure(grasp, "load_margin_g"), grasp_figure(grasp, "robustness")
        if min_load_margin_g is not None and (margin is None or margin < min_load_margin_g):
            continue
        if min_robustness is not None and (robustness is None or robustness < min_robustness):
            continue
        kept.append(grasp)
    if rank_by == "id":
        return sorted(kept, key=lambda g: g.id)
    figure = {
        "margin": lambda g: grasp_figure(g, "load_margin_g"),
        "robustness": lambda g: grasp_figure(g, "robustness"),
    }
    value = figure.get(rank_by, lambda g: g.score)
    return sorted(kept, key=lambda g: (-(value(g) if value(g) is not None else -float("inf")), g.id))
