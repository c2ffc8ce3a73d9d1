"""Authoring panel (manual ground truth): a ghost gripper on a transform gizmo, snap-to-surface by a
server-side ray cast when the object is clicked (TCP on the clicked point, approach along the inward
normal), an opening slider, a live gripper/object collision indicator, "Test in simulation" (the
authored grasp played in real time), and the ground-truth list: add, select, delete, undo, save to and
load from a grasps.xml (kind manual) in the run folder.

This module composes the panel: "Show ghost gripper" and "Test in simulation" are its own; its parts,
each owning its state and controls and given what it needs, are the snap to the surface
(panels/authoring_snap.py), the pose, ghost and numeric fields (panels/authoring_pose.py) and the
ground-truth list (panels/authoring_truth.py)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import viser
from numpy.typing import ArrayLike

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Outcome, TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.panels.authoring_pose import (
    GHOST_COLOURS,
    GHOST_OPACITY,
    GIZMO,
    INDICATOR_COLOURS,
    ROTATIONS,
    GhostPose,
)
from graspstudio.studio.panels.authoring_snap import SurfaceSnap
from graspstudio.studio.panels.authoring_truth import NONE_OPTION, TRUTH, TRUTH_COLOUR, GroundTruthList
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.selection import Selection

MANUAL_CANDIDATE_ID = -1
"""Id of the candidate a "Test in simulation" plays (not one of the set's)."""

__all__ = [
    "GHOST_COLOURS",
    "GHOST_OPACITY",
    "GIZMO",
    "INDICATOR_COLOURS",
    "MANUAL_CANDIDATE_ID",
    "NONE_OPTION",
    "ROTATIONS",
    "TRUTH",
    "TRUTH_COLOUR",
    "AuthoringPanel",
]


class AuthoringPanel:
    """Authoring state: the ghost's pose (object_T_gripper) and opening, the ground-truth list.

    Its parts are `snapping` (the snap to the surface), `ghost` (the pose, the ghost and the numeric
    fields) and `truth` (the ground-truth list).

    `play(candidate)` is the app's: it plays a candidate in the playback panel (for "Test in simulation").
    The app hands the object mesh to `attach_object` (clicks snap; in snap mode drags too, and the
    camera stays put), hears `on_ghost_shown(shown)` (the candidates step aside while authoring) and
    `on_ground_truth(object_T_gripper poses)` after every change to the list. "Copy selected candidate"
    reads `selection`. Any edit of the grasp while a trial is shown calls `leave_trial()` (the app unloads
    it, and the ghost comes back), and clears a test result that no longer applies.
    """

    def __init__(
        self,
        context: StudioContext,
        *,
        play: Callable[[Candidate], TrialPlayer],
        selection: Selection | None = None,
        on_ghost_shown: Callable[[bool], None] = lambda shown: None,
        on_ground_truth: Callable[[list[Pose]], None] = lambda poses: None,
        leave_trial: Callable[[], None] = lambda: None,
    ) -> None:
        self.context = context
        self.play = play
        self.leave_trial = leave_trial
        self.selection = selection or Selection()
        self.on_ghost_shown = on_ghost_shown
        self.test_thread: threading.Thread | None = None
        self.last_test: tuple[Pose, TrialPlayer] | None = None
        self._visible = True
        gui = context.server.gui
        self.show = gui.add_checkbox("Show ghost gripper", False, hint="the ghost gripper and its gizmo")
        self.show.on_update(lambda _: self.set_visible(self._visible))
        # The parts build their controls in the panel's order: the snap's, the pose's, (the test,) the
        # list's; the snap reaches the ghost, built after it, through these lambdas.
        self.snapping = SurfaceSnap(
            context=context,
            pose=lambda: self.ghost.pose,
            set_pose=lambda pose: self.ghost.set_pose(pose),  # noqa: PLW0108 (built below)
            ghost_shown=self._shown,
            on_snap_mode=self._on_snap_mode,
        )
        self.ghost = GhostPose(
            context=context, selection=self.selection, show_ghost=self._show_ghost, on_change=self._on_ghost_change
        )
        self.test_button = gui.add_button("Test in simulation", icon=viser.Icon.FLASK)
        self.test_button.on_click(lambda _: self.test_in_simulation())
        self.test_text = gui.add_markdown("Not tested yet.")
        self.truth = GroundTruthList(
            context=context,
            authored=self.authored_candidate,
            tested_score=self._tested_score,
            colliding=lambda: self.ghost.start_check is not None and self.ghost.start_check.colliding,
            place=self.ghost.place,
            on_ground_truth=on_ground_truth,
        )
        self.on_session()

    # ------------------------------------------------------------------ session and visibility

    def on_session(self) -> None:
        """New scene: a new probe, the ghost rebuilt, the gizmo over the object, the ground truth reloaded."""
        self.last_test = None
        self.ghost.on_session(shown=self._shown())
        self.truth.on_session()
        self.test_text.content = "Not tested yet."

    def _shown(self) -> bool:
        return self._visible and bool(self.show.value)

    def _on_ghost_change(self) -> None:
        """An edit of pose, opening or mode: a finished test of another grasp stops speaking for this one, and a
        trial still shown gives way to the ghost."""
        if self.last_test is not None and self.last_test[1].result is not None and self._tested_score() is None:
            result = self.last_test[1].result
            self.test_text.content = (
                f"Not tested at this grasp: it changed after the last test ({result.outcome}, score "
                f"{result.score:.3f}). Test again before adding it, or it is kept as untested."
            )
        if not self._visible:
            self.leave_trial()

    def _show_ghost(self) -> None:
        self.show.value = True  # runs set_visible

    def set_visible(self, visible: bool) -> None:
        """Show or hide the gizmo and ghost (hidden while a trial plays, or when unticked); in snap mode
        the ghost shows without its gizmo, so that the gizmo cannot catch clicks meant for the object."""
        self._visible = visible
        self.ghost.show_gizmo(self._shown(), locked=bool(self.snapping.snap_mode.value))
        self.truth.set_visible(visible)
        self.on_ghost_shown(self._shown())

    def _on_snap_mode(self, snap_mode: bool) -> None:
        """Snap mode shows the ghost; either way the gizmo's handles follow it."""
        if snap_mode and not self.show.value:
            self._show_ghost()
        else:
            self.set_visible(self._visible)

    # ------------------------------------------------------------------ the parts' work, as the app and tests ask it

    @property
    def pose(self) -> Pose:
        """The authored `object_T_gripper` (the gizmo's pose in the object frame)."""
        return self.ghost.pose

    @property
    def opening_m(self) -> float:
        """The opening slider's value in metres."""
        return self.ghost.opening_m

    def set_pose(self, object_T_gripper: Pose) -> None:
        """Move the gizmo (and ghost) to a pose and re-check collisions."""
        self.ghost.set_pose(object_T_gripper)

    def turn(self, which: str) -> Pose:
        """Turn the ghost 90° or 180° about its own approach or closing axis, about the TCP."""
        return self.ghost.turn(which)

    def copy_selected(self) -> Pose | None:
        """Put the ghost at the selected candidate's pose (and its mode and opening); None when nothing is selected."""
        return self.ghost.copy_selected()

    def attach_object(self, handle: viser.MeshHandle) -> None:
        """The object mesh of the current scene: clicks on it snap; in snap mode, so do drags."""
        self.snapping.attach_object(handle)

    def on_object_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the object mesh: snap the gripper there (see `SurfaceSnap.on_object_click`)."""
        self.snapping.on_object_click(event)

    def snap_to(self, ray_origin: ArrayLike, ray_direction: ArrayLike) -> Pose | None:
        """Ray-cast the object and put the TCP on the hit (see `SurfaceSnap.snap_to`); None when the ray misses."""
        return self.snapping.snap_to(ray_origin, ray_direction)

    def add_current(self) -> int:
        """Add the authored grasp to the ground truth; returns its index."""
        return self.truth.add_current()

    def save(self, *, overwrite: bool = False) -> Path:
        """Write the ground truth as grasps.xml (kind manual) in the run folder (see `GroundTruthList.save`)."""
        return self.truth.save(overwrite=overwrite)

    def ground_truth_path(self) -> Path:
        """The file the Save and Load buttons use: the GUI's name, inside the run folder (checked)."""
        return self.truth.ground_truth_path()

    def export_isaac_grasp(self) -> tuple[str, str]:
        """The ground truth as isaac_grasp YAML (file name, text); see `GroundTruthList.export_isaac_grasp`."""
        return self.truth.export_isaac_grasp()

    # ------------------------------------------------------------------ simulate

    def authored_candidate(self) -> Candidate:
        """The authored grasp as a candidate (id -1, source manual)."""
        return Candidate(
            id=MANUAL_CANDIDATE_ID,
            mode=self.ghost.mode.value,
            gripper_T_object=self.pose.inverse(),
            opening_m=self.opening_m,
            source=MANUAL,
        )

    def test_in_simulation(self) -> TrialPlayer:
        """Play the authored grasp in real time (drawn where the ghost is); its verdict shows here, in
        the Authoring tab, when the trial ends."""
        pose = self.pose
        self.show.value = True
        candidate = self.authored_candidate()
        player = self.play(candidate)
        self.last_test = (pose, player)
        self.test_text.content = "Testing: the trial plays in the 3D view…"
        self.test_thread = self.context.run_in_thread(self._await_test, pose, player, name="studio-author-test")
        return player

    def _await_test(self, pose: Pose, player: TrialPlayer) -> None:
        done = player.wait_done(timeout=600.0)
        deadline = time.monotonic() + 10.0
        while done and player.result is None and time.monotonic() < deadline:  # set just after `done`
            time.sleep(0.01)
        if player.result is None:
            if self.last_test is not None and self.last_test[1] is player:
                self.test_text.content = "The test was stopped before it ended."
            return
        if self.last_test is not None and self.last_test[1] is player:
            self.test_text.content = self.test_verdict(pose, player.result)

    def test_verdict(self, pose: Pose, result: TrialResult) -> str:
        """What the last test found, as markdown (core's outcome, score and reason)."""
        verdict = "holds" if Outcome(result.outcome).is_grasp else "does not hold"
        text = f"**Tested: {result.outcome}** (the grasp {verdict}), score {result.score:.3f}  \n{result.reason}"
        if not np.allclose(pose.matrix, self.pose.matrix, atol=1e-9):
            text += "  \n_The ghost has moved since: test again._"
        return text

    def _tested_score(self) -> float | None:
        """The score of the last test, if it was made at the current pose, opening and mode and has finished."""
        if self.last_test is None:
            return None
        pose, player = self.last_test
        result, tested = player.result, player.candidate
        if result is None or not np.allclose(pose.matrix, self.pose.matrix, atol=1e-9):
            return None
        if tested.mode != self.ghost.mode.value or tested.opening_m != self.opening_m:
            return None  # tested at this pose, but not with this opening and mode
        return float(result.score)
