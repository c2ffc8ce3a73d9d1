"""The playback debugger end to end in a real browser (Playwright driving Debian's chromium, software
WebGL): scrub with the tick slider and the step buttons, force arrows, the verdict of a bad trial,
compare, a re-trial from robustness.jsonl, and the share export opened from file:// with the studio
stopped. Set GS_SCREENSHOTS=<folder> to keep 1280x800 screenshots of each view."""

from __future__ import annotations

import io
import os
import re
import time
import zipfile
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from browser_helpers import needs_chromium
from helpers import bar_candidate
from studio_fixtures import make_studio, small_candidates, wait_for

from graspstudio.core.config import RobustnessConfig
from graspstudio.core.formats.fileio import append_jsonl
from graspstudio.core.run.folder import ROBUSTNESS_JSONL
from graspstudio.core.run.retrials import draw_retrial
from graspstudio.core.sim.perturbation import perturbed
from graspstudio.core.sim.trial import run_trial, start_trial, step_trial
from graspstudio.studio.panels.playback import BACK, PAUSE, PLAY, SEEK_CAUSE, TO_END

VIEWPORT = {"width": 1280, "height": 800}
BAD_ID = 6
EDGE_2MM = bar_candidate([0.0, 0.038, 0.008], id=BAD_ID)  # a corner sliver: the bar keeps turning (bad)

playwright_api = pytest.importorskip("playwright.sync_api", reason="Playwright (the test extra) is not installed")
pytestmark = needs_chromium


def _shot(page, name: str) -> None:
    folder = os.environ.get("GS_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        time.sleep(1.0)  # a few frames of the software renderer
        page.screenshot(path=str(Path(folder) / f"{name}.png"))


def _write_retrial(studio, candidate) -> dict:
    """One real re-trial of `candidate`, journalled in the run folder's robustness.jsonl as the
    robustness stage writes it."""
    retrial = draw_retrial(candidate, 0, RobustnessConfig(trials=1, pose_noise_m=0.002, pose_noise_deg=3.0))
    scene = studio.session.scene
    with perturbed(scene, retrial.perturbation):
        result = run_trial(scene, retrial.candidate)
    record = {
        **result.to_dict(),
        "trial": 0,
        "gripper_T_object": retrial.candidate.gripper_T_object.to_dict(),
        "base_gripper_T_object": candidate.gripper_T_object.to_dict(),
        "offset_m": retrial.offset_m,
        "offset_deg": retrial.offset_deg,
        **retrial.perturbation.to_dict(),
    }
    append_jsonl(studio.session.folder.path / ROBUSTNESS_JSONL, record)
    return record


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    studio.candidates.set_candidates([*small_candidates(), EDGE_2MM])
    studio.candidates.validate_all().join(timeout=180)
    yield studio
    studio.stop()


@pytest.fixture(scope="module")
def page(browser, studio):
    before = set(studio.server.get_clients())
    page = browser.new_page(viewport=VIEWPORT, accept_downloads=True)
    page.goto(studio.url)
    wait_for(lambda: set(studio.server.get_clients()) - before, timeout=60)
    page.locator("canvas").first.wait_for(timeout=60_000)
    page.get_by_role("tab", name="Play").click()
    yield page
    page.close()


def _button(page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def _slider(page, label: str):
    """The thumb of the viser slider labelled `label`."""
    row = page.locator("div.mantine-Flex-root", has=page.locator("label", has_text=label)).last
    return row.get_by_role("slider").first


def _scrub(page, player, fraction: float, *, label: str = "Tick", wanted: float | None = None) -> int:
    """Click the track of the slider labelled `label` at `fraction` of its width; the tick the server
    then shows (near `wanted`, by default that fraction of the trial's ticks)."""
    row = page.locator("div.mantine-Flex-root", has=page.locator("label", has_text=label)).last
    track = row.locator(".mantine-Slider-track").first
    track.scroll_into_view_if_needed()
    box = track.bounding_box()
    before = player.tick
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + 0.5 * box["height"])
    wanted = fraction * player.end_tick if wanted is None else wanted
    return wait_for(
        lambda: player.tick if player.tick != before and abs(player.tick - wanted) <= 4 else None, timeout=30
    )


def _choose(page, label: str, option: str) -> None:
    """Pick `option` in the viser dropdown labelled `label`."""
    row = page.locator("div.mantine-Flex-root", has=page.locator("label", has_text=label)).last
    row.locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def _cursor_fraction(page) -> float | None:
    """Where the page's time cursor sits on the first plot, as a fraction of its width (None: not drawn)."""
    return page.evaluate(
        """() => { const over = document.querySelector(".uplot .u-over");
                   const line = over && over.querySelector(".gs-cursor");
                   return line ? parseFloat(line.style.left) / over.clientWidth : null; }"""
    )


def _coloured(pixels: np.ndarray) -> float:
    """The share of pixels in colour (the part, the fingers, the markers), not white, grey or black."""
    return float((pixels.max(axis=-1) - pixels.min(axis=-1) > 40).mean())


def _states(scene, candidate, ticks) -> dict:
    """The batch trial's body poses after each of `ticks` ticks."""
    out = {}
    state = start_trial(scene, candidate)
    while True:
        if state.tick in ticks:
            out[state.tick] = (np.array(state.data.xpos), np.array(state.data.xquat))
        if state.done:
            return out
        step_trial(state)


def _assert_shown(panel, tick, states) -> None:
    """The poses sent for the tick shown are the batch trial's after `tick` ticks (1e-9)."""
    wait_for(lambda: panel.drawing.view_a.shown_tick == tick, timeout=30)
    xpos, xquat = states[tick]
    ids = panel.body_ids
    assert np.allclose(panel.drawing.view_a.shown_positions, xpos[ids], atol=1e-9, rtol=0)
    assert np.allclose(panel.drawing.view_a.shown_quats, xquat[ids], atol=1e-9, rtol=0)


def _load(studio, candidate_id: int):
    studio.candidates.select_id(candidate_id)
    player = studio.playback.load_selected()
    assert player is not None
    return player


def test_scrub_to_a_tick_shows_the_batch_state_forward_and_backward(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    thumb = _slider(page, "Tick")
    thumb.wait_for(timeout=20_000)
    states = _states(studio.session.scene, player.candidate, set(range(0, player.end_tick + 1)))
    for fraction in (0.3, 0.75, 0.45, 0.1):  # forward, then backward
        tick = _scrub(page, player, fraction)
        _assert_shown(panel, tick, states)
    page.keyboard.press("End")
    end = player.end_tick  # 135 ticks to the end of the hold, then the default protocol's six pushes
    wait_for(lambda: player.tick == end, timeout=20)
    _assert_shown(panel, end, states)
    _shot(page, "scrub_end")
    # Stepping back from the end reaches tick 0: one tick back a few times, then the slider's Home key.
    _button(page, TO_END).click()
    wait_for(lambda: player.tick == end, timeout=20)
    back = _button(page, BACK)
    for k in range(5):
        back.click()
        wait_for(lambda k=k: player.tick == end - 1 - k, timeout=20)
        _assert_shown(panel, end - 1 - k, states)
    thumb.focus()
    page.keyboard.press("Home")
    wait_for(lambda: player.tick == 0, timeout=20)
    back.click()  # no further than 0
    time.sleep(0.5)
    assert player.tick == 0
    _assert_shown(panel, 0, states)
    page.get_by_text(f"tick 0/{end}").first.wait_for(timeout=20_000)


def test_a_click_on_a_plot_seeks_to_that_time_and_the_cursor_follows(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    timeline = panel.timeline
    states = _states(studio.session.scene, player.candidate, set(range(0, player.end_tick + 1)))
    plot = page.locator(".uplot .u-over").first
    plot.wait_for(timeout=20_000)
    for fraction in (0.6, 0.2):
        plot.scroll_into_view_if_needed()
        box = plot.bounding_box()
        page.mouse.click(box["x"] + fraction * box["width"], box["y"] + 0.5 * box["height"])
        wanted = timeline.nearest_tick(fraction * float(timeline.times_s[-1]))
        tick = wait_for(lambda w=wanted: player.tick if abs(player.tick - w) <= 2 else None, timeout=30)
        _assert_shown(panel, tick, states)
        # The page's cursor line sits at that time on every plot.
        wait_for(
            lambda f=tick / player.end_tick: (
                _cursor_fraction(page) is not None and abs(_cursor_fraction(page) - f) < 0.02
            ),
            timeout=20,
        )
    _shot(page, "plot_click_seek")


def test_a_click_on_a_phase_band_seeks_to_its_first_tick(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    lift = next(band for band in panel.timeline.phase_bands() if band[0] == "lift")
    band = page.locator(f'[data-gs-bands] [data-gs-tick="{lift[1]}"]').first
    band.wait_for(timeout=20_000)
    band.click()
    wait_for(lambda: player.tick == lift[1], timeout=30)
    # The strip lies under the tick slider's track (the page script lays it there).
    track = page.locator("div.mantine-Flex-root", has=page.locator("label", has_text="Tick")).last.locator(
        ".mantine-Slider-track"
    )
    strip = page.locator("[data-gs-bands]").first
    wait_for(lambda: abs(track.bounding_box()["x"] - strip.bounding_box()["x"]) < 1.5, timeout=20)
    assert abs(track.bounding_box()["width"] - strip.bounding_box()["width"]) < 1.5


def test_space_plays_and_pauses_and_the_arrows_step_one_tick(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    panel.speed.value = 0.2
    player.seek(20)
    _button(page, PLAY).wait_for(timeout=20_000)
    page.evaluate("() => document.activeElement && document.activeElement.blur()")  # no field has the focus
    page.keyboard.press("Space")
    wait_for(lambda: player.playing, timeout=20)
    _button(page, PAUSE).wait_for(timeout=20_000)  # the toggle shows what a click does
    page.keyboard.press("Space")
    wait_for(lambda: not player.playing, timeout=20)
    _button(page, PLAY).wait_for(timeout=20_000)
    tick = player.tick
    page.keyboard.press("ArrowRight")
    wait_for(lambda: player.tick == tick + 1, timeout=20)
    page.keyboard.press("ArrowLeft")
    # viser's client sends a control's updates at most every few tens of ms (the latest wins): two presses
    # closer than that step once, as a held key steps at that rate.
    page.wait_for_timeout(150)
    page.keyboard.press("ArrowLeft")
    wait_for(lambda: player.tick == tick - 1, timeout=20)
    page.keyboard.press("End")
    wait_for(lambda: player.tick == player.end_tick, timeout=20)
    page.keyboard.press("Home")
    wait_for(lambda: player.tick == 0, timeout=20)
    page.get_by_text("Space").first.wait_for(timeout=20_000)  # the keys named in the Play tab
    panel.speed.value = 1.0


def test_force_arrows_follow_the_contact_forces_and_the_grip_plot_has_data(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    timeline = panel.timeline
    lift = [b for b in timeline.phase_bands() if b[0] == "lift"][0]
    tick = _scrub(page, player, (lift[1] + lift[2]) / 2 / player.end_tick)  # lifting: both fingers squeeze
    forces = np.linalg.norm(timeline.contact_force_n[timeline.contacts(tick)], axis=1)
    wait_for(lambda: len(panel.drawing.view_a.force_points) == len(forces) > 0, timeout=30)  # drawn a moment later
    arrows = panel.drawing.view_a.force_points
    assert panel.drawing.view_a.forces.visible
    lengths = np.linalg.norm(arrows[:, 1] - arrows[:, 0], axis=1)
    assert np.allclose(lengths, forces * panel.drawing.force_scale, rtol=1e-6)
    assert np.corrcoef(lengths, forces)[0, 1] > 0.999
    grip = panel.plots.handles["grip"].data
    assert np.nanmax(grip[1]) > 1.0 and np.nanmax(grip[2]) > 1.0
    page.get_by_text("force arrows:").first.wait_for(timeout=20_000)
    panel.frame_camera()
    _shot(page, "forces_lift")


def _contact_red(pixels: np.ndarray) -> np.ndarray:
    """Pixels of the contact markers' red (CONTACT_COLOUR), also seen through a translucent body."""
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return (r > 140) & (r - g > 80) & (r - b > 80)


def test_with_x_ray_on_the_contacts_inside_the_grip_show_and_off_they_do_not(page, studio):
    panel = studio.playback
    player = _load(studio, 0)
    drawing = panel.drawing
    drawing.show_forces.value = False  # only the contact markers are red ...
    view = drawing.view_a
    triad = view.body_handles[list(view.body_ids).index(studio.session.scene.g_ref_body)]
    triad.show_axes = False  # ... but for g_ref's red x axis
    try:
        hold = next(band for band in panel.timeline.phase_bands() if band[0] == "hold")
        player.seek((hold[1] + hold[2]) // 2)  # held: the contacts lie between the pads and the bar
        wait_for(lambda: view.contacts.visible, timeout=20)
        drawing.frame_camera(on=view.pad_points(panel.timeline, player.tick), distance=2.0)
        counts = {}
        for xray in (True, False, True):
            drawing.xray.value = xray
            wait_for(lambda x=xray: view.xray == x, timeout=20)
            time.sleep(2.0)  # a few frames of the software renderer
            # The scene between viser's notification (left) and the panel (right), which hold reds of their own.
            clip = {"x": 320, "y": 0, "width": 550, "height": VIEWPORT["height"]}
            pixels = iio.imread(io.BytesIO(page.screenshot(clip=clip, timeout=120_000))).astype(float)[..., :3]
            counts[xray] = int(_contact_red(pixels).sum())
            _shot(page, f"xray_{'on' if xray else 'off'}")
        # Off, only the markers' parts that stick out of the bodies show.
        assert counts[True] > 100 and counts[False] < 0.3 * counts[True], counts
    finally:
        triad.show_axes = True
        drawing.show_forces.value = True
        drawing.xray.value = True


def test_the_verdict_of_a_bad_trial_names_the_rule_and_the_number(page, studio):
    panel = studio.playback
    player = _load(studio, BAD_ID)
    _button(page, TO_END).click()
    wait_for(lambda: player.done and panel.last_result is not None, timeout=30)
    result = panel.last_result
    assert result.outcome == "bad" and result.verdict is not None  # the default protocol's rules decided
    # The v2 rule and the number that failed it: the pad margin against rules.min_pad_margin_m.
    value, bound = 1e3 * result.verdict.value, 1e3 * result.verdict.bound
    expected = f"bad: contact too close to the pad edge: {value:.2f} mm (bound {bound:.2f} mm)"
    page.get_by_text(expected).first.wait_for(timeout=20_000)
    page.get_by_text("rule pad_engagement, rules.min_pad_margin_m").first.wait_for(timeout=20_000)
    _shot(page, "verdict_bad")
    # Beside the verdict: seek to the moment the verdict names (its time), with the pad view shown.
    time_s = result.verdict.time_s
    tick = panel.timeline.tick_at(time_s)
    button = page.get_by_role("button", name=re.compile(f"^{SEEK_CAUSE}"))
    assert f"{panel.timeline.times_s[tick]:.2f} s" in button.inner_text()
    button.click()
    wait_for(lambda: player.tick == tick == panel.drawing.view_a.shown_tick, timeout=20)
    wait_for(lambda: panel.drawing.show_pads.value and panel.drawing.view_a.pad_outlines[0].visible, timeout=20)
    _shot(page, "seek_deciding_moment")
    panel.drawing.show_pads.value = False


def test_compare_two_candidates_and_open_a_retrial(page, studio):
    panel = studio.playback
    record = _write_retrial(studio, studio.candidates.set.candidates[0])
    player = _load(studio, 0)
    _choose(page, "Compare with", "candidate 1")
    wait_for(lambda: panel.compare.timeline is not None and panel.drawing.view_b.visible, timeout=30)
    assert panel.compare.timeline.candidate.id == 1
    # both trials' drift on one time axis (the plot follows the compare a moment later)
    wait_for(lambda: any(series["label"].endswith(" B") for series in panel.plot.series), timeout=30)
    page.get_by_text("≠").first.wait_for(timeout=20_000)
    player.seek(80)
    panel.frame_camera()
    _shot(page, "compare_0_vs_1")
    label = f"re-trial 0 ({record['outcome']})"
    _choose(page, "Trial", label)
    wait_for(lambda: panel.source is not None and panel.source.label == label, timeout=30)
    assert panel.timeline.perturbation.friction_scale == record["friction_scale"]
    assert panel.timeline.result.score == record["score"]  # the journalled re-trial, replayed
    page.get_by_text(f"friction ×{record['friction_scale']:.3f}").first.wait_for(timeout=20_000)
    page.get_by_text(f"pose offset {1e3 * record['offset_m']:.2f} mm").first.wait_for(timeout=20_000)
    _shot(page, "retrial_0")


def test_the_exported_trial_plays_from_file_with_the_studio_stopped(browser, tmp_path):
    studio = make_studio(tmp_path / "out")
    try:
        studio.candidates.set_candidates(small_candidates())
        studio.candidates.select_id(0)
        studio.playback.load_selected()
        page = browser.new_page(viewport=VIEWPORT, accept_downloads=True)
        page.goto(studio.url)
        wait_for(studio.server.get_clients, timeout=60)
        page.locator("canvas").first.wait_for(timeout=60_000)
        page.get_by_role("tab", name="Play").click(timeout=90_000)
        _button(page, "Export trial (HTML)").click(timeout=90_000)
        link = page.get_by_text("trial_0.zip").first  # viser offers the file in a notification
        link.wait_for(timeout=120_000)
        with page.expect_download(timeout=60_000) as download_info:
            link.click()
        archive = tmp_path / "trial.zip"
        download_info.value.save_as(archive)
        page.close()
    finally:
        studio.stop()
    with zipfile.ZipFile(archive) as z:
        z.extractall(tmp_path / "shared")
    folder = next((tmp_path / "shared").iterdir())
    assert {"index.html", "trial.html", "verdict.txt", "timeline.npz"} <= {p.name for p in folder.iterdir()}
    page = browser.new_page(viewport=VIEWPORT)
    try:
        index = (folder / "index.html").as_uri()
        page.goto(index)
        page.get_by_text("good: held at rest through lift, hold and pushes").first.wait_for(timeout=20_000)
        player = page.locator("iframe").first.get_attribute("src")
        page.goto(f"{(folder / 'trial.html').as_uri()}?{player.split('?', 1)[1]}")
        canvas = page.locator("canvas").first
        canvas.wait_for(timeout=60_000)
        time.sleep(3.0)  # the recording decodes and a few frames are drawn
        box = canvas.bounding_box()
        clip = {"x": box["x"], "y": box["y"], "width": box["width"], "height": box["height"] - 60}  # not the bar
        pixels = iio.imread(io.BytesIO(page.screenshot(clip=clip, timeout=120_000))).astype(float)[..., :3]
        # The gripper and the bar, not a blank canvas: many pixels well away from the background.
        background = np.median(pixels.reshape(-1, 3), axis=0)
        drawn = np.linalg.norm(pixels - background, axis=-1) > 30
        assert drawn.mean() > 0.002, drawn.mean()
        _shot(page, "export_file_url")
        # Opened on its own (no camera in the URL), the recording's own camera frames the trial: the part,
        # the fingers and the markers cover a share of the view like the framed page's (not a speck).
        framed = _coloured(pixels)
        page.goto((folder / "trial.html").as_uri())
        page.locator("canvas").first.wait_for(timeout=60_000)
        wait_for(
            lambda: (
                _coloured(iio.imread(io.BytesIO(page.screenshot(clip=clip, timeout=120_000))).astype(float)[..., :3])
                > 0.2 * framed
            ),
            timeout=60,
            interval=2.0,
        )
        _shot(page, "export_trial_alone")
    finally:
        page.close()
