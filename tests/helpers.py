"""Helpers shared by the tests (plain functions and constants; the pytest fixtures stay in conftest.py)."""

from __future__ import annotations

import contextlib
import dataclasses
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from graspstudio.core.transforms import Pose, quat_from_axis_angle
from graspstudio.core.vocabulary import Candidate, Mode, TrialResult

REPO = Path(__file__).resolve().parents[1]
OBJECTS = REPO / "assets" / "objects"


MACHINE_FIELDS = tuple(f.name for f in dataclasses.fields(TrialResult) if not f.compare)
"""A result's figures of the machine that ran it, not of the trial (what results compare without)."""


def trial_fields(record: dict) -> dict:
    """A candidates.jsonl / robustness.jsonl record without MACHINE_FIELDS (runs compared across machines,
    executors and worker counts)."""
    return {k: v for k, v in record.items() if k not in MACHINE_FIELDS}


def random_pose(rng: np.random.Generator) -> Pose:
    """A pose within 10 cm of the origin, turned at random (for file round trips)."""
    q = rng.normal(size=4)
    return Pose.from_arrays(rng.uniform(-0.1, 0.1, 3), q / np.linalg.norm(q))


def bundled(name: str) -> Path:
    """Path of a bundled object."""
    return OBJECTS / f"{name}.stl"


def bar_candidate(pos, yaw_deg: float = 0.0, *, id: int = 0, mode: str = Mode.OUTER) -> Candidate:
    """The bundled bar (long axis object x) turned so that its 20 mm width lies along the closing axis,
    then turned `yaw_deg` more about the approach axis, its centre at `pos` in g_ref."""
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(90.0 + yaw_deg))
    return Candidate(id=id, mode=mode, gripper_T_object=Pose.from_arrays(pos, quat))


UNSETTLED_DISCOVERY = Candidate(
    id=4,
    mode=Mode.OUTER,
    gripper_T_object=Pose.from_arrays(
        [2.7836116764905086e-06, 0.0027497767226395543, -0.020836807980632605],
        [0.7069949478524137, 0.7069949478524138, -0.01257552031379845, 0.01257552031379845],
    ),
)
"""A candidate on the bundled cylinder made 0.5 kg in the Robotiq 2F-85 (UNSETTLED_CASE; the sampler's, seed 4,
id 4) that the default protocol first finds a discovery (it turns in the lift and settles) whose settled
pose, re-run, fails a push (its load margin is below 1 g): labelled bad. Under ramped pushes a settled pose
of the parallel jaw's bar holds as its discovery did."""
UNSETTLED_CASE = ("cylinder", "robotiq_2f85", ("object.mass_kg=0.5",))
"""(bundled object, gripper, config overrides) of UNSETTLED_DISCOVERY."""


_HOLD_LOCK = (
    "import sys, time\n"
    "from graspstudio.core.run.claim import lock_run_folder\n"
    "lock = lock_run_folder(sys.argv[1], shared=sys.argv[2] == 'shared')\n"
    "print('held', flush=True)\n"
    "time.sleep(600)\n"
)


@contextlib.contextmanager
def lock_held_by_another_process(run: Path, *, shared: bool) -> Iterator[Path]:
    """`run`'s lock held by another process for the block: shared as a reader holds it, else as a writer."""
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD_LOCK, str(run), "shared" if shared else "exclusive"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        yield run
    finally:
        holder.kill()
        holder.wait()
