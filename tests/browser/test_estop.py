"""E-STOP in the real browser: always on screen, taken at once, shown at once, mirroring off after it.

The leg app drives a simulated native board on a real pty. E-STOP is looked for after what moves
a panel (a folder opened, a field typed in, the panel scrolled to its end, the phone's panel
collapsed) at 1280×800 and 390×844, and must be on screen and the element under its own centre.
Clicked, the server takes it and every page shows the stopped state; the time from the page's
click to the server's callback and to the red banner is measured in the page's and the
server's clocks (the same machine's), a median over a few clicks. After it mirroring is off,
and Arm alone holds the pose; mirroring on while armed first says how far and how fast the
servos move, and they move there at the bridge's slew.
"""

from __future__ import annotations

import re
import statistics
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pages import close_notifications, leg_app, native_board, open_app, wait_until

from app.boards.simboard import SimBoard
from app.hexapod.robot import Robot
from app.viewer.hexapod import start as start_hexapod
from app.viewer.panels.safety import ESTOPPED

pytestmark = pytest.mark.browser
OUT = Path(__file__).resolve().parents[2] / "out"
LATENCY_S = 0.3
"""The issue's bound from the click to the server taking it, and to the page showing it."""

# A pointerdown listener in the capture phase records when the page dispatched the click, and a
# mutation observer when the stopped banner entered the page's document (both on the page's
# Date clock; the banner is painted in the frame that follows).
_WATCH = """() => {
  window.__estop = {down: [], shown: []};
  document.addEventListener('pointerdown', () => window.__estop.down.push(Date.now()), true);
  let was = false;
  new MutationObserver(() => {
    const now = document.querySelector('.antleg-stopped') !== null;
    if (now && !was) window.__estop.shown.push(Date.now());
    was = now;
  }).observe(document.body, {subtree: true, childList: true});
}"""


@pytest.fixture(scope="module")
def board() -> Iterator[tuple[SimBoard, str]]:
    with native_board() as served:
        yield served


@pytest.fixture(scope="module")
def app(board) -> Iterator[object]:
    with leg_app(serial=board[1], protocol="native") as served:
        yield served


def _estop(page, app):
    # By its DOM id (its handle's uuid): a collapsed bottom sheet marks its content aria-hidden,
    # so a role query no longer finds the button although it is on screen and takes clicks.
    return page.locator(f'[id="{app.hardware.estop._impl.uuid}"]')


def _on_screen(page, app, width: int, height: int, what: str) -> dict:
    """E-STOP wholly inside the viewport, and the element under its centre is E-STOP itself."""
    box = _estop(page, app).bounding_box(timeout=20_000)
    assert box is not None, f"E-STOP is not in the page {what}"
    assert box["x"] >= 0 and box["x"] + box["width"] <= width, f"E-STOP off screen {what}: {box}"
    assert box["y"] >= 0 and box["y"] + box["height"] <= height, f"E-STOP off screen {what}: {box}"
    assert box["width"] >= 40 and box["height"] >= 30, f"E-STOP too small to hit {what}: {box}"
    ours = page.evaluate(
        """([id, x, y]) => {
          const e = document.elementFromPoint(x, y);
          return !!e && !!e.closest(`[id="${id}"]`);
        }""",
        [app.hardware.estop._impl.uuid, box["x"] + box["width"] / 2, box["y"] + box["height"] / 2],
    )
    assert ours, f"something covers E-STOP {what}"
    return box


def _scroll_panel_to_end(page) -> None:
    page.evaluate(
        """() => document.querySelectorAll('.mantine-ScrollArea-viewport').forEach(v => v.scrollTop = 1e6)"""
    )


@pytest.mark.parametrize("size", [(1280, 800), (390, 844)], ids=["1280x800", "390x844"])
def test_estop_is_on_screen_whatever_the_panel_does(browser, app, size):
    width, height = size
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": width, "height": height})
        open_app(page, app.server.url())
        _on_screen(page, app, width, height, "on opening")  # even under the software-WebGL notification
        close_notifications(page)
        page.get_by_text("Hardware", exact=True).click()
        page.get_by_role("button", name="Refresh ports").wait_for(timeout=20_000)
        _on_screen(page, app, width, height, "with the Hardware folder open")
        label = page.locator("label", has_text="path").first
        field = label.locator("xpath=ancestor::div[.//input][1]").locator("input").first
        field.click()
        field.press("End")
        page.keyboard.type("0")
        _on_screen(page, app, width, height, "while a field is typed in")
        field.press("Backspace")
        _scroll_panel_to_end(page)
        time.sleep(0.3)
        _on_screen(page, app, width, height, "with the panel scrolled to its end")
        page.screenshot(path=str(OUT / f"estop-{width}x{height}.png"))
        if width < 800:
            # The bottom sheet's title bar does not fold it (a folded sheet is inert, E-STOP with it).
            title = page.get_by_text("antleg ·").first
            title.scroll_into_view_if_needed()
            bar = title.bounding_box()
            page.mouse.click(bar["x"] + bar["width"] / 2, bar["y"] + bar["height"] / 2)
            time.sleep(1.0)
            assert page.get_by_role("button", name="Disarm").is_visible()
            box = _on_screen(page, app, width, height, "after a tap on the panel's title bar")
            taken = len(app.hardware.safety.taken)
            page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            wait_until(lambda: len(app.hardware.safety.taken) > taken)
    finally:
        page.close()


def _arm(page, app, sim) -> None:
    page.get_by_role("button", name="Arm", exact=True).click()
    # The board's ARM switches the outputs on at once, before the next PWM frame logs them:
    # wait for that frame too, so that a test's frame log starts from the pulses held, not off.
    sim.wait_for(lambda s: s.state == "ACTIVE" and all(s.applied_us), timeout=15)
    sim.wait_for(lambda _: bool(sim.frame_log) and all(sim.frame_log[-1]), timeout=15)
    wait_until(lambda: app.hardware.safety.stopped is None)


def test_estop_is_taken_and_shown_at_once_and_mirroring_stays_off(browser, app, board):
    sim, _ = board
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": 1280, "height": 800})
        open_app(page, app.server.url())
        close_notifications(page)
        page.evaluate(_WATCH)
        page.get_by_text("Hardware", exact=True).click()
        page.get_by_text("mirror to board").wait_for(timeout=20_000)
        to_server, to_page = [], []
        for _ in range(3):
            _arm(page, app, sim)
            page.get_by_text("mirror to board").click()
            wait_until(lambda: app.hardware.mirror.value is True)
            app.controller.jog(1, 0.1)  # mirrored: the board follows
            goal = app.leg.pulses_us(app.controller.pose.inputs)[0]
            sim.wait_for(lambda s, g=goal: abs(s.applied_us[0] - g) < 1)
            taken = len(app.hardware.safety.taken)
            shown = page.evaluate("() => window.__estop.shown.length")
            box = _estop(page, app).bounding_box()
            page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            wait_until(lambda n=taken: len(app.hardware.safety.taken) > n)
            wait_until(lambda n=shown: page.evaluate("() => window.__estop.shown.length") > n)
            marks = page.evaluate("() => window.__estop")
            down = marks["down"][-1] / 1e3
            to_server.append(app.hardware.safety.taken[-1] - down)
            to_page.append(marks["shown"][-1] / 1e3 - down)
            state = sim.wait_for(lambda s: s.state == "ESTOP", timeout=10)
            assert not any(state.applied_us)
            # Every page: the banner, the panel's title, and the mirror box unticked.
            assert ESTOPPED in page.locator(".antleg-stopped").inner_text()
            box_id = app.hardware.mirror._impl.uuid
            wait_until(lambda i=box_id: not page.locator(f'[id="{i}"]').is_checked())
            assert app.hardware.mirror.value is False
            app.controller.jog(1, -0.1)
        page.screenshot(path=str(OUT / "estop-stopped.png"))
        print(f"click → server median {statistics.median(to_server) * 1e3:.0f} ms {to_server}")
        print(f"click → page shows it median {statistics.median(to_page) * 1e3:.0f} ms {to_page}")
        assert statistics.median(to_server) < LATENCY_S, to_server
        assert statistics.median(to_page) < LATENCY_S, to_page
        # Arm alone holds the pose: the servos no longer follow the app until mirror is ticked.
        _arm(page, app, sim)
        wait_until(lambda: page.locator(".antleg-stopped").count() == 0)
        held = sim.snapshot().applied_us
        app.controller.jog(2, 0.15)
        time.sleep(0.5)
        assert sim.snapshot().applied_us == held
        assert app.hardware.mirror.value is False
        page.get_by_role("button", name="Disarm").click()
        sim.wait_for(lambda s: not any(s.applied_us), timeout=10)
    finally:
        app.controller.home()
        page.close()


def test_mirroring_on_while_armed_says_so_then_moves_at_the_slew(browser, app, board):
    sim, _ = board
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": 1280, "height": 800})
        open_app(page, app.server.url())
        close_notifications(page)
        page.get_by_text("Hardware", exact=True).click()
        page.get_by_text("mirror to board").wait_for(timeout=20_000)
        if app.hardware.mirror.value:
            page.get_by_text("mirror to board").click()
        _arm(page, app, sim)
        held = np.array(sim.snapshot().applied_us)
        # The pose shown leaves the one held: ch1 and ch3 about 235 µs away.
        app.controller.jog(1, 0.4)
        app.controller.jog(3, -0.4)
        goal = app.leg.pulses_us(app.controller.pose.inputs)
        far = float(np.max(np.abs(goal - held)))
        assert far > 150.0
        frames = len(sim.frame_log)
        page.get_by_text("mirror to board").click()
        note = page.locator("p", has_text="Mirror on:").first
        note.wait_for(timeout=15_000)
        text = note.inner_text()
        # The distance said is the bridge's own (from what it last sent), which can differ from the
        # board's report read above by a few frames; it must announce the large move, at the slew.
        said = float(re.search(r"up to (\d+) µs", text).group(1))
        assert f"{app.hardware.bridge.slew_us_per_s:.0f} µs/s" in text and 150.0 < said <= far + 1.0, text
        assert "ch1" in text and "ch3" in text and "ch2" not in text
        sim.wait_for(lambda s: np.allclose(s.applied_us, goal, atol=0.5), timeout=15)
        applied = np.array(list(sim.frame_log)[frames - 1 :])
        jumps = np.abs(np.diff(applied, axis=0)).max(axis=1)
        worst = int(np.argmax(jumps))
        # One 20 ms PWM frame moves no channel more than the bridge's slew allows (quarter-µs rounding).
        assert jumps[worst] <= app.hardware.bridge.slew_us_per_s * 0.020 + 0.5, (
            jumps[worst],
            applied[max(0, worst - 3) : worst + 4].tolist(),
            sim.snapshot(),
        )
        page.get_by_role("button", name="Disarm").click()
        sim.wait_for(lambda s: not any(s.applied_us), timeout=10)
    finally:
        app.controller.home()
        page.close()


def test_hexapod_estop_while_walking_stops_the_boards_the_walker_and_the_drawn_robot(browser):
    boards = [SimBoard("native") for _ in range(6)]
    paths = [b.start() for b in boards]
    hex_app = start_hexapod(Robot.default(), host="127.0.0.1", port=0, rate_hz=25.0)
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": 1280, "height": 800})
        page.goto(hex_app.server.url())
        page.get_by_text("show plots").wait_for(timeout=60_000)
        close_notifications(page)
        page.evaluate(_WATCH)
        page.get_by_text("Hardware", exact=True).click()
        page.get_by_role("button", name="Arm", exact=True).wait_for(timeout=20_000)
        panel, safety = hex_app.hardware, hex_app.hardware.safety
        panel.group.connect(paths)
        wait_until(lambda: panel.group.status().state == "DISARMED", timeout=20)
        to_server, from_click = [], []
        for k in range(3):
            page.get_by_role("button", name="Arm", exact=True).click()
            wait_until(lambda: panel.group.status().state == "ARMED" and safety.stopped is None, timeout=20)
            panel.mirror.value = True
            hex_app.controller.start()
            wait_until(lambda: hex_app.controller.frame.walking)
            time.sleep(1.0)
            if k == 2:
                # A board that stops by itself stops the body, the walk and the mirroring too.
                boards[0].stall()
                wait_until(lambda: panel.group.status().state == "FAULT", timeout=10)
                wait_until(lambda: not hex_app.controller.frame.walking, timeout=5)
                wait_until(lambda: panel.mirror.value is False and safety.stopped is not None, timeout=5)
                boards[0].resume()
                hex_app.controller.start()
                wait_until(lambda: hex_app.controller.frame.walking)
                time.sleep(0.5)
            taken = len(safety.taken)
            box = page.locator(f'[id="{panel.safety.estop._impl.uuid}"]').bounding_box()
            # From the click sent (a page busy with its frames dispatches it late) to the server
            # taking it, and from the page dispatching it.
            clicked = time.time()
            page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            wait_until(lambda n=taken: len(safety.taken) > n, timeout=30)
            down = page.evaluate("() => window.__estop.down")[-1] / 1e3
            from_click.append(safety.taken[-1] - clicked)
            to_server.append(safety.taken[-1] - down)
            assert not hex_app.controller.frame.walking  # the walker stopped with the boards
            frame = hex_app.controller.frame
            assert frame.source == "estop" or "stopped" in frame.refusal, frame.source
            for b in boards[:1] if k == 2 else boards:
                b.wait_for(lambda s: not any(s.applied_us), 10.0)
            wait_until(lambda: panel.mirror.value is False, timeout=5)  # unticked by the stop's own thread
            # The drawn robot stands still: the page's body node no longer moves.
            still = page.evaluate(
                "() => window.__viserMutable.nodeRefFromName['/world/hexapod/body'].position.toArray()"
            )
            time.sleep(0.8)
            assert (
                page.evaluate(
                    "() => window.__viserMutable.nodeRefFromName['/world/hexapod/body'].position.toArray()"
                )
                == still
            )
        page.screenshot(path=str(OUT / "estop-hexapod.png"))
        print(f"hexapod: page → server median {statistics.median(to_server) * 1e3:.0f} ms {to_server}")
        print(f"hexapod: click → server median {statistics.median(from_click) * 1e3:.0f} ms {from_click}")
        assert statistics.median(to_server) < LATENCY_S, to_server
        # From the click sent it is the page's frame time too: a page busy drawing the walk
        # dispatches the click after the frame it is in (software rendering draws every pixel
        # on the CPU; see app/viewer/hexapod/scene.py for what the scene leaves out for it).
        assert statistics.median(from_click) < LATENCY_S, from_click
    finally:
        page.close()
        hex_app.close()
        for b in boards:
            b.stop()
