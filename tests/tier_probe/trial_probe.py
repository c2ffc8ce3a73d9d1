"""Notices MuJoCo trials: every trial builds one TrialState (start_trial does, and only it), and the bench runs
its batched trials through mujoco.rollout. conftest wraps those in the test process; sitecustomize.py wraps them
in every Python process the tests start (CLI runs, pool workers), each noting a trial as a line of a file."""

from __future__ import annotations

import functools
import importlib.abc
import importlib.machinery
import os
import sys
from types import ModuleType
from typing import Callable

ENV = "GRASPSTUDIO_TRIAL_PROBE"
"""The file a process the tests started appends a line to for each trial it begins (set by conftest)."""

TRIAL_ENTRIES = {
    "graspstudio.core.sim.state": (("TrialState", "__init__"),),
    "mujoco.rollout": (("rollout",), ("Rollout", "rollout")),
}
"""Module -> the attributes every trial passes through (looked up at call time, so wrapping them catches callers
that imported the names)."""


def wrap(module: ModuleType, on_trial: Callable[[], None]) -> None:
    """Make the module's trial entries call `on_trial()` before they run (once: a wrapped entry is left)."""
    for *owners, name in TRIAL_ENTRIES[module.__name__]:
        owner = functools.reduce(getattr, owners, module)
        original = getattr(owner, name)
        if not getattr(original, "noting_trials", False):
            setattr(owner, name, _noting(original, on_trial))


def _noting(original: Callable, on_trial: Callable[[], None]) -> Callable:
    @functools.wraps(original)
    def noted(*args, **kwargs):
        on_trial()
        return original(*args, **kwargs)

    noted.noting_trials = True
    return noted


def note_in_file() -> None:
    """Append this process's id to the file ENV names (read when called: a process may be given a new one)."""
    path = os.environ.get(ENV)
    if path:
        with open(path, "a", encoding="ascii") as file:
            file.write(f"{os.getpid()}\n")


class _WrapOnImport(importlib.abc.MetaPathFinder):
    """Finds the TRIAL_ENTRIES modules as the path finder would, and wraps them once they have run."""

    noting_trials = True  # (conftest imports this file under another name than sitecustomize does)

    def find_spec(self, fullname, path, target=None):
        if fullname not in TRIAL_ENTRIES:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is None or not hasattr(spec.loader, "exec_module"):
            return spec
        exec_module = spec.loader.exec_module

        def exec_and_wrap(module):
            exec_module(module)
            wrap(module, note_in_file)

        spec.loader.exec_module = exec_and_wrap
        return spec


def watch_imports() -> None:
    """Wrap the trial entries of this process when (if ever) their modules are imported."""
    for name in TRIAL_ENTRIES:
        if name in sys.modules:
            wrap(sys.modules[name], note_in_file)
    if not any(getattr(finder, "noting_trials", False) for finder in sys.meta_path):
        sys.meta_path.insert(0, _WrapOnImport())
