"""The candidates panel's markers: the candidate set drawn as unlit batched gripper markers through the
filter (outcomes, mode, minimum score), coloured by outcome, robustness or similarity; which of the
filtered rows are drawn (all, the selected one, or it and its nearest by S); their visibility and
opacity (dimmed while a trial is loaded, hidden while authoring); and the counts line.

`CandidateMarkers` is a part of `CandidatesPanel` (panels/candidates.py), which owns the widgets."""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.core.geometry.similarity import GraspPoses, SetSimilarity, most_similar
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.bounds import bounded, bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.markers import CATEGORIES, LABELS, CandidateSet, Filter, swatch
from graspstudio.studio.unlit import UnlitBatches

MARKERS = "/candidates/markers"
DEFAULT_OPACITY = 0.35
"""Marker opacity: low enough that the object shows through thousands of markers."""
DIMMED_OPACITY = 0.1
"""Marker opacity while a trial is loaded (the markers stay, faint, so the panel's count stays true)."""
SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST = "all shown", "selected only", "selected + nearest"
SHOW_MODES = (SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST)
"""Which of the filtered candidates are drawn: all, the selected one, or it and its N most similar (S)."""


def assign(handle: object, name: str, value: object) -> None:
    """Set a GUI property only when it changes."""
    if getattr(handle, name) != value:
        setattr(handle, name, value)


class CandidateMarkers:
    """Draws `set` through `filter`; `rows` are the filter's rows, `drawn` the rows drawn (instance order)."""

    context: StudioContext
    set: CandidateSet
    filter: Filter
    rows: np.ndarray
    drawn: np.ndarray
    selected_row: int | None
    markers: UnlitBatches | None
    selected_handle: viser.GlbHandle | None
    selected_frame: viser.FrameHandle | None
    truth: GraspPoses
    truth_comparison: SetSimilarity | None
    marker_vertices: np.ndarray
    marker_faces: np.ndarray
    reference_opening_m: float
    _visible: bool
    _trial: Candidate | None
    _authoring: bool
    banner: viser.GuiMarkdownHandle
    back_button: viser.GuiButtonHandle
    status: viser.GuiMarkdownHandle
    show_markers: viser.GuiCheckboxHandle
    show_mode: viser.GuiDropdownHandle
    nearest: viser.GuiNumberHandle
    opacity: viser.GuiSliderHandle
    size: viser.GuiSliderHandle
    colour_by: viser.GuiDropdownHandle
    outcome_boxes: dict[str, viser.GuiCheckboxHandle]
    mode_filter: viser.GuiDropdownHandle
    min_score: viser.GuiSliderHandle
    _compare_truth: Callable[[], None]
    """GroundTruthSimilarity._compare_truth."""
    _show_selection: Callable[[], None]
    """CandidateSelection._show_selection."""
    _update_slider: Callable[[], None]
    """CandidateSelection._update_slider."""
    _on_marker_click: Callable[[viser.SceneNodePointerEvent], None]
    """CandidateSelection._on_marker_click."""

    def set_candidates(
        self, candidates: list[Candidate], results: list[TrialResult] = (), robustness: dict[int, float] | None = None
    ) -> None:
        """Replace the candidate set (results and robustness matched by id) and redraw; the selection is cleared."""
        with self.context.lock:
            self.set = CandidateSet.build(candidates, results, robustness)
            self.selected_row = None
            self.rows = np.zeros(0, dtype=np.int64)
            self.drawn = np.zeros(0, dtype=np.int64)
            self._compare_truth()
            self._render(force=True)
            self._show_selection()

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
            self._render()
            self._show_selection()

    def drawn_rows(self) -> np.ndarray:
        """The rows to draw: the filter's, or (per the Draw control) the selection and its nearest (S)."""
        mode, row = self.show_mode.value, self.selected_row
        if mode == SHOW_ALL:
            return self.rows
        if row is None or row not in set(self.rows.tolist()):
            return np.zeros(0, dtype=np.int64)
        if mode == SHOW_SELECTED:
            return np.array([row], dtype=np.int64)
        where = int(np.flatnonzero(self.rows == row)[0])
        nearest = most_similar(self.set.grasp_poses(self.rows), where, bounded_int(self.nearest))
        return np.sort(np.concatenate([[row], self.rows[nearest]])).astype(np.int64)

    def _render(self, *, force: bool = False) -> None:
        """Draw `set` through `filter` (unlit, one batch per colour); when the rows are unchanged only the
        batches whose members changed colour are sent."""
        self.rows = self.set.rows(self.filter)
        drawn = self.drawn_rows()
        colours = self.set.colours(drawn, by=self.colour_by.value)
        if not force and self.markers is not None and np.array_equal(drawn, self.drawn) and len(drawn):
            self.markers.set_colours(colours)
        elif len(drawn) == 0:
            if self.markers is not None:
                self.markers.remove()
                self.markers = None
        else:
            if self.markers is not None and not self.markers.draws(self.marker_vertices, self.marker_faces):
                self.markers.remove()
                self.markers = None
            if self.markers is None:
                self.markers = UnlitBatches(
                    self.context.server,
                    MARKERS,
                    vertices=self.marker_vertices,
                    faces=self.marker_faces,
                    opacity=self.marker_opacity(),
                    visible=self._shown(),
                )
                self.markers.on_click(self._on_marker_click)
            self.markers.set_instances(
                positions=self.set.positions[drawn],
                wxyzs=self.set.wxyzs[drawn],
                scales=self.set.instance_scales(drawn, self.reference_opening_m) * bounded(self.size),
                colours=colours,
            )
        self.drawn = drawn
        self._update_slider()
        self._update_status()

    def refresh(self) -> None:
        """Redraw after results changed (colours, or the rows when a filter depends on outcomes)."""
        with self.context.lock:
            self._render()
            self._show_selection()

    def marker_opacity(self) -> float:
        """The markers' material opacity: the Opacity control's, fainter while a trial is loaded."""
        value = bounded(self.opacity)
        return min(value, DIMMED_OPACITY) if self._trial is not None else value

    def set_visible(self, visible: bool) -> None:
        """Show or hide the markers and the selection."""
        self._visible = visible
        self._apply_visibility()

    def set_trial(self, candidate: Candidate | None) -> None:
        """A trial of `candidate` is loaded in playback (None: unloaded): dim the markers, say so above."""
        self._trial = candidate
        if candidate is None:
            self.banner.visible = self.back_button.visible = False
        else:
            what = "the authored grasp" if candidate.source == MANUAL else f"candidate {candidate.id}"
            self.banner.content = f"**Trial loaded: {what}** (Play tab). Markers are dimmed."
            self.banner.visible = self.back_button.visible = True
        self._apply_visibility()

    def set_authoring(self, authoring: bool) -> None:
        """The ghost gripper is being authored: the candidate markers step aside (hidden)."""
        self._authoring = authoring
        self._apply_visibility()

    def _apply_visibility(self) -> None:
        shown = self._shown()
        if self.markers is not None:
            self.markers.visible = shown
            self.markers.opacity = self.marker_opacity()
        for handle in (self.selected_handle, self.selected_frame):
            if handle is not None:
                handle.visible = shown and self.selected_row is not None

    def _shown(self) -> bool:
        return self._visible and not self._authoring and bool(self.show_markers.value)

    def counts(self) -> dict[str, int]:
        """Candidates per category, over the whole set."""
        return self.set.counts()

    def _update_status(self) -> None:
        counts = self.set.counts()
        parts = [f"{swatch(name)} {LABELS[name]} {counts[name]}" for name in CATEGORIES if counts[name]]
        text = f"**{len(self.set)} candidates**, {len(self.rows)} shown"
        if len(self.drawn) != len(self.rows):
            text += f", {len(self.drawn)} drawn"
        if parts:
            text += "  \n" + " · ".join(parts)
        comparison = self.truth_comparison
        if comparison is not None:
            precision = "-" if comparison.precision is None else f"{comparison.precision:.2f}"
            n_system = comparison.matrix.shape[1]
            text += (
                f"  \nvs ground truth ({len(self.truth)} grasps, {n_system} good or discovery): "
                f"coverage **{comparison.coverage:.2f}**, precision **{precision}**"
            )
        assign(self.status, "content", text)
