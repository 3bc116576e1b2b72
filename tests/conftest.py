"""Shared fixtures: a real viser server running the app, and a real headless chromium.

Browser tests skip when Debian's chromium is missing, unless ANTLEG_REQUIRE_BROWSER=1 (CI),
which turns a missing browser into a failure.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator

import pytest

from app.browser import CHROMIUM_ARGS, chromium_path

CHROMIUM = chromium_path()


def _require_browser() -> bool:
    return os.environ.get("ANTLEG_REQUIRE_BROWSER") == "1"


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    """One headless chromium for the session (playwright drives the Debian binary)."""
    if not os.path.exists(CHROMIUM):
        if _require_browser():
            pytest.fail(f"ANTLEG_REQUIRE_BROWSER=1 but no chromium at {CHROMIUM}")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            args=list(CHROMIUM_ARGS),
            headless=True,
            viewport={"width": 1280, "height": 800},
        )
        yield context
        context.close()
