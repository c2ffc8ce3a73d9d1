"""graspstudio's validation engine: prepare an object, load a gripper, build a scene, sample and validate.

`graspstudio.core` never imports the studio or viser. Its public API is listed in `__all__` and loaded
on first use: offscreen rendering needs `MUJOCO_GL` chosen before mujoco is imported, so importing this
package only makes that choice (cheaply) and imports nothing heavy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from graspstudio.core.render.backend import select_gl_backend as _select_gl_backend

_select_gl_backend()

# name -> module that defines it
_API = {
    # configuration and errors
    "Config": "graspstudio.core.config",
    "load_config": "graspstudio.core.formats.tables",
    "GraspStudioError": "graspstudio.core.errors",
    "InputError": "graspstudio.core.errors",
    "ObjectError": "graspstudio.core.errors",
    "ConfigError": "graspstudio.core.errors",
    "GripperError": "graspstudio.core.errors",
    "GraspFileError": "graspstudio.core.errors",
    # geometry
    "Pose": "graspstudio.core.transforms",
    "PreparedObject": "graspstudio.core.geometry.objects",
    "prepare_object": "graspstudio.core.geometry.objects",
    # grippers
    "Gripper": "graspstudio.core.grippers.base",
    "load_gripper": "graspstudio.core.grippers",
    "known_grippers": "graspstudio.core.grippers",
    # simulation
    "Scene": "graspstudio.core.sim.scene",
    "build_scene": "graspstudio.core.sim.scene",
    "TrialState": "graspstudio.core.sim.state",
    "TrialResult": "graspstudio.core.vocabulary",
    "start_trial": "graspstudio.core.sim.trial",
    "step_trial": "graspstudio.core.sim.trial",
    "run_trial": "graspstudio.core.sim.trial",
    "Timeline": "graspstudio.core.sim.timeline",
    "record_timeline": "graspstudio.core.sim.timeline",
    "Verdict": "graspstudio.core.vocabulary",
    "Explanation": "graspstudio.core.sim.explain",
    "explain": "graspstudio.core.sim.explain",
    # sampling
    "Candidate": "graspstudio.core.vocabulary",
    "sample_candidates": "graspstudio.core.sampling.sampler",
    "read_candidates": "graspstudio.core.formats.candidates",
    "write_candidates": "graspstudio.core.formats.candidates",
    # validation into a run folder
    "validate_into_folder": "graspstudio.core.run.pipeline",
    "open_run_folder": "graspstudio.core.run.folder",
    # grasp files
    "Grasp": "graspstudio.core.vocabulary",
    "GraspSet": "graspstudio.core.vocabulary",
    "read_grasps": "graspstudio.core.formats.grasp_file",
    "write_grasps": "graspstudio.core.formats.grasp_file",
}

__all__ = sorted(_API)


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'graspstudio.core' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from graspstudio.core.config import Config
    from graspstudio.core.errors import (
        ConfigError,
        GraspFileError,
        GraspStudioError,
        GripperError,
        InputError,
        ObjectError,
    )
    from graspstudio.core.formats.candidates import read_candidates, write_candidates
    from graspstudio.core.formats.grasp_file import read_grasps, write_grasps
    from graspstudio.core.formats.tables import load_config
    from graspstudio.core.geometry.objects import PreparedObject, prepare_object
    from graspstudio.core.grippers import known_grippers, load_gripper
    from graspstudio.core.grippers.base import Gripper
    from graspstudio.core.run.folder import open_run_folder
    from graspstudio.core.run.pipeline import validate_into_folder
    from graspstudio.core.sampling.sampler import sample_candidates
    from graspstudio.core.sim.explain import Explanation, explain
    from graspstudio.core.sim.scene import Scene, build_scene
    from graspstudio.core.sim.state import TrialState
    from graspstudio.core.sim.timeline import Timeline, record_timeline
    from graspstudio.core.sim.trial import run_trial, start_trial, step_trial
    from graspstudio.core.transforms import Pose
    from graspstudio.core.vocabulary import Candidate, Grasp, GraspSet, TrialResult, Verdict
