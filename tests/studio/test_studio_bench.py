"""graspstudio.studio.bench: the committed benchmark numbers hold (10,000 markers load and re-filter in <= 1 s of
server time; the real-time playback numbers are asserted in test_studio_playback and the browser test)."""

from __future__ import annotations

import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from graspstudio.studio.bench import bench_markers


def test_ten_thousand_markers_load_and_refilter_within_a_second():
    numbers = bench_markers(10_000)
    assert numbers["shown_after_filter"] == 7_500  # the filter really changed what is drawn
    assert numbers["load_s"] + numbers["filter_s"] <= 1.0, numbers
    assert numbers["unfilter_s"] <= 1.0, numbers
