"""MuJoCo's warnings go to graspstudio's log, never to a MUJOCO_LOG.TXT in the working folder."""

from __future__ import annotations

import logging

import mujoco

from graspstudio.core.run.mujoco_log import route_mujoco_warnings

BALL = "<mujoco><worldbody><body><freejoint/><geom size='0.01'/></body></worldbody></mujoco>"


def test_a_simulation_that_blows_up_logs_its_warning_and_writes_no_file(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    route_mujoco_warnings()
    model = mujoco.MjModel.from_xml_string(BALL)
    data = mujoco.MjData(model)
    data.qpos[0] = 1e300  # a candidate 10³⁰⁰ m away: MuJoCo warns of a huge value and resets the state
    with caplog.at_level(logging.INFO, logger="graspstudio"):
        mujoco.mj_step(model, data)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number == 1
    assert any("huge value in QPOS" in r.getMessage() for r in caplog.records)
    assert list(tmp_path.iterdir()) == []
