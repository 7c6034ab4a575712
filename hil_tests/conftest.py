"""Fixtures the browser tests share (hil_tests/test_hmi_browser*.py, test_recipe_authoring_browser.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

CHROMIUM = "/usr/bin/chromium"  # Debian's package (Playwright's own download is not reachable)


@pytest.fixture
def browser() -> Iterator[object]:
    """One Chromium per test: Playwright's sync API keeps its own event loop running while it is
    open, which must not span the asyncio fixtures of other tests (conftest's task check)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"], headless=True)
        try:
            yield b
        finally:
            b.close()
