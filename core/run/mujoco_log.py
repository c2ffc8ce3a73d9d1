"""MuJoCo's warnings go to graspstudio's log, never to a MUJOCO_LOG.TXT in the working folder.

MuJoCo reports a warning (a simulation that blew up, a huge value in a state) by printing it and appending it
to MUJOCO_LOG.TXT in the current folder: a file no command was asked to write. `route_mujoco_warnings`
hands them to the `graspstudio` logger instead (at INFO: a trial that goes unstable is an outcome, not a
problem of the run; `--debug` shows them). The CLI routes them in its process, the worker pools in theirs.
"""

from __future__ import annotations

import logging

import mujoco

logger = logging.getLogger(__name__)


def _log_warning(message: str) -> None:
    logger.info("MuJoCo: %s", " ".join(str(message).split()))


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings of this process to the log (idempotent)."""
    if mujoco.get_mju_user_warning() is not _log_warning:
        mujoco.set_mju_user_warning(_log_warning)
