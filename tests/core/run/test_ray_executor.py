"""The Ray backend gives the results of the process executor (a local Ray cluster started by the test)."""

from __future__ import annotations

import pytest
from helpers import bar_candidate, bundled, trial_fields

from graspstudio.core.config import Config
from graspstudio.core.run.executors import ProcessExecutor, SceneSpec

ray = pytest.importorskip("ray", reason="Ray is not installed: pip install 'graspstudio[ray]'")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_ray_matches_the_process_executor(local_ray):
    from graspstudio.core.run.ray_executor import RayExecutor

    candidates = [
        bar_candidate([x, 0.0, -0.015], yaw_deg=yaw, id=i)
        for i, (x, yaw) in enumerate([(0.0, 0.0), (0.002, 10.0), (0.0, 25.0), (0.0425, 0.0), (0.0, -30.0)])
    ]
    spec = SceneSpec(object_path=str(bundled("bar")), gripper="parallel_jaw", config=Config())
    strip = lambda r: trial_fields(r.to_dict())  # noqa: E731
    with RayExecutor(chunk_size=2) as executor:
        on_ray = sorted((strip(r) for r in executor.run(spec, candidates)), key=lambda r: r["id"])
    with ProcessExecutor(2) as executor:
        on_processes = sorted((strip(r) for r in executor.run(spec, candidates)), key=lambda r: r["id"])
    assert on_ray == on_processes
    assert ray.is_initialized()  # the executor joined the test's cluster and left it running
