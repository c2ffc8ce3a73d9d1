"""The playback panel's re-trials and comparison: the loaded candidate's own trial, its robustness
re-trials (robustness.jsonl) and disturbance pushes, one of them opened by label; and a second trial
(another candidate, a re-trial or a push) on the same timeline, drawn as a ghost with its plots overlaid
and the details side by side, the differences marked (studio/compare.py).

`TrialCompare` is a part of `PlaybackPanel` (panels/playback.py): it owns the loaded candidate's trials,
the compared trial and the "Re-trials and compare" folder, reads the loaded trial from the panel and asks
the panel to open another trial of the candidate and the drawing part to show the ghost."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import viser

from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.compare import compare_table
from graspstudio.studio.context import StudioContext
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.trials import NOMINAL, TrialSource, trial_sources

NONE = "none"
"""The Compare with choice of no second trial."""

CandidateList = Callable[[], list[tuple[Candidate, TrialResult | None]]]


class TrialCompare:
    """Opens the loaded candidate's re-trials and compares a second trial (`timeline`, `source`) with the
    loaded one.

    `candidates()` lists the session's candidates and results (what Compare offers); `loaded_timeline()`
    and `loaded_source()` are the panel's loaded trial; `reopen(source, autoplay=...)` opens another
    trial of the loaded candidate in its place; `redraw(frame=...)` and `show_ghost(visible)` are the
    drawing part's.
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        candidates: CandidateList,
        loaded_timeline: Callable[[], Timeline | None],
        loaded_source: Callable[[], TrialSource | None],
        reopen: Callable[..., TrialPlayer | None],
        redraw: Callable[..., None],
        show_ghost: Callable[[bool], None],
    ) -> None:
        self.context = context
        self.list_candidates = candidates
        self.loaded_timeline = loaded_timeline
        self.loaded_source = loaded_source
        self.reopen = reopen
        self.redraw = redraw
        self.show_ghost = show_ghost
        self.sources: list[TrialSource] = []
        """The loaded candidate's trials: its own, its re-trials, its pushes."""
        self.timeline: Timeline | None = None
        """The trial compared with the loaded one (None: none)."""
        self.source: TrialSource | None = None
        gui = context.server.gui
        with gui.add_folder("Re-trials and compare"):
            self.trial_choice = gui.add_dropdown(
                "Trial", (NOMINAL,), hint="the candidate's own trial, a re-trial or a push"
            )
            self.trial_choice.on_update(lambda _: self._on_trial_choice())
            self.perturbation_text = gui.add_markdown("")
            self.choice = gui.add_dropdown("Compare with", (NONE,), hint="a second trial on the same timeline (ghost)")
            self.choice.on_update(lambda _: self._on_compare_choice())
            self.table = gui.add_markdown("")

    # ------------------------------------------------------------------ the loaded candidate's trials

    def _journal(self) -> Path:
        return self.context.session.folder.robustness_jsonl

    def list_trials(self, candidate: Candidate, *, grasp: bool) -> None:
        """A candidate's own trial was loaded: list its trials (re-trials, and pushes when it is a grasp)
        and what it can be compared with."""
        self.sources = trial_sources(candidate, journal=self._journal(), grasp=grasp)
        self._set_options(self.trial_choice, [s.label for s in self.sources], NOMINAL)
        self._refresh_compare_options(candidate)

    def describe(self, source: TrialSource) -> None:
        """State the perturbation of the trial loaded."""
        self.perturbation_text.content = (
            f"**{source.label}**: {source.description}" if source.description else "the candidate's own trial"
        )

    def open_trial(self, label: str, *, autoplay: bool = False) -> TrialPlayer | None:
        """Open one of the loaded candidate's trials (its own, a re-trial, a push) by label."""
        source = next((s for s in self.sources if s.label == label), None)
        if source is None:
            return None
        sources = self.sources
        player = self.reopen(source, autoplay=autoplay)
        self.sources = sources
        return player

    def _on_trial_choice(self) -> None:
        label = str(self.trial_choice.value)
        loaded = self.loaded_source()
        if loaded is not None and label != loaded.label:
            self.open_trial(label)

    @staticmethod
    def _set_options(handle: viser.GuiDropdownHandle, options: list[str], value: str) -> None:
        handle.options = tuple(options)
        handle.value = value

    def _refresh_compare_options(self, candidate: Candidate) -> None:
        own = [f"this candidate: {s.label}" for s in self.sources if s.label != NOMINAL]
        others = [f"candidate {c.id}" for c, _ in self.list_candidates() if c.id != candidate.id]
        self._set_options(self.choice, [NONE, *own, *others], NONE)

    # ------------------------------------------------------------------ a second trial

    def _on_compare_choice(self) -> None:
        choice = str(self.choice.value)
        if choice == NONE:
            self.clear_compare()
        elif self.source is None or self.source.label != choice:
            self.compare_with(choice)

    def compare_with(self, choice: str | Candidate) -> Timeline | None:
        """Show a second trial beside the loaded one: a Candidate, "candidate N", or "this candidate: <trial>"."""
        if self.loaded_timeline() is None:
            return None
        if isinstance(choice, Candidate):
            source = TrialSource(f"candidate {choice.id}", choice)
        elif choice.startswith("this candidate: "):
            label = choice.removeprefix("this candidate: ")
            found = next((s for s in self.sources if s.label == label), None)
            if found is None:
                return None
            source = dataclasses.replace(found, label=choice)
        else:
            wanted = int(choice.split()[-1])
            candidate = next((c for c, _ in self.list_candidates() if c.id == wanted), None)
            if candidate is None:
                return None
            source = TrialSource(choice, candidate)
        with self.context.lock:
            self.timeline = source.record(self.context.session.scene)
            self.source = source
        assert self.loaded_source() is not None
        self.show_ghost(True)
        self.update_table()
        self.redraw(frame=True)
        return self.timeline

    def update_table(self) -> None:
        """The loaded and the compared trial side by side, the differences marked (nothing when only one)."""
        a, b, source_a, source_b = self.loaded_timeline(), self.timeline, self.loaded_source(), self.source
        if a is None or b is None or source_a is None or source_b is None:
            return
        self.table.content = compare_table(
            a,
            b,
            labels=(f"candidate {a.candidate.id} {source_a.label}", source_b.label),
            descriptions=(source_a.description, source_b.description),
            config=self.context.session.scene.config,
        )

    def clear_compare(self) -> None:
        """Back to one trial."""
        self.timeline = None
        self.source = None
        self.table.content = ""
        self.show_ghost(False)
        if self.loaded_timeline() is not None:
            self.redraw(frame=True)
