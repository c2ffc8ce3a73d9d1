"""The candidates panel's "Validate all": every candidate validated into the run folder on a background
thread (worker processes unless the studio has workers=1), after the asking tab confirms when results
would be replaced; a progress bar while the markers recolour as results arrive (at most 4 times a
second); Cancel stops it after the running trials with the finished results kept.

`BackgroundValidation` is a part of `CandidatesPanel` (panels/candidates.py): it owns the Validate all
and Cancel buttons and the progress bar, and writes the results into the panel's candidate set."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser

from graspstudio.core.run.executors import available_cores, make_executor
from graspstudio.core.run.pipeline import RunReport, validate_into_folder
from graspstudio.core.vocabulary import TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.markers import CandidateSet

RECOLOUR_INTERVAL_S = 0.25


class ValidationCancelled(Exception):
    """Raised inside the validation loop when Cancel is pressed (finished results stay in candidates.jsonl)."""


class BackgroundValidation:
    """Runs Validate all; `validating`, `cancelled` and `last_report` say how it stands.

    `candidate_set()` is the set the panel shows; `refresh()` redraws the panel as results arrive.
    """

    def __init__(
        self, *, context: StudioContext, candidate_set: Callable[[], CandidateSet], refresh: Callable[[], None]
    ) -> None:
        self.context = context
        self.candidate_set = candidate_set
        self.refresh = refresh
        self.validating = False
        self.validate_thread: threading.Thread | None = None
        self.last_report: RunReport | None = None
        self.cancelled = False
        self._cancel = threading.Event()
        self._last_recolour = 0.0
        gui = context.server.gui
        self.validate_button = gui.add_button("Validate all", icon=viser.Icon.CHECKS, color="green")
        self.validate_button.on_click(lambda event: self.request_validate_all(client=event.client))
        self.cancel_button = gui.add_button(
            "Cancel validation", icon=viser.Icon.X, color="red", visible=False, hint="keeps the finished results"
        )
        self.cancel_button.on_click(lambda _: self.cancel_validation())
        self.progress = gui.add_progress_bar(0.0, visible=False)

    def request_validate_all(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """The Validate all button: straight away when nothing has a result yet, else after the tab that
        asked confirms that the existing results will be replaced."""
        with self.context.lock:
            candidate_set = self.candidate_set()
            known = int(np.count_nonzero(candidate_set.codes))
        if known == 0 or client is None or self.validating:
            return self.validate_all(client=client)
        with client.gui.add_modal("Replace the results?") as modal:
            client.gui.add_markdown(
                f"{known} of {len(candidate_set)} candidates have results. Validate all runs every candidate again "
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
            candidate_set = self.candidate_set()
            if not len(candidate_set):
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
            candidates = list(candidate_set.candidates)
            candidate_set.clear_results()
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
                    self.candidate_set().set_result(result)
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
                        shown = self.candidate_set()
                        for result in report.results:
                            shown.set_result(result)
                        self.last_report = report
                        self.progress.value = 100.0
                        self.refresh()
                counts = report.summary.outcomes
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
