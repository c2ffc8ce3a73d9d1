"""Candidates panel: the candidate set as one batched gripper marker set coloured by outcome (or by
robustness), filtered; one selected (click a marker or the index slider) with its details; and
"Validate all" in the background (HMT) with a progress bar while the markers recolour as results
arrive. Where the candidates come from (generate, open, upload) is the sources panel's part.

The selected candidate is published on the shared `Selection`, which the playback and recording
panels read."""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.core.run.executors import available_cores, make_executor
from graspstudio.core.run.pipeline import RunReport, validate_into_folder
from graspstudio.core.sim.result import TrialResult
from graspstudio.studio.bounds import bounded
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import (
    CATEGORIES,
    COLOUR_BY,
    LABELS,
    MODE_FILTERS,
    CandidateSet,
    Filter,
    describe_candidate,
    swatch,
)
from graspstudio.studio.selection import Selection
from graspstudio.studio.session import load_robustness

MARKERS = "/candidates/markers"
SELECTED = "/candidates/selected"
RECOLOUR_INTERVAL_S = 0.25
SELECTED_COLOUR = (255, 215, 0)


class CandidatesPanel:
    """The candidate set in the browser; `set`, `filter` and `rows` are the state the markers show."""

    def __init__(self, context: StudioContext, selection: Selection) -> None:
        self.context = context
        self.selection = selection
        gui = context.server.gui
        self.filter = Filter()
        self.set = CandidateSet()
        self.rows = np.zeros(0, dtype=np.int64)
        """Candidate rows currently drawn, in instance order (instance i is candidate row rows[i])."""
        self.selected_row: int | None = None
        self.markers: viser.BatchedMeshHandle | None = None
        self.selected_handle: viser.MeshHandle | None = None
        self.selected_frame: viser.FrameHandle | None = None
        self.validating = False
        self.validate_thread: threading.Thread | None = None
        self.last_report: RunReport | None = None
        self._syncing = False
        self._visible = True
        self._last_recolour = 0.0

        self.validate_button = gui.add_button("Validate all", icon=viser.Icon.CHECKS, color="green")
        self.validate_button.on_click(lambda event: self.validate_all(client=event.client))
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.status = gui.add_markdown("")
        with gui.add_folder("Filters"):
            self.show_markers = gui.add_checkbox("Show markers", True)
            self.show_markers.on_update(lambda _: self.set_visible(self._visible))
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
            self.colour_by = gui.add_dropdown(
                "Colour by",
                COLOUR_BY,
                initial_value="outcome",
                hint="robustness: red 0 to green 1 (graspstudio robustness RUN_DIR)",
            )
            self.colour_by.on_update(lambda _: self.refresh())
        with gui.add_folder("Selection"):
            self.index_slider = gui.add_slider("Index", 0, 1, 1, 0, hint="position among the shown candidates")
            self.index_slider.on_update(lambda _: self._on_index())
            self.details = gui.add_markdown("No candidate selected.")
        self.on_session()

    # ------------------------------------------------------------------ session

    def on_session(self) -> None:
        """Load the session's candidates (and results) into the marker set."""
        session = self.context.session
        fingers = session.gripper.finger_geometry
        self.reference_opening_m = float(fingers.max_opening_m)
        self.marker_vertices, self.marker_faces = gripper_marker_mesh(fingers)
        self.set_candidates(session.candidates, session.results, load_robustness(session.folder))

    # ------------------------------------------------------------------ markers

    def set_candidates(
        self, candidates: list[Candidate], results: list[TrialResult] = (), robustness: dict[int, float] | None = None
    ) -> None:
        """Replace the candidate set (results and robustness matched by id) and redraw; the selection is cleared."""
        with self.context.lock:
            self.set = CandidateSet.build(candidates, results, robustness)
            self.selected_row = None
            self.rows = np.zeros(0, dtype=np.int64)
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

    def _render(self, *, force: bool = False) -> None:
        """Draw `set` through `filter`: one batched mesh; only colours are sent when the rows are unchanged."""
        rows = self.set.rows(self.filter)
        scene = self.context.server.scene
        if not force and self.markers is not None and np.array_equal(rows, self.rows) and len(rows):
            self.markers.batched_colors = self.set.colours(rows, by=self.colour_by.value)
        elif len(rows) == 0:
            if self.markers is not None:
                self.markers.remove()
                self.markers = None
        else:
            self.markers = scene.add_batched_meshes_simple(
                MARKERS,
                vertices=self.marker_vertices,
                faces=self.marker_faces,
                batched_wxyzs=self.set.wxyzs[rows].astype(np.float32),
                batched_positions=self.set.positions[rows].astype(np.float32),
                batched_scales=self.set.instance_scales(rows, self.reference_opening_m),
                batched_colors=self.set.colours(rows, by=self.colour_by.value),
                lod="off",
                material="toon3",
                cast_shadow=False,
                receive_shadow=False,
                visible=self._shown(),
            )
            self.markers.on_click(self._on_marker_click)
        self.rows = rows
        self._update_slider()
        self._update_status()

    def refresh(self) -> None:
        """Redraw after results changed (colours, or the rows when a filter depends on outcomes)."""
        with self.context.lock:
            self._render()
            self._show_selection()

    def set_visible(self, visible: bool) -> None:
        """Show or hide the markers and the selection (hidden while a trial plays)."""
        self._visible = visible
        for handle in (self.markers, self.selected_handle, self.selected_frame):
            if handle is not None:
                handle.visible = self._shown()

    def _shown(self) -> bool:
        return self._visible and bool(self.show_markers.value)

    def counts(self) -> dict[str, int]:
        """Candidates per category, over the whole set."""
        return self.set.counts()

    def _update_status(self) -> None:
        counts = self.set.counts()
        shown = len(self.rows)
        parts = [f"{swatch(name)} {LABELS[name]} {counts[name]}" for name in CATEGORIES if counts[name]]
        text = f"**{len(self.set)} candidates**, {shown} shown"
        if parts:
            text += "  \n" + " · ".join(parts)
        self.status.content = text

    # ------------------------------------------------------------------ selection

    def _update_slider(self) -> None:
        self._syncing = True
        try:
            top = max(1, len(self.rows) - 1)
            self.index_slider.value = min(self.index_slider.value, top)
            self.index_slider.max = top
            self.index_slider.disabled = len(self.rows) == 0
            if self.selected_row is not None:
                where = np.flatnonzero(self.rows == self.selected_row)
                if len(where):
                    self.index_slider.value = int(where[0])
        finally:
            self._syncing = False

    def _on_index(self) -> None:
        if self._syncing or len(self.rows) == 0:
            return
        index = int(np.clip(self.index_slider.value, 0, len(self.rows) - 1))
        self.select_row(int(self.rows[index]))

    def _on_marker_click(self, event: viser.SceneNodePointerEvent) -> None:
        if event.instance_index is None:
            return
        self.select_instance(int(event.instance_index))

    def select_instance(self, instance: int) -> int | None:
        """Select the candidate drawn as marker instance `instance`; returns its row."""
        with self.context.lock:
            if not 0 <= instance < len(self.rows):
                return None
            row = int(self.rows[instance])
        self.select_row(row)
        return row

    def select_row(self, row: int | None) -> None:
        """Select candidate `row` of the set (None: nothing)."""
        with self.context.lock:
            if row is not None and not 0 <= row < len(self.set):
                raise IndexError(f"no candidate row {row} (there are {len(self.set)})")
            self.selected_row = row
            self._update_slider()
            self._show_selection()

    def select_id(self, candidate_id: int) -> None:
        """Select a candidate by its id."""
        row = self.set.row_of_id.get(int(candidate_id))
        if row is None:
            raise KeyError(f"no candidate with id {candidate_id}")
        self.select_row(row)

    def _show_selection(self) -> None:
        """Draw the selected marker and its details, and publish the selection (with its latest result)."""
        scene = self.context.server.scene
        row = self.selected_row
        if row is None:
            self.selection.clear()
            for handle in (self.selected_handle, self.selected_frame):
                if handle is not None:
                    handle.visible = False
            self.details.content = "No candidate selected: click a marker or move the index slider."
            return
        self.selection.set(self.set.candidates[row], self.set.results[row])
        position = tuple(float(v) for v in self.set.positions[row])
        wxyz = tuple(float(v) for v in self.set.wxyzs[row])
        scale = self.set.instance_scales(np.array([row]), self.reference_opening_m)[0]
        if self.selected_frame is None:
            size = self.context.object_size()
            self.selected_frame = scene.add_frame(SELECTED, axes_length=0.35 * size, axes_radius=0.008 * size)
            self.selected_handle = scene.add_mesh_simple(
                SELECTED + "/marker",
                vertices=self.marker_vertices,
                faces=self.marker_faces,
                color=SELECTED_COLOUR,
            )
        assert self.selected_handle is not None
        self.selected_frame.position, self.selected_frame.wxyz = position, wxyz
        self.selected_handle.scale = tuple(float(v) for v in scale)
        self.selected_frame.visible = self._shown()
        self.selected_handle.visible = self._shown()
        self.details.content = self.describe(row)

    def describe(self, row: int) -> str:
        """The details view of candidate `row` (pose, opening, outcome, scores, reason, robustness)."""
        return describe_candidate(self.set.candidates[row], self.set.results[row], float(self.set.robustness[row]))

    # ------------------------------------------------------------------ validate

    def validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Validate every candidate into the run folder on a background thread (worker processes unless
        the studio has workers=1); the progress bar moves and markers recolour as results arrive."""
        with self.context.lock:
            if self.validating:
                self.context.notify("Busy", "a validation is already running", client=client)
                return None
            if not len(self.set):
                self.context.notify("Nothing to validate", "generate or load candidates first", client=client)
                return None
            self.validating = True
            self.validate_button.disabled = True
            self.last_report = None
            session = self.context.session
            candidates = list(self.set.candidates)
            self.set.clear_results()
            self.progress.value = 0.0
            self.progress.animated = True
            self.progress.visible = True
            self.refresh()
        total = len(candidates)

        def progress(done: int, _total: int, result: TrialResult) -> None:
            with self.context.lock:
                if session is not self.context.session:
                    return
                self.set.set_result(result)
                now = time.monotonic()
                if done == total or now - self._last_recolour >= RECOLOUR_INTERVAL_S:
                    self._last_recolour = now
                    self.progress.value = 100.0 * done / total
                    self.refresh()

        def work() -> None:
            begin = time.perf_counter()
            try:
                workers = self.context.workers or available_cores()
                with make_executor(workers) as executor:
                    report = validate_into_folder(
                        spec=session.spec,
                        prepared=session.prepared,
                        candidates=candidates,
                        folder=session.folder,
                        executor=executor,
                        progress=progress,
                        workers=workers,
                    )
                with self.context.lock:
                    session.results = list(report.results)
                    if session is self.context.session:
                        for result in report.results:
                            self.set.set_result(result)
                        self.last_report = report
                        self.progress.value = 100.0
                        self.refresh()
                counts = report.summary["outcomes"]
                body = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
                self.context.notify(
                    "Validation finished",
                    f"{total} candidates in {time.perf_counter() - begin:.1f} s: {body}",
                    client=client,
                )
            except Exception as exc:
                self.context.error(exc, client=client, title="Validation failed")
            finally:
                self.progress.animated = False
                self.progress.visible = False
                self.validating = False
                self.validate_button.disabled = False

        self.validate_thread = self.context.run_in_thread(work, name="studio-validate")
        return self.validate_thread
