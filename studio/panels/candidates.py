"""Candidates panel: the candidate set as one batched gripper marker set coloured by outcome (or by
robustness), filtered; one selected (click a marker or the index slider) with its details; and
"Validate all" in the background (HMT) with a progress bar while the markers recolour as results
arrive. Where the candidates come from (generate, open, upload) is the sources panel's part.

The selected candidate is published on the shared `Selection`, which the playback and recording
panels read.

This module holds the panel's widgets; its parts are the markers (panels/candidates_markers.py), the
selection (panels/candidates_selection.py), the similarity to the ground truth
(panels/candidates_truth.py) and Validate all (panels/candidates_validation.py)."""

from __future__ import annotations

import threading
from typing import Callable

import numpy as np
import viser

from graspstudio.core.geometry.similarity import GraspPoses, SetSimilarity
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.core.run.pipeline import RunReport
from graspstudio.core.vocabulary import Candidate
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import (
    CATEGORIES,
    COLOUR_BY,
    LABELS,
    MODE_FILTERS,
    CandidateSet,
    Filter,
)
from graspstudio.studio.panels.candidates_markers import (
    DEFAULT_OPACITY,
    DIMMED_OPACITY,
    MARKERS,
    SHOW_ALL,
    SHOW_MODES,
    SHOW_NEAREST,
    SHOW_SELECTED,
    CandidateMarkers,
)
from graspstudio.studio.panels.candidates_selection import SELECTED, CandidateSelection
from graspstudio.studio.panels.candidates_truth import GroundTruthSimilarity
from graspstudio.studio.panels.candidates_validation import (
    RECOLOUR_INTERVAL_S,
    BackgroundValidation,
    ValidationCancelled,
)
from graspstudio.studio.selection import Selection
from graspstudio.studio.session import load_robustness
from graspstudio.studio.unlit import UnlitBatches

__all__ = [
    "DEFAULT_OPACITY",
    "DIMMED_OPACITY",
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


class CandidatesPanel(CandidateMarkers, CandidateSelection, GroundTruthSimilarity, BackgroundValidation):
    """The candidate set in the browser; `set`, `filter` and `rows` are the state the markers show.

    `rows` are the rows the filter shows (the index slider runs over them); `drawn` are the rows drawn
    as marker instances (all of `rows`, the selected one, or it and its nearest), instance i = drawn[i].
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
        self.reset_view = reset_view
        gui = context.server.gui
        self.filter = Filter()
        self.set = CandidateSet()
        self.rows = np.zeros(0, dtype=np.int64)
        """Candidate rows the filter shows, in candidate order."""
        self.drawn = np.zeros(0, dtype=np.int64)
        """Candidate rows drawn, in instance order (instance i is candidate row drawn[i])."""
        self.selected_row: int | None = None
        self.markers: UnlitBatches | None = None
        self.selected_handle: viser.GlbHandle | None = None
        self.selected_frame: viser.FrameHandle | None = None
        self.validating = False
        self.validate_thread: threading.Thread | None = None
        self.last_report: RunReport | None = None
        self.cancelled = False
        self._cancel = threading.Event()
        self.truth = GraspPoses(np.zeros((0, 3)), np.zeros((0, 4)))
        self.truth_comparison: SetSimilarity | None = None
        self._syncing = False
        self._visible = True
        self._trial: Candidate | None = None
        self._authoring = False
        self._last_recolour = 0.0

        # A trial loaded in playback: said at the top, with the way back.
        self.banner = gui.add_markdown("", visible=False)
        self.back_button = gui.add_button("Back to candidates", icon=viser.Icon.ARROW_BACK_UP, visible=False)
        self.back_button.on_click(lambda _: self.back())
        # The selected candidate's details first, then how to pick another.
        self.details = gui.add_markdown("No candidate selected.")
        self.id_field = gui.add_number(
            "Candidate id", 0, min=0, max=2**63 - 1, step=1, hint="type an id to select that candidate"
        )
        self.id_field.on_update(lambda event: self._on_id(event.client))
        self.index_slider = gui.add_slider(
            "Index", 0, 1, 1, 0, hint="position among the shown candidates (the id field shows which one)"
        )
        self.index_slider.on_update(lambda _: self._on_index())
        self.view_buttons = gui.add_button_group("View", ("Focus on selection", "Reset view"))
        self.view_buttons.on_click(lambda event: self._on_view(event.target.value, event.client))
        self.validate_button = gui.add_button("Validate all", icon=viser.Icon.CHECKS, color="green")
        self.validate_button.on_click(lambda event: self.request_validate_all(client=event.client))
        self.cancel_button = gui.add_button(
            "Cancel validation", icon=viser.Icon.X, color="red", visible=False, hint="keeps the finished results"
        )
        self.cancel_button.on_click(lambda _: self.cancel_validation())
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.status = gui.add_markdown("")  # below the buttons: its changing length must not move them
        with gui.add_folder("Display"):
            self.show_markers = gui.add_checkbox("Show markers", True)
            self.show_markers.on_update(lambda _: self._apply_visibility())
            self.show_mode = gui.add_dropdown("Draw", SHOW_MODES, initial_value=SHOW_ALL)
            self.show_mode.on_update(lambda _: self.refresh())
            self.nearest = gui.add_number(
                "Nearest N", 10, min=1, max=1000, step=1, hint="selected + nearest: the N most similar (S)"
            )
            self.nearest.on_update(lambda _: self.refresh())
            self.opacity = gui.add_slider("Opacity", 0.05, 1.0, 0.05, DEFAULT_OPACITY)
            self.opacity.on_update(lambda _: self._apply_visibility())
            self.size = gui.add_slider("Size", 0.25, 2.0, 0.05, 1.0, hint="marker scale about the TCP")
            self.size.on_update(lambda _: self._render(force=True))
            self.colour_by = gui.add_dropdown(
                "Colour by",
                COLOUR_BY,
                initial_value="outcome",
                hint="robustness: red 0 to green 1 (graspstudio robustness RUN_DIR); "
                "similarity: S to the ground truth of the Author tab",
            )
            self.colour_by.on_update(lambda _: self.refresh())
        with gui.add_folder("Filters", expand_by_default=False):
            self.outcome_boxes: dict[str, viser.GuiCheckboxHandle] = {}
            for name in CATEGORIES:
                box = gui.add_checkbox(LABELS[name], True, hint=f"show {LABELS[name]} candidates")
                box.on_update(lambda _: self.apply_filter())
                self.outcome_boxes[name] = box
            self.mode_filter = gui.add_dropdown("Show mode", MODE_FILTERS, initial_value="all")
            self.mode_filter.on_update(lambda _: self.apply_filter())
            self.min_score = gui.add_slider(
                "Min score", 0.0, 1.0, 0.05, 0.0, hint="above 0, candidates without a score are hidden"
            )
            self.min_score.on_update(lambda _: self.apply_filter())
        self.on_session()

    # ------------------------------------------------------------------ session

    def on_session(self) -> None:
        """Load the session's candidates (and results) into the marker set."""
        session = self.context.session
        fingers = session.gripper.finger_geometry
        self.reference_opening_m = float(fingers.max_opening_m)
        self.marker_vertices, self.marker_faces = gripper_marker_mesh(fingers)
        if self.selected_frame is not None:
            self.selected_frame.remove()
            self.selected_frame = self.selected_handle = None
        self.set_candidates(session.candidates, session.results, load_robustness(session.folder))
