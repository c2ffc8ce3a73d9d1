"""The candidates panel's markers: the candidate set drawn as unlit batched gripper markers through the
filter (outcomes, mode, minimum score), coloured by outcome, robustness or similarity; which of the
filtered rows are drawn (all, the selected one, or it and its nearest by S); the selected candidate's
highlight; their visibility and opacity (failures opaque and drawn through the translucent rest; hidden
while a trial is loaded or authoring); the counts line and the Display and Filters folders.

`CandidateMarkers` is a part of `CandidatesPanel` (panels/candidates.py): it draws the panel's candidate
set, reads the selected row from the selection part and tells it when the markers were drawn or clicked."""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.core.geometry.similarity import most_similar
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.studio.bounds import bounded, bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import (
    CATEGORIES,
    COLOUR_BY,
    FAILURES,
    LABELS,
    MODE_FILTERS,
    SELECTED_COLOUR,
    CandidateSet,
    Filter,
    swatch,
)
from graspstudio.studio.unlit import UnlitBatches, unlit_glb

MARKERS = "/candidates/markers"
SELECTED = "/candidates/selected"
DEFAULT_OPACITY = 0.15
"""Opacity of the markers that hold or are not validated yet, the many: low, so that the part shows
through hundreds of them."""
DEFAULT_FAILURE_OPACITY = 1.0
"""Opacity of the failures (FAILURES), the few a user looks for: opaque, they are drawn before every
translucent marker and show through them."""
SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST = "all shown", "selected only", "selected + nearest"
SHOW_MODES = (SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST)
"""Which of the filtered candidates are drawn: all, the selected one, or it and its N most similar (S)."""


def assign(handle: object, name: str, value: object) -> None:
    """Set a GUI property only when it changes."""
    if getattr(handle, name) != value:
        setattr(handle, name, value)


class CandidateMarkers:
    """Draws the candidate set through `filter`: `rows` are the filter's rows, `drawn` the rows drawn
    (instance i is candidate row drawn[i]), `batches` the marker batches (None while nothing is drawn).

    `candidate_set()` is the set the panel shows, `selected_row()` the selection part's row;
    `on_drawn()` is called after every drawing (the index slider follows `rows`), `on_click(instance)`
    when a marker is clicked, `show_selection()` after a redraw the selection may have to follow, and
    `truth_summary()` gives the counts line's comparison with the ground truth (None: no ground truth).
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        candidate_set: Callable[[], CandidateSet],
        selected_row: Callable[[], int | None],
        on_drawn: Callable[[], None],
        on_click: Callable[[int], object],
        show_selection: Callable[[], None],
        truth_summary: Callable[[], str | None],
    ) -> None:
        self.context = context
        self.candidate_set = candidate_set
        self.selected_row = selected_row
        self.on_drawn = on_drawn
        self.on_click = on_click
        self.show_selection = show_selection
        self.truth_summary = truth_summary
        self.filter = Filter()
        self.rows = np.zeros(0, dtype=np.int64)
        """Candidate rows the filter shows, in candidate order."""
        self.drawn = np.zeros(0, dtype=np.int64)
        """Candidate rows drawn, in instance order (instance i is candidate row drawn[i])."""
        self.batches: UnlitBatches | None = None
        self.selected_handle: viser.GlbHandle | None = None
        self.selected_frame: viser.FrameHandle | None = None
        self.marker_vertices = np.zeros((0, 3))
        self.marker_faces = np.zeros((0, 3), dtype=np.int64)
        self.reference_opening_m = 0.0
        self._visible = True
        self._trial_loaded = False
        self._authoring = False
        gui = context.server.gui
        self.status = gui.add_markdown("")  # below the panel's buttons: its changing length must not move them
        with gui.add_folder("Display"):
            self.show_markers = gui.add_checkbox("Show markers", True)
            self.show_markers.on_update(lambda _: self._apply_visibility())
            self.show_mode = gui.add_dropdown("Draw", SHOW_MODES, initial_value=SHOW_ALL)
            self.show_mode.on_update(lambda _: self.refresh())
            self.nearest = gui.add_number(
                "Nearest N", 10, min=1, max=1000, step=1, hint="selected + nearest: the N most similar (S)"
            )
            self.nearest.on_update(lambda _: self.refresh())
            self.opacity = gui.add_slider(
                "Opacity", 0.05, 1.0, 0.05, DEFAULT_OPACITY, hint="markers that hold or are not validated yet"
            )
            self.opacity.on_update(lambda _: self._apply_visibility())
            self.failure_opacity = gui.add_slider(
                "Failures opacity",
                0.05,
                1.0,
                0.05,
                DEFAULT_FAILURE_OPACITY,
                hint="markers of failed candidates (" + ", ".join(LABELS[name] for name in FAILURES) + ")",
            )
            self.failure_opacity.on_update(lambda _: self._apply_visibility())
            self.size = gui.add_slider("Size", 0.25, 2.0, 0.05, 1.0, hint="marker scale about the TCP")
            self.size.on_update(lambda _: self.render(force=True))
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

    def on_session(self) -> None:
        """The session's gripper: its marker mesh and full opening (the scale reference); the old highlight goes."""
        fingers = self.context.session.gripper.finger_geometry
        self.reference_opening_m = float(fingers.max_opening_m)
        self.marker_vertices, self.marker_faces = gripper_marker_mesh(fingers)
        if self.selected_frame is not None:
            self.selected_frame.remove()
            self.selected_frame = self.selected_handle = None

    # ------------------------------------------------------------------ filter and drawing

    def current_filter(self) -> Filter:
        """The filter the GUI describes."""
        return Filter(
            outcomes=frozenset(name for name, box in self.outcome_boxes.items() if box.value),
            mode=self.mode_filter.value,
            min_score=bounded(self.min_score),
        )

    def apply_filter(self, flt: Filter | None = None) -> None:
        """Re-filter (from the GUI, or the given filter) and redraw the markers."""
        with self.context.lock:
            self.filter = flt if flt is not None else self.current_filter()
            self.render()
            self.show_selection()

    def refresh(self) -> None:
        """Redraw after results changed (colours, or the rows when a filter depends on outcomes)."""
        with self.context.lock:
            self.render()
            self.show_selection()

    def drawn_rows(self) -> np.ndarray:
        """The rows to draw: the filter's, or (per the Draw control) the selection and its nearest (S)."""
        mode, row = self.show_mode.value, self.selected_row()
        if mode == SHOW_ALL:
            return self.rows
        if row is None or row not in set(self.rows.tolist()):
            return np.zeros(0, dtype=np.int64)
        if mode == SHOW_SELECTED:
            return np.array([row], dtype=np.int64)
        where = int(np.flatnonzero(self.rows == row)[0])
        nearest = most_similar(self.candidate_set().grasp_poses(self.rows), where, bounded_int(self.nearest))
        return np.sort(np.concatenate([[row], self.rows[nearest]])).astype(np.int64)

    def selection_moved(self) -> None:
        """The selected row changed: redraw when what is drawn depends on it (selected only, or + nearest)."""
        if self.show_mode.value != SHOW_ALL:
            self.render()

    def render(self, *, force: bool = False) -> None:
        """Draw the set through `filter` (unlit, one batch per colour); when the rows are unchanged only the
        batches whose members changed colour are sent."""
        candidate_set = self.candidate_set()
        self.rows = candidate_set.rows(self.filter)
        drawn = self.drawn_rows()
        colours = candidate_set.colours(drawn, by=self.colour_by.value)
        failed = candidate_set.failed(drawn)
        if not force and self.batches is not None and np.array_equal(drawn, self.drawn) and len(drawn):
            self.batches.set_colours(colours, failed)
        elif len(drawn) == 0:
            if self.batches is not None:
                self.batches.remove()
                self.batches = None
        else:
            if self.batches is not None and not self.batches.draws(self.marker_vertices, self.marker_faces):
                self.batches.remove()
                self.batches = None
            if self.batches is None:
                self.batches = UnlitBatches(
                    self.context.server,
                    MARKERS,
                    vertices=self.marker_vertices,
                    faces=self.marker_faces,
                    opacity=bounded(self.opacity),
                    emphasis_opacity=bounded(self.failure_opacity),
                    visible=self._shown(),
                )
                self.batches.on_click(self.on_marker_click)
            self.batches.set_instances(
                positions=candidate_set.positions[drawn],
                wxyzs=candidate_set.wxyzs[drawn],
                scales=candidate_set.instance_scales(drawn, self.reference_opening_m) * bounded(self.size),
                colours=colours,
                emphasised=failed,
            )
        self.drawn = drawn
        self.on_drawn()
        self._update_status()

    def on_marker_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on a marker (viser's callback): the clicked instance goes to `on_click`."""
        if event.instance_index is None:
            return
        self.on_click(int(event.instance_index))

    def highlight(self, row: int | None) -> None:
        """Draw candidate `row` highlighted (None: hide the highlight)."""
        if row is None:
            for handle in (self.selected_handle, self.selected_frame):
                if handle is not None:
                    handle.visible = False
            return
        candidate_set = self.candidate_set()
        position = tuple(float(v) for v in candidate_set.positions[row])
        wxyz = tuple(float(v) for v in candidate_set.wxyzs[row])
        scale = candidate_set.instance_scales(np.array([row]), self.reference_opening_m)[0] * bounded(self.size)
        if self.selected_frame is None:
            scene = self.context.server.scene
            size = self.context.object_size()
            self.selected_frame = scene.add_frame(SELECTED, axes_length=0.35 * size, axes_radius=0.008 * size)
            self.selected_handle = scene.add_glb(  # unlit: exactly its colour, like the markers
                SELECTED + "/marker",
                glb_data=unlit_glb(self.marker_vertices, self.marker_faces, rgb=SELECTED_COLOUR),
                cast_shadow=False,
                receive_shadow=False,
            )
        assert self.selected_handle is not None
        with self.context.server.atomic():
            self.selected_frame.position, self.selected_frame.wxyz = position, wxyz
            self.selected_handle.scale = tuple(float(v) for v in scale)
            self.selected_frame.visible = self._shown()
            self.selected_handle.visible = self._shown()

    # ------------------------------------------------------------------ visibility

    def set_visible(self, visible: bool) -> None:
        """Show or hide the markers and the selection."""
        self._visible = visible
        self._apply_visibility()

    def set_trial_loaded(self, loaded: bool) -> None:
        """A trial is loaded in playback (True) or unloaded: the markers and the selection step aside
        (hidden: even faint, a cloud of markers fogs the trial and its contacts)."""
        self._trial_loaded = loaded
        self._apply_visibility()

    def set_authoring(self, authoring: bool) -> None:
        """The ghost gripper is being authored: the candidate markers step aside (hidden)."""
        self._authoring = authoring
        self._apply_visibility()

    def _apply_visibility(self) -> None:
        shown = self._shown()
        if self.batches is not None:
            self.batches.visible = shown
            self.batches.opacity = bounded(self.opacity)
            self.batches.emphasis_opacity = bounded(self.failure_opacity)
        for handle in (self.selected_handle, self.selected_frame):
            if handle is not None:
                handle.visible = shown and self.selected_row() is not None

    def _shown(self) -> bool:
        return self._visible and not self._authoring and not self._trial_loaded and bool(self.show_markers.value)

    # ------------------------------------------------------------------ counts line

    def _update_status(self) -> None:
        candidate_set = self.candidate_set()
        counts = candidate_set.counts()
        parts = [f"{swatch(name)} {LABELS[name]} {counts[name]}" for name in CATEGORIES if counts[name]]
        text = f"**{len(candidate_set)} candidates**, {len(self.rows)} shown"
        if len(self.drawn) != len(self.rows):
            text += f", {len(self.drawn)} drawn"
        if parts:
            text += "  \n" + " · ".join(parts)
        summary = self.truth_summary()
        if summary is not None:
            text += "  \n" + summary
        assign(self.status, "content", text)
