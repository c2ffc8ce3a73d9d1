"""The browser the studio tests drive: Debian's chromium through Playwright, and a tab on a studio that counts
the update batches it receives (the `browser` fixture is tests/studio/conftest.py's)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from studio_fixtures import wait_for

from graspstudio.core.transforms import quat_to_matrix
from graspstudio.studio.bench import CHROMIUM, PAGE_COUNTERS

VIEWPORT = {"width": 1280, "height": 860}
needs_chromium = pytest.mark.skipif(
    not Path(CHROMIUM).exists() and shutil.which("chromium") is None,
    reason=f"Debian chromium is not installed at {CHROMIUM} (`make test` installs it)",
)
"""Marks a module whose tests drive the real browser."""


class Tab:
    """One browser tab on the studio, counting the update batches it receives."""

    def __init__(self, browser, studio) -> None:
        self.studio = studio
        before = set(studio.server.get_clients())
        self.page = browser.new_page(viewport=VIEWPORT)
        self.page.add_init_script(PAGE_COUNTERS)
        self.page.goto(studio.url)
        new = wait_for(lambda: set(studio.server.get_clients()) - before, timeout=60)
        self.client = studio.server.get_clients()[next(iter(new))]
        self.page.locator("canvas").first.wait_for(timeout=30_000)

    def now_ms(self) -> float:
        return self.page.evaluate("performance.now()")

    def batches_since(self, begin_ms: float) -> int:
        """Update batches (websocket messages) the page has received since a page time."""
        return self.page.evaluate("(a) => window.__batches.filter(t => t >= a).length", begin_ms)

    def tab(self, name: str) -> None:
        self.page.get_by_role("tab", name=name).click()

    def button(self, name: str):
        return self.page.get_by_role("button", name=name, exact=True)

    def project(self, point) -> np.ndarray:
        """Page pixel coordinates of a point of the studio's world frame, from the browser's camera."""
        camera = self.client.camera
        rotation = quat_to_matrix(np.asarray(camera.wxyz))
        p = rotation.T @ (np.asarray(point, dtype=float) - np.asarray(camera.position))
        height, width = camera.image_height, camera.image_width
        focal = 0.5 * height / np.tan(0.5 * camera.fov)
        box = self.page.locator("canvas").first.bounding_box()
        u = (focal * p[0] / p[2] + 0.5 * width) / width * box["width"] + box["x"]
        v = (focal * p[1] / p[2] + 0.5 * height) / height * box["height"] + box["y"]
        return np.array([u, v])

    def drag(self, start, end, steps: int = 12) -> None:
        mouse = self.page.mouse
        mouse.move(*start)
        mouse.down()
        for k in range(1, steps + 1):
            mouse.move(*(start + (end - start) * k / steps))
            time.sleep(0.03)
        mouse.up()
