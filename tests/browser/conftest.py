"""Fixtures the browser modules share: the module's chromium, and a dashboard page per test.

A module defines `stack` (its ground station); it may define its own `page` (another window
size, another page) or `browser` (one that closes what each test opened)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from gs_stack import Stack, open_dashboard, shared_browser


@pytest.fixture(scope="module")
def browser(stack: Stack) -> Iterator[Any]:
    """One chromium for the module, started once its ground station is up."""
    with shared_browser() as chromium:
        yield chromium


@pytest.fixture
def page(stack: Stack, browser: Any) -> Iterator[Any]:
    """A dashboard page of the test's own (its own browser context) in the module's chromium,
    1440 x 900; it must have had no errors."""
    pg = open_dashboard(browser, stack, 1440, 900)
    try:
        yield pg
        assert pg.errors == [], f"page errors: {pg.errors}"
    finally:
        pg.close()
