"""The hand-authored ground truth: a list of manual grasps with add, delete and undo, saved as a
grasps.xml (kind `manual`) in the run folder through core's grasp file writer and reader."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from graspstudio.core.config import Config
from graspstudio.core.formats.grasp_file import read_grasps, write_grasps
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.run.summary import grasp_set
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import AUTHORED_COLLIDING, Grasp, Mode

DEFAULT_FILE = "ground_truth.xml"
MANUAL = "manual"
"""The grasp file kind of authored grasps, and the `Candidate.source` of an authored grasp under test."""
MAX_UNDO = 100


@dataclass(eq=False)
class GroundTruth:
    """Authored grasps; every change can be undone (add, delete, load, clear)."""

    grasps: list[Grasp] = field(default_factory=list)
    _history: list[list[Grasp]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.grasps)

    def _remember(self) -> None:
        self._history.append(list(self.grasps))
        del self._history[:-MAX_UNDO]

    @property
    def can_undo(self) -> bool:
        """Whether there is a change to undo."""
        return bool(self._history)

    def add(
        self,
        gripper_T_object: Pose,
        *,
        mode: str = Mode.OUTER,
        opening_m: float | None = None,
        score: float | None = None,
        colliding: bool = False,
        note: str = "",
    ) -> Grasp:
        """Append a manual grasp (the object pose in g_ref, as every grasp file stores it); `colliding`: it
        was authored where the gripper collides with the object as a trial starts."""
        self._remember()
        extra = {"note": note} if note else {}
        if colliding:
            extra[AUTHORED_COLLIDING] = "true"
        grasp = Grasp(
            id=len(self.grasps),
            kind=MANUAL,
            mode=mode,
            gripper_T_object=gripper_T_object,
            score=score,
            opening_m=opening_m,
            extra=extra,
        )
        self.grasps.append(grasp)
        return grasp

    def delete(self, index: int) -> Grasp:
        """Remove the grasp at `index` (IndexError when there is none)."""
        if not 0 <= index < len(self.grasps):
            raise IndexError(f"no authored grasp at index {index} (there are {len(self.grasps)})")
        self._remember()
        return self.grasps.pop(index)

    def clear(self) -> None:
        """Remove every grasp."""
        if self.grasps:
            self._remember()
            self.grasps = []

    def undo(self) -> bool:
        """Revert the last change; False when there is nothing to undo."""
        if not self._history:
            return False
        self.grasps = self._history.pop()
        return True

    def renumbered(self) -> list[Grasp]:
        """The grasps with ids 0..n-1 and kind manual (what a saved file holds)."""
        return [replace(g, id=i, kind=MANUAL) for i, g in enumerate(self.grasps)]

    def save(self, path: Path, *, prepared: PreparedObject, gripper_name: str, config: Config) -> Path:
        """Write the grasps as grasps.xml (kind manual) at `path`, atomically."""
        write_grasps(
            path, grasp_set(prepared=prepared, gripper_name=gripper_name, config=config, grasps=self.renumbered())
        )
        return path

    def load(self, path: Path, *, undoable: bool = True) -> int:
        """Replace the list with the grasps of a grasp file; returns how many were read."""
        grasp_set = read_grasps(path)
        if undoable:
            self._remember()
        self.grasps = list(grasp_set.grasps)
        return len(self.grasps)
