"""Candidates panel: the candidate set as one batched gripper marker set coloured by outcome (or by
robustness), filtered; one selected (click a marker or the index slider) with its details; and
"Validate all" in the background (HMT) with a progress bar while the markers recolour as results
arrive. Where the candidates come from (generate, open, upload) is the sources panel's part.

The selected candidate is published on the shared `Selection`, which the playback and recording
panels read."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.similarity import GraspPoses, SetSimilarity, best_similarity, compare_sets, most_similar
from graspstudio.core.geometry.transforms import Pose
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.core.run.executors import available_cores, make_executor
from graspstudio.core.run.pipeline import RunReport, validate_into_folder
from graspstudio.core.sim.result import TrialResult
from graspstudio.core.vocabulary import Outcome
from graspstudio.studio.bounds import bounded, bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import MANUAL
from graspstudio.studio.markers import (
    CATEGORIES,
    COLOUR_BY,
    LABELS,
    MODE_FILTERS,
    SELECTED_COLOUR,
    CandidateSet,
    Filter,
    category_code,
    describe_candidate,
    swatch,
)
from graspstudio.studio.selection import Selection
from graspstudio.studio.session import load_robustness

MARKERS = "/candidates/markers"
SELECTED = "/candidates/selected"
RECOLOUR_INTERVAL_S = 0.25
DEFAULT_OPACITY = 0.35
"""Marker opacity: low enough that the object shows through thousands of markers."""
DIMMED_OPACITY = 0.1
"""Marker opacity while a trial is loaded (the markers stay, faint, so the panel's count stays true)."""
SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST = "all shown", "selected only", "selected + nearest"
SHOW_MODES = (SHOW_ALL, SHOW_SELECTED, SHOW_NEAREST)
"""Which of the filtered candidates are drawn: all, the selected one, or it and its N most similar (S)."""


def _assign(handle: object, name: str, value: object) -> None:
    """Set a GUI property only when it changes."""
    if getattr(handle, name) != value:
        setattr(handle, name, value)


class ValidationCancelled(Exception):
    """Raised inside the validation loop when Cancel is pressed (finished results stay in candidates.jsonl)."""


class CandidatesPanel:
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
        self.markers: viser.BatchedMeshHandle | None = None
        self.selected_handle: viser.MeshHandle | None = None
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

    # ------------------------------------------------------------------ markers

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
        """Draw `set` through `filter`: one batched mesh; only colours are sent when the rows are unchanged."""
        self.rows = self.set.rows(self.filter)
        drawn = self.drawn_rows()
        scene = self.context.server.scene
        if not force and self.markers is not None and np.array_equal(drawn, self.drawn) and len(drawn):
            self.markers.batched_colors = self.set.colours(drawn, by=self.colour_by.value)
        elif len(drawn) == 0:
            if self.markers is not None:
                self.markers.remove()
                self.markers = None
        else:
            self.markers = scene.add_batched_meshes_simple(
                MARKERS,
                vertices=self.marker_vertices,
                faces=self.marker_faces,
                batched_wxyzs=self.set.wxyzs[drawn].astype(np.float32),
                batched_positions=self.set.positions[drawn].astype(np.float32),
                batched_scales=self.set.instance_scales(drawn, self.reference_opening_m) * bounded(self.size),
                batched_colors=self.set.colours(drawn, by=self.colour_by.value),
                lod="off",
                material="toon3",
                opacity=self.marker_opacity(),
                flat_shading=True,
                cast_shadow=False,
                receive_shadow=False,
                visible=self._shown(),
            )
            self.markers.on_click(self._on_marker_click)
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
        _assign(self.status, "content", text)

    # ------------------------------------------------------------------ ground truth

    def set_ground_truth(self, object_T_gripper: list[Pose]) -> None:
        """The authored ground truth changed: similarity S of every candidate, coverage and precision."""
        with self.context.lock:
            self.truth = GraspPoses.from_poses(object_T_gripper)
            self._compare_truth()
            self.refresh()

    def _compare_truth(self) -> None:
        """S per candidate (core's similarity) and the run's held grasps against the ground truth."""
        if len(self.truth) == 0 or len(self.set) == 0:
            self.set.similarity[:] = np.nan
            self.truth_comparison = None
            return
        self.set.similarity[:] = best_similarity(self.truth, self.set.grasp_poses())
        grasp_codes = [category_code(o) for o in Outcome if o.is_grasp]  # what the run's grasps.xml holds
        held = np.flatnonzero(np.isin(self.set.codes, grasp_codes))
        self.truth_comparison = compare_sets(self.truth, self.set.grasp_poses(held))

    # ------------------------------------------------------------------ selection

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
                _assign(self.id_field, "value", int(self.set.candidates[self.selected_row].id))
            _assign(self.index_slider, "max", top)
            _assign(self.index_slider, "value", value)
            _assign(self.index_slider, "disabled", len(self.rows) == 0)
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
            _assign(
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
            self.selected_handle = scene.add_mesh_simple(
                SELECTED + "/marker",
                vertices=self.marker_vertices,
                faces=self.marker_faces,
                color=SELECTED_COLOUR,
                material="toon3",
                flat_shading=True,
                cast_shadow=False,
                receive_shadow=False,
            )
        assert self.selected_handle is not None
        with self.context.server.atomic():
            self.selected_frame.position, self.selected_frame.wxyz = position, wxyz
            self.selected_handle.scale = tuple(float(v) for v in scale)
            self.selected_frame.visible = self._shown()
            self.selected_handle.visible = self._shown()
        _assign(self.details, "content", self.describe(row))

    def describe(self, row: int) -> str:
        """The details view of candidate `row` (pose, opening, outcome, scores, reason, robustness, S)."""
        text = describe_candidate(self.set.candidates[row], self.set.results[row], float(self.set.robustness[row]))
        if np.isfinite(self.set.similarity[row]):
            text += f"\n- similarity to the ground truth: S {self.set.similarity[row]:.2f}"
        return text

    # ------------------------------------------------------------------ validate

    def request_validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """The Validate all button: straight away when nothing has a result yet, else after the tab that
        asked confirms that the existing results will be replaced."""
        with self.context.lock:
            known = int(np.count_nonzero(self.set.codes))
        if known == 0 or client is None or self.validating:
            return self.validate_all(client=client)
        with client.gui.add_modal("Replace the results?") as modal:
            client.gui.add_markdown(
                f"{known} of {len(self.set)} candidates have results. Validate all runs every candidate again "
                "and replaces them (candidates.jsonl is rewritten)."
            )
            replace = client.gui.add_button("Replace results", color="red")
            keep = client.gui.add_button("Keep them")

            @replace.on_click
            def _(_event: viser.GuiEvent) -> None:
                modal.close()
                self.validate_all(client=client)

            @keep.on_click
            def _(_event: viser.GuiEvent) -> None:
                modal.close()

        return None

    def cancel_validation(self) -> bool:
        """Stop Validate all after the trial(s) now running; finished results stay (markers and
        candidates.jsonl). False when nothing is running."""
        if not self.validating:
            return False
        self._cancel.set()
        self.cancel_button.disabled = True
        return True

    def validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Validate every candidate into the run folder on a background thread (worker processes unless
        the studio has workers=1); the progress bar moves and markers recolour as results arrive.
        Cancel (`cancel_validation`) stops it with the finished results kept."""
        with self.context.lock:
            if self.validating:
                self.context.notify("Busy", "a validation is already running", client=client)
                return None
            if not len(self.set):
                self.context.notify("Nothing to validate", "generate or load candidates first", client=client)
                return None
            self.validating = True
            self.cancelled = False
            self._cancel.clear()
            self.validate_button.disabled = True
            self.cancel_button.disabled = False
            self.cancel_button.visible = True
            self.last_report = None
            session = self.context.session
            candidates = list(self.set.candidates)
            self.set.clear_results()
            self.progress.value = 0.0
            self.progress.animated = True
            self.progress.visible = True
            self.refresh()
        total = len(candidates)
        finished: list[TrialResult] = []

        def progress(done: int, _total: int, result: TrialResult) -> None:
            finished.append(result)  # already appended to candidates.jsonl by core
            with self.context.lock:
                if session is self.context.session:
                    self.set.set_result(result)
                    now = time.monotonic()
                    if done == total or now - self._last_recolour >= RECOLOUR_INTERVAL_S:
                        self._last_recolour = now
                        self.progress.value = 100.0 * done / total
                        self.refresh()
            if self._cancel.is_set() and done < total:
                raise ValidationCancelled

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
            except ValidationCancelled:
                with self.context.lock:
                    session.results = list(finished)
                    self.cancelled = True
                    if session is self.context.session:
                        self.refresh()
                self.context.notify(
                    "Validation cancelled",
                    f"{len(finished)} of {total} results kept in candidates.jsonl; the rest are not validated",
                    client=client,
                )
            except Exception as exc:
                self.context.error(exc, client=client, title="Validation failed")
            finally:
                self.progress.animated = False
                self.progress.visible = False
                self.cancel_button.visible = False
                self.validating = False
                self.validate_button.disabled = False

        self.validate_thread = self.context.run_in_thread(work, name="studio-validate")
        return self.validate_thread
