"""The selected candidate, as an observable value: the candidates panel sets it, the playback and
recording panels read it, and anyone may subscribe to hear when it changes. No viser here."""

from __future__ import annotations

import threading
from typing import Callable

from graspstudio.core.vocabulary import Candidate, TrialResult

SelectionCallback = Callable[["Selection"], None]


class Selection:
    """The selected candidate (None: nothing) and its batch result, if it has one yet."""

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._candidate: Candidate | None = None
        self._result: TrialResult | None = None
        self._subscribers: list[SelectionCallback] = []

    @property
    def candidate(self) -> Candidate | None:
        """The selected candidate."""
        return self._candidate

    @property
    def result(self) -> TrialResult | None:
        """The batch result of the selected candidate (None until it is validated)."""
        return self._result

    @property
    def candidate_id(self) -> int | None:
        """Id of the selected candidate."""
        return None if self._candidate is None else self._candidate.id

    def set(self, candidate: Candidate | None, result: TrialResult | None = None) -> None:
        """Select `candidate` (None clears); subscribers hear of it when something changed."""
        with self._lock:
            if candidate is self._candidate and result is self._result:
                return
            self._candidate, self._result = candidate, (result if candidate is not None else None)
            subscribers = list(self._subscribers)
        for callback in subscribers:
            callback(self)

    def clear(self) -> None:
        """Select nothing."""
        self.set(None)

    def subscribe(self, callback: SelectionCallback) -> None:
        """Call `callback(selection)` after every change (on the thread that made it)."""
        with self._lock:
            self._subscribers.append(callback)
