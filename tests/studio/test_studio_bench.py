"""graspstudio.studio.bench: the benchmarks measure what they say (the figures themselves are the
benchmark's output, `graspstudio bench`; no test judges a speed)."""

from __future__ import annotations

import math

import pytest

from graspstudio.studio.bench import BROWSER_FIGURES, bench_browser, bench_markers, browser_problem


def test_the_marker_benchmark_loads_and_refilters_every_candidate():
    numbers = bench_markers(1_000)
    assert numbers["candidates"] == 1_000
    assert numbers["shown_after_filter"] == 750  # the filter really changed what is drawn (a quarter are inner)
    assert all(math.isfinite(numbers[key]) for key in ("load_s", "filter_s", "unfilter_s"))  # reported, not judged


@pytest.mark.skipif(browser_problem() is not None, reason=f"no browser: {browser_problem()}")
def test_the_browser_benchmark_measures_what_the_page_receives():
    numbers = bench_browser()
    assert set(numbers) == set(BROWSER_FIGURES), numbers
    # The whole trial played: the hold ends at 2.7 s, the default protocol's six 0.3 s pushes follow.
    assert numbers["sim_s"] == pytest.approx(2.7 + 6 * 0.3, abs=1e-6)


def test_the_click_benchmark_times_the_details_of_the_clicked_marker():
    from graspstudio.studio.bench import bench_marker_click

    numbers = bench_marker_click(500, clicks=5)
    assert numbers["candidates"] == 500 and numbers["clicks"] == 5
    assert all(
        math.isfinite(numbers[k]) for k in ("all_median_ms", "all_max_ms", "nearest_median_ms", "nearest_max_ms")
    )
