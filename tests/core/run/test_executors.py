"""Executors: worker processes give exactly the results of one process."""

from __future__ import annotations

import math

import pytest
from helpers import bar_candidate, bundled, trial_fields

from graspstudio.core.config import Config
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor, chunk_size_for


def _strip(result):
    return trial_fields(result.to_dict())


def test_two_workers_match_one_process():
    candidates = [
        bar_candidate([x, 0.0, -0.015], yaw_deg=yaw, id=i)
        for i, (x, yaw) in enumerate(
            [(0.0, 0.0), (0.002, 10.0), (0.0, 25.0), (0.0425, 0.0), (0.0, -30.0), (0.001, 5.0)]
        )
    ]
    spec = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=Config())
    with SerialExecutor() as executor:
        serial = sorted((_strip(r) for r in executor.run(spec, candidates)), key=lambda r: r["id"])
    with ProcessExecutor(2, chunk_size=2) as executor:
        parallel = sorted((_strip(r) for r in executor.run(spec, candidates)), key=lambda r: r["id"])
        # The same pool serves a second run (a batch) and gives the same results again.
        again = sorted((_strip(r) for r in executor.run(spec, candidates[::-1])), key=lambda r: r["id"])
    assert serial == parallel == again
    assert [r["id"] for r in serial] == list(range(len(candidates)))


@pytest.mark.parametrize("workers", [1, 2, 16])
@pytest.mark.parametrize("count", [1, 10, 100, 1000, 100_000])
def test_chunks_keep_every_worker_busy_to_the_end(count, workers):
    size = chunk_size_for(count, workers)
    chunks = math.ceil(count / size)
    # Enough chunks that the last ones are a small part of each worker's share (or one per candidate).
    assert chunks >= min(count, 32 * workers)
    assert size >= 1


def test_chunks_grow_with_the_work_so_messaging_stays_small():
    assert chunk_size_for(100_000, 2) > chunk_size_for(1000, 2) > chunk_size_for(100, 2)
