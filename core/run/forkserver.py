"""The forkserver that process pools fork their workers from (core/run/executors.py).

A clean server process (none of this process's MuJoCo or GL state, as with spawn) imports the engine once
and forks each worker from it, so that the workers do not each import it again. Its imports take about a
second: a command that will need a pool starts it first (`start_worker_server`), so that they run on the
other core while this process does its own imports, prepares and samples. Light on purpose: importing
this module imports no part of the engine.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import multiprocessing.forkserver
import os

WORKER_MODULE = "graspstudio.core.run.executors"
"""What the server imports before it forks a worker: the executors and, through them, the whole engine."""


def available_cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_context() -> multiprocessing.context.ForkServerContext:
    """The multiprocessing context of the worker pools: the forkserver, preloading the engine."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([WORKER_MODULE])
    return context


def start_worker_server() -> None:
    """Start the forkserver now (it imports the engine in its own process); pools made later fork from it."""
    worker_context()
    multiprocessing.forkserver.ensure_running()
