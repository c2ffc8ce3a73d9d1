"""The candidates panel's selection: one candidate selected by a click on its marker, its id or the
index slider (which run over the filtered rows and always name the same candidate), drawn highlighted
with its details, and published on the shared `Selection`; the camera turned to it on request.

`CandidateSelection` is a part of `CandidatesPanel` (panels/candidates.py), which owns the widgets."""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.studio.bounds import bounded, bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import SELECTED_COLOUR, CandidateSet, describe_candidate
from graspstudio.studio.panels.candidates_markers import SHOW_ALL, assign
from graspstudio.studio.selection import Selection
from graspstudio.studio.unlit import unlit_glb

SELECTED = "/candidates/selected"


class CandidateSelection:
    """Selects a candidate of `set` (`selected_row`) and shows it."""

    context: StudioContext
    selection: Selection
    set: CandidateSet
    rows: np.ndarray
    drawn: np.ndarray
    selected_row: int | None
    selected_handle: viser.GlbHandle | None
    selected_frame: viser.FrameHandle | None
    marker_vertices: np.ndarray
    marker_faces: np.ndarray
    reference_opening_m: float
    reset_view: Callable[[], None]
    _syncing: bool
    details: viser.GuiMarkdownHandle
    id_field: viser.GuiNumberHandle
    index_slider: viser.GuiSliderHandle
    show_mode: viser.GuiDropdownHandle
    size: viser.GuiSliderHandle
    _render: Callable[..., None]
    """CandidateMarkers._render."""
    _shown: Callable[[], bool]
    """CandidateMarkers._shown."""

    def _update_slider(self) -> None:
        """Index slider and id field after the rows or the selection changed; only changed values are
        sent (a steady stream of equal updates re-mounts the panel's controls, eating clicks)."""
        self._syncing = True
        try:
            top = max(1, len(self.rows) - 1)
            value = min(bounded_int(self.index_slider), top)
            if self.selected_row is not None:
                where = np.flatnonzero(self.rows == self.selected_row)
                if len(where):
                    value = int(where[0])
                assign(self.id_field, "value", int(self.set.candidates[self.selected_row].id))
            assign(self.index_slider, "max", top)
            assign(self.index_slider, "value", value)
            assign(self.index_slider, "disabled", len(self.rows) == 0)
        finally:
            self._syncing = False

    def _on_index(self) -> None:
        if self._syncing or len(self.rows) == 0:
            return
        index = int(np.clip(bounded_int(self.index_slider), 0, len(self.rows) - 1))
        self.select_row(int(self.rows[index]))

    def _on_id(self, client: viser.ClientHandle | None = None) -> None:
        if self._syncing:
            return
        try:
            self.select_id(bounded_int(self.id_field))
        except KeyError as exc:
            self.context.notify("No such candidate", str(exc).strip("'\""), client=client, color="yellow")

    def _on_view(self, which: str, client: viser.ClientHandle | None) -> None:
        if which == "Reset view":
            self.reset_view()
        elif not self.focus_on_selection():
            self.context.notify("Nothing selected", "select a candidate to focus on", client=client)

    def focus_on_selection(self) -> bool:
        """Turn every tab's camera to look at the selected candidate's TCP from close by."""
        row = self.selected_row
        if row is None:
            return False
        target = np.asarray(self.set.positions[row], dtype=float)
        distance = 0.8 * self.context.object_size()
        for client in self.context.server.get_clients().values():
            camera = client.camera
            direction = np.asarray(camera.position, dtype=float) - np.asarray(camera.look_at, dtype=float)
            norm = float(np.linalg.norm(direction))
            direction = direction / norm if norm > 1e-9 else np.array([0.55, -0.75, 0.45]) / 1.0654
            with client.atomic():
                camera.look_at = tuple(target)
                camera.position = tuple(target + distance * direction)
        return True

    def _on_marker_click(self, event: viser.SceneNodePointerEvent) -> None:
        if event.instance_index is None:
            return
        self.select_instance(int(event.instance_index))

    def select_instance(self, instance: int) -> int | None:
        """Select the candidate drawn as marker instance `instance`; returns its row."""
        with self.context.lock:
            if not 0 <= instance < len(self.drawn):
                return None
            row = int(self.drawn[instance])
        self.select_row(row)
        return row

    def select_row(self, row: int | None) -> None:
        """Select candidate `row` of the set (None: nothing)."""
        with self.context.lock:
            if row is not None and not 0 <= row < len(self.set):
                raise IndexError(f"no candidate row {row} (there are {len(self.set)})")
            self.selected_row = row
            if self.show_mode.value != SHOW_ALL:
                self._render()
            else:
                self._update_slider()
            self._show_selection()

    def select_id(self, candidate_id: int) -> None:
        """Select a candidate by its id."""
        row = self.set.row_of_id.get(int(candidate_id))
        if row is None:
            raise KeyError(f"no candidate with id {candidate_id}")
        if row not in set(self.rows.tolist()):
            raise KeyError(f"candidate {candidate_id} is hidden by the filters")
        self.select_row(row)

    def _show_selection(self) -> None:
        """Draw the selected marker and its details, and publish the selection (with its latest result).

        A selection the filters now hide moves to the candidate at the index slider, so that the id
        field, the slider and the details always name the same candidate."""
        scene = self.context.server.scene
        row = self.selected_row
        if row is not None and row not in set(self.rows.tolist()):
            row = self.selected_row = int(self.rows[bounded_int(self.index_slider)]) if len(self.rows) else None
            if row is not None:
                self._update_slider()
        if row is None:
            self.selection.clear()
            for handle in (self.selected_handle, self.selected_frame):
                if handle is not None:
                    handle.visible = False
            assign(
                self.details, "content", "No candidate selected: click a marker, type an id or move the index slider."
            )
            return
        self.selection.set(self.set.candidates[row], self.set.results[row])
        position = tuple(float(v) for v in self.set.positions[row])
        wxyz = tuple(float(v) for v in self.set.wxyzs[row])
        scale = self.set.instance_scales(np.array([row]), self.reference_opening_m)[0] * bounded(self.size)
        if self.selected_frame is None:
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
        assign(self.details, "content", self.describe(row))

    def describe(self, row: int) -> str:
        """The details view of candidate `row` (pose, opening, outcome, scores, reason, robustness, S)."""
        text = describe_candidate(self.set.candidates[row], self.set.results[row], float(self.set.robustness[row]))
        if np.isfinite(self.set.similarity[row]):
            text += f"\n- similarity to the ground truth: S {self.set.similarity[row]:.2f}"
        return text
