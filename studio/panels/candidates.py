"""Candidates panel: the candidate set as one batched gripper marker set coloured by outcome (or by
robustness), filtered; one selected (click a marker or the index slider) with its details; and
"Validate all" in the background (HMT) with a progress bar while the markers recolour as results
arrive. Where the candidates come from (generate, open, upload) is the sources panel's part.

The selected candidate is published on the shared `Selection`, which the playback and recording
panels read.

This module composes the panel: the trial banner with its way back is its own; its parts, each owning
its state and controls and given what it needs of the others, are the selection
(panels/candidates_selection.py), Validate all (panels/candidates_validation.py), the markers
(panels/candidates_markers.py) and the similarity to the ground truth (panels/candidates_truth.py)."""

from __future__ import annotations

import threading
from typing import Callable

import viser

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.markers import CandidateSet, Filter
from graspstudio.studio.panels.candidates_markers import (
    DEFAULT_FAILURE_OPACITY,
    DEFAULT_OPACITY,
    MARKERS,
    SELECTED,
    SHOW_ALL,
    SHOW_MODES,
    SHOW_NEAREST,
    SHOW_SELECTED,
    CandidateMarkers,
)
from graspstudio.studio.panels.candidates_selection import CandidateSelection
from graspstudio.studio.panels.candidates_truth import GroundTruthSimilarity
from graspstudio.studio.panels.candidates_validation import (
    RECOLOUR_INTERVAL_S,
    BackgroundValidation,
    ValidationCancelled,
)
from graspstudio.studio.selection import Selection
from graspstudio.studio.session import load_robustness

__all__ = [
    "DEFAULT_FAILURE_OPACITY",
    "DEFAULT_OPACITY",
    "MARKERS",
    "RECOLOUR_INTERVAL_S",
    "SELECTED",
    "SHOW_ALL",
    "SHOW_MODES",
    "SHOW_NEAREST",
    "SHOW_SELECTED",
    "CandidatesPanel",
    "ValidationCancelled",
]


class CandidatesPanel:
    """The candidate set in the browser: `set` is the set shown; its parts are `picker` (the selection),
    `validation` (Validate all), `markers` (drawing, filters, the counts line) and `truth` (similarity to
    the ground truth), each given the set and what it needs of the others.

    `back()` (the app's) unloads a played trial; `reset_view()` frames the camera on the object.
    """

    def __init__(
        self,
        context: StudioContext,
        selection: Selection,
        *,
        back: Callable[[], None] = lambda: None,
        reset_view: Callable[[], None] = lambda: None,
    ) -> None:
        self.context = context
        self.selection = selection
        self.back = back
        self.set = CandidateSet()
        """The candidates shown and what is known about them (replaced by `set_candidates`)."""
        gui = context.server.gui

        def candidate_set() -> CandidateSet:
            return self.set

        # A trial loaded in playback: said at the top, with the way back.
        self.banner = gui.add_markdown("", visible=False)
        self.back_button = gui.add_button("Back to candidates", icon=viser.Icon.ARROW_BACK_UP, visible=False)
        self.back_button.on_click(lambda _: self.back())
        self.truth = GroundTruthSimilarity(context=context, candidate_set=candidate_set, refresh=self.refresh)
        # The parts build their controls in the panel's order (the selection's, Validate all, the markers'):
        # the selection reaches the markers, built after it, through these lambdas.
        self.picker = CandidateSelection(
            context=context,
            selection=selection,
            candidate_set=candidate_set,
            rows=lambda: self.markers.rows,
            drawn=lambda: self.markers.drawn,
            redraw=lambda: self.markers.selection_moved(),  # noqa: PLW0108 (built below)
            highlight=lambda row: self.markers.highlight(row),  # noqa: PLW0108 (built below)
            reset_view=reset_view,
        )
        self.validation = BackgroundValidation(context=context, candidate_set=candidate_set, refresh=self.refresh)
        self.markers = CandidateMarkers(
            context=context,
            candidate_set=candidate_set,
            selected_row=lambda: self.picker.selected_row,
            on_drawn=self.picker.update_slider,
            on_click=self.picker.select_instance,
            show_selection=self.picker.show_selection,
            truth_summary=self.truth.summary,
        )
        self.on_session()

    # ------------------------------------------------------------------ session and set

    def on_session(self) -> None:
        """Load the session's candidates (and results) into the marker set."""
        session = self.context.session
        self.markers.on_session()
        with session.reading():
            robustness = load_robustness(session.folder)
        self.set_candidates(session.candidates, session.results, robustness)

    def set_candidates(
        self, candidates: list[Candidate], results: list[TrialResult] = (), robustness: dict[int, float] | None = None
    ) -> None:
        """Replace the candidate set (results and robustness matched by id) and redraw; the selection is cleared."""
        with self.context.lock:
            self.set = CandidateSet.build(candidates, results, robustness)
            self.picker.reset()
            self.truth.compare()
            self.markers.render(force=True)
            self.picker.show_selection()

    def counts(self) -> dict[str, int]:
        """Candidates per category, over the whole set."""
        return self.set.counts()

    def refresh(self) -> None:
        """Redraw after results changed (colours, or the rows when a filter depends on outcomes)."""
        self.markers.refresh()

    def apply_filter(self, flt: Filter | None = None) -> None:
        """Re-filter (from the GUI, or the given filter) and redraw the markers."""
        self.markers.apply_filter(flt)

    # ------------------------------------------------------------------ selection

    def select_row(self, row: int | None) -> None:
        """Select candidate `row` of the set (None: nothing)."""
        self.picker.select_row(row)

    def select_id(self, candidate_id: int) -> None:
        """Select a candidate by its id."""
        self.picker.select_id(candidate_id)

    def select_instance(self, instance: int) -> int | None:
        """Select the candidate drawn as marker instance `instance`; returns its row."""
        return self.picker.select_instance(instance)

    # ------------------------------------------------------------------ the rest of the studio

    def validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Validate every candidate into the run folder on a background thread (see `BackgroundValidation`)."""
        return self.validation.validate_all(client=client)

    def set_ground_truth(self, object_T_gripper: list[Pose]) -> None:
        """The authored ground truth changed: similarity S of every candidate, coverage and precision."""
        self.truth.set_ground_truth(object_T_gripper)

    def set_trial(self, candidate: Candidate | None) -> None:
        """A trial of `candidate` is loaded in playback (None: unloaded): dim the markers, say so above."""
        if candidate is None:
            self.banner.visible = self.back_button.visible = False
        else:
            what = "the authored grasp" if candidate.source == MANUAL else f"candidate {candidate.id}"
            self.banner.content = f"**Trial loaded: {what}** (Play tab). Markers are hidden while it is loaded."
            self.banner.visible = self.back_button.visible = True
        self.markers.set_trial_loaded(candidate is not None)

    def set_authoring(self, authoring: bool) -> None:
        """The ghost gripper is being authored: the candidate markers step aside (hidden)."""
        self.markers.set_authoring(authoring)
