"""Run by every Python process the tests start (conftest puts this folder on PYTHONPATH): it notes the MuJoCo
trials the process runs in the file GRASPSTUDIO_TRIAL_PROBE names, so that a test that runs trials through the
CLI or a worker pool is seen to."""

import os

if os.environ.get("GRASPSTUDIO_TRIAL_PROBE"):
    import trial_probe

    trial_probe.watch_imports()
