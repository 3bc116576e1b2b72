"""The real app in a real browser: headless Debian chromium driven by playwright.

One server and one page for the module (a page load costs seconds on this machine); each test
drives a widget the way a person does and reads the answer back from the page.
"""

from __future__ import annotations

import io
import math
import re
import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import app_page, leg_app

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with leg_app() as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    with app_page(browser, app.server.url()) as page:
        yield page


def _control_id(page, label: str) -> str:
    return page.locator("label", has_text=label).first.get_attribute("for")


def _canvas_pixels(page) -> np.ndarray:
    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def _readout_foot(page) -> tuple[float, ...]:
    text = page.locator("td", has_text="foot (mm)").locator("xpath=..").inner_text()
    return tuple(float(v) for v in re.findall(r"-?\d+\.\d+", text))


def _wait_until(predicate, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.1)


def test_canvas_shows_the_leg_and_changes_when_it_moves(page, app):
    time.sleep(1.5)  # let the software renderer draw a few frames
    before = _canvas_pixels(page)
    # Not blank: the leg's colours stand out from the white background.
    coloured = np.abs(before - before.mean(axis=-1, keepdims=True)).sum(axis=-1) > 60
    assert coloured.sum() > 500
    app.controller.set_inputs((0.5, 0.5, -0.5, -0.5))
    time.sleep(1.5)
    after = _canvas_pixels(page)
    assert np.abs(after - before).sum(axis=-1).astype(bool).sum() > 500
    app.controller.home()


def test_servo_slider_changes_the_foot_readout(page, app):
    app.controller.home()
    _wait_until(lambda: _readout_foot(page)[:3] == (17.68, 0.0, -42.68))
    slider = page.locator(f'[id="{_control_id(page, "ch1 (°)")}"] [role="slider"]')
    slider.focus()
    slider.press("End")  # to +stroke: fires the Python callback like a drag would
    stroke_deg = math.degrees(float(app.leg.stroke[0]))
    expected = app.leg.fk(np.radians([stroke_deg, 0, 0, 0])).foot * 1e3
    _wait_until(lambda: np.allclose(_readout_foot(page)[:3], expected, atol=0.006))
    assert abs(float(slider.get_attribute("aria-valuenow")) - stroke_deg) < 1e-6


def test_typed_foot_target_moves_the_sliders_to_the_ik_answer(page, app):
    app.controller.home()
    target_mm = (12.0, 5.0, -40.0)
    for axis, value in zip("xyz", target_mm, strict=True):
        box = page.locator(f'[id="{_control_id(page, f"{axis} (mm)")}"]')
        box.fill(str(value))
        box.press("Enter")
    expected = np.degrees(app.leg.ik(np.array(target_mm) * 1e-3, 0.0).inputs)

    def sliders_at_answer() -> bool:
        values = [
            float(
                page.locator(f'[id="{_control_id(page, f"ch{i} (°)")}"] [role="slider"]').get_attribute(
                    "aria-valuenow"
                )
            )
            for i in range(1, 5)
        ]
        return np.allclose(values, expected, atol=0.006)

    _wait_until(sliders_at_answer)
    assert "target reachable" in page.inner_text("body")


def test_unreachable_target_shows_red_and_its_reason(page, app):
    app.controller.home()
    box = page.locator(f'[id="{_control_id(page, "x (mm)")}"]')
    _wait_until(lambda: box.input_value() == "17.678")  # the push of Home has landed
    box.fill("100")
    box.press("Enter")
    _wait_until(lambda: "stopped at" in page.inner_text("body"))
    status = page.get_by_text("too far from the hip").first
    text = status.inner_text()
    # The request stays in the status line, said once, in plain words; the fields show where
    # the foot is.
    assert "asked 100.0, 0.0, −42.7; stopped at" in text and "too far from the hip: at most 50.0 mm" in text
    assert text.count("too far from the hip") == 1
    colour = status.evaluate("el => getComputedStyle(el).color")
    assert colour == "rgb(198, 40, 40)"
    pose = app.controller.pose
    _wait_until(lambda: abs(float(box.input_value()) - pose.foot[0] * 1e3) < 1e-3)
    assert f"stopped at {pose.foot[0] * 1e3:.1f}" in text
    assert not pose.target_reachable and bool(app.leg.ik(np.array(pose.foot), pose.theta3).reachable)
    # Straight down past full extension: the leg stops 2° short of straight, the readout says so.
    app.controller.home()
    box = page.locator(f'[id="{_control_id(page, "z (mm)")}"]')
    _wait_until(lambda: box.input_value() == "-42.678")
    box.fill("-90")
    box.press("Enter")
    _wait_until(lambda: "asked 17.7, 0.0, −90.0" in page.inner_text("body"))
    assert math.degrees(app.controller.pose.leg_margin) == pytest.approx(2.0, abs=1e-3)
    row = page.locator("td", has_text="singularity margin").locator("xpath=..")
    _wait_until(lambda: "leg 2.0" in row.inner_text())
    app.controller.home()


def test_theta3_slider_spans_the_window_that_reaches_the_foot(page, app):
    from app.kinematics.window import theta3_window

    pose = app.controller.drag_to((0.012, 0.004, -0.041))
    app.theta3.show(pose, force=True)
    lo, hi = (math.degrees(v) for v in theta3_window(app.leg, pose.foot, pose.theta3))
    slider = page.locator(f'[id="{_control_id(page, "θ3 (°)")}"] [role="slider"]')
    _wait_until(lambda: abs(float(slider.get_attribute("aria-valuemax")) - math.floor(2 * hi) / 2) < 1e-6)
    assert abs(float(slider.get_attribute("aria-valuemin")) - math.ceil(2 * lo) / 2) < 1e-6
    assert "reaches this foot for θ3 in" in page.inner_text("body")
    # Its end is reachable: End sets θ3 there and the foot stays put.
    slider.focus()
    slider.press("End")
    _wait_until(lambda: abs(math.degrees(app.controller.pose.theta3) - math.floor(2 * hi) / 2) < 1e-6)
    assert app.controller.pose.target_reachable
    np.testing.assert_allclose(app.controller.pose.foot, pose.foot, atol=1e-9)
    app.controller.home()


def test_a_tab_joining_mid_session_sees_the_current_pose_and_leaves_nothing(browser, page, app):
    pose = app.controller.drag_to((0.013, -0.004, -0.041))
    assert pose.target_reachable
    clients_before = len(app.server.get_clients())
    second = browser.new_page()
    second.goto(app.server.url())
    second.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
    second.get_by_text("Readouts").wait_for(timeout=60_000)
    expected = tuple(round(c * 1e3, 2) for c in pose.foot)
    _wait_until(lambda: _readout_foot(second)[:3] == expected)
    _wait_until(lambda: len(app.server.get_clients()) == clients_before + 1)
    second.close()
    _wait_until(lambda: len(app.server.get_clients()) == clients_before)
    # The first tab is still live and in step.
    assert _readout_foot(page)[:3] == expected
    app.controller.home()
