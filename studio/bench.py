"""Benchmarks of the studio (for `graspstudio bench` and the README's committed numbers).

- `bench_playback`: a full trial played in real time through the playback panel of a running studio
  (poses streamed to the viser server, which serialises them for its clients): real-time factor and
  pose updates per second.
- `bench_markers`: 10,000 candidates loaded into the candidates panel (arrays + one batched mesh
  message) and re-filtered, in server time.
- `bench_browser`: the same trial played with a real browser attached (Playwright driving Debian's
  chromium, software WebGL): update batches per second the page receives, frames per second it draws.

Each starts a studio on a free 127.0.0.1 port and stops it. These are the rates; the tests check only
behaviour (updates arrive, the played trial ends with the batch's result).
"""

from __future__ import annotations

import json
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspstudio import assets
from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle
from graspstudio.core.sim.trial import run_trial
from graspstudio.core.vocabulary import Mode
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
            shown = len(panel.rows)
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


def browser_problem() -> str | None:
    """Why `bench_browser` cannot run here (Playwright or chromium missing), or None."""
    try:
        import playwright.sync_api  # noqa: F401  # lazy: Playwright is in the test extra only
    except ImportError:
        return "Playwright is not installed (the test extra)"
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        return f"Debian chromium is not installed at {CHROMIUM}"
    return None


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
            page = browser.new_page(viewport={"width": 1280, "height": 860})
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
            return {
                "sim_s": float(player.stats.sim_s),
                "server_updates_per_s": float(player.stats.updates_per_s),
                "real_time_factor": float(player.stats.real_time_factor),
                "browser_batches_per_s": batches / seconds,
                "browser_frames_per_s": frames / seconds,
            }
        finally:
            browser.close()
            studio.stop()


def run_benchmarks(quick: bool = False) -> dict[str, Any]:
    """The studio's benchmarks as one JSON-able dict: the `graspstudio.benchmarks` entry point that
    `graspstudio bench` runs (`quick` plays the trial once instead of three times)."""
    return {
        "playback": bench_playback(repeats=1 if quick else 3),
        "markers": bench_markers(),
        "browser": bench_browser(),
    }


if __name__ == "__main__":
    print(json.dumps(run_benchmarks(), indent=2))
