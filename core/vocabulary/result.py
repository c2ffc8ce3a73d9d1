"""A trial's result: what the trial decided about one candidate, and its candidates.jsonl form."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary.terms import DISTURB_DIRECTIONS, GRASP_OUTCOMES
from graspstudio.core.vocabulary.verdict import Verdict


@dataclass(frozen=True)
class TrialResult:
    """Everything a trial decided about one candidate."""

    candidate_id: int
    mode: str
    outcome: str
    reason: str
    score: float = 0.0
    translation_score: float = 0.0
    rotation_score: float = 0.0
    score_second_half: float = 0.0
    speed_m_s: float | None = None
    angular_speed_rad_s: float | None = None
    settled_gripper_T_object: Pose | None = None
    contact_time_s: float | None = None
    end_time_s: float = 0.0
    lift_m: float = 0.0
    """Rise of the object in the world frame from placement to the end of the trial."""
    max_drift_m: float = 0.0
    steps: int = 0
    wall_time_s: float = field(default=0.0, compare=False)
    """Seconds the stepping function took: a figure of the machine, not of the trial (not compared)."""
    disturbance_passed: bool | None = None
    """Disturbance test: True when no push moved the object more than fall_distance_m; None = not run."""
    disturbance_failed: tuple[str, ...] | None = None
    """The push directions (DISTURB_DIRECTIONS) that failed, e.g. ("+x", "-z")."""
    disturbance_drift_m: tuple[float, ...] | None = None
    """Largest centre-of-mass displacement in the gripper during each push, in DISTURB_DIRECTIONS order."""
    disturbance_rotation_rad: tuple[float, ...] | None = None
    """Ramped pushes: the largest rotation in the gripper during each push, in DISTURB_DIRECTIONS order."""
    load_margin_g: float | None = None
    """Ramped pushes: the smallest load (g) at which a push broke the drift or rotation bound (the ramp's cap
    when none did); None where no ramped pushes ran."""
    load_margin_by_direction_g: tuple[float, ...] | None = None
    """Ramped pushes: each direction's load margin (g), in DISTURB_DIRECTIONS order."""
    max_penetration_m: float | None = None
    """Deepest gripper/object penetration at any tick of the trial (None: results from before it was tracked)."""
    verdict: Verdict | None = None
    """`default` protocol: the rule that decided the outcome, its value and bound (core/sim/rules.py)."""
    rotation_rad: float | None = None
    """`default` protocol: total rotation of the object in the gripper, two-finger contact -> end of hold."""
    slip_m: float | None = None
    """`default` protocol: centre-of-mass displacement in the gripper over the same span."""
    pad_margin_m: float | None = None
    """`default` protocol: the smaller pad engagement margin at the end of the hold (contact.py)."""
    revalidation_outcome: str | None = None
    """`default` protocol, discoveries: the outcome of the settled pose re-run as a candidate."""

    @property
    def is_grasp(self) -> bool:
        """True for the outcomes that make grasps.xml (GRASP_OUTCOMES: good and discovery)."""
        return self.outcome in GRASP_OUTCOMES

    def to_dict(self) -> dict[str, Any]:
        """JSON form for candidates.jsonl (floats rounded only where it hides nothing)."""
        out: dict[str, Any] = {
            "id": self.candidate_id,
            "mode": self.mode,
            "outcome": self.outcome,
            "reason": self.reason,
            "score": self.score,
            "translation_score": self.translation_score,
            "rotation_score": self.rotation_score,
            "score_second_half": self.score_second_half,
            "speed_m_s": self.speed_m_s,
            "angular_speed_rad_s": self.angular_speed_rad_s,
            "contact_time_s": self.contact_time_s,
            "end_time_s": self.end_time_s,
            "lift_m": self.lift_m,
            "max_drift_m": self.max_drift_m,
            "steps": self.steps,
            "wall_time_s": self.wall_time_s,
        }
        if self.settled_gripper_T_object is not None:
            out["settled_gripper_T_object"] = self.settled_gripper_T_object.to_dict()
        if self.max_penetration_m is not None:
            out["max_penetration_m"] = self.max_penetration_m
        for name in ("rotation_rad", "slip_m", "pad_margin_m"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value if math.isfinite(value) else None
        if self.verdict is not None:
            out["verdict"] = self.verdict.to_dict()
        if self.revalidation_outcome is not None:
            out["revalidation_outcome"] = self.revalidation_outcome
        if self.disturbance_passed is not None:  # only when the test ran: plain results stay as they were
            out["disturbance_passed"] = self.disturbance_passed
            out["disturbance_failed"] = list(self.disturbance_failed or ())
            # null for a push that blew up numerically (JSON has no inf)
            for name in ("disturbance_drift_m", "disturbance_rotation_rad", "load_margin_by_direction_g"):
                values = getattr(self, name)
                if values is not None:
                    out[name] = _by_direction(values)
            if self.load_margin_g is not None:
                out["load_margin_g"] = self.load_margin_g
        return out

    @staticmethod
    def from_dict(record: dict[str, Any]) -> TrialResult:
        """Inverse of `to_dict` (for resumed runs and loaded run folders)."""
        settled = record.get("settled_gripper_T_object")
        fields = {k: record[k] for k in _RESULT_FIELDS if k in record}
        if record.get("pad_margin_m", 0.0) is None:  # a non-box pad (not judged) is stored as null
            fields["pad_margin_m"] = math.inf
        if record.get("verdict") is not None:
            fields["verdict"] = Verdict.from_dict(record["verdict"])
        if record.get("revalidation_outcome") is not None:
            fields["revalidation_outcome"] = str(record["revalidation_outcome"])
        if record.get("disturbance_passed") is not None:
            fields["disturbance_passed"] = bool(record["disturbance_passed"])
            fields["disturbance_failed"] = tuple(str(d) for d in record.get("disturbance_failed") or ())
            for name in ("disturbance_drift_m", "disturbance_rotation_rad", "load_margin_by_direction_g"):
                values = record.get(name)
                if isinstance(values, dict):
                    fields[name] = tuple(
                        math.inf if values.get(d) is None else float(values[d]) for d in DISTURB_DIRECTIONS
                    )
            if record.get("load_margin_g") is not None:
                fields["load_margin_g"] = float(record["load_margin_g"])
        return TrialResult(
            candidate_id=int(record["id"]),
            mode=record["mode"],
            outcome=record["outcome"],
            reason=record.get("reason", ""),
            # Exactly as written (no re-normalisation), so a resumed run equals an uninterrupted one.
            settled_gripper_T_object=None
            if settled is None
            else Pose(tuple(map(float, settled["pos"])), tuple(map(float, settled["quat"]))),
            **fields,
        )


_RESULT_FIELDS = (
    "score",
    "translation_score",
    "rotation_score",
    "score_second_half",
    "speed_m_s",
    "angular_speed_rad_s",
    "contact_time_s",
    "end_time_s",
    "lift_m",
    "max_drift_m",
    "steps",
    "wall_time_s",
    "max_penetration_m",
    "rotation_rad",
    "slip_m",
    "pad_margin_m",
)


def _by_direction(values: tuple[float, ...]) -> dict[str, float | None]:
    """Per-push figures keyed by direction (null for inf: JSON has none)."""
    return {d: (v if math.isfinite(v) else None) for d, v in zip(DISTURB_DIRECTIONS, values, strict=True)}
