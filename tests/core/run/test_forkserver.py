"""The forkserver of the process pools: it preloads the engine, so a worker has it before its first task."""

from __future__ import annotations

import sys

from graspstudio.core.run import executors
from graspstudio.core.run.forkserver import WORKER_MODULE, start_worker_server, worker_context


def _engine_loaded(_: int) -> bool:
    return WORKER_MODULE in sys.modules and "mujoco" in sys.modules


def test_the_server_preloads_the_executors_module():
    assert executors.__name__ == WORKER_MODULE


def test_workers_forked_from_the_early_server_have_the_engine_before_their_first_task():
    start_worker_server()  # as the CLI does before it parses a worker command
    context = worker_context()
    assert context.get_start_method() == "forkserver"
    with context.Pool(1) as pool:
        assert pool.map(_engine_loaded, [0]) == [True]
