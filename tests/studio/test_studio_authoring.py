"""The authoring panel in-process: gizmo pose, snap by server-side ray cast, opening, live collision
indicator, test in simulation, ground-truth list with undo, save/load inside the run folder."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import bar_candidate, lock_held_by_another_process
from studio_fixtures import FakeClickEvent, make_studio, wait_for

from graspstudio.core.errors import InputError
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.run.claim import RunFolderError
from graspstudio.core.transforms import Pose
from graspstudio.studio.panels.authoring import GHOST_COLOURS


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    yield studio
    studio.stop()


def test_default_pose_is_over_the_object_and_free(studio):
    panel = studio.authoring
    assert not panel.ghost.gizmo.visible  # hidden until asked for
    panel.show.value = True
    assert panel.ghost.gizmo.visible
    pose = panel.pose
    assert np.allclose(pose.matrix[:3, 2], [0.0, 0.0, -1.0])  # approaching down onto the bar's top
    assert pose.pos[2] == pytest.approx(0.0, abs=1e-6)  # TCP half the bar's 20 mm height below its top
    assert not panel.ghost.check.colliding and not panel.ghost.start_check.colliding
    assert "free" in panel.ghost.indicator.content


def test_click_on_the_object_snaps_the_tcp_with_inward_approach(studio):
    panel = studio.authoring
    panel.show.value = True
    panel.snapping.depth.value = 0.0
    panel.on_object_click(FakeClickEvent(ray_origin=(0.5, 0.004, 0.003), ray_direction=(-1.0, 0.0, 0.0)))
    pose = panel.pose
    assert np.allclose(pose.pos, [0.03, 0.004, 0.003], atol=1e-6)  # the bar's +x end face
    assert np.allclose(pose.matrix[:3, 2], [-1.0, 0.0, 0.0])  # approach along the inward normal
    panel.snapping.depth.value = 5.0
    panel.snap_to((0.0, 0.0, 0.5), (0.0, 0.0, -1.0))
    assert np.allclose(panel.pose.pos, [0.0, 0.0, 0.005], atol=1e-6)
    before = panel.pose
    assert panel.snap_to((0.0, 0.5, 0.5), (0.0, 0.0, -1.0)) is None  # missed: nothing moves
    assert np.allclose(panel.pose.matrix, before.matrix)
    panel.snapping.snap.value = False
    panel.on_object_click(FakeClickEvent(ray_origin=(0.5, 0.0, 0.0), ray_direction=(-1.0, 0.0, 0.0)))
    assert np.allclose(panel.pose.matrix, before.matrix)  # snapping switched off
    panel.snapping.snap.value = True


def test_opening_and_pose_drive_the_collision_indicator(studio):
    panel = studio.authoring
    centred = bar_candidate([0.0, 0.0, -0.015])
    panel.set_pose(centred.object_T_gripper)
    panel.ghost.opening.value = 40.0
    assert not panel.ghost.check.in_contact and panel.ghost.meshes[0].color == GHOST_COLOURS["free"]
    panel.ghost.opening.value = 15.0  # the bar is 20 mm wide
    assert panel.ghost.check.colliding and panel.ghost.check.penetration_m == pytest.approx(0.0025, abs=2e-4)
    assert panel.ghost.meshes[0].color == GHOST_COLOURS["colliding"]
    assert "colliding" in panel.ghost.indicator.content and "no collision" in panel.ghost.indicator.content
    # The ghost's fingers close with the slider (their poses in g_ref).
    right = list(panel.ghost.bodies).index(studio.session.scene.model.body("right_finger").id)
    assert panel.ghost.frames[right].position[0] == pytest.approx(0.0075, abs=1e-6)
    panel.set_pose(bar_candidate([0.0425, 0.0, -0.015]).object_T_gripper)  # through the bar
    assert panel.ghost.start_check.colliding and "trial would stop" in panel.ghost.indicator.content


def test_gizmo_updates_from_the_browser_run_the_check(studio):
    panel = studio.authoring
    panel.ghost.opening.value = 40.0
    panel.set_pose(bar_candidate([0.0, 0.0, -0.015]).object_T_gripper)
    count = panel.ghost.updates
    # What viser does with a TransformControlsUpdateMessage: set the pose, then call the gizmo's callback.
    panel.ghost.gizmo.position = (0.0, 0.0, 0.05)
    panel.ghost._on_gizmo(None)
    assert panel.ghost.updates == count + 1 and panel.pose.pos[2] == pytest.approx(0.05)
    assert panel.ghost.position_mm.value[2] == pytest.approx(50.0)  # the numeric fields follow the gizmo


def test_test_in_simulation_then_add_with_its_score(studio):
    panel = studio.authoring
    panel.ghost.mode.value = "outer"
    panel.ghost.opening.value = 30.0
    panel.set_pose(bar_candidate([0.0, 0.0, -0.015]).object_T_gripper)
    panel.test_button.value = True
    player = studio.playback.player
    assert player.candidate.source == "manual" and player.candidate.id == -1
    assert player.wait_done(timeout=15)
    wait_for(lambda: player.result is not None)
    assert player.result.outcome == "good"
    index = panel.add_current()
    grasp = panel.truth.ground_truth.grasps[index]
    assert grasp.kind == "manual" and grasp.score == player.result.score and grasp.opening_m == pytest.approx(0.03)
    assert np.allclose(grasp.object_T_gripper.matrix, panel.pose.matrix, atol=1e-9)
    studio.playback.unload()


def test_list_select_delete_undo_save_load(studio):
    panel = studio.authoring
    panel.truth.ground_truth.clear()
    poses = [bar_candidate([0.002 * i, 0.0, -0.015], yaw_deg=10.0 * i).object_T_gripper for i in range(3)]
    for pose in poses:
        panel.set_pose(pose)
        panel.truth.add_button.value = True
    assert len(panel.truth.list.options) == 3 and panel.truth.list.value.startswith("2:")
    panel.truth.list.value = panel.truth.list.options[0]
    panel.set_pose(Pose())
    panel.truth.select_button.value = True
    assert np.allclose(panel.pose.matrix, poses[0].matrix, atol=1e-9)
    panel.truth.list.value = panel.truth.list.options[1]
    panel.truth.delete_button.value = True
    assert len(panel.truth.ground_truth) == 2
    panel.truth.undo_button.value = True
    assert len(panel.truth.ground_truth) == 3 and not panel.truth.undo_button.disabled
    panel.truth.file_name.value = "gt_test.xml"
    panel.truth.save_button.value = True
    path = studio.session.folder.path / "gt_test.xml"
    saved = read_grasps(path)
    assert [g.kind for g in saved.grasps] == ["manual"] * 3
    assert np.allclose(saved.grasps[2].object_T_gripper.matrix, poses[2].matrix, atol=1e-9)
    panel.truth.ground_truth.clear()
    panel.truth.load_button.value = True
    assert len(panel.truth.ground_truth) == 3


def test_names_from_the_gui_cannot_leave_the_run_folder(studio, tmp_path):
    panel = studio.authoring
    for name in ("../escape.xml", "/tmp/escape.xml", "sub/escape.xml", "escape.txt"):
        panel.truth.file_name.value = name
        with pytest.raises(InputError):
            panel.save()
        panel.truth.save_button.value = True  # in the GUI: a notification, no file, no crash
    assert not (studio.session.folder.path.parent / "escape.xml").exists()
    panel.truth.file_name.value = "ground_truth.xml"


def test_ground_truth_is_not_saved_while_a_cli_command_reads_the_run_folder(studio):
    panel = studio.authoring
    panel.set_pose(bar_candidate([0.0, 0.0, -0.015]).object_T_gripper)
    panel.truth.add_button.value = True
    panel.truth.file_name.value = "gt_beside_a_reader.xml"
    path = studio.session.folder.path / "gt_beside_a_reader.xml"
    with lock_held_by_another_process(studio.session.folder.path, shared=True):
        with pytest.raises(RunFolderError, match="another graspstudio process is using"):
            panel.save()
        assert not path.exists()
    panel.save()
    assert len(read_grasps(path).grasps) == len(panel.truth.ground_truth)
    panel.truth.file_name.value = "ground_truth.xml"


def test_numeric_fields_turns_and_copying_a_candidate(studio):
    from graspstudio.core.transforms import quat_from_rpy_deg

    panel = studio.authoring
    panel.show.value = True
    panel.ghost.position_mm.value = (1.0, 2.0, 3.0)
    panel.ghost.rpy_deg.value = (180.0, 0.0, 45.0)
    assert np.allclose(panel.pose.pos, [0.001, 0.002, 0.003])
    assert np.allclose(
        panel.pose.matrix[:3, :3], Pose.from_arrays([0, 0, 0], quat_from_rpy_deg([180, 0, 45])).matrix[:3, :3]
    )
    before = panel.pose.matrix.copy()
    panel.turn("90° approach")
    after = panel.pose.matrix
    assert np.allclose(after[:3, 3], before[:3, 3]) and np.allclose(after[:3, 2], before[:3, 2])  # about the TCP
    assert np.allclose(after[:3, 0], before[:3, 1])  # the closing axis turned a quarter about the approach
    panel.turn("180° closing")
    assert np.allclose(panel.pose.matrix[:3, 2], -after[:3, 2]) and np.allclose(panel.pose.matrix[:3, 0], after[:3, 0])
    studio.candidates.set_candidates([bar_candidate([0.0, 0.0, -0.015], yaw_deg=20.0, id=9)])
    studio.candidates.select_id(9)
    assert np.array_equal(panel.copy_selected().pos, panel.pose.pos)
    assert np.array_equal(panel.pose.quat, studio.selection.candidate.object_T_gripper.quat)


def test_the_verdict_shows_in_the_tab_and_untested_grasps_say_so(studio):
    panel = studio.authoring
    panel.show.value = True
    panel.set_pose(bar_candidate([0.0015, 0.0, -0.015]).object_T_gripper)
    panel.truth.ground_truth.clear()
    panel.add_current()
    assert "untested" in panel.truth.list.value
    player = panel.test_in_simulation()
    wait_for(lambda: "Tested:" in panel.test_text.content, timeout=60)
    assert f"Tested: {player.result.outcome}" in panel.test_text.content
    panel.add_current()
    assert f"tested, score {player.result.score:.2f}" in panel.truth.list.value
    studio.playback.unload()
    name, text = panel.export_isaac_grasp()
    assert name.endswith(".yaml") and text.count("  confidence: ") == 2  # one entry per authored grasp
    exported = yaml.safe_load(text)["grasps"]
    untested, tested = exported["manual_0"], exported["manual_1"]
    assert untested["confidence"] == 0.0 and untested["tested"] is False  # no evidence: never above a tested one
    assert tested["confidence"] == pytest.approx(min(1.0, player.result.score)) and "tested" not in tested


def test_an_edit_after_a_test_clears_its_verdict_and_brings_the_ghost_back(studio):
    panel = studio.authoring
    panel.show.value = True
    panel.ghost.mode.value = "outer"
    panel.ghost.opening.value = 30.0
    panel.set_pose(bar_candidate([0.0, 0.0, -0.015]).object_T_gripper)
    player = panel.test_in_simulation()
    wait_for(lambda: "Tested:" in panel.test_text.content, timeout=60)
    assert studio.playback.candidate is not None and not panel.ghost.gizmo.visible  # the trial shown, not the ghost
    panel.set_pose(bar_candidate([0.0425, 0.0, -0.015]).object_T_gripper)  # into the bar's end: colliding
    assert "Not tested at this grasp" in panel.test_text.content and player.result.outcome in panel.test_text.content
    assert studio.playback.candidate is None and panel.ghost.gizmo.visible  # unloaded: the ghost is back
    assert panel._tested_score() is None


def test_a_grasp_added_untested_or_colliding_is_marked_and_said(studio, monkeypatch):
    panel = studio.authoring
    notes = []
    monkeypatch.setattr(studio.context, "notify", lambda title, body="", **kwargs: notes.append((title, body)))
    panel.truth.ground_truth.clear()
    panel.ghost.mode.value = "outer"
    panel.set_pose(bar_candidate([0.0425, 0.0, -0.015]).object_T_gripper)  # the fingers through the bar's end
    assert panel.ghost.start_check.colliding
    panel.truth.add_button.value = True
    grasp = panel.truth.ground_truth.grasps[-1]
    assert grasp.score is None and grasp.authored_colliding and grasp.extra["colliding"] == "true"
    assert panel.truth.list.value.endswith(", untested, colliding")
    assert notes and notes[-1][0] == "Added untested and colliding" and "confidence 0" in notes[-1][1]
    entry = yaml.safe_load(panel.export_isaac_grasp()[1])["grasps"]["manual_0"]
    assert entry["confidence"] == 0.0 and entry["colliding"] is True and entry["tested"] is False
    panel.truth.file_name.value = "gt_colliding.xml"
    saved = read_grasps(panel.save(overwrite=True)).grasps[-1]  # the mark survives the file
    assert saved.authored_colliding and saved.score is None
    panel.truth.file_name.value = "ground_truth.xml"
    panel.truth.ground_truth.clear()


def test_the_indicator_warns_when_no_material_lies_between_the_open_fingers(studio):
    panel = studio.authoring
    panel.ghost.mode.value = "outer"
    panel.set_pose(bar_candidate([0.0, 0.0, -0.015]).object_T_gripper)  # across the bar's middle
    assert panel.ghost.material_points > 0 and "no material" not in panel.ghost.indicator.content
    panel.set_pose(
        bar_candidate([0.0, 0.0, 0.03]).object_T_gripper
    )  # the bar 3 cm ahead of the fingertips: air between them
    assert panel.ghost.material_points == 0 and "no material between the open fingers" in panel.ghost.indicator.content
    panel.ghost.mode.value = "inner"  # an inner grasp opens against walls outside its fingers: not counted
    assert panel.ghost.material_points is None and "no material" not in panel.ghost.indicator.content
    panel.ghost.mode.value = "outer"
