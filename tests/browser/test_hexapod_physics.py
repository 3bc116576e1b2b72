"""The hexapod app's Physics switch in a real browser (headless Debian chromium via playwright).

Ticking the page's Physics checkbox hands the robot to MuJoCo: the body node in the page's
scene follows the simulated body (not the commanded one), the ghost and the force arrows
appear, the status line reports the simulation, and a collapse is named there.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import app_page, hexapod_app

pytestmark = pytest.mark.browser

BODY = "/world/hexapod/body"
GHOST = "/world/physics/ghost"


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with hexapod_app() as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    with app_page(browser, app.server.url(), ready="Restart physics") as page:  # with its token
        yield page


def _wait_until(predicate, timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not met in time")
        time.sleep(0.1)


def _node(page, name: str, what: str) -> object:
    return page.evaluate(
        f"() => {{ const n = window.__viserMutable.nodeRefFromName['{name}']; return n ? {what} : null; }}"
    )


def test_physics_switch_draws_the_simulated_robot(page, app):
    checkbox = page.locator("label", has_text="Physics").first.get_attribute("for")
    page.locator(f'[id="{checkbox}"]').check()
    _wait_until(lambda: app.physics.active and app.physics.sim.time > 0.5, what="physics running")
    page.get_by_text("real time").wait_for(timeout=30_000)
    assert _node(page, GHOST, "n.visible")
    # The body the page draws is the simulated one: it sags below the commanded 42 mm.
    _wait_until(lambda: app.physics.sim.time > 1.0, what="a second simulated")
    body_mm = np.array(_node(page, BODY, "n.position.toArray()"))
    commanded_mm = app.controller.frame.tick.pose.z * 1e3
    assert body_mm[2] < commanded_mm - 0.2
    assert abs(body_mm[2] - app.physics.sim.body_pose().z * 1e3) < 1.0


def test_a_collapse_is_named_in_the_status_line(page, app):
    # The servos lose nearly all their torque: the robot sinks onto its belly.
    app.physics.sim.model.actuator_forcerange[:] *= 0.02
    page.get_by_text("FELL at").wait_for(timeout=30_000)
    assert "belly on the ground" in page.get_by_text("FELL at").inner_text()


def test_switching_off_draws_the_commanded_robot_again(page, app):
    checkbox = page.locator("label", has_text="Physics").first.get_attribute("for")
    page.locator(f'[id="{checkbox}"]').uncheck()
    _wait_until(lambda: not app.physics.active, what="physics off")
    commanded_mm = app.controller.frame.tick.pose.z * 1e3
    page.wait_for_function(
        f"() => Math.abs(window.__viserMutable.nodeRefFromName['{BODY}'].position.z - {commanded_mm}) < 0.01",
        timeout=30_000,
    )
    assert not _node(page, GHOST, "n.visible")
