"""Label agreement: another dataset's success labels against graspstudio's outcomes on the same grasps.

The workflow: `graspstudio validate OBJECT --candidates THEIRS.h5` re-labels a public dataset's grasps (the
candidates keep the file's ids), then `graspstudio compare RUN THEIRS.h5` pairs each labelled file entry
with the run's candidate of the same id whose pose is the same (to 1 µm and 1 µrad), and counts the
2 x 2 table: theirs held / not held against ours held (good or discovery: the object stayed in the gripper,
what ACRONYM's object_in_gripper means) / not held, with the agreement and Cohen's kappa, and our outcomes
split by their label.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.evaluation.sources import Source
from graspstudio.core.interop.readers import read_grasp_source
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import GRASP_OUTCOMES, OUTCOMES

POSE_TOLERANCE_M = 1e-6
POSE_TOLERANCE_RAD = 1e-6


@dataclass
class Agreement:
    """The 2 x 2 table of one labelled file against one run."""

    ours: str
    theirs: str
    both_held: int = 0
    ours_only: int = 0
    """We hold it, their label says it fails."""
    theirs_only: int = 0
    neither: int = 0
    unmatched: int = 0
    """Labelled entries with no candidate of the same id and pose in the run."""
    unlabelled: int = 0
    by_outcome: dict[str, list[int]] = field(default_factory=dict)
    """Our outcome -> [their held, their not held]."""

    @property
    def matched(self) -> int:
        """Entries compared."""
        return self.both_held + self.ours_only + self.theirs_only + self.neither

    @property
    def agreement(self) -> float | None:
        """Fraction of the matched entries where the labels agree."""
        return (self.both_held + self.neither) / self.matched if self.matched else None

    @property
    def kappa(self) -> float | None:
        """Cohen's kappa (agreement beyond chance); None when undefined."""
        n = self.matched
        if not n:
            return None
        observed = (self.both_held + self.neither) / n
        ours_yes = (self.both_held + self.ours_only) / n
        theirs_yes = (self.both_held + self.theirs_only) / n
        chance = ours_yes * theirs_yes + (1 - ours_yes) * (1 - theirs_yes)
        return None if chance >= 1.0 else (observed - chance) / (1.0 - chance)

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "ours": self.ours,
            "theirs": self.theirs,
            "matched": self.matched,
            "both_held": self.both_held,
            "ours_only": self.ours_only,
            "theirs_only": self.theirs_only,
            "neither": self.neither,
            "unmatched": self.unmatched,
            "unlabelled": self.unlabelled,
            "agreement": self.agreement,
            "kappa": self.kappa,
            "by_outcome": self.by_outcome,
        }


def _same_pose(a: Pose, b: Pose) -> bool:
    delta = np.linalg.inv(a.matrix) @ b.matrix
    angle = float(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(delta[:3, 3])) <= POSE_TOLERANCE_M and angle <= POSE_TOLERANCE_RAD


def label_agreement(run: Source, labelled: Path, *, name: str, base_to_tcp: Pose | str | None = None) -> Agreement:
    """Their labels (a grasp file with per-entry success labels) against the run's outcomes."""
    imported = read_grasp_source(labelled, base_to_tcp=base_to_tcp)
    records = {int(r["id"]): r for r in run.records if "id" in r}
    out = Agreement(ours=run.name, theirs=name)
    for candidate, label in zip(imported.candidates, imported.succeeded, strict=True):
        if label is None:
            out.unlabelled += 1
            continue
        record = records.get(candidate.id)
        pose = record.get("gripper_T_object") if record else None
        if not isinstance(pose, dict) or not _same_pose(
            Pose.from_arrays(pose["pos"], pose["quat"]), candidate.gripper_T_object
        ):
            out.unmatched += 1
            continue
        outcome = str(record.get("outcome"))
        ours = outcome in GRASP_OUTCOMES
        if ours and label:
            out.both_held += 1
        elif ours:
            out.ours_only += 1
        elif label:
            out.theirs_only += 1
        else:
            out.neither += 1
        row = out.by_outcome.setdefault(outcome, [0, 0])
        row[0 if label else 1] += 1
    out.by_outcome = {
        o: out.by_outcome[o] for o in [*OUTCOMES, *sorted(set(out.by_outcome) - set(OUTCOMES))] if o in out.by_outcome
    }
    return out


def label_agreements(sources: Sequence[Source], *, base_to_tcp: Pose | str | None = None) -> list[Agreement]:
    """Every (run folder, labelled grasp file) pair among the sources whose ids and poses meet."""
    runs = [s for s in sources if s.kind == "run" and s.records]
    files = [s for s in sources if s.kind != "run" and any(k in s.labels for k in ("passed", "failed"))]
    pairs = [label_agreement(run, f.path, name=f.name, base_to_tcp=base_to_tcp) for run in runs for f in files]
    return [a for a in pairs if a.matched]


def agreement_lines(agreements: Sequence[Agreement]) -> list[str]:
    """The agreement section of a comparison report (Markdown)."""
    lines: list[str] = []
    for a in agreements:
        pct = "-" if a.agreement is None else f"{100 * a.agreement:.1f} %"
        kappa = "-" if a.kappa is None else f"{a.kappa:.3f}"
        lines += [
            f"### {a.theirs}'s labels vs {a.ours}",
            "",
            f"{a.matched} grasps matched by id and pose ({a.unmatched} unmatched, {a.unlabelled} unlabelled): "
            f"agreement {pct}, Cohen's kappa {kappa}. Held = the object stayed in the gripper "
            "(ours: good or discovery).",
            "",
            f"| | {a.theirs}: held | {a.theirs}: not held |",
            "|---|---|---|",
            f"| {a.ours}: held | {a.both_held} | {a.ours_only} |",
            f"| {a.ours}: not held | {a.theirs_only} | {a.neither} |",
            "",
            f"| our outcome | {a.theirs}: held | {a.theirs}: not held |",
            "|---|---|---|",
            *(f"| {o} | {held} | {failed} |" for o, (held, failed) in a.by_outcome.items()),
            "",
        ]
    return lines


__all__ = ["Agreement", "agreement_lines", "label_agreement", "label_agreements"]
