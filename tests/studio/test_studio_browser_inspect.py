"""Inspecting candidates and authoring ground truth in a real browser (Playwright driving Debian's
chromium against a studio served in-process): the id field, the Draw and Opacity controls, numeric pose
entry tested in simulation against `graspstudio validate`, copying a candidate into the ghost, snap mode
keeping the camera still, the isaac_grasp download against `graspstudio export`, and Cancel during
Validate all.

Every wait is for a condition (generous timeouts: the machine may be loaded); nothing asserts a rate.
"""

from __future__ import annotations

import contextlib
import io
import re
import time

import imageio.v3 as iio
import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from browser_helpers import Tab, needs_chromium
from cli_helpers import graspstudio
from playwright.sync_api import Error as PlaywrightError
from studio_fixtures import make_studio, small_candidates, wait_for

from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.formats.fileio import read_jsonl
from graspstudio.core.transforms import Pose, quat_from_rpy_deg, quat_to_matrix, quat_to_rpy_deg
from graspstudio.core.vocabulary import Candidate
from graspstudio.studio.panels.candidates import DEFAULT_OPACITY, SHOW_ALL, SHOW_SELECTED

pytestmark = needs_chromium


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"), workers=1)
    studio.candidates.set_candidates(small_candidates())
    studio.candidates.validate_all().join(timeout=180)
    yield studio
    studio.stop()


@pytest.fixture(scope="module")
def tab(browser, studio):  # noqa: F811
    tab = Tab(browser, studio)
    tab.page.get_by_text("6 candidates").first.wait_for(timeout=30_000)
    yield tab
    tab.page.close()


def row(tab: Tab, label: str):
    """The GUI row of the control labelled `label` (the innermost flex row holding the label)."""
    page = tab.page
    starting = page.locator("label", has_text=re.compile(rf"^{re.escape(label)}"))  # not "Failures opacity"
    return page.locator("div.mantine-Flex-root", has=starting).last


def type_into(tab: Tab, label: str, values, handle=None) -> None:
    """Type values into the number input(s) of a control (one for a number, three for a vector); with
    the control's handle, wait for each value to reach the server before typing the next."""
    inputs = row(tab, label).locator("input")
    values = list(values)
    for k, value in enumerate(values):
        field = inputs.nth(k) if len(values) > 1 else inputs.last
        field.fill(str(value))
        field.press("Enter")
        if handle is not None:
            wait_for(lambda k=k, value=value: abs(handle.value[k] - value) < 1e-9, timeout=60)


def press(tab: Tab, name: str, until, timeout: float = 90.0) -> None:
    """Click the button `name` where it is on the page until `until()` holds. A pointer click, not
    Playwright's `click()`: viser re-mounts panel controls while updates stream in (a trial playing,
    results arriving), so Playwright's wait for a "stable" element may never end; a press still lands."""
    button = tab.button(name)

    def pressed() -> bool:
        with contextlib.suppress(PlaywrightError):  # a control below the panel's fold is scrolled to first
            button.scroll_into_view_if_needed(timeout=2_000)
        box = button.bounding_box()
        if box is not None:
            tab.page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
            try:
                return bool(wait_for(until, timeout=3.0))
            except AssertionError:
                return False
        return bool(until())

    wait_for(pressed, timeout=timeout, interval=0.2)


def choose(tab: Tab, label: str, option: str) -> None:
    """Pick an option of a dropdown."""
    row(tab, label).locator("input").first.click()
    tab.page.get_by_role("option", name=option, exact=True).click()


def test_typing_a_candidate_id_selects_it_and_shows_its_details(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    type_into(tab, "Candidate id", [4])
    wait_for(lambda: panel.picker.selected_row == panel.set.row_of_id[4], timeout=20)
    assert studio.selection.candidate_id == 4
    assert panel.picker.index_slider.value == int(np.flatnonzero(panel.markers.rows == panel.picker.selected_row)[0])
    tab.page.get_by_text("Candidate 4").first.wait_for(timeout=20_000)  # the details, at the top of the tab
    tab.page.get_by_text("score 0.").first.wait_for(timeout=20_000)


def test_the_id_field_selects_on_enter_not_at_every_keystroke(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    panel.select_id(2)
    field = row(tab, "Candidate id").locator("input").last
    wait_for(lambda: field.input_value() == "2", timeout=20)
    field.click()
    field.press("Control+a")
    field.press_sequentially("35", delay=50)  # an id being typed: 3 on the way to 35 (no such candidate)
    time.sleep(1.0)  # what a keystroke would have sent arrives well within this
    assert studio.selection.candidate_id == 2 and panel.picker.id_field.value == 2
    field.press("Backspace")
    field.press("Enter")  # "3", committed
    wait_for(lambda: studio.selection.candidate_id == 3, timeout=20)
    wait_for(lambda: field.input_value() == "3", timeout=20)  # the server's echo, before typing again
    field.press("Control+a")
    field.press_sequentially("1")
    tab.page.get_by_text("Candidate 3").first.click()  # leaving the field commits it too
    wait_for(lambda: studio.selection.candidate_id == 1, timeout=20)


def test_selected_only_leaves_one_marker_drawn(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    panel.select_id(2)
    assert len(panel.markers.drawn) == 6
    choose(tab, "Draw", SHOW_SELECTED)
    wait_for(lambda: list(panel.markers.drawn) == [panel.set.row_of_id[2]], timeout=20)
    assert len(panel.markers.batches.batched_positions) == 1
    assert np.allclose(
        panel.markers.batches.batched_positions[0], panel.set.positions[panel.set.row_of_id[2]], atol=1e-6
    )
    tab.page.get_by_text("1 drawn").first.wait_for(timeout=20_000)
    choose(tab, "Draw", SHOW_ALL)
    wait_for(lambda: len(panel.markers.drawn) == 6, timeout=20)


def test_the_opacity_control_changes_the_markers_material(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    assert panel.markers.batches.opacity == pytest.approx(DEFAULT_OPACITY)
    type_into(tab, "Opacity", [0.8])
    wait_for(lambda: panel.markers.batches.opacity == pytest.approx(0.8), timeout=20)
    type_into(tab, "Opacity", [DEFAULT_OPACITY])
    wait_for(lambda: panel.markers.batches.opacity == pytest.approx(DEFAULT_OPACITY), timeout=20)


def legend_colours(tab: Tab) -> dict[str, tuple[int, int, int]]:
    """The legend of the counts line as the page shows it: category label -> its swatch's colour."""
    found = tab.page.evaluate(
        """() => Array.from(document.querySelectorAll('span[style*="rgb("]')).map(s => [
            getComputedStyle(s).color, (s.nextSibling && s.nextSibling.textContent) || ''])"""
    )
    legend = {}
    for colour, text in found:
        label = re.match(r"\s*([a-z ]*?)\s+\d+", text)  # "<swatch> discovery 1 · "
        if label:
            legend[label.group(1)] = tuple(int(v) for v in colour[colour.index("(") + 1 : colour.index(")")].split(","))
    return legend


def canvas_pixels(tab: Tab) -> np.ndarray:
    png = tab.page.locator("canvas").first.screenshot()
    return iio.imread(io.BytesIO(png))[..., :3].astype(int)


def test_markers_are_drawn_in_their_legend_colours(tab, studio, tmp_path):
    """Unlit markers: a marker's rendered pixels are its legend swatch's colour (within 3 of 255)."""
    panel = studio.candidates
    tab.tab("Candidates")
    choose(tab, "Draw", SHOW_ALL)
    panel.select_id(0)  # a good candidate: the bad marker below is not the highlighted one
    type_into(tab, "Opacity", [1.0])
    wait_for(lambda: panel.markers.batches.opacity == pytest.approx(1.0), timeout=20)
    wait_for(lambda: "bad" in legend_colours(tab), timeout=20)
    legend = legend_colours(tab)
    row = panel.set.row_of_id[1]  # the bad candidate: its marker stands apart from the others
    fingers = studio.session.gripper.finger_geometry
    rotation = quat_to_matrix(panel.set.wxyzs[row])
    scale = panel.set.instance_scales(np.array([row]), fingers.max_opening_m)[0]
    t = max(0.002, 0.5 * fingers.finger_thickness_m)
    on_finger = np.array([0.5 * fingers.max_opening_m * scale[0] + 0.5 * t, 0.0, -0.6 * fingers.finger_length_m])
    u, v = tab.project(rotation @ on_finger + panel.set.positions[row])
    box = tab.page.locator("canvas").first.bounding_box()
    x, y = int(round(u - box["x"])), int(round(v - box["y"]))

    wanted = np.array(legend["bad"])

    def matching():  # the screenshot, once the marker's pixel there (median of 3x3) is its legend colour
        pixels = canvas_pixels(tab)
        colour = np.median(pixels[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3), axis=0)
        return [pixels] if np.abs(colour - wanted).max() <= 3 else None

    try:
        (pixels,) = wait_for(matching, timeout=20)
    finally:
        iio.imwrite(tmp_path / "markers.png", canvas_pixels(tab).astype(np.uint8))
        print(f"\nscreenshot: {tmp_path / 'markers.png'}; bad marker pixel at ({x}, {y})")
    # Every category drawn shows its legend colour on many pixels (not only where lighting happens to agree).
    for label in ("good", "bad", "collision"):
        close = np.abs(pixels - np.array(legend[label])).max(axis=-1) <= 3
        assert close.sum() >= 20, (label, legend[label], int(close.sum()))
    type_into(tab, "Opacity", [DEFAULT_OPACITY])
    wait_for(lambda: panel.markers.batches.opacity == pytest.approx(DEFAULT_OPACITY), timeout=20)


def test_numeric_pose_then_test_in_simulation_gives_the_outcome_of_validate(tab, studio, tmp_path):
    panel = studio.authoring
    tab.tab("Author")
    target = small_candidates()[0].object_T_gripper  # a good grasp of the bar
    position_mm = [round(1e3 * float(v), 3) for v in target.pos]
    rpy_deg = [round(float(v), 3) for v in quat_to_rpy_deg(target.quat)]
    typed = Pose.from_arrays(np.array(position_mm) * 1e-3, quat_from_rpy_deg(rpy_deg))
    type_into(tab, "TCP (mm)", position_mm, panel.ghost.position_mm)
    type_into(tab, "Roll/pitch/yaw", rpy_deg, panel.ghost.rpy_deg)
    wait_for(lambda: np.allclose(panel.pose.matrix, typed.matrix, atol=1e-12), timeout=60)
    tab.button("Test in simulation").click()
    tab.page.get_by_text("Tested:").first.wait_for(timeout=90_000)  # the verdict, in the Authoring tab
    result = panel.last_test[1].result
    # `graspstudio validate` on the same pose (and opening, mode).
    candidates_file = tmp_path / "typed.json"
    write_candidates(
        candidates_file,
        [Candidate(id=0, mode=panel.ghost.mode.value, gripper_T_object=typed.inverse(), opening_m=panel.opening_m)],
    )
    run_dir = tmp_path / "run"
    proc = graspstudio(
        "validate", studio.session.prepared.source_path, "--candidates", candidates_file, "--out", run_dir
    )
    assert proc.returncode == 0, proc.stderr
    (record,) = read_jsonl(run_dir / "candidates.jsonl")
    assert result.outcome == record["outcome"] == "good"
    assert result.score == pytest.approx(record["score"], abs=1e-9)
    assert f"Tested: {record['outcome']}" in panel.test_text.content
    studio.playback.unload()
    wait_for(lambda: studio.playback.candidate is None, timeout=20)


def test_copy_selected_candidate_puts_the_ghost_exactly_at_its_pose(tab, studio):
    panel = studio.authoring
    studio.candidates.select_id(4)
    candidate = studio.selection.candidate
    tab.tab("Author")
    expected = candidate.object_T_gripper
    press(tab, "Copy selected candidate", lambda: np.array_equal(panel.pose.pos, expected.pos))
    assert np.array_equal(panel.pose.quat, expected.quat) and panel.ghost.mode.value == candidate.mode
    assert panel.ghost.position_mm.value == pytest.approx(
        tuple(1e3 * np.asarray(expected.pos)), abs=1e-3
    )  # the fields follow


def _jittery_press(tab: Tab, point) -> None:
    """A press-and-release on `point` that wanders 12 px: past the viewer's drag threshold, so outside
    snap mode it orbits the camera."""
    mouse = tab.page.mouse
    mouse.move(*point)
    mouse.down()
    for k in range(1, 7):
        mouse.move(point[0] + 2 * k, point[1] + k)
        time.sleep(0.03)
    mouse.up()


def test_a_click_on_the_object_in_snap_mode_never_moves_the_camera(tab, studio):
    panel = studio.authoring
    tab.tab("Author")
    bounds = studio.object_bounds()
    on_top = np.array([bounds[0][0] + 0.8 * (bounds[1][0] - bounds[0][0]), 0.0, bounds[1][2]])

    def camera():
        return np.array(tab.client.camera.position, dtype=float)

    # Outside snap mode (ghost hidden) the same sloppy press orbits the camera: the check below can fail.
    if panel.show.value:
        tab.page.locator("label", has_text="Show ghost gripper").click()
        wait_for(lambda: not panel.show.value, timeout=20)
    before = camera()
    for _ in range(3):  # the page may still be applying the ghost's removal: press again
        _jittery_press(tab, tab.project(on_top))
        try:
            wait_for(lambda: not np.allclose(camera(), before, atol=1e-6), timeout=5)
            break
        except AssertionError:
            continue
    assert not np.allclose(camera(), before, atol=1e-6), "outside snap mode a sloppy press should orbit"

    tab.page.locator("label", has_text="Snap mode").click()
    wait_for(lambda: panel.snapping.snap_mode.value and panel.show.value, timeout=20)
    time.sleep(0.5)  # the camera settles after the orbit above
    point = tab.project(on_top)
    for press in ("jittery", "plain"):
        pose_before = panel.pose.matrix.copy()
        camera_before = camera()
        if press == "jittery":
            _jittery_press(tab, point)
        else:
            tab.page.mouse.click(*point)
        wait_for(lambda before=pose_before: not np.allclose(panel.pose.matrix, before, atol=1e-9), timeout=20)
        # The snap puts the TCP below the pressed point, approach straight down (the top face's inward normal).
        assert panel.pose.matrix[:3, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-6)
        assert abs(panel.pose.pos[0] - on_top[0]) < 0.01
        time.sleep(1.0)  # time for camera updates from the page, had there been any
        assert np.allclose(camera(), camera_before, atol=1e-9), f"the camera moved after a {press} press"
        point = point + np.array([-6.0, 0.0])  # the next press lands elsewhere on the top face
    tab.page.locator("label", has_text="Snap mode").click()
    wait_for(lambda: not panel.snapping.snap_mode.value, timeout=20)


def test_the_gui_isaac_grasp_export_equals_graspstudio_export(tab, studio, tmp_path):
    panel = studio.authoring
    tab.tab("Author")
    panel.truth.ground_truth.clear()
    panel.set_pose(small_candidates()[0].object_T_gripper)
    tab.button("Add to ground truth").click()
    wait_for(lambda: len(panel.truth.ground_truth) == 1, timeout=20)
    tab.button("90° approach").click()
    wait_for(lambda: not np.allclose(panel.pose.matrix, panel.truth.ground_truth.grasps[0].object_T_gripper.matrix), 20)
    tab.button("Add to ground truth").click()
    wait_for(lambda: len(panel.truth.ground_truth) == 2, timeout=20)
    tab.button("Save").click()
    saved = panel.ground_truth_path()
    wait_for(saved.is_file, timeout=20)
    with tab.page.expect_download(timeout=60_000) as download_info:
        tab.button("Export isaac_grasp (YAML)").click()
    downloaded = tmp_path / "gui.yaml"
    download_info.value.save_as(downloaded)
    exported = tmp_path / "cli.yaml"
    proc = graspstudio("export", saved, "--format", "isaac_grasp", "--out", exported)
    assert proc.returncode == 0, proc.stderr
    assert downloaded.read_bytes() == exported.read_bytes()
    assert "manual_0" in exported.read_text() and "manual_1" in exported.read_text()  # authored: no candidate id


def test_validate_all_asks_before_replacing_results(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    assert np.count_nonzero(panel.set.codes)  # results from the fixture's validation
    report = panel.validation.last_report
    tab.button("Validate all").click()
    tab.page.get_by_text("Replace the results?").first.wait_for(timeout=20_000)
    assert not panel.validation.validating
    tab.button("Keep them").click()
    tab.page.get_by_text("Replace the results?").first.wait_for(state="hidden", timeout=20_000)
    assert not panel.validation.validating and panel.validation.last_report is report


def test_cancel_during_validate_all_keeps_the_finished_results(tab, studio):
    panel = studio.candidates
    tab.tab("Candidates")
    base = small_candidates()
    many = [Candidate(id=i, mode=base[i % 6].mode, gripper_T_object=base[i % 6].gripper_T_object) for i in range(400)]
    panel.set_candidates(many)
    tab.page.get_by_text("400 candidates").first.wait_for(timeout=20_000)
    tab.button("Validate all").click()  # nothing validated yet: no question asked
    wait_for(lambda: np.count_nonzero(panel.set.codes) >= 2, timeout=120)
    press(tab, "Cancel validation", lambda: panel.validation._cancel.is_set() or not panel.validation.validating)
    wait_for(lambda: not panel.validation.validating, timeout=120)
    assert panel.validation.cancelled and panel.validation.last_report is None
    kept = {c.id for c, r in zip(panel.set.candidates, panel.set.results, strict=True) if r is not None}
    assert 2 <= len(kept) < 400
    records = list(read_jsonl(studio.session.folder.candidates_jsonl))
    assert {r["id"] for r in records} == kept  # the finished results, each once, as computed
    outcomes = {r["id"]: r["outcome"] for r in records}
    assert all(panel.set.results[panel.set.row_of_id[i]].outcome == outcomes[i] for i in kept)
    tab.page.get_by_text("Validation cancelled").first.wait_for(timeout=20_000)


@pytest.fixture(scope="module")
def fresh_tab(browser, tmp_path_factory):  # noqa: F811
    """A studio and page of their own: the tests above leave the run folder mid-validation."""
    studio = make_studio(tmp_path_factory.mktemp("fold"), workers=1)
    studio.candidates.set_candidates(small_candidates())
    studio.candidates.validate_all().join(timeout=180)
    tab = Tab(browser, studio)
    tab.page.get_by_text("6 candidates").first.wait_for(timeout=30_000)
    yield tab, studio
    tab.page.close()
    studio.stop()


def test_open_folds_away_once_a_run_is_loaded(fresh_tab):
    tab, studio = fresh_tab
    tab.tab("Candidates")
    load = tab.button("Load run folder")
    if not load.is_visible():
        tab.page.get_by_text("Open", exact=True).first.click()  # the folder's header
    load.wait_for(state="visible", timeout=20_000)
    studio.sources.refresh_run_folders()  # the studio's run folder exists now (validated above)
    studio.sources.run_folders.value = studio.session.folder.path.name
    before = studio.sources.open_folder
    press(tab, "Load run folder", until=lambda: studio.sources.open_folder is not before, timeout=120)
    tab.page.get_by_text("Run folder loaded").first.wait_for(timeout=60_000)
    tab.button("Load run folder").wait_for(state="hidden", timeout=20_000)  # folded: its buttons are out of sight
    assert tab.button("Generate candidates").is_hidden()
    tab.page.get_by_text("Open", exact=True).first.click()  # and it opens again on a click
    tab.button("Load run folder").wait_for(state="visible", timeout=20_000)
