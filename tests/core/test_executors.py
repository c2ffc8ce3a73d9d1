"""Executors: worker processes give exactly the results of one process."""

from __future__ import annotations

from conftest import bar_candidate, bundled
from graspstudio.core.config import Config
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec, SerialExecutor, chunk_size_for


def _strip(result):
    record = result.to_dict()
    record.pop("wall_time_s")
    return record


def test_two_workers_match_one_process():
    candidates = [bar_candidate([x, 0.0, -0.015], yaw_deg=yaw, id=i) for i, (x, yaw) in enumerate(
        [(0.0, 0.0), (0.002, 10.0), (0.0, 25.0), (0.0425, 0.0), (0.0, -30.0), (0.001, 5.0)]
    )]
    spec = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=Config())
    serial = sorted((_strip(r) for r in SerialExecutor().run(spec, candidates)), key=lambda r: r["id"])
    parallel = sorted((_strip(r) for r in ProcessExecutor(2, chunk_size=2).run(spec, candidates)), key=lambda r: r["id"])
    assert serial == parallel
    assert [r["id"] for r in serial] == list(range(len(candidates)))


def test_chunks_balance_the_workers():
    assert chunk_size_for(10, 2) == 1
    assert chunk_size_for(1000, 2) == 15
    assert chunk_size_for(100000, 2) == 16
    assert chunk_size_for(100, 2) == 1
