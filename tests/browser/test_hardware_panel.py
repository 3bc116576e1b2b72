"""The Hardware folder in the real browser, against a simulated board on a real pty.

One app, one board and one page for the module: the folder is read as a person reads it (one
status line, a disabled Save with its reason), E-STOP is pressed on the keyboard, and the
downloaded leg file is parsed as the leg file it claims to be.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import close_notifications, leg_app, native_board, open_app, wait_until

from app.boards.simboard import SimBoard
from app.kinematics import Leg
from app.legfile import load_leg, parse_leg

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def board() -> Iterator[tuple[SimBoard, str]]:
    with native_board() as served:
        yield served


@pytest.fixture(scope="module")
def app(board) -> Iterator[object]:
    with leg_app(serial=board[1], protocol="native") as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    page = browser.new_page()
    page.set_viewport_size({"width": 1280, "height": 1000})
    open_app(page, app.server.url())
    close_notifications(page)
    page.get_by_text("Hardware", exact=True).click()
    # A click on a folder still opening can miss under the full suite's load: click
    # Calibration again only after 20 s without its button.
    download = page.get_by_role("button", name="Download leg file")
    for _ in range(3):
        page.get_by_text("Calibration", exact=True).click()
        try:
            download.wait_for(timeout=20_000)
            break
        except Exception:
            continue
    download.wait_for(timeout=20_000)
    yield page
    page.close()


def test_status_is_one_line_and_says_off_where_outputs_are_off(page, board):
    _, path = board
    wait_until(lambda: f"native on {path}" in page.inner_text("body"))
    body = page.inner_text("body")
    line = next(row for row in body.splitlines() if f"native on {path}" in row)
    assert "DISARMED" in line and "outputs off" in line and "rtt" in line
    assert "applied µs" not in body and " 0 0 0 0" not in body
    # No second line repeating the counters.
    assert sum("sent " in row for row in body.splitlines()) == 1


def test_save_is_disabled_for_the_built_in_leg_with_the_reason_shown(page):
    save = page.get_by_role("button", name="Save to leg file")
    assert save.is_disabled()
    assert "built-in leg is read-only" in page.inner_text("body")


def test_escape_key_estops_the_board(page, app, board):
    sim, _ = board
    bridge = app.hardware.bridge
    page.get_by_role("button", name="Arm", exact=True).click()
    page.get_by_text("mirror to board").click()
    wait_until(lambda: app.hardware.mirror.value is True)
    sim.wait_for(lambda s: s.state == "ACTIVE", timeout=15)
    app.controller.jog(1, 0.2)  # mirrored: the board moves off neutral
    sim.wait_for(lambda s: abs(s.applied_us[0] - app.leg.pulses_us(app.controller.pose.inputs)[0]) < 1, 15)
    wait_until(lambda: "ACTIVE" in page.inner_text("body"))
    # In a text field viser keeps the keys for the field (README says so): no E-STOP there.
    label = page.locator("label", has_text="path").first
    label.locator("xpath=ancestor::div[.//input][1]").locator("input").first.focus()
    page.keyboard.press("Escape")
    time.sleep(0.5)
    assert sim.snapshot().state == "ACTIVE"
    # Anywhere else (here a servo slider has the focus) Escape is E-STOP.
    page.locator(
        f'[id="{page.locator("label", has_text="ch2 (°)").first.get_attribute("for")}"] [role="slider"]'
    ).focus()
    page.keyboard.press("Escape")
    state = sim.wait_for(lambda s: s.state == "ESTOP", timeout=10)
    assert not any(state.applied_us)  # every output off
    assert bridge.status().state == "ESTOP"
    wait_until(lambda: "ESTOP" in page.inner_text("body"))
    # Latched: poses no longer reach the board.
    app.controller.jog(2, 0.2)
    time.sleep(0.5)
    assert sim.snapshot().state == "ESTOP" and not any(sim.snapshot().applied_us)
    app.controller.home()


def test_download_gives_a_leg_file_with_the_current_calibration(page, app, tmp_path):
    trim_box = page.locator(f'[id="{page.locator("label", has_text="ch1 trim").first.get_attribute("for")}"]')
    trim_box.fill("25")
    trim_box.press("Enter")
    wait_until(lambda: app.hardware.trims[0].value == 25.0)
    with page.expect_download(timeout=20_000) as info:
        page.get_by_role("button", name="Download leg file").click()
    download = info.value
    saved = tmp_path / download.suggested_filename
    download.save_as(saved)
    spec = parse_leg(saved.read_text(encoding="utf-8"), source=str(saved))
    assert spec.channel.c1.trim_us == 25.0
    assert spec.channel.c2.trim_us == app.leg.spec.channel.c2.trim_us
    # The file is what --leg takes: comments kept, and the trim shifts channel 1 by 25 µs.
    assert "#" in saved.read_text(encoding="utf-8")
    neutral = np.zeros(4)
    shift = Leg(load_leg(saved)).pulses_us(neutral) - app.leg.pulses_us(neutral)
    assert np.allclose(shift, [25.0, 0, 0, 0], atol=1e-6)


def test_the_port_field_refuses_a_url_that_would_write_a_file_in_one_line(page, app, tmp_path):
    victim = tmp_path / "victim.txt"
    label = page.locator("label", has_text="path").first
    field = label.locator("xpath=ancestor::div[.//input][1]").locator("input").first
    field.fill(f"spy://loop://?file={victim}")
    field.press("Enter")
    wait_until(lambda: app.hardware.path.value.startswith("spy://"))
    page.get_by_role("button", name="Connect", exact=True).click()
    note = page.locator("p", has_text="Not connected:").first
    note.wait_for(timeout=15_000)
    assert "spy:// is not allowed" in note.inner_text() and "\n" not in note.inner_text().strip()
    assert not victim.exists()
    assert app.hardware.bridge.status().connected  # the board's link stays as it was
