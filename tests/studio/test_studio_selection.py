"""graspstudio.studio.selection: the observable selected candidate."""

from __future__ import annotations

from helpers import bar_candidate

from graspstudio.studio.selection import Selection


def test_subscribers_hear_each_change_once():
    selection = Selection()
    heard = []
    selection.subscribe(lambda s: heard.append(s.candidate_id))
    candidate = bar_candidate([0.0, 0.0, -0.015], id=4)
    selection.set(candidate)
    selection.set(candidate)  # no change: nobody is told
    assert selection.candidate is candidate and selection.result is None and heard == [4]
    selection.clear()
    assert selection.candidate is None and heard == [4, None]
