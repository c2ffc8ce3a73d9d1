"""End to end in a real browser: Playwright driving Debian's chromium (installed by `make test`) against
a studio served in-process. Clicks, slider/text edits and gizmo drags go through the real viser client.

The 3D view is WebGL rendered by SwiftShader (software); screen positions of markers and of the gizmo
are computed from the camera the browser reports to the server.
"""

from __future__ import annotations

import io
import time

import imageio.v3 as iio
import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from browser_helpers import Tab, needs_chromium
from studio_fixtures import SMALL_SET_OUTCOMES, make_studio, small_candidates, wait_for

from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.transforms import quat_to_matrix
from graspstudio.studio.markers import COLOURS
from graspstudio.studio.panels.playback import PLAY

pytestmark = needs_chromium


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"), workers=2)  # Validate all with 2 worker processes
    studio.candidates.set_candidates(small_candidates())
    yield studio
    studio.stop()


@pytest.fixture(scope="module")
def tab(browser, studio):
    tab = Tab(browser, studio)
    yield tab
    tab.page.close()


def _validated(studio) -> None:
    if studio.candidates.validation.last_report is None:
        studio.candidates.validate_all().join(timeout=120)


def test_page_connects_and_the_canvas_is_not_blank(tab, studio):
    wait_for(studio.server.get_clients)
    time.sleep(1.5)  # a few frames of the software renderer
    png = tab.page.locator("canvas").first.screenshot()
    pixels = iio.imread(io.BytesIO(png)).astype(float)[..., :3]
    assert pixels.std() > 10.0, pixels.std()  # the object, markers and grid, not a flat colour
    assert tab.page.get_by_text("6 candidates").first.is_visible()


def test_validate_all_ends_with_the_runs_outcome_counts(tab, studio):
    tab.tab("Candidates")
    tab.button("Validate all").click()
    wait_for(lambda: studio.candidates.validation.validating, timeout=10)
    report = wait_for(
        lambda: studio.candidates.validation.last_report if not studio.candidates.validation.validating else None,
        timeout=120,
    )
    assert report.summary.workers == 2
    assert [r.outcome for r in studio.candidates.set.results] == SMALL_SET_OUTCOMES
    assert studio.candidates.set.outcome_counts() == report.summary.outcomes
    colours = studio.candidates.markers.batches.batched_colors
    assert tuple(colours[0]) == COLOURS["good"] and tuple(colours[2]) == COLOURS["collision"]
    tab.page.get_by_text("good 2").first.wait_for(timeout=10_000)  # the counts reached the browser


def test_click_a_marker_then_play_reaches_the_batch_outcome(tab, studio):
    _validated(studio)
    panel = studio.candidates
    tab.tab("Candidates")
    fingers = studio.session.gripper.finger_geometry
    row = 1  # the bad candidate (0.5 mm of the bar's end): its marker stands apart from the others
    rotation = quat_to_matrix(panel.set.wxyzs[row])
    scale = panel.set.instance_scales(np.array([row]), fingers.max_opening_m)[0]
    on_finger = np.array([0.5 * fingers.max_opening_m * scale[0] + 0.001, 0.0, -0.8 * fingers.finger_length_m])
    point = tab.project(rotation @ on_finger + panel.set.positions[row])
    tab.page.mouse.click(*point)
    wait_for(lambda: panel.picker.selected_row == row, timeout=10)
    tab.page.get_by_text(f"Candidate {panel.set.candidates[row].id}").first.wait_for(timeout=10_000)
    tab.tab("Play")
    tab.button(PLAY).click()  # the play/pause toggle
    wait_for(lambda: studio.playback.player is not None and studio.playback.player.playing, timeout=10)
    begin = tab.now_ms()
    result = wait_for(lambda: studio.playback.last_result, timeout=20)
    player = studio.playback.player
    batch = panel.set.results[row]
    assert result.outcome == batch.outcome == "bad" and result.score == batch.score
    # The poses streamed while it played reached the page, and the last one drawn is the final state (it
    # goes out once the tab has drawn the frame before it: the frame pacer).
    wait_for(lambda: tab.batches_since(begin) > 0, timeout=10)
    wait_for(lambda: studio.playback.drawing.view_a.shown_tick == player.end_tick, timeout=20)
    assert studio.playback.drawing.pacer.acknowledged > 0  # the tab answered the frames it drew
    timeline = player.timeline
    for body, handle in zip(studio.playback.body_ids, studio.playback.body_handles, strict=True):
        assert np.allclose(handle.wxyz, timeline.xquat[-1, body], atol=1e-6)
    tab.page.get_by_text("Outcome: bad").first.wait_for(timeout=10_000)
    tab.button("Stop").click()
    wait_for(lambda: studio.playback.player is None, timeout=10)


def test_dragging_the_gizmo_changes_the_authored_pose(tab, studio):
    panel = studio.authoring
    tab.tab("Author")
    tab.page.locator("label", has_text="Show ghost gripper").click()
    wait_for(lambda: panel.ghost.gizmo.visible, timeout=10)
    time.sleep(1.0)
    before = panel.pose.matrix.copy()
    updates = panel.ghost.updates
    scale = panel.ghost.gizmo.scale
    moved = False
    for axis in range(3):  # the gizmo's translation arrows
        matrix = panel.pose.matrix
        start = tab.project(matrix[:3, :3] @ (np.eye(3)[axis] * 0.6 * scale) + matrix[:3, 3])
        end = tab.project(matrix[:3, :3] @ (np.eye(3)[axis] * 1.0 * scale) + matrix[:3, 3])
        tab.drag(start, end)
        try:
            wait_for(lambda: not np.allclose(panel.pose.matrix, before), timeout=3)
            moved = True
            print(f"\ngizmo moved by dragging axis {axis}")
            break
        except AssertionError:
            continue
    assert moved, "no drag of the gizmo reached the server"
    assert panel.ghost.updates > updates  # the collision check ran on the gizmo's updates
    assert np.linalg.norm(panel.pose.matrix[:3, 3] - before[:3, 3]) > 1e-3


def test_add_to_ground_truth_then_save_writes_grasps_xml(tab, studio):
    panel = studio.authoring
    tab.tab("Author")
    authored = panel.pose
    tab.button("Add to ground truth").click()
    wait_for(lambda: len(panel.truth.ground_truth) == 1, timeout=10)
    field = tab.page.locator(
        "div.mantine-Flex-root", has=tab.page.locator("label", has_text="File (in the run folder)")
    )
    field.locator("input").last.fill("browser_truth.xml")
    tab.page.keyboard.press("Enter")
    wait_for(lambda: panel.truth.file_name.value == "browser_truth.xml", timeout=10)
    tab.button("Save").click()
    path = studio.session.folder.path / "browser_truth.xml"
    wait_for(path.is_file, timeout=10)
    grasp_set = read_grasps(path)  # the reader validates against the XSD
    assert len(grasp_set.grasps) == 1 and grasp_set.grasps[0].kind == "manual"
    assert np.allclose(grasp_set.grasps[0].object_T_gripper.matrix, authored.matrix, atol=1e-9)
    assert grasp_set.object_sha256 == studio.prepared.sha256


def test_two_tabs_share_the_session_and_a_closed_tab_is_harmless(browser, tab, studio):
    second = Tab(browser, studio)
    assert len(studio.server.get_clients()) == 2
    second.page.get_by_text("6 candidates").first.wait_for(timeout=20_000)  # the same session
    second.page.close()
    wait_for(lambda: len(studio.server.get_clients()) == 1, timeout=20)
    # The remaining tab still drives the server.
    tab.tab("Candidates")
    shown = len(studio.candidates.markers.rows)
    first = studio.candidates.set.results[0] if studio.candidates.set.results else None
    category = "not validated" if first is None else first.outcome  # a filter that hides some markers
    tab.page.get_by_text("Filters", exact=True).click()  # the folder is collapsed by default
    tab.page.locator("label", has_text=category).first.click()
    wait_for(lambda: len(studio.candidates.markers.rows) != shown, timeout=10)
    tab.page.locator("label", has_text=category).first.click()
    wait_for(lambda: len(studio.candidates.markers.rows) == shown, timeout=10)
