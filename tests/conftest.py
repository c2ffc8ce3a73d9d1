"""Shared fixtures: bundled objects, the default gripper, compiled scenes (built once per session)."""

from __future__ import annotations

import pytest
from helpers import UNSETTLED_CASE, bundled

from graspstudio.core.config import Config, ObjectConfig, TrialConfig
from graspstudio.core.formats.tables import load_config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper, load_gripper
from graspstudio.core.sim.scene import build_scene

PAPER = Config().replace(trial=TrialConfig(protocol="paper"))


@pytest.fixture(scope="session")
def bar_object():
    return prepare_object(bundled("bar"), ObjectConfig())


@pytest.fixture(scope="session")
def ring_object():
    return prepare_object(bundled("ring"), ObjectConfig())


@pytest.fixture(scope="session")
def bar_scene(bar_object):
    return build_scene(bar_object, ParallelJawGripper(), Config())


@pytest.fixture(scope="session")
def unsettled_scene():
    """The scene of helpers.UNSETTLED_CASE: where UNSETTLED_DISCOVERY is a discovery that fails re-validation."""
    name, gripper, overrides = UNSETTLED_CASE
    config = load_config(None, list(overrides))
    try:
        hand = load_gripper(gripper)
    except Exception as exc:  # the Menagerie files come from test-only packages
        pytest.skip(f"{gripper} is not available here ({exc})")
    return build_scene(prepare_object(bundled(name), config.object), hand, config)


@pytest.fixture(scope="session")
def paper_bar_scene(bar_object):
    """The bar under the `paper` protocol (for tests of paper-era labels and scores)."""
    return build_scene(bar_object, ParallelJawGripper(), PAPER)


@pytest.fixture(scope="session")
def ring_scene(ring_object):
    return build_scene(ring_object, ParallelJawGripper(), Config())
