"""The first minute in the page, as a new user meets it: a real pointer, a reload, a phone.

One server for the module; each test opens its own page (a reload, or a phone-sized context
with touch) and drives it the way a person does: real pointer and touch events on the gizmo
at its projected place on the screen, not messages sent for it.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from pages import close_notifications, leg_app, open_app, shaped, wait_until

from app.viewer.camera import PINNED_PX, PRESETS

pytestmark = pytest.mark.browser

_PROJECT = """(points) => {
  const m = window.__viserMutable, camera = m.camera;
  const canvas = m.canvas || document.querySelector('canvas');
  const rect = canvas.getBoundingClientRect();
  camera.updateMatrixWorld();
  const root = m.nodeRefFromName[''];
  root.updateMatrixWorld(true);
  return points.map(p => {
    const v = root.localToWorld(new camera.position.constructor(p[0], p[1], p[2])).project(camera);
    return [rect.left + (v.x + 1) / 2 * rect.width, rect.top + (1 - v.y) / 2 * rect.height];
  });
}"""


def _screen(page, points_mm) -> np.ndarray:
    """Where scene points (mm) are on the page (CSS px), through the page's own camera."""
    return np.array(page.evaluate(_PROJECT, [[float(c) for c in p] for p in points_mm]))


def _settled(page, app) -> None:
    """Wait until the page's camera has stopped moving (a framing on connect animates)."""
    last = [None]

    def still() -> bool:
        time.sleep(0.4)
        now = _screen(page, [np.array(app.controller.pose.foot) * 1e3])
        done = last[0] is not None and np.allclose(now, last[0], atol=0.5)
        last[0] = now
        return done

    wait_until(still, timeout=60.0)


# drei's PivotControls paints the part under the pointer in its hover colour (#ffff40): the page's
# own raycast, against the gizmo as it last drew it, has found the arrow there.
_HOVERED = """() => {
  const gizmo = window.__viserMutable.nodeRefFromName['/foot_gizmo'];
  let found = false;
  if (gizmo) gizmo.traverse(o => {
    const c = o.material && o.material.color;
    if (c && c.r > 0.95 && c.g > 0.95 && c.b < 0.3) found = true;
  });
  return found;
}"""


# Trusted pointerdowns the page has been given since it loaded (the listener is installed on the
# first call after each load).
_PRESSES = """() => {
  if (window.__antlegPresses === undefined) {
    window.__antlegPresses = 0;
    document.addEventListener('pointerdown', e => { if (e.isTrusted) window.__antlegPresses++; }, true);
  }
  return window.__antlegPresses;
}"""


def _reopen(page, app) -> None:
    """Reload the page and wait until it is live and its camera has settled."""
    page.reload()
    open_app(page, app.server.url())
    close_notifications(page)
    _settled(page, app)


def _press(page, at: np.ndarray) -> bool:
    """Rest the pointer on `at` (CSS px) until the gizmo's part there lights up, press, and say
    whether the page was given the pointerdown.

    A page drawing on the CPU may pick against the gizmo where it last drew it, until the next
    pointer move after the next frame; so the pointer rests there, moving by a pixel, until the
    page shows the hover.
    """
    page.mouse.move(*at)
    nudges = iter(range(1, 10**6))

    def lit() -> bool:
        if page.evaluate(_HOVERED):
            return True
        page.mouse.move(at[0] + next(nudges) % 2, at[1])
        return False

    try:
        wait_until(lit, timeout=30.0)
    except AssertionError:
        raise AssertionError(f"the gizmo never lit up under the pointer at {at}") from None
    before = page.evaluate(_PRESSES)
    page.mouse.down()
    try:
        wait_until(lambda: page.evaluate(_PRESSES) > before, timeout=3.0)
    except AssertionError:
        return False
    return True


def _grab(page, app, point_mm: np.ndarray) -> None:
    """Press the mouse on the gizmo where it draws the scene point `point_mm`, as a person does;
    the drag must start.

    Headless chromium under load sometimes takes a press without giving the page any
    pointerdown, and from then on none of that page's presses (about one load in forty beside
    two busy processes). The page never saw the hand, so the hand reloads it, as a person whose
    page ignores the mouse does, and presses again. A press the page was given must start the
    drag.
    """
    for _ in range(3):
        at = _screen(page, [point_mm])[0]
        if _press(page, at):
            try:
                wait_until(lambda: app.scene._dragging)
            except AssertionError:
                raise AssertionError(f"the page was given the press at {at}; no drag started") from None
            return
        page.mouse.up()
        warnings.warn(f"chromium gave the page no pointerdown for a press at {at}; reloaded", stacklevel=1)
        _reopen(page, app)
    raise AssertionError(f"three loads in a row were given no pointerdown at {point_mm} mm")


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with leg_app() as served:
        yield served


def test_reload_mid_drag_at_the_edge_then_drag_back_and_type(browser, app):
    app.controller.home()
    page = browser.new_page()
    try:
        open_app(page, app.server.url())
        close_notifications(page)
        _settled(page, app)
        # A slow hand's drag forward, past the edge of reach, in half-millimetre steps: the leg
        # stops on the straight-leg margin (the page's own pointer events come as the browser
        # batches them, so the steps that end there are made here, as the gizmo sends them).
        start = np.array(app.controller.pose.foot)
        for k in range(1, 40):
            app.controller.drag_to(start + np.array([k * 0.5e-3, 0.0, 0.0]))
        app.controller.drag_end()
        app.scene.drag_ended(app.controller.pose)
        edge = np.array(app.controller.pose.foot) * 1e3
        assert "too far from the hip" in app.controller.pose.reason
        _settled(page, app)
        # The hand goes on pulling the gizmo's x arrow outward with the pointer: the leg stays.
        _grab(page, app, edge + np.array([8.0, 0, 0]))
        (far,) = _screen(page, [edge + np.array([30.0, 0, 0])])
        page.mouse.move(*far, steps=10)
        time.sleep(0.5)
        assert np.allclose(app.controller.pose.foot, edge / 1e3, atol=1e-5)
        page.reload()  # mid-drag: the button is still down
        open_app(page, app.server.url())
        page.mouse.up()
        close_notifications(page)
        _settled(page, app)
        assert not app.scene._dragging  # the closed tab's drag ended with it
        # Drag back inward with the pointer: the leg follows.
        _grab(page, app, edge + np.array([8.0, 0, 0]))
        (inward,) = _screen(page, [edge])
        page.mouse.move(*inward, steps=10)
        page.mouse.up()
        wait_until(lambda: app.controller.pose.foot[0] * 1e3 < edge[0] - 2.0)
        assert app.controller.pose.target_reachable, app.controller.pose.reason
        # And x = 20 typed in its field is taken.
        uuid = page.locator("label", has_text="x (mm)").first.get_attribute("for")
        page.locator(f'[id="{uuid}"]').fill("20")
        wait_until(lambda: abs(app.controller.pose.foot[0] - 0.020) < 1e-6)
        assert app.controller.pose.target_reachable
        page.get_by_text("● target reachable").wait_for()
    finally:
        page.close()
        app.controller.home()


def _phone(browser) -> tuple[Any, Callable[..., None]]:
    """A 390×844 page with touch input, and `touch(kind, at)`: one touch event through chromium's
    own input pipeline, as a finger makes it (`at` None for the end of the touch)."""
    page = browser.new_page()
    page.set_viewport_size({"width": 390, "height": 844})
    cdp = page.context.new_cdp_session(page)
    cdp.send("Emulation.setTouchEmulationEnabled", {"enabled": True, "maxTouchPoints": 1})

    def touch(kind: str, at: np.ndarray | None = None) -> None:
        points = [] if at is None else [{"x": float(at[0]), "y": float(at[1]), "id": 1}]
        cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

    return page, touch


def _drag_foot_forward(page, touch: Callable[..., None], app, foot: np.ndarray) -> None:
    """A finger on the gizmo's x arrow drags the foot (`foot`, mm) forward: it moves, reachable."""
    grab, to = _screen(page, [foot + np.array([8.0, 0, 0]), foot + np.array([12.0, 0, 0])])
    touch("touchStart", grab)
    for k in range(1, 9):
        touch("touchMove", grab + (to - grab) * k / 8)
    touch("touchEnd")
    wait_until(lambda: app.controller.pose.foot[0] * 1e3 > foot[0] + 1.0)
    assert app.controller.pose.target_reachable


def test_on_a_phone_the_leg_gizmo_and_estop_are_on_screen_and_a_touch_drag_moves_the_foot(browser, app):
    app.controller.home()
    page, touch = _phone(browser)

    try:
        open_app(page, app.server.url())
        close_notifications(page)
        _settled(page, app)
        estop = page.get_by_role("button", name="E-STOP").bounding_box()
        assert estop is not None and estop["y"] >= 0 and estop["y"] + estop["height"] <= 844
        # The sheet begins at its title bar, which carries the panel's label.
        title = page.get_by_text(f"antleg · {app.controller.leg.spec.name}").first.bounding_box()
        assert title is not None and title["y"] < 844
        sheet_top = title["y"]
        pose = app.controller.pose
        leg = app.scene.leg_sphere(pose.inputs)[0]
        foot = np.array(pose.foot) * 1e3
        gizmo_tip = foot + np.array([0.3 * 50.0, 0.0, 0.0])  # the gizmo's x arrow (scale 0.3 × reach)
        for x, y in _screen(page, [np.zeros(3), leg, foot, gizmo_tip]):
            # The hip, the leg's middle, the foot and the gizmo: on screen, above the sheet.
            assert 0 <= x <= 390 and 0 <= y <= sheet_top, (x, y)
        _drag_foot_forward(page, touch, app, foot)
    finally:
        page.close()
        app.controller.home()


def _sheet(page, app) -> dict:
    """The box of the phone's bottom sheet (the viser Paper that holds E-STOP)."""
    return page.evaluate(
        """(id) => { const r = document.querySelector(`.mantine-Paper-root:has([id="${id}"])`)
              .getBoundingClientRect(); return {top: r.top, height: r.height}; }""",
        app.hardware.estop._impl.uuid,
    )


def test_on_a_phone_the_panel_folds_to_a_bar_with_estop_live_and_the_leg_in_the_freed_space(browser, app):
    """390×844, the panel folded by its own button: only the sheet's title bar is left; the hip,
    the leg, the foot and the gizmo are framed above it; E-STOP is on screen, the element under
    its own centre, and a tap on it reaches the server; a touch drag moves the foot; Unfold gives
    the panel back."""
    app.controller.home()
    page, touch = _phone(browser)

    estop_id = app.hardware.estop._impl.uuid
    try:
        open_app(page, app.server.url())
        close_notifications(page)
        _settled(page, app)
        assert _sheet(page, app)["height"] > 300  # open: the sheet takes up to 60 % of the height
        fold = page.get_by_role("button", name="Fold panel")
        box = fold.bounding_box()
        assert box is not None and box["y"] >= 0 and box["x"] + box["width"] <= 390  # pinned on screen
        touch("touchStart", np.array([box["x"] + box["width"] / 2, box["y"] + box["height"] / 2]))
        touch("touchEnd")
        wait_until(lambda: any(f.folded for f in app.folds.values()))
        page.get_by_role("button", name="Unfold panel").wait_for(timeout=20_000)
        time.sleep(0.5)
        _settled(page, app)
        sheet = _sheet(page, app)
        assert sheet["height"] < 80 and sheet["top"] > 844 - 80, sheet  # the title bar alone
        pose = app.controller.pose
        leg = app.scene.leg_sphere(pose.inputs)[0]
        foot = np.array(pose.foot) * 1e3
        gizmo_tip = foot + np.array([0.3 * 50.0, 0.0, 0.0])
        points = _screen(page, [np.zeros(3), leg, foot, gizmo_tip])
        for x, y in points:
            assert 0 <= x <= 390 and 0 <= y <= sheet["top"], (x, y)
        # Framed in the freed space: the leg's middle in the upper part's middle third, not
        # where the open sheet's framing put it (above 40 % of the height).
        assert (844 - 80) / 3 < points[1][1] < 2 * (844 - 80) / 3, points[1]
        # E-STOP: on screen, the element under its own centre, and a tap there reaches the server.
        estop = page.locator(f'[id="{estop_id}"]').bounding_box()
        assert estop is not None and estop["y"] >= 0 and estop["y"] + estop["height"] <= 844
        centre = np.array([estop["x"] + estop["width"] / 2, estop["y"] + estop["height"] / 2])
        ours = page.evaluate(
            """([id, x, y]) => { const e = document.elementFromPoint(x, y);
                 return !!e && !!e.closest(`[id="${id}"]`); }""",
            [estop_id, float(centre[0]), float(centre[1])],
        )
        assert ours, "something covers E-STOP with the panel folded"
        _drag_foot_forward(page, touch, app, foot)
        taken = len(app.hardware.safety.taken)
        touch("touchStart", centre)
        touch("touchEnd")
        wait_until(lambda: len(app.hardware.safety.taken) > taken)
        # Unfolded: the panel is back, its controls live.
        box = page.get_by_role("button", name="Unfold panel").bounding_box()
        touch("touchStart", np.array([box["x"] + box["width"] / 2, box["y"] + box["height"] / 2]))
        touch("touchEnd")
        wait_until(lambda: not any(f.folded for f in app.folds.values()))
        page.get_by_role("button", name="Fold panel").wait_for(timeout=20_000)
        wait_until(lambda: _sheet(page, app)["height"] > 300)
        assert page.get_by_role("button", name="Disarm").is_visible()
    finally:
        page.close()
        app.hardware.safety.show_stopped(None)
        app.controller.home()


def _newest_client(app):
    """The tab that connected last (this test's page)."""
    clients = app.server.get_clients()
    return clients[max(clients)]


def _in_view(page, app, *, right: float, bottom: float) -> np.ndarray:
    """The hip, the leg's middle, the foot and the gizmo's tip on the page (CSS px), each asserted
    inside the canvas's part left of `right`, above `bottom` and below E-STOP's band."""
    pose = app.controller.pose
    foot = np.array(pose.foot) * 1e3
    points = _screen(
        page, [np.zeros(3), app.scene.leg_sphere(pose.inputs)[0], foot, foot + np.array([15.0, 0.0, 0.0])]
    )
    for x, y in points:
        assert 0 <= x <= right and PINNED_PX <= y <= bottom, (x, y, right, bottom)
    return points


def test_a_resized_window_keeps_the_leg_framed_until_the_user_moves_the_camera(browser, app):
    """1280×800 dragged to 820 wide: the leg is framed again in the part the panel leaves free.
    A zoom of the user's own is then kept through the next resize; a preset frames again, and
    the window turned into a phone's frames the leg above the sheet."""
    from app.viewer.panels.view import OPENING

    app.controller.home()
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": 1280, "height": 800})
        open_app(page, app.server.url())
        close_notifications(page)
        client = _newest_client(app)
        framing = app.view.framer.framing(client)
        _settled(page, app)
        assert framing.kept
        page.set_viewport_size({"width": 820, "height": 800})
        wait_until(lambda: shaped(client.camera, 820, 800) and framing.refits >= 1)
        wait_until(lambda: np.allclose(client.camera.position, framing.view.position, atol=0.05))
        opening = np.asarray(PRESETS[OPENING]) / np.linalg.norm(PRESETS[OPENING])
        assert np.allclose(framing.view.direction, opening)  # framed again by the opening's rule
        _settled(page, app)
        _in_view(page, app, right=820 - 385, bottom=800)
        # The user zooms out: the camera is theirs now, and a resize leaves it where they put it.
        page.mouse.move(150, 650)
        for _ in range(3):
            page.mouse.wheel(0, 300)
            time.sleep(0.2)
        wait_until(lambda: not framing.kept, timeout=20)
        _settled(page, app)
        theirs = client.camera.position.copy(), client.camera.look_at.copy()
        refits = framing.refits
        page.set_viewport_size({"width": 1280, "height": 800})
        wait_until(lambda: shaped(client.camera, 1280, 800))
        time.sleep(1.0)
        assert framing.refits == refits
        assert np.allclose(client.camera.position, theirs[0], atol=1e-3)
        assert np.allclose(client.camera.look_at, theirs[1], atol=1e-3)
        # A preset is the app's framing again: kept through the window turned into a phone's.
        page.get_by_role("button", name="¾ view").click()
        wait_until(lambda: framing.kept)
        page.set_viewport_size({"width": 390, "height": 844})
        wait_until(lambda: shaped(client.camera, 390, 844) and framing.refits > refits)
        _settled(page, app)
        sheet = _sheet(page, app)
        _in_view(page, app, right=390, bottom=sheet["top"])
    finally:
        page.close()
        app.controller.home()
