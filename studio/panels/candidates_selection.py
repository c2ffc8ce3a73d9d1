"""The candidates panel's selection: one candidate selected by a click on its marker, its id or the
index slider (which run over the filtered rows and always name the same candidate), shown highlighted
(by the markers) with its details, and published on the shared `Selection`; the camera turned to it on
request.

`CandidateSelection` is a part of `CandidatesPanel` (panels/candidates.py): it owns the selected row,
the details, the id field, the index slider and the view buttons, and asks the markers part for the
rows it shows and draws."""

from __future__ import annotations

from typing import Callable

import numpy as np
import viser

from graspstudio.core.transforms import Pose
from graspstudio.studio.bounds import bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import CandidateSet, describe_candidate
from graspstudio.studio.panels.candidates_markers import assign
from graspstudio.studio.selection import Selection


def grasp_view(object_T_gripper: Pose, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at) in the object frame for one grasp: looking at its TCP along the fingers'
    width (both jaws and the material between them in view), from a little behind the hand, and from
    outside the object's bounding sphere (never inside the part)."""
    matrix = object_T_gripper.matrix
    # g_ref: +x closing (the jaws face each other along it), +y the fingers' width, +z approach.
    tcp, width, approach = matrix[:3, 3], matrix[:3, 1], matrix[:3, 2]
    direction = width - 0.5 * approach
    direction /= np.linalg.norm(direction)
    centre = 0.5 * (bounds[0] + bounds[1])
    radius = 0.5 * float(np.linalg.norm(bounds[1] - bounds[0]))
    # The smallest t >= 0 with |tcp + t d - centre| = 1.2 radius (d a unit vector), and no closer than 0.8 radius.
    offset = tcp - centre
    half_b = float(offset @ direction)
    c = float(offset @ offset) - (1.2 * radius) ** 2
    t = -half_b + np.sqrt(max(half_b**2 - c, 0.0))
    return tcp + max(t, 0.8 * radius) * direction, tcp


class CandidateSelection:
    """Selects a candidate of the set (`selected_row`) and shows it.

    `rows()` and `drawn()` are the markers' filtered and drawn rows; `redraw()` redraws the markers
    when what they draw depends on the selection, `highlight(row)` draws the selected one;
    `reset_view()` (the app's) frames the camera on the object.
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        selection: Selection,
        candidate_set: Callable[[], CandidateSet],
        rows: Callable[[], np.ndarray],
        drawn: Callable[[], np.ndarray],
        redraw: Callable[[], None],
        highlight: Callable[[int | None], None],
        reset_view: Callable[[], None],
    ) -> None:
        self.context = context
        self.selection = selection
        self.candidate_set = candidate_set
        self.rows = rows
        self.drawn = drawn
        self.redraw = redraw
        self.highlight = highlight
        self.reset_view = reset_view
        self.selected_row: int | None = None
        self._syncing = False
        gui = context.server.gui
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

    def reset(self) -> None:
        """Select nothing (a new candidate set); `show_selection` publishes it."""
        self.selected_row = None

    def update_slider(self) -> None:
        """Index slider and id field after the rows or the selection changed; only changed values are
        sent (a steady stream of equal updates re-mounts the panel's controls, eating clicks)."""
        self._syncing = True
        try:
            rows = self.rows()
            top = max(1, len(rows) - 1)
            value = min(bounded_int(self.index_slider), top)
            if self.selected_row is not None:
                where = np.flatnonzero(rows == self.selected_row)
                if len(where):
                    value = int(where[0])
                assign(self.id_field, "value", int(self.candidate_set().candidates[self.selected_row].id))
            assign(self.index_slider, "max", top)
            assign(self.index_slider, "value", value)
            assign(self.index_slider, "disabled", len(rows) == 0)
        finally:
            self._syncing = False

    def _on_index(self) -> None:
        rows = self.rows()
        if self._syncing or len(rows) == 0:
            return
        index = int(np.clip(bounded_int(self.index_slider), 0, len(rows) - 1))
        self.select_row(int(rows[index]))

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
        """Turn every tab's camera to the selected candidate's TCP, seen from outside the object across its
        jaws (`grasp_view`)."""
        row = self.selected_row
        if row is None:
            return False
        candidate = self.candidate_set().candidates[row]
        position, look_at = grasp_view(candidate.object_T_gripper, self.context.object_bounds())
        for client in self.context.server.get_clients().values():
            with client.atomic():
                client.camera.look_at = tuple(look_at)
                client.camera.position = tuple(position)
        return True

    def select_instance(self, instance: int) -> int | None:
        """Select the candidate drawn as marker instance `instance`; returns its row."""
        with self.context.lock:
            drawn = self.drawn()
            if not 0 <= instance < len(drawn):
                return None
            row = int(drawn[instance])
        self.select_row(row)
        return row

    def select_row(self, row: int | None) -> None:
        """Select candidate `row` of the set (None: nothing)."""
        with self.context.lock:
            candidate_set = self.candidate_set()
            if row is not None and not 0 <= row < len(candidate_set):
                raise IndexError(f"no candidate row {row} (there are {len(candidate_set)})")
            self.selected_row = row
            self.redraw()  # the markers, when they draw only the selection (and its nearest)
            self.update_slider()
            self.show_selection()

    def select_id(self, candidate_id: int) -> None:
        """Select a candidate by its id."""
        row = self.candidate_set().row_of_id.get(int(candidate_id))
        if row is None:
            raise KeyError(f"no candidate with id {candidate_id}")
        if row not in set(self.rows().tolist()):
            raise KeyError(f"candidate {candidate_id} is hidden by the filters")
        self.select_row(row)

    def show_selection(self) -> None:
        """Highlight the selected candidate, show its details, and publish the selection (with its latest
        result).

        A selection the filters now hide moves to the candidate at the index slider, so that the id
        field, the slider and the details always name the same candidate."""
        rows = self.rows()
        row = self.selected_row
        if row is not None and row not in set(rows.tolist()):
            row = self.selected_row = int(rows[bounded_int(self.index_slider)]) if len(rows) else None
            if row is not None:
                self.update_slider()
        if row is None:
            self.selection.clear()
            self.highlight(None)
            assign(
                self.details, "content", "No candidate selected: click a marker, type an id or move the index slider."
            )
            return
        candidate_set = self.candidate_set()
        self.selection.set(candidate_set.candidates[row], candidate_set.results[row])
        self.highlight(row)
        assign(self.details, "content", self.describe(row))

    def describe(self, row: int) -> str:
        """The details view of candidate `row` (pose, opening, outcome, scores, reason, robustness, S)."""
        candidate_set = self.candidate_set()
        text = describe_candidate(
            candidate_set.candidates[row], candidate_set.results[row], float(candidate_set.robustness[row])
        )
        if np.isfinite(candidate_set.similarity[row]):
            text += f"\n- similarity to the ground truth: S {candidate_set.similarity[row]:.2f}"
        return text
