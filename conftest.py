"""Fixtures shared by every test (tests/ and hil_tests/)."""

from __future__ import annotations

import asyncio

import pytest
import pytest_asyncio


@pytest_asyncio.fixture(autouse=True)
async def _no_leftover_tasks():
    """Fail any test that leaves asyncio tasks running behind it (a leak in a driver or twin)."""
    yield
    await asyncio.sleep(0)
    current = asyncio.current_task()
    left = [t for t in asyncio.all_tasks() if t is not current and not t.done()]
    if left:
        for t in left:
            t.cancel()
        await asyncio.gather(*left, return_exceptions=True)
        pytest.fail(
            f"test left {len(left)} asyncio task(s) running: {[t.get_name() for t in left]}"
        )
