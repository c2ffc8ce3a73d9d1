"""The playback panel's re-trials and comparison: the loaded candidate's own trial, its robustness
re-trials (robustness.jsonl) and disturbance pushes, one of them opened by label; and a second trial
(another candidate, a re-trial or a push) on the same timeline, drawn as a ghost with its plots overlaid
and the details side by side, the differences marked (studio/compare.py).

`TrialCompare` is a part of `PlaybackPanel` (panels/playback.py), which owns the widgets and the state
it reads."""

from __future__ import annotations

import dataclasses
from typing import Callable

import viser

from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.compare import compare_table
from graspstudio.studio.context import StudioContext
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.trials import NOMINAL, TrialSource
from graspstudio.studio.trialview import TrialView

NONE = "none"
"""The Compare with choice of no second trial."""


class TrialCompare:
    """Opens the loaded candidate's re-trials and compares a second trial with the loaded one."""

    context: StudioContext
    list_candidates: Callable[[], list[tuple[Candidate, TrialResult | None]]]
    timeline: Timeline | None
    source: TrialSource | None
    candidate: Candidate | None
    batch_result: TrialResult | None
    compare_timeline: Timeline | None
    compare_source: TrialSource | None
    sources: list[TrialSource]
    view_b: TrialView | None
    trial_choice: viser.GuiDropdownHandle
    compare_choice: viser.GuiDropdownHandle
    compare_text: viser.GuiMarkdownHandle

    load: Callable[..., TrialPlayer]
    """PlaybackPanel.load."""
    _redraw: Callable[..., None]
    """TrialDrawing._redraw."""

    def open_trial(self, label: str, *, autoplay: bool = False) -> TrialPlayer | None:
        """Open one of the loaded candidate's trials (its own, a re-trial, a push) by label."""
        if self.candidate is None:
            return None
        source = next((s for s in self.sources if s.label == label), None)
        if source is None:
            return None
        candidate, batch = self.candidate, self.batch_result
        sources = self.sources
        player = self.load(
            candidate, batch_result=batch if label == NOMINAL else None, autoplay=autoplay, source=source
        )
        self.sources = sources
        return player

    def _on_trial_choice(self) -> None:
        label = str(self.trial_choice.value)
        if self.source is not None and label != self.source.label:
            self.open_trial(label)

    @staticmethod
    def _set_options(handle: viser.GuiDropdownHandle, options: list[str], value: str) -> None:
        handle.options = tuple(options)
        handle.value = value

    def _refresh_compare_options(self) -> None:
        own = [f"this candidate: {s.label}" for s in self.sources if s.label != NOMINAL]
        others = [
            f"candidate {c.id}"
            for c, _ in self.list_candidates()
            if self.candidate is None or c.id != self.candidate.id
        ]
        self._set_options(self.compare_choice, [NONE, *own, *others], NONE)

    def _on_compare_choice(self) -> None:
        choice = str(self.compare_choice.value)
        if choice == NONE:
            self.clear_compare()
        elif self.compare_source is None or self.compare_source.label != choice:
            self.compare_with(choice)

    def compare_with(self, choice: str | Candidate) -> Timeline | None:
        """Show a second trial beside the loaded one: a Candidate, "candidate N", or "this candidate: <trial>"."""
        if self.timeline is None:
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
            self.compare_timeline = source.record(self.context.session.scene)
            self.compare_source = source
        assert self.view_b is not None and self.source is not None
        self.view_b.visible = True
        self._update_compare_text()
        self._redraw(frame=True)
        return self.compare_timeline

    def _update_compare_text(self) -> None:
        a, b, source_a, source_b = self.timeline, self.compare_timeline, self.source, self.compare_source
        if a is None or b is None or source_a is None or source_b is None:
            return
        self.compare_text.content = compare_table(
            a,
            b,
            labels=(f"candidate {a.candidate.id} {source_a.label}", source_b.label),
            descriptions=(source_a.description, source_b.description),
        )

    def clear_compare(self) -> None:
        """Back to one trial."""
        self.compare_timeline = None
        self.compare_source = None
        self.compare_text.content = ""
        if self.view_b is not None:
            self.view_b.visible = False
        if self.timeline is not None:
            self._redraw(frame=True)
