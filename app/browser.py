"""Headless Debian chromium, as the browser tests and the viewer benchmark start it.

Never a browser download (`playwright install` fails on a closed network): playwright drives
the system's chromium. As root and without a display these flags are what it needs; without
the background-networking ones it keeps trying to reach hosts a closed network refuses.
"""

from __future__ import annotations

import shutil

__all__ = ["CHROMIUM_ARGS", "chromium_path"]

CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def chromium_path() -> str:
    """Debian's chromium (`apt-get install chromium`): on PATH, else its usual place."""
    return shutil.which("chromium") or "/usr/bin/chromium"
