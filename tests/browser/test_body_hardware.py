"""The hexapod's Hardware folder and the always-visible E-STOP, in a real browser.

Six simulated native boards on real ptys. In the page: the six ports typed into the folder,
Connect, Arm (every board armed, none moving before all are), mirror on, walk; E-STOP from the
button that sits above every folder stops all six boards. The leg app shows E-STOP and Disarm
above its folders too, with every folder closed.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from pages import close_notifications, open_app, wait_until

from app.boards.simboard import SimBoard
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.viewer.hexapod import start as start_hexapod
from app.viewer.serve import start as start_leg

pytestmark = pytest.mark.browser
SHOT = Path(__file__).resolve().parents[2] / "out" / "hexapod-hardware.png"


@pytest.fixture(scope="module")
def boards() -> Iterator[list[SimBoard]]:
    boards = [SimBoard("native") for _ in range(6)]
    for b in boards:
        b.start()
    yield boards
    for b in boards:
        b.stop()


def _above_every_folder(page) -> None:
    """E-STOP and Disarm are on screen, above the first folder, with no folder opened."""
    estop = page.get_by_role("button", name="E-STOP")
    disarm = page.get_by_role("button", name="Disarm")
    estop.wait_for(timeout=30_000)
    assert estop.is_visible() and disarm.is_visible()
    box, dbox = estop.bounding_box(), disarm.bounding_box()
    assert box is not None and dbox is not None
    assert 0 <= box["y"] < 800 and 0 <= dbox["y"] < 800  # in the 1280×800 viewport, unscrolled
    folder = page.get_by_text("Hardware", exact=True).bounding_box()
    assert folder is not None and box["y"] < folder["y"] and dbox["y"] < folder["y"]


def test_the_leg_app_has_estop_and_disarm_above_every_folder(browser):
    app = start_leg(Leg(), host="127.0.0.1", port=0, compute_workspace=False)
    page = browser.new_page()
    try:
        open_app(page, app.server.url())
        close_notifications(page)
        _above_every_folder(page)
    finally:
        page.close()
        app.close()


def test_the_hexapod_hardware_folder_drives_six_boards_and_estop_stops_all(browser, boards):
    app = start_hexapod(Robot.default(), host="127.0.0.1", port=0, rate_hz=25.0)
    page = browser.new_page()
    try:
        page.goto(app.server.url())
        page.get_by_text("show plots").wait_for(timeout=60_000)
        close_notifications(page)
        _above_every_folder(page)
        page.get_by_text("Hardware", exact=True).click()
        for name, board in zip(app.robot.names, boards, strict=True):
            label = page.locator("label", has_text=f"{name} port").first
            box = label.locator("xpath=ancestor::div[.//input][1]").locator("input").first
            box.fill(board.path)
            box.press("Enter")
            handle = app.hardware.ports[app.robot.names.index(name)]
            wait_until(lambda h=handle, p=board.path: h.value == p, timeout=10)
        try:
            wait_until(lambda: [p.value for p in app.hardware.ports] == [b.path for b in boards])
        except AssertionError:
            page.screenshot(path=str(SHOT))
            raise AssertionError(f"ports not taken: {[p.value for p in app.hardware.ports]}") from None
        page.get_by_role("button", name="Connect", exact=True).click()
        wait_until(lambda: app.hardware.group.status().state == "DISARMED", timeout=20)
        wait_until(lambda: sum("DISARMED" in row for row in page.inner_text("body").splitlines()) >= 6)
        assert all(b.snapshot().state == "DISARMED" for b in boards)
        # Arm: every board at once; the pose shown now goes out only once all six are armed.
        page.get_by_role("button", name="Arm", exact=True).click()
        for b in boards:
            b.wait_for(lambda s: s.state == "ACTIVE" and any(s.applied_us), 15.0)
        page.get_by_text("mirror to boards").click()
        wait_until(lambda: app.hardware.mirror.value is True)
        before = [len(b.received_q) for b in boards]
        app.controller.start()
        try:
            wait_until(lambda: all(len(b.received_q) > n + 10 for b, n in zip(boards, before, strict=True)))
        except AssertionError:
            raise AssertionError(
                f"the walk did not reach every board: {app.hardware.group.status().line}"
            ) from None
        page.screenshot(path=str(SHOT))
        # E-STOP above the folders: every board off at once.
        page.get_by_role("button", name="E-STOP").click()
        for b in boards:
            state = b.wait_for(lambda s: s.state == "ESTOP", 10.0)
            assert not any(state.applied_us)
        wait_until(lambda: "ESTOP" in page.inner_text("body"))
        assert app.hardware.group.status().state == "ESTOP", app.hardware.group.status().line
        app.controller.stop()
    finally:
        page.close()
        app.close()
