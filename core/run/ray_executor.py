"""The Ray backend: the same trials as tasks on a Ray cluster (`pip install graspstudio[ray]`).

Tasks are (object, chunk of candidates or of robustness re-trial requests). The mesh file travels through Ray's object store, so worker
nodes need no shared filesystem; each worker process compiles the scene once and keeps it.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterator, Sequence

from graspstudio.core.errors import GraspStudioError
from graspstudio.core.formats.fileio import atomic_write_bytes
from graspstudio.core.run.executors import (
    Executor,
    RequestResult,
    SceneSpec,
    TrialItem,
    chunk_size_for,
    run_items,
)
from graspstudio.core.sim.perturbation import TrialRequest
from graspstudio.core.sim.scene import Scene
from graspstudio.core.vocabulary import Candidate, TrialResult

# Per worker process: scenes by (mesh sha256, gripper, config).
_SCENES: dict[tuple[str, str, Any], Scene] = {}


def _worker_scene(spec: SceneSpec, mesh_bytes: bytes) -> Scene:
    digest = hashlib.sha256(mesh_bytes).hexdigest()
    key = (digest, spec.gripper, spec.config)
    if key not in _SCENES:
        local = Path(tempfile.gettempdir()) / "graspstudio-ray" / digest / Path(spec.object_path).name
        if not local.exists():
            local.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(local, mesh_bytes)
        _SCENES[key] = replace(spec, object_path=str(local)).build()
    return _SCENES[key]


def _run_chunk(
    spec: SceneSpec, mesh_bytes: bytes, candidates: Sequence[TrialItem]
) -> list[TrialResult | RequestResult]:
    return run_items(_worker_scene(spec, mesh_bytes), candidates)


class RayExecutor(Executor):
    """Runs chunks of candidates as Ray tasks; connects to `address` (or starts a local Ray)."""

    def __init__(
        self, address: str | None = None, *, num_cpus: int | None = None, chunk_size: int | None = None
    ) -> None:
        try:
            import ray  # lazy: Ray is an optional extra
        except ImportError:
            raise GraspStudioError("the Ray executor needs Ray: pip install 'graspstudio[ray]'") from None
        self._ray = ray
        self.address = address
        self.num_cpus = num_cpus
        self.chunk_size = chunk_size
        self._started_here = False

    def start(self, spec: SceneSpec | None = None, *, prepared: object = None) -> None:
        """Connect to (or start) Ray ahead of the first tasks."""
        self._connect()

    def _connect(self) -> None:
        ray = self._ray
        if ray.is_initialized():
            return
        try:
            ray.init(
                address=self.address,
                num_cpus=self.num_cpus if self.address is None else None,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise GraspStudioError(f"cannot connect to Ray at {self.address or 'a new local cluster'}: {exc}") from None
        self._started_here = True

    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Submit every chunk, then yield results chunk by chunk as tasks finish."""
        yield from self._submit(spec, candidates)

    def run_requests(self, spec: SceneSpec, requests: Sequence[TrialRequest]) -> Iterator[RequestResult]:
        """Robustness re-trials as tasks like candidates; yield (key, result) as tasks finish."""
        yield from self._submit(spec, requests)

    def _submit(self, spec: SceneSpec, items: Sequence[TrialItem]) -> Iterator:
        if not items:
            return
        self._connect()
        ray = self._ray
        workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        size = self.chunk_size or chunk_size_for(len(items), workers)
        remote = ray.remote(num_cpus=1)(_run_chunk)
        spec_ref = ray.put(spec)
        mesh_ref = ray.put(Path(spec.object_path).read_bytes())
        pending = [remote.remote(spec_ref, mesh_ref, list(items[i : i + size])) for i in range(0, len(items), size)]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for results in ray.get(done):
                yield from results

    def close(self) -> None:
        """Shut down a local Ray this executor started (a cluster it joined keeps running)."""
        if self._started_here and self._ray.is_initialized():
            self._ray.shutdown()
            self._started_here = False
