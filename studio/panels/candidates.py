"""Candidates panel: generate (sampler parameters in the GUI) or load candidates, show them all as one
batched gripper marker set coloured by outcome, filter them, select one (click a marker or the index
slider), read its details, and "Validate all" in the background (HMT) with a progress bar while the
markers recolour as results arrive."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.run.executors import ProcessExecutor, SerialExecutor, available_cores
from graspstudio.core.geometry.objects import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.run.pipeline import RunReport, default_run_dir, validate_into_folder
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.sim.trial import TrialResult
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.studio.markers import CATEGORIES, COLOUR_BY, COLOURS, MODE_FILTERS, NOT_VALIDATED, CandidateSet, Filter
from graspstudio.studio.paths import inside, sanitize_file_name
from graspstudio.studio.session import Session, find_run_folders, load_robustness

if TYPE_CHECKING:
    from graspstudio.studio.app import Studio

MARKERS = "/candidates/markers"
SELECTED = "/candidates/selected"
RECOLOUR_INTERVAL_S = 0.25
LABELS = {
    NOT_VALIDATED: "not validated",
    "good": "good",
    "discovery": "discovery",
    "bad": "bad",
    "fall": "fall",
    "collision": "collision",
    "no_contact": "no contact",
    "unstable": "unstable",
}
SELECTED_COLOUR = (255, 215, 0)


def _swatch(name: str) -> str:
    r, g, b = COLOURS[name]
    return f'<span style="color:rgb({r},{g},{b})">&#9632;</span>'


def _mm(values: Any) -> str:
    return ", ".join(f"{1e3 * v:.1f}" for v in values)


class CandidatesPanel:
    """The candidate set in the browser; `set`, `filter` and `rows` are the state the markers show."""

    def __init__(self, studio: "Studio") -> None:
        self.studio = studio
        gui = studio.server.gui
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
        self.generating = False
        self.render_s = 0.0
        """Server time of the last marker (re)build or filter, for the benchmark."""
        self._syncing = False
        self._visible = True
        self._last_recolour = 0.0

        self.info = gui.add_markdown("")
        with gui.add_folder("Generate", expand_by_default=False):
            sampler = studio.session.spec.config.sampler
            self.mode = gui.add_dropdown("Mode", ("outer", "inner", "both"), initial_value="outer")
            self.num_samples = gui.add_number("Surface samples", sampler.num_samples, min=1, max=100000, step=1)
            self.num_orientations = gui.add_number("Orientations", sampler.num_orientations, min=1, max=64, step=1)
            self.num_placements = gui.add_number("Placements", sampler.num_placements, min=1, max=64, step=1)
            self.max_candidates = gui.add_number("Max candidates", sampler.max_candidates, min=1, max=100000, step=1)
            self.seed = gui.add_number("Seed", sampler.seed, min=0, max=2**31 - 1, step=1)
            self.generate_button = gui.add_button("Generate candidates", icon=viser.Icon.WAND)
            self.generate_button.on_click(lambda event: self.generate_async(client=event.client))
        with gui.add_folder("Open", expand_by_default=False):
            self.run_folders = gui.add_dropdown("Run folder", self._run_folder_options())
            self.refresh_button = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
            self.refresh_button.on_click(lambda _: self.refresh_run_folders())
            self.load_button = gui.add_button("Load run folder", icon=viser.Icon.FOLDER_OPEN)
            self.load_button.on_click(lambda event: self.load_run_async(self.run_folders.value, client=event.client))
            limit_mb = studio.max_upload_bytes / 1e6
            self.upload = gui.add_upload_button(
                "Upload mesh", icon=viser.Icon.UPLOAD,
                hint=f"STL, OBJ, PLY, GLB/GLTF, OFF or STEP, at most {limit_mb:.0f} MB",
            )
            self.upload.on_upload(lambda event: self.upload_async(event.target.value.name, event.target.value.content,
                                                                  client=event.client))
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
            self.min_score = gui.add_slider("Min score", 0.0, 1.0, 0.05, 0.0,
                                            hint="above 0, candidates without a score are hidden")
            self.min_score.on_update(lambda _: self.apply_filter())
            self.colour_by = gui.add_dropdown("Colour by", COLOUR_BY, initial_value="outcome",
                                              hint="robustness: red 0 to green 1 (graspstudio robustness RUN_DIR)")
            self.colour_by.on_update(lambda _: self.refresh())
        with gui.add_folder("Selection"):
            self.index_slider = gui.add_slider("Index", 0, 1, 1, 0, hint="position among the shown candidates")
            self.index_slider.on_update(lambda _: self._on_index())
            self.details = gui.add_markdown("No candidate selected.")
        self.on_session()

    # ------------------------------------------------------------------ session

    def on_session(self) -> None:
        """Load the session's candidates (and results) into the marker set."""
        session = self.studio.session
        fingers = session.gripper.finger_geometry
        self.reference_opening_m = float(fingers.max_opening_m)
        self.marker_vertices, self.marker_faces = gripper_marker_mesh(fingers)
        self.set_candidates(session.candidates, session.results, load_robustness(session.folder))
        self._update_info()

    def _update_info(self) -> None:
        session = self.studio.session
        self.info.content = (
            f"**{session.prepared.name}** ({session.prepared.source_path.name}, {session.prepared.units}) · "
            f"gripper **{session.gripper.name}**  \nrun folder `{session.folder.path}`"
        )

    def _run_folder_options(self) -> tuple[str, ...]:
        names = tuple(p.name for p in find_run_folders(self.studio.out_root))
        return names or ("(none)",)

    def refresh_run_folders(self) -> None:
        """Re-list the run folders under the output root."""
        self.run_folders.options = self._run_folder_options()

    # ------------------------------------------------------------------ markers

    def set_candidates(
        self, candidates: list[Candidate], results: list[TrialResult] = (), robustness: dict[int, float] | None = None
    ) -> None:
        """Replace the candidate set (results and robustness matched by id) and redraw; the selection is cleared."""
        begin = time.perf_counter()
        with self.studio.lock:
            self.set = CandidateSet.build(candidates, results, robustness)
            self.selected_row = None
            self.rows = np.zeros(0, dtype=np.int64)
            self._render(force=True)
            self._show_selection()
        self.render_s = time.perf_counter() - begin

    def current_filter(self) -> Filter:
        """The filter the GUI describes."""
        return Filter(
            outcomes=frozenset(name for name, box in self.outcome_boxes.items() if box.value),
            mode=self.mode_filter.value,
            min_score=float(self.min_score.value),
        )

    def apply_filter(self, flt: Filter | None = None) -> None:
        """Re-filter (from the GUI, or the given filter) and redraw the markers."""
        begin = time.perf_counter()
        with self.studio.lock:
            self.filter = flt if flt is not None else self.current_filter()
            self._render()
        self.render_s = time.perf_counter() - begin

    def _render(self, *, force: bool = False) -> None:
        """Draw `set` through `filter`: one batched mesh; only colours are sent when the rows are unchanged."""
        rows = self.set.rows(self.filter)
        scene = self.studio.server.scene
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
        with self.studio.lock:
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
        parts = [f"{_swatch(name)} {LABELS[name]} {counts[name]}" for name in CATEGORIES if counts[name]]
        text = f"**{len(self.set)} candidates**, {shown} shown"
        if parts:
            text += "  \n" + " · ".join(parts)
        self.status.content = text

    # ------------------------------------------------------------------ selection

    def _update_slider(self) -> None:
        self._syncing = True
        try:
            top = max(1, len(self.rows) - 1)
            if self.index_slider.value > top:
                self.index_slider.value = top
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
        with self.studio.lock:
            if not 0 <= instance < len(self.rows):
                return None
            row = int(self.rows[instance])
        self.select_row(row)
        return row

    def select_row(self, row: int | None) -> None:
        """Select candidate `row` of the set (None: nothing)."""
        with self.studio.lock:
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

    def selected_candidate(self) -> Candidate | None:
        """The selected candidate, if any."""
        with self.studio.lock:
            return None if self.selected_row is None else self.set.candidates[self.selected_row]

    def selected_result(self) -> TrialResult | None:
        """The batch result of the selected candidate, if it has one."""
        with self.studio.lock:
            return None if self.selected_row is None else self.set.results[self.selected_row]

    def _show_selection(self) -> None:
        scene = self.studio.server.scene
        row = self.selected_row
        if row is None:
            for handle in (self.selected_handle, self.selected_frame):
                if handle is not None:
                    handle.visible = False
            self.details.content = "No candidate selected: click a marker or move the index slider."
            return
        position = tuple(float(v) for v in self.set.positions[row])
        wxyz = tuple(float(v) for v in self.set.wxyzs[row])
        scale = self.set.instance_scales(np.array([row]), self.reference_opening_m)[0]
        if self.selected_frame is None:
            size = float(np.max(self.studio.object_bounds()[1] - self.studio.object_bounds()[0]))
            self.selected_frame = scene.add_frame(SELECTED, axes_length=0.35 * size, axes_radius=0.008 * size)
            self.selected_handle = scene.add_mesh_simple(
                SELECTED + "/marker", vertices=self.marker_vertices, faces=self.marker_faces, color=SELECTED_COLOUR,
            )
        assert self.selected_handle is not None
        self.selected_frame.position, self.selected_frame.wxyz = position, wxyz
        self.selected_handle.scale = tuple(float(v) for v in scale)
        self.selected_frame.visible = self._shown()
        self.selected_handle.visible = self._shown()
        self.details.content = self.describe(row)

    def describe(self, row: int) -> str:
        """The details view of one candidate (pose, opening, outcome, scores, reason)."""
        candidate = self.set.candidates[row]
        result = self.set.results[row]
        pose = candidate.object_T_gripper
        lines = [
            f"**Candidate {candidate.id}** ({candidate.mode}{', ' + candidate.source if candidate.source else ''})",
            f"- object_T_gripper: pos [{_mm(pose.pos)}] mm, quat [{', '.join(f'{q:.4f}' for q in pose.quat)}]",
            f"- opening: {'-' if candidate.opening_m is None else f'{candidate.opening_m * 1e3:.1f} mm'}"
            + ("" if candidate.antipodal is None else f", antipodal {'yes' if candidate.antipodal else 'no'}"),
        ]
        if result is None:
            lines.append(f"- outcome: {_swatch(NOT_VALIDATED)} not validated")
        else:
            lines.append(f"- outcome: {_swatch(result.outcome)} **{result.outcome}**, score {result.score:.3f} "
                         f"(translation {result.translation_score:.3f}, rotation {result.rotation_score:.3f}; "
                         f"second half {result.score_second_half:.3f})")
            lines.append(f"- max drift {result.max_drift_m * 1e3:.1f} mm, lift {result.lift_m * 1e3:.1f} mm, "
                         f"ended at {result.end_time_s:.2f} s")
            lines.append(f"- reason: {result.reason}")
        robustness = self.set.robustness[row]
        if np.isfinite(robustness):
            lines.append(f"- robustness: {robustness:.2f} (fraction of perturbed re-trials that held)")
        return "\n".join(lines)

    # ------------------------------------------------------------------ generate / load / upload

    def sampler_config(self):
        """The session's sampler config with the GUI's values."""
        base = self.studio.session.spec.config.sampler
        return dataclasses.replace(
            base,
            num_samples=int(self.num_samples.value),
            num_orientations=int(self.num_orientations.value),
            num_placements=int(self.num_placements.value),
            max_candidates=int(self.max_candidates.value),
            seed=int(self.seed.value),
        )

    def generate(self) -> int:
        """Sample candidates with the GUI's parameters (blocking); returns how many were found."""
        session = self.studio.session
        result = sample_candidates(session.prepared, session.gripper.finger_geometry, self.sampler_config(),
                                   mode=self.mode.value)
        candidates = list(result.candidates)
        with self.studio.lock:
            session.save_candidates(candidates)
            self.set_candidates(candidates)
        self.generate_message = result.message
        return len(candidates)

    def generate_async(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Sample on a background thread, with a notification when done."""
        if self.generating:
            self.studio.notify("Busy", "candidates are being generated", client=client)
            return None
        self.generating = True
        self.generate_button.disabled = True

        def work() -> None:
            try:
                n = self.generate()
                body = f"{n} candidates" + (f": {self.generate_message}" if self.generate_message else "")
                self.studio.notify("Candidates generated", body, client=client)
            except Exception as exc:
                self.studio.error(exc, client=client, title="Sampling failed")
            finally:
                self.generating = False
                self.generate_button.disabled = False

        from graspstudio.studio.app import run_in_thread

        return run_in_thread(work, name="studio-generate")

    def load_run(self, name: str) -> Session:
        """Open a run folder (by name, under the output root) as the session (blocking)."""
        path = self.studio.out_root / name
        if name not in {p.name for p in find_run_folders(self.studio.out_root)}:
            from graspstudio.core.errors import InputError

            raise InputError("not a run folder under the studio's output root", path=path)
        session = Session.for_run(path)
        self.studio.set_session(session)
        return session

    def load_run_async(self, name: str, *, client: viser.ClientHandle | None = None) -> threading.Thread:
        """Open a run folder on a background thread."""

        def work() -> None:
            try:
                session = self.load_run(name)
                self.studio.notify("Run folder loaded", f"{len(session.candidates)} candidates, "
                                   f"{len(session.results)} with results", client=client)
            except Exception as exc:
                self.studio.error(exc, client=client, title="Cannot load the run folder")

        from graspstudio.studio.app import run_in_thread

        return run_in_thread(work, name="studio-load")

    def accept_upload(self, name: str, content: bytes) -> Session:
        """Take an uploaded mesh (size and type checked), save it in its own run folder and open it."""
        from graspstudio.core.errors import InputError, ObjectError

        limit = self.studio.max_upload_bytes
        if len(content) > limit:
            raise InputError(f"{name}: {len(content) / 1e6:.1f} MB is more than the upload limit of {limit / 1e6:.0f} MB")
        if not content:
            raise InputError(f"{name}: the file is empty")
        safe = sanitize_file_name(name)
        extension = Path(safe).suffix.lower().lstrip(".")
        if extension not in MESH_EXTENSIONS + CAD_EXTENSIONS:
            raise InputError(f"{name}: not a mesh file (use one of {', '.join(MESH_EXTENSIONS + CAD_EXTENSIONS)})")
        current = self.studio.session
        folder = default_run_dir(Path(safe).stem, current.gripper.name, self.studio.out_root)
        folder.mkdir(parents=True, exist_ok=True)
        path = inside(folder, safe)
        existed = path.exists()
        from graspstudio.core.formats.fileio import atomic_write_bytes

        atomic_write_bytes(path, content)
        try:
            session = Session.for_object(path, gripper=current.spec.gripper, config=current.spec.config, run_dir=folder)
        except Exception as exc:
            if not existed:
                path.unlink(missing_ok=True)
                try:
                    folder.rmdir()  # only if empty
                except OSError:
                    pass
            if isinstance(exc, InputError):
                raise
            raise ObjectError(f"{name}: cannot be used ({exc})") from None
        self.studio.set_session(session)
        return session

    def upload_async(self, name: str, content: bytes, *, client: viser.ClientHandle | None = None) -> threading.Thread:
        """Handle an upload on a background thread (preparing a mesh can take seconds)."""

        def work() -> None:
            try:
                session = self.accept_upload(name, content)
                self.studio.notify("Mesh loaded", f"{session.prepared.name}: " + "; ".join(session.prepared.report),
                                   client=client)
            except Exception as exc:
                self.studio.error(exc, client=client, title="Upload rejected")

        from graspstudio.studio.app import run_in_thread

        return run_in_thread(work, name="studio-upload")

    # ------------------------------------------------------------------ validate

    def _executor(self):
        workers = self.studio.workers or available_cores()
        if workers == 1:
            return SerialExecutor(self.studio.session.scene), 1
        return ProcessExecutor(workers), workers

    def validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Validate every candidate into the run folder on a background thread (worker processes unless
        the studio has workers=1); the progress bar moves and markers recolour as results arrive."""
        with self.studio.lock:
            if self.validating:
                self.studio.notify("Busy", "a validation is already running", client=client)
                return None
            if not len(self.set):
                self.studio.notify("Nothing to validate", "generate or load candidates first", client=client)
                return None
            self.validating = True
            self.validate_button.disabled = True
            self.last_report = None
            session = self.studio.session
            candidates = list(self.set.candidates)
            self.set.clear_results()
            self.progress.value = 0.0
            self.progress.animated = True
            self.progress.visible = True
            self.refresh()
        total = len(candidates)

        def progress(done: int, _total: int, result: TrialResult) -> None:
            with self.studio.lock:
                if session is not self.studio.session:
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
                executor, workers = self._executor()
                with executor:
                    report = validate_into_folder(
                        spec=session.spec, prepared=session.prepared, candidates=candidates, folder=session.folder,
                        executor=executor, progress=progress, workers=workers,
                    )
                with self.studio.lock:
                    session.results = list(report.results)
                    if session is self.studio.session:
                        for result in report.results:
                            self.set.set_result(result)
                        self.last_report = report
                        self.progress.value = 100.0
                        self.refresh()
                counts = report.summary["outcomes"]
                body = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
                self.studio.notify("Validation finished",
                                   f"{total} candidates in {time.perf_counter() - begin:.1f} s: {body}", client=client)
            except Exception as exc:
                self.studio.error(exc, client=client, title="Validation failed")
            finally:
                self.progress.animated = False
                self.progress.visible = False
                self.validating = False
                self.validate_button.disabled = False

        from graspstudio.studio.app import run_in_thread

        self.validate_thread = run_in_thread(work, name="studio-validate")
        return self.validate_thread
