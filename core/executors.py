"""Executors run trials for a list of candidates and yield the results in candidate order.

An executor gets a `SceneSpec` (small, picklable) rather than a compiled scene, so that workers in
other processes or on other machines compile the scene themselves, once each.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Iterator, Sequence

from core.candidates import Candidate
from core.config import Config
from core.scene import Scene, build_scene
from core.trial import TrialResult, run_trial


@dataclass(frozen=True)
class SceneSpec:
    """What a worker needs to rebuild the scene: the object file, the gripper name or file, the config."""

    object_path: str
    gripper: str
    config: Config = field(default_factory=Config)

    def build(self) -> Scene:
        """Prepare the object (the decomposition comes from the cache) and compile the scene."""
        from core.grippers import load_gripper
        from core.objects import prepare_object

        return build_scene(prepare_object(self.object_path, self.config.object), load_gripper(self.gripper), self.config)


class Executor(abc.ABC):
    """Runs trials; subclasses decide where (this process, worker processes, a Ray cluster)."""

    @abc.abstractmethod
    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Yield one result per candidate, in candidate order, as they become available."""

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
        scene = self._scene if self._scene is not None else spec.build()
        data = scene.new_data()
        for candidate in candidates:
            yield run_trial(scene, candidate, data=data)
