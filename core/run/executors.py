"""Executors run trials for a list of candidates and yield each result as it finishes.

Results may arrive out of candidate order (worker pools); callers that need candidate order sort by
`candidate_id` (the pipeline does).

An executor gets a `SceneSpec` (small, picklable) rather than a compiled scene, so that workers in
other processes or on other machines compile the scene themselves, once each.

`run` validates plain candidates; `run_requests` runs `TrialRequest`s (a candidate plus a perturbation
of the scene and the disturbance test on or off: the robustness re-trials) through the same workers and
the same `run_trial`, and yields `(request.key, result)` pairs. Candidates are labelled with
`label_candidate` (core/sim/label.py): under the `default` protocol a discovery is re-validated from its
settled pose in the same worker, so every executor gives the same labels.
"""

from __future__ import annotations

import abc
import multiprocessing.pool
import os
import resource
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Hashable, Iterator, Sequence, Union

from graspstudio.core.config import Config
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.grippers import load_gripper
from graspstudio.core.run.forkserver import available_cores, worker_context
from graspstudio.core.run.mujoco_log import route_mujoco_warnings
from graspstudio.core.sim.label import label_candidate
from graspstudio.core.sim.perturbation import TrialRequest, run_request
from graspstudio.core.sim.scene import Scene, build_scene
from graspstudio.core.vocabulary import Candidate, TrialResult

RequestResult = tuple[Hashable, TrialResult]
"""What `run_requests` yields: the request's key and its result."""
TrialItem = Union[Candidate, TrialRequest]
ProgressCallback = Callable[[int, int, TrialResult], None]
"""Called as trials finish: (trials finished, trials in all, the result that just finished)."""


@dataclass(frozen=True)
class SceneSpec:
    """What a worker needs to rebuild the scene: the object file, the gripper name or file, the config."""

    object_path: str
    gripper: str
    config: Config = field(default_factory=Config)

    def build(self) -> Scene:
        """Prepare the object (the decomposition comes from the cache) and compile the scene."""
        return build_scene(
            prepare_object(self.object_path, self.config.object),
            load_gripper(self.gripper),
            self.config,
        )


class Executor(abc.ABC):
    """Runs trials; subclasses decide where (this process, worker processes, a Ray cluster).

    Use it as a context manager (or call `close`) to release its workers.
    """

    @abc.abstractmethod
    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Yield one result per candidate as each becomes available (any order)."""

    def run_requests(self, spec: SceneSpec, requests: Sequence[TrialRequest]) -> Iterator[RequestResult]:
        """Yield `(key, result)` per request as each becomes available (any order).

        This default runs them one after the other in this process; the pools fan them out."""
        yield from SerialExecutor().run_requests(spec, requests)

    def start(self, spec: SceneSpec | None = None, *, prepared: PreparedObject | None = None) -> None:
        """Get workers ready ahead of `run` (and, given `spec`, compile its scene), while the caller samples.

        `prepared` is the spec's object already prepared by the caller: workers that can be handed it
        build their scene from it instead of preparing the mesh again."""

    def close(self) -> None:
        """Release workers."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """HST: one process, one thread; the scene is compiled once (or passed in already compiled)."""

    def __init__(self, scene: Scene | None = None) -> None:
        self._scene = scene

    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Run the trials one after the other in this process."""
        scene = self._scene_for(spec)
        data = scene.new_data()
        for candidate in candidates:
            yield label_candidate(scene, candidate, data=data)

    def run_requests(self, spec: SceneSpec, requests: Sequence[TrialRequest]) -> Iterator[RequestResult]:
        """Run the requests one after the other in this process (on the scene passed in, if any)."""
        if not requests:
            return
        scene = self._scene_for(spec)
        data = scene.new_data()
        for request in requests:
            yield request.key, run_request(scene, request, data=data)

    def _scene_for(self, spec: SceneSpec) -> Scene:
        """The scene passed in where it has the spec's config (the audit's half-timestep spec has another)."""
        if self._scene is not None and self._scene.config == spec.config:
            return self._scene
        return spec.build()


def chunk_size_for(num_candidates: int, workers: int) -> int:
    """Chunks small enough that no worker idles long at the end, large enough to keep messaging negligible."""
    return max(1, min(16, num_candidates // (workers * 32)))


# Compiled scenes of this worker process, by spec: a pool serves many runs (a batch) without recompiling.
_WORKER_SCENES: dict[SceneSpec, Scene] = {}


def run_items(scene: Scene, items: Sequence[TrialItem]) -> list[TrialResult | RequestResult]:
    """A chunk's trials on one scene: a result per candidate, a (key, result) pair per TrialRequest."""
    data = scene.new_data()
    return [
        label_candidate(scene, item, data=data)
        if isinstance(item, Candidate)
        else (item.key, run_request(scene, item, data=data))
        for item in items
    ]


# Objects prepared by the parent, handed to this worker when its pool started (no re-preparation).
_WORKER_PREPARED: dict[SceneSpec, PreparedObject] = {}


def _warm_worker(spec: SceneSpec, prepared: PreparedObject | None) -> None:
    if prepared is not None and spec not in _WORKER_SCENES:
        _WORKER_PREPARED[spec] = prepared
    _worker_scene(spec)


def _worker_scene(spec: SceneSpec) -> Scene:
    scene = _WORKER_SCENES.get(spec)
    if scene is None:
        prepared = _WORKER_PREPARED.pop(spec, None)
        if prepared is None:
            scene = spec.build()
        else:
            scene = build_scene(prepared, load_gripper(spec.gripper), spec.config)
        _WORKER_SCENES[spec] = scene
    return scene


def _run_chunk(spec: SceneSpec, candidates: Sequence[TrialItem]) -> list[TrialResult | RequestResult]:
    return run_items(_worker_scene(spec), candidates)


class ProcessExecutor(Executor):
    """HMT: worker processes (spawned once, kept until `close`), each compiling a scene once per spec."""

    def __init__(self, workers: int | None = None, *, chunk_size: int | None = None) -> None:
        self.workers = workers or available_cores()
        self.chunk_size = chunk_size
        self._pool_future: Future | None = None
        self._starter: ThreadPoolExecutor | None = None

    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Fan the candidates out in chunks; yield results chunk by chunk as workers finish them."""
        yield from self._fan_out(spec, candidates)

    def run_requests(self, spec: SceneSpec, requests: Sequence[TrialRequest]) -> Iterator[RequestResult]:
        """Fan the requests out in chunks like candidates; yield (key, result) as workers finish them."""
        yield from self._fan_out(spec, requests)

    def start(self, spec: SceneSpec | None = None, *, prepared: PreparedObject | None = None) -> None:
        """Start the workers and, given `spec`, have them compile its scene (from `prepared`, this process's
        prepared object, so that the mesh is not prepared again); returns at once.

        Both happen in a thread of this process, in that order: making the pool waits for the forkserver's
        imports (core/run/forkserver.py) and the caller need not. `run_job` calls it before it prepares
        the object, then with the spec before it samples, so the workers compile while it samples."""
        if self._pool_future is None:
            self._starter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="graspstudio-pool")
            self._pool_future = self._starter.submit(
                worker_context().Pool, self.workers, initializer=route_mujoco_warnings
            )
        if spec is not None:
            self._starter.submit(self._warm, spec, prepared)

    def _warm(self, spec: SceneSpec, prepared: PreparedObject | None) -> None:
        for _ in range(self.workers):  # a worker that gets none compiles on its first chunk
            self._pool().apply_async(_warm_worker, (spec, prepared))

    def _fan_out(self, spec: SceneSpec, items: Sequence[TrialItem]) -> Iterator:
        if not items:
            return
        self.start()
        size = self.chunk_size or chunk_size_for(len(items), self.workers)
        chunks = [(spec, list(items[i : i + size])) for i in range(0, len(items), size)]
        for results in self._pool().imap_unordered(_star_run_chunk, chunks):
            yield from results

    def worker_peak_rss_mb(self) -> dict[int, float]:
        """Peak resident memory (MB) of each worker process so far, by pid (empty before `start`)."""
        if self._pool_future is None:
            return {}
        return dict(self._pool().map(_peak_rss_mb, range(4 * self.workers), chunksize=1))

    def close(self) -> None:
        """Stop the worker processes."""
        if self._pool_future is not None:
            self._starter.shutdown(wait=True)  # a scene it was asked to compile is queued before the end
            pool = self._pool()
            pool.terminate()
            pool.join()
            self._pool_future = None

    def _pool(self) -> multiprocessing.pool.Pool:
        """The worker pool, once made (`start` makes it in a thread)."""
        self.start()
        return self._pool_future.result()


def _peak_rss_mb(_: int) -> tuple[int, float]:
    time.sleep(0.05)  # long enough that every worker takes one of these tasks
    try:
        # VmHWM starts afresh at exec; ru_maxrss would keep the forked parent's size.
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return os.getpid(), int(line.split()[1]) / 1024
    except OSError:
        pass
    return os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _star_run_chunk(args: tuple[SceneSpec, Sequence[TrialItem]]) -> list[TrialResult | RequestResult]:
    return _run_chunk(*args)


def make_executor(workers: int | None) -> Executor:
    """`workers == 1` is HST in this process; more (default: all cores) is a process pool."""
    workers = workers or available_cores()
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)
