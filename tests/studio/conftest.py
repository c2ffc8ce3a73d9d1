"""The studio tests' shared fixtures: one headless chromium per test module."""

from __future__ import annotations

import pytest

from graspstudio.studio.bench import CHROMIUM, CHROMIUM_ARGS


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium, headless, through Playwright (software WebGL)."""
    playwright_api = pytest.importorskip("playwright.sync_api", reason="Playwright (the test extra) is not installed")
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS))
        yield browser
        browser.close()
