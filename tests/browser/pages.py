"""Helpers for real-browser tests: the apps and a simulated board to test against, a page open on
an app, waiting for a condition, clearing notifications.

The apps and the board are context managers: a module's fixture is `with leg_app() as app:
yield app`, and whatever the test does, the app's threads and its port are closed after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from app.boards.simboard import SimBoard
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.viewer.hexapod import start as start_hexapod
from app.viewer.serve import start


@contextmanager
def leg_app(**options: Any) -> Iterator[Any]:
    """The leg app (the built-in leg) on a free loopback port, without the workspace unless
    `compute_workspace=True`; `options` go to `app.viewer.serve.start`."""
    options.setdefault("compute_workspace", False)
    app = start(Leg(), host="127.0.0.1", port=0, **options)
    try:
        yield app
    finally:
        app.close()


@contextmanager
def hexapod_app(*, rate_hz: float = 25.0) -> Iterator[Any]:
    """The hexapod app (the built-in robot) on a free loopback port. Its clock at 25 Hz by
    default: the same app at half the messages, so that a software-rendered page keeps up."""
    app = start_hexapod(Robot.default(), host="127.0.0.1", port=0, rate_hz=rate_hz)
    try:
        yield app
    finally:
        app.close()


@contextmanager
def native_board() -> Iterator[tuple[SimBoard, str]]:
    """A simulated native board behind a pty: the board and its port's path."""
    sim = SimBoard(protocol="native")
    path = sim.start()
    try:
        yield sim, path
    finally:
        sim.stop()


@contextmanager
def app_page(
    browser, url: str, *, ready: str = "Readouts", width: int = 1280, height: int = 800
) -> Iterator[Any]:
    """A page open on `url`, connected, showing the text `ready`, its notifications closed."""
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": width, "height": height})
        page.goto(url)
        page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
        page.get_by_text(ready).first.wait_for(timeout=60_000)
        close_notifications(page)
        yield page
    finally:
        page.close()


def wait_until(predicate: Callable[[], bool], timeout: float = 15.0) -> None:
    """Poll `predicate` until it holds; fail after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.1)


def shaped(camera, width: float, height: float) -> bool:
    """The page reports a canvas of this window's shape. (Its size is in device pixels, and viser
    lowers a slow page's pixel ratio by itself: only the shape is the window's.)"""
    w, h = float(camera.image_width), float(camera.image_height)
    return h > 0 and abs((w / h) / (width / height) - 1.0) < 0.01


def close_notifications(page) -> None:
    """Close viser's notifications (the software-WebGL one covers the panel's corner), until none
    has come back for 0.3 s or 5 s have passed."""
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        notes = page.locator(".mantine-Notification-root")
        if notes.count() == 0:
            time.sleep(0.3)
            if page.locator(".mantine-Notification-root").count() == 0:
                return
            continue
        try:
            notes.first.locator("button").first.click(timeout=1000)
        except Exception:  # it closed by itself, or moved while animating
            time.sleep(0.2)


def open_app(page, url: str) -> None:
    """Load the app and wait until its panel is live."""
    page.goto(url)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
    page.get_by_text("Readouts").wait_for(timeout=60_000)
