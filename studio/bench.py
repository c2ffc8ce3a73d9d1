"""Benchmarks of the studio (for `graspstudio bench` and the README's committed numbers).

- `bench_playback`: a full trial played in real time through the playback panel of a running studio
  (poses streamed to the viser server, which serialises them for its clients): real-time factor and
  pose updates per second.
- `bench_markers`: 10,000 candidates loaded into the candidates panel (arrays + one batched mesh
  message) and re-filtered, in server time.
- `bench_seek`: server time to show a tick of a loaded trial (stored poses, contacts, force arrows, text
  and plots), over random ticks; and the time to compute the timeline once.
- `bench_browser`: the same trial played with a real browser attached (Playwright driving Debian's
  chromium, software WebGL, 1280x800): update batches per second the page receives, frames per second
  it draws.
- `bench_marker_click`: with 10,000 candidates loaded, the server time from a marker click (the
  callback viser runs) until its details, the id field, the slider and the highlight are set.
- `bench_marker_fps`: 2,000 markers drawn in chromium (software WebGL) while the camera turns about
  the object: frames per second the page draws.

Each starts a studio on a free 127.0.0.1 port and stops it. These are the rates; the tests check only
behaviour (updates arrive, the played trial ends with the batch's result).
"""

from __future__ import annotations

import json
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspstudio import assets
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.transforms import Pose, quat_from_axis_angle
from graspstudio.core.vocabulary import Candidate, Mode
from graspstudio.studio.app import Studio
from graspstudio.studio.markers import Filter

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
PAGE_COUNTERS = """
(() => {
  // viser's client receives on a Web Worker and posts each websocket message (a batch of updates) to
  // the page: record when the page gets each batch, and the page's animation frames.
  const Original = window.Worker;
  window.__batches = [];
  window.__frames = [];
  window.Worker = class extends Original {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", () => window.__batches.push(performance.now()));
    }
  };
  const tick = (t) => { window.__frames.push(t); requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
})();
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _studio(out_root: Path) -> Studio:
    return Studio(source=assets.object_path(), port=_free_port(), out_root=out_root, workers=1)


def _centred_bar_grasp(cid: int = 0, yaw_deg: float = 0.0) -> Candidate:
    """The bundled bar held across its 20 mm width at mid-height (a full-length trial)."""
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(90.0 + yaw_deg))
    return Candidate(id=cid, mode=Mode.OUTER, gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.015], quat))


def bench_playback(*, speed: float = 1.0, repeats: int = 1) -> dict[str, Any]:
    """Play the centred bar grasp (4.5 s of simulated time: the hold and the pushes) `repeats` times; the worst real-time factor
    (farthest from 1.0) and the lowest update rate, plus whether the result matched the batch."""
    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            candidate = _centred_bar_grasp()
            studio.candidates.set_candidates([candidate])
            studio.candidates.select_row(0)
            studio.playback.speed.value = speed
            factors, rates, same = [], [], True
            for _ in range(repeats):
                player = studio.playback.load_selected(autoplay=True)
                assert player is not None
                player.wait_done(timeout=60.0 / speed)
                time.sleep(0.05)
                factors.append(player.stats.real_time_factor)
                rates.append(player.stats.updates_per_s)
                batch = run_trial(studio.session.scene, candidate)
                same = (
                    same
                    and player.result is not None
                    and player.result.outcome == batch.outcome
                    and player.result.score == batch.score
                )
            worst = max(factors, key=lambda f: abs(f - 1.0))
            return {
                "speed": speed,
                "sim_s": float(player.stats.sim_s),
                "real_time_factor": float(worst),
                "updates_per_s": float(min(rates)),
                "matches_batch": bool(same),
            }
        finally:
            studio.stop()


def bench_markers(count: int = 10_000, *, seed: int = 0) -> dict[str, Any]:
    """Load `count` random candidates into the candidates panel, then re-filter them twice (a third
    shown, then all): server time of each step (building arrays, instance arrays and the batched-mesh
    message; candidate objects are made beforehand)."""
    rng = np.random.default_rng(seed)
    positions = rng.normal(scale=0.03, size=(count, 3))
    quats = rng.normal(size=(count, 4))
    candidates = [
        Candidate(
            id=i,
            mode=Mode.OUTER if i % 4 else Mode.INNER,
            gripper_T_object=Pose.from_arrays(p, q),
            opening_m=float(0.01 + 0.06 * (i % 7) / 6),
        )
        for i, (p, q) in enumerate(zip(positions, quats, strict=True))
    ]
    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            panel = studio.candidates
            begin = time.perf_counter()
            panel.set_candidates(candidates)
            load_s = time.perf_counter() - begin
            begin = time.perf_counter()
            panel.apply_filter(Filter(mode=Mode.OUTER, min_score=0.0))
            filter_s = time.perf_counter() - begin
            shown = len(panel.markers.rows)
            begin = time.perf_counter()
            panel.apply_filter(Filter())
            unfilter_s = time.perf_counter() - begin
            return {
                "candidates": count,
                "load_s": load_s,
                "filter_s": filter_s,
                "shown_after_filter": shown,
                "unfilter_s": unfilter_s,
            }
        finally:
            studio.stop()


def bench_seek(*, seeks: int = 200, seed: int = 0) -> dict[str, Any]:
    """Seek the playback panel to `seeks` random ticks of the centred bar grasp (paused, so every marker
    is drawn and the text and plots are updated each time): median and worst server time per seek."""
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            candidate = _centred_bar_grasp()
            studio.candidates.set_candidates([candidate])
            studio.candidates.select_row(0)
            begin = time.perf_counter()
            player = studio.playback.load_selected()
            load_s = time.perf_counter() - begin
            assert player is not None
            times = []
            for tick in rng.integers(0, player.end_tick + 1, size=seeks):
                begin = time.perf_counter()
                studio.playback.seek(int(tick))
                studio.playback.drawing.redraw()  # the text and plots too, as for the last tick of a scrub
                times.append(time.perf_counter() - begin)
            return {
                "seeks": seeks,
                "ticks": int(player.end_tick),
                "load_s": load_s,
                "seek_median_ms": 1e3 * float(np.median(times)),
                "seek_max_ms": 1e3 * float(np.max(times)),
            }
        finally:
            studio.stop()


def _random_candidates(count: int, *, seed: int = 0, spread_m: float = 0.03) -> list[Candidate]:
    rng = np.random.default_rng(seed)
    positions = rng.normal(scale=spread_m, size=(count, 3))
    quats = rng.normal(size=(count, 4))
    return [
        Candidate(
            id=i,
            mode=Mode.OUTER if i % 4 else Mode.INNER,
            gripper_T_object=Pose.from_arrays(p, q),
            opening_m=float(0.01 + 0.06 * (i % 7) / 6),
        )
        for i, (p, q) in enumerate(zip(positions, quats, strict=True))
    ]


@dataclass
class _Click:
    """What viser hands a marker's click callback (the fields the panel reads)."""

    instance_index: int
    client: Any = None


def bench_marker_click(count: int = 10_000, *, clicks: int = 50, seed: int = 0) -> dict[str, Any]:
    """Load `count` candidates, then click `clicks` random markers (the panel's click callback, as
    viser calls it): median and worst server time until the details are set, in the default view and
    with "selected + nearest" (which redraws the neighbours on every click)."""
    from graspstudio.studio.panels.candidates import SHOW_ALL, SHOW_NEAREST

    candidates = _random_candidates(count, seed=seed)
    rng = np.random.default_rng(seed + 1)
    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            panel = studio.candidates
            panel.set_candidates(candidates)
            out: dict[str, Any] = {"candidates": count, "clicks": clicks}
            for label, mode in (("all", SHOW_ALL), ("nearest", SHOW_NEAREST)):
                panel.markers.show_mode.value = SHOW_ALL
                panel.select_row(0)
                panel.markers.show_mode.value = mode
                times = []
                for instance in rng.integers(0, count, size=clicks):
                    instance = int(instance) % max(1, len(panel.markers.drawn))
                    begin = time.perf_counter()
                    panel.markers.on_marker_click(_Click(instance_index=instance))
                    times.append(time.perf_counter() - begin)
                    assert panel.picker.details.content.startswith(
                        f"**Candidate {panel.set.candidates[panel.picker.selected_row].id}**"
                    )
                out[f"{label}_median_ms"] = 1e3 * float(np.median(times))
                out[f"{label}_max_ms"] = 1e3 * float(np.max(times))
            return out
        finally:
            studio.stop()


def bench_marker_fps(
    count: int = 2_000, *, opacity: float | None = None, seconds: float = 6.0, timeout_s: float = 90.0
) -> dict[str, Any]:
    """`count` markers around the bundled object in one chromium tab (software WebGL), the camera turned
    about the object from the server ~30 times a second: frames per second the page drew (at the
    studio's default marker opacity, or `opacity`)."""
    problem = browser_problem()
    if problem is not None:
        return {"skipped": problem}
    from playwright.sync_api import sync_playwright  # lazy: Playwright is in the test extra only

    executable = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    candidates = _random_candidates(count, spread_m=0.02)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as playwright:
        studio = _studio(Path(tmp))
        browser = playwright.chromium.launch(executable_path=executable, args=list(CHROMIUM_ARGS))
        try:
            if opacity is not None:
                studio.candidates.markers.opacity.value = opacity
            studio.candidates.set_candidates(candidates)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.add_init_script(PAGE_COUNTERS)
            page.goto(studio.url)
            page.locator("canvas").first.wait_for(timeout=timeout_s * 1000)
            deadline = time.monotonic() + timeout_s
            while not studio.server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.05)
            page.get_by_text(f"{count} candidates").first.wait_for(timeout=timeout_s * 1000)
            time.sleep(2.0)  # the markers reach the GPU
            client = next(iter(studio.server.get_clients().values()))
            centre = np.asarray(client.camera.look_at, dtype=float)
            offset = np.asarray(client.camera.position, dtype=float) - centre
            begin_ms = page.evaluate("performance.now()")
            begin = time.monotonic()
            while time.monotonic() - begin < seconds:
                angle = 2.0 * np.pi * (time.monotonic() - begin) / seconds
                c, s = np.cos(angle), np.sin(angle)
                turned = np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1], offset[2]])
                client.camera.position = tuple(centre + turned)
                time.sleep(1.0 / 30.0)
            end_ms = page.evaluate("performance.now()")
            frames = page.evaluate(
                "([a, b]) => window.__frames.filter(t => t >= a && t <= b).length", [begin_ms, end_ms]
            )
            return {
                "markers": count,
                "seconds": (end_ms - begin_ms) / 1e3,
                "frames_per_s": frames / ((end_ms - begin_ms) / 1e3),
            }
        finally:
            browser.close()
            studio.stop()


def browser_problem() -> str | None:
    """Why `bench_browser` cannot run here (Playwright or chromium missing), or None."""
    try:
        import playwright.sync_api  # noqa: F401  # lazy: Playwright is in the test extra only
    except ImportError:
        return "Playwright is not installed (the test extra)"
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        return f"Debian chromium is not installed at {CHROMIUM}"
    return None


BROWSER_FIGURES = (
    "sim_s",
    "server_updates_per_s",
    "real_time_factor",
    "browser_batches_per_s",
    "browser_frames_per_s",
)
"""What `bench_browser` reports (the rates are `graspstudio bench`'s figures, never a test's)."""


def bench_browser(*, timeout_s: float = 60.0) -> dict[str, Any]:
    """Play the centred bar grasp at 1x with one chromium tab attached: the update batches per second
    the page received and the frames per second it drew while the trial played, beside the server's
    pose updates per second."""
    problem = browser_problem()
    if problem is not None:
        return {"skipped": problem}
    from playwright.sync_api import sync_playwright  # lazy: Playwright is in the test extra only

    executable = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as playwright:
        studio = _studio(Path(tmp))
        browser = playwright.chromium.launch(executable_path=executable, args=list(CHROMIUM_ARGS))
        try:
            candidate = _centred_bar_grasp()
            studio.candidates.set_candidates([candidate])
            studio.candidates.select_row(0)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.add_init_script(PAGE_COUNTERS)
            page.goto(studio.url)
            page.locator("canvas").first.wait_for(timeout=30_000)
            deadline = time.monotonic() + timeout_s
            while not studio.server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)  # the initial scene reaches the page
            begin_ms = page.evaluate("performance.now()")
            player = studio.playback.load_selected(autoplay=True)
            assert player is not None
            player.wait_done(timeout=timeout_s)
            end_ms = page.evaluate("performance.now()")
            batches, frames = page.evaluate(
                "([a, b]) => [window.__batches.filter(t => t >= a && t <= b).length,"
                " window.__frames.filter(t => t >= a && t <= b).length]",
                [begin_ms, end_ms],
            )
            seconds = (end_ms - begin_ms) / 1000.0
            figures = {
                "sim_s": float(player.stats.sim_s),
                "server_updates_per_s": float(player.stats.updates_per_s),
                "real_time_factor": float(player.stats.real_time_factor),
                "browser_batches_per_s": batches / seconds,
                "browser_frames_per_s": frames / seconds,
            }
            return figures
        finally:
            browser.close()
            studio.stop()


def run_benchmarks(quick: bool = False) -> dict[str, Any]:
    """The studio's benchmarks as one JSON-able dict: the `graspstudio.benchmarks` entry point that
    `graspstudio bench` runs (`quick` plays the trial once instead of three times)."""
    return {
        "playback": bench_playback(repeats=1 if quick else 3),
        "markers": bench_markers(),
        "seek": bench_seek(),
        "browser": bench_browser(),
        "marker_click": bench_marker_click(),
        "marker_fps": bench_marker_fps(),
        "marker_fps_opaque": bench_marker_fps(opacity=1.0),
    }


if __name__ == "__main__":
    print(json.dumps(run_benchmarks(), indent=2))
