"""The hexapod app in a real browser: headless Debian chromium driven by playwright.

One server and one page for the module. The default robot walks each gait chosen in the page's
dropdown and started with the page's button: the body and the leg meshes move in the page's
three.js scene, the margin plot redraws; Stop brings it to a stand; a body-pose gizmo drag
sent by the page moves the body.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import app_page, hexapod_app, shaped

from app.viewer.camera import PINNED_PX

pytestmark = pytest.mark.browser

BODY = "/world/hexapod/body"
FEMUR = "/world/hexapod/body/femur_R"


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with hexapod_app() as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    with app_page(browser, app.server.url(), ready="show plots") as page:
        page.wait_for_function(f"() => window.__viserMutable.nodeRefFromName['{FEMUR}']", timeout=60_000)
        # The stability plots are drawn only in a tab that asks for them.
        page.locator("label", has_text="show plots").first.click()
        page.get_by_text("static stability margin").wait_for(timeout=20_000)
        yield page


def _wait_until(predicate, timeout: float = 20.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not met in time")
        time.sleep(0.1)


def _body(page) -> np.ndarray:
    """The body node's position in the page's scene (mm, world frame)."""
    return np.array(
        page.evaluate(f"() => window.__viserMutable.nodeRefFromName['{BODY}'].position.toArray()")
    )


def _instances(page) -> np.ndarray:
    """The femur batch's instance matrices as the page's three.js holds them (InstancedMesh2)."""
    return np.array(
        page.evaluate(
            f"""() => {{
              let out = null;
              window.__viserMutable.nodeRefFromName['{FEMUR}'].traverse(o => {{
                if (o.isInstancedMesh2 && out === null)
                  out = Array.from(o.matricesTexture.image.data.slice(0, 16 * o.instancesCount));
              }});
              return out;
            }}"""
        )
    )


def _plot_image(page) -> str:
    """The margin plot's canvas as the page last drew it (a data URL)."""
    return page.locator(".uplot canvas").first.evaluate("c => c.toDataURL()")


def _status(page) -> str:
    return page.locator(".antleg-hex-status").first.inner_text()


def _drag_gizmo(page, position_mm: list[float]) -> None:
    """The messages the pose gizmo sends while it is dragged, through the page's own websocket."""
    page.evaluate(
        """(position) => {
          const send = window.__viserMutable.sendMessage;
          const name = "/world/hexapod/pose_gizmo";
          send({type: "TransformControlsDragStartMessage", name, owner: ""});
          send({type: "TransformControlsUpdateMessage", name, wxyz: [1, 0, 0, 0], position, owner: ""});
          send({type: "TransformControlsDragEndMessage", name, owner: ""});
        }""",
        position_mm,
    )


def _choose_gait(page, name: str) -> None:
    box = page.locator(f'[id="{page.locator("label", has_text="gait").first.get_attribute("for")}"]')
    box.click()
    page.get_by_role("option", name=name, exact=True).click()


_PROJECT = """([hips, feet]) => {
  const m = window.__viserMutable, camera = m.camera;
  const rect = (m.canvas || document.querySelector('canvas')).getBoundingClientRect();
  camera.updateMatrixWorld();
  const body = m.nodeRefFromName['BODY_NODE'], world = m.nodeRefFromName['/world'];
  body.updateMatrixWorld(true);
  world.updateMatrixWorld(true);
  const V = camera.position.constructor;
  const at = (node, p) => {
    const v = node.localToWorld(new V(p[0], p[1], p[2])).project(camera);
    return [rect.left + (v.x + 1) / 2 * rect.width, rect.top + (1 - v.y) / 2 * rect.height];
  };
  return [...hips.map(p => at(body, p)), ...feet.map(p => at(world, p))];
}""".replace("BODY_NODE", BODY)


def test_opening_view_frames_the_robot_beside_the_panel(page, app):
    """Every hip and foot is on the canvas, in the part the 385-px panel leaves free."""
    client = next(iter(app.server.get_clients().values()))
    # (Its first report, which the opening view is made for, can come before the page's layout
    # has settled: the framing is made again for the report after.)
    framing = app.framer.framing(client)
    _wait_until(lambda: _at(client.camera, framing.view), what="the framing")
    time.sleep(1.0)  # drawn
    tick = app.controller.frame.tick
    hips = (app.robot.mount_position * 1e3).tolist()
    feet = (tick.solution.feet_world * 1e3).tolist()
    width, height = page.viewport_size["width"], page.viewport_size["height"]
    for x, y in page.evaluate(_PROJECT, [hips, feet]):
        assert 0 <= x <= width - 385 and 0 <= y <= height, (x, y)


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_each_gait_walks_in_the_page(page, app, gait):
    app.controller.reset_pose()
    _choose_gait(page, gait)
    _wait_until(lambda: app.controller.frame.gait.name == gait, what=f"{gait} chosen")
    body0, legs0 = _body(page), _instances(page)
    plot0 = _plot_image(page)
    page.get_by_role("button", name="Start", exact=True).click()
    _wait_until(lambda: "walking" in _status(page), what="walking shown")
    # The body walks forward (+x) in the page's scene; the legs' links move.
    _wait_until(lambda: _body(page)[0] - body0[0] > 8.0, what="the body to walk 8 mm")
    assert np.abs(_instances(page) - legs0).max() > 0.02  # the femurs turn (a rotation entry, > 1°)
    _wait_until(lambda: _plot_image(page) != plot0, what="the margin plot to redraw")
    assert app.controller.frame.refusal == ""
    page.get_by_role("button", name="Stop", exact=True).click()
    _wait_until(lambda: not app.controller.frame.walking, what="the stop")
    _wait_until(lambda: "standing" in _status(page), what="standing shown")
    page.get_by_role("button", name="Start", exact=True).wait_for()
    time.sleep(0.5)
    still = _body(page)
    time.sleep(0.5)
    assert np.allclose(_body(page), still)


def test_pose_gizmo_moves_the_body(page, app):
    standing = app.controller.reset_pose().tick.pose.position * 1e3
    _wait_until(
        lambda: np.allclose(_body(page), standing, atol=1e-6), what="the page to show the standing body"
    )
    x0, y0 = (float(c) for c in _body(page)[:2])
    z1 = float(app.robot.height * 1e3 + 2.5)
    _drag_gizmo(page, [x0, y0, z1])
    _wait_until(lambda: abs(_body(page)[2] - z1) < 1e-3, what="the body to rise 2.5 mm")
    box = page.locator(f'[id="{page.locator("label", has_text="z (mm)").first.get_attribute("for")}"]')
    _wait_until(lambda: abs(float(box.input_value()) - 2.5) < 1e-6, what="the pose box to show it")
    # Out of reach: refused, the body stays, the status says which leg.
    _drag_gizmo(page, [x0, y0, z1 + 40.0])
    _wait_until(lambda: "body pose refused: leg" in page.inner_text("body"), what="the refusal")
    assert abs(_body(page)[2] - z1) < 1e-3
    app.controller.reset_pose()


def test_keys_drive_the_robot_and_the_panel_lists_them(page, app):
    app.controller.halt()
    _wait_until(lambda: not app.controller.frame.walking, timeout=60, what="standing")
    text = page.inner_text("body")
    assert "Keys" in text and "faster ahead" in text and "space" in text  # listed in the panel
    page.mouse.click(300, 400)  # the 3-D view has the keyboard, not a field
    page.keyboard.press("w")
    _wait_until(lambda: app.controller.frame.command.vx > 0, what="W to step vx")
    _wait_until(lambda: app.controller.frame.walking, what="W to start the walk")
    page.keyboard.press("w")
    _wait_until(lambda: app.controller.frame.command.vx == pytest.approx(0.010), what="W again")
    page.keyboard.press("a")
    _wait_until(lambda: app.controller.frame.command.yaw_rate > 0, what="A to turn left")
    # The sliders show the command the keys set.
    vx = page.locator("label", has_text="vx (mm/s)").first.get_attribute("for")
    _wait_until(
        lambda: page.locator(f'[id="{vx}"] [role="slider"]').get_attribute("aria-valuenow") == "10",
        what="the vx slider at 10",
    )
    page.keyboard.press(" ")
    _wait_until(lambda: app.controller.frame.command.vx == 0.0, what="space to zero the command")
    _wait_until(lambda: not app.controller.frame.walking, timeout=60, what="space to stop the walk")
    app.controller.reset_pose()


def test_a_refused_pose_is_said_beside_its_field_and_a_stop_reads_the_walker(page, app):
    """A pose typed out of reach: the note under the pose fields names the legs (the red ones)
    and why; then a stop from a fast turn ends standing with the speed readout at zero."""
    app.controller.reset_pose()
    z = page.locator(f'[id="{page.locator("label", has_text="z (mm)").first.get_attribute("for")}"]')
    # (The panel reflows at every frame, so playwright never finds the box "stable": typed
    # into where it is, as a person would.)
    z.wait_for(state="attached", timeout=60_000)
    z.evaluate("e => e.scrollIntoView({block: 'center'})", timeout=90_000)
    z.fill("30", force=True, timeout=60_000)
    z.press("Enter", timeout=60_000)
    note = page.locator(".antleg-pose-refused")
    note.wait_for(timeout=20_000)
    text = note.inner_text()
    bad = [k + 1 for k, ok in enumerate(app.controller.frame.reachable) if not ok]
    assert bad and "cannot reach it" in text
    assert (f"leg {bad[0]} " in text) if len(bad) == 1 else ("legs" in text or "all six legs" in text)
    # Beside the field typed in: under the pose boxes, above Reset pose, in the same column.
    yaw = page.locator(f'[id="{page.locator("label", has_text="yaw (°)").first.get_attribute("for")}"]')
    reset = page.get_by_role("button", name="Reset pose", exact=True)
    zb, yb, nb, rb = (e.bounding_box() for e in (z, yaw, note, reset))
    assert zb["y"] < yb["y"] < nb["y"] < rb["y"], (zb, yb, nb, rb)
    assert nb["x"] < zb["x"] + zb["width"] and nb["y"] - (yb["y"] + yb["height"]) < 80
    app.controller.reset_pose()
    note.wait_for(state="hidden", timeout=20_000)

    _choose_gait(page, "tripod")  # (the gait tests before may leave the slow wave chosen)
    _wait_until(lambda: app.controller.frame.gait.name == "tripod", what="tripod chosen")
    app.controller.set_velocity(0.045, 0.0, math.radians(5.0))
    app.controller.start()
    readout = page.get_by_text("now:").first
    _wait_until(lambda: float(readout.inner_text().split()[1]) > 30.0, what="the walk up to speed")
    stop = page.get_by_role("button", name="Stop", exact=True)
    stop.wait_for(timeout=60_000)
    stop.evaluate("e => e.click()", timeout=90_000)  # (a DOM click: the reflowing panel is never "stable")
    _wait_until(lambda: not app.controller.frame.walking, timeout=60, what="the stop")
    _wait_until(lambda: "standing" in _status(page), what="standing shown")
    _wait_until(lambda: readout.inner_text().startswith("now: 0.0 mm/s"), what="the readout at rest")
    assert app.controller.frame.refusal == ""
    assert all(app.controller.frame.tick.contact)
    app.controller.halt()
    app.controller.reset_pose()


def test_a_second_tab_shows_no_plots_until_it_asks(browser, page, app):
    """The module's page shows its plots; a second tab opens with them off (its checkbox
    unticked, no chart on its page) while both name the leg nearest its stroke limit."""
    with app_page(browser, app.server.url(), ready="show plots") as two:
        app.controller.start()
        try:
            _wait_until(
                lambda: "nearest its stroke limit" in two.inner_text("body"), what="the worst leg in tab two"
            )
            assert "nearest its stroke limit" in page.inner_text("body")
            assert page.get_by_text("static stability margin").count() == 1
            assert two.get_by_text("static stability margin").count() == 0
            box = two.locator("label", has_text="show plots").first.get_attribute("for")
            assert not two.locator(f'[id="{box}"]').is_checked()
            # Tab two asks for them: its charts appear; the module's page keeps its own.
            two.locator("label", has_text="show plots").first.click()
            two.get_by_text("static stability margin").wait_for(timeout=20_000)
            assert page.get_by_text("static stability margin").count() == 1
        finally:
            app.controller.stop()
            _wait_until(lambda: not app.controller.frame.walking, what="the stop")


def test_a_tab_opened_after_a_walk_frames_the_robot_where_it_is_drawn(browser, app):
    """The page draws the world shifted under the walking body; a tab that opens once the robot
    has walked 150 mm and more is framed on the robot, not on where it started."""
    start = app.controller.frame.tick.pose.position[:2].copy()
    app.controller.set_velocity(0.035, 0.0, 0.0)
    app.controller.start()
    try:
        _wait_until(
            lambda: np.linalg.norm(app.controller.frame.tick.pose.position[:2] - start) > 0.15,
            timeout=30,
            what="a walk of 150 mm",
        )
    finally:
        app.controller.stop()
        _wait_until(lambda: not app.controller.frame.walking, what="the stop")
    with app_page(browser, app.server.url(), ready="show plots") as tab:
        clients = app.server.get_clients()
        client = clients[max(clients)]
        _wait_until(lambda: app.framer.framing(client).kept, what="the opening framing")
        time.sleep(1.5)  # drawn
        width, height = tab.viewport_size["width"], tab.viewport_size["height"]
        points = _robot_on_page(tab, app)
        for x, y in points:
            assert 0 <= x <= width - 385 and PINNED_PX <= y <= height, (x, y)
        # In the middle of the part the panel and E-STOP leave free.
        middle = 0.5 * (points.min(axis=0) + points.max(axis=0))
        free = np.array([0.5 * (width - 385), 0.5 * (PINNED_PX + height)])
        assert np.all(np.abs(middle - free) < 0.15 * np.array([width - 385, height])), (middle, free)


def _at(camera, view) -> bool:
    """The page reports its camera at `view` (the app's framing)."""
    return (
        view is not None
        and np.allclose(camera.position, view.position, atol=0.5)
        and np.allclose(camera.look_at, view.look_at, atol=0.5)
    )


def _sheet(page, app) -> dict:
    """The box of a phone's bottom sheet (the viser Paper that holds E-STOP)."""
    return page.evaluate(
        """(id) => { const r = document.querySelector(`.mantine-Paper-root:has([id="${id}"])`)
              .getBoundingClientRect(); return {top: r.top, height: r.height}; }""",
        app.hardware.safety.estop._impl.uuid,
    )


def _robot_on_page(page, app) -> np.ndarray:
    """Every hip and foot of the standing robot where the page draws it (CSS px)."""
    hips = (app.robot.mount_position * 1e3).tolist()
    feet = (app.controller.frame.tick.solution.feet_world * 1e3).tolist()
    return np.array(page.evaluate(_PROJECT, [hips, feet]))


def test_a_window_turned_into_a_phone_frames_the_robot_and_its_panel_folds_with_estop_live(browser, app):
    """1280×800 resized to 390×844: the robot is framed again above the bottom sheet. The tab's
    Fold panel leaves the sheet's title bar alone, the robot framed in the space freed; E-STOP
    is on screen, the element under its own centre, and a click there reaches the server.
    Unfold panel gives the panel back."""
    with app_page(browser, app.server.url(), ready="show plots") as tab:
        clients = app.server.get_clients()
        client = clients[max(clients)]
        framing, fold = app.framer.framing(client), app.folds[client.client_id]
        camera = client.camera
        _wait_until(lambda: framing.kept, what="the opening framing")
        tab.set_viewport_size({"width": 390, "height": 844})
        _wait_until(lambda: shaped(camera, 390, 844) and framing.refits >= 1, what="the refit")
        _wait_until(lambda: _at(camera, framing.view), what="the framing")
        time.sleep(1.0)  # drawn
        sheet = _sheet(tab, app)
        assert sheet["height"] > 300  # open: the sheet takes up to 60 % of the height
        for x, y in _robot_on_page(tab, app):
            assert 0 <= x <= 390 and PINNED_PX <= y <= sheet["top"], (x, y, sheet)
        button = tab.get_by_role("button", name="Fold panel").bounding_box()
        assert button is not None and button["y"] >= 0 and button["x"] + button["width"] <= 390
        open_view = framing.view
        tab.mouse.click(button["x"] + button["width"] / 2, button["y"] + button["height"] / 2)
        _wait_until(lambda: fold.folded, what="the fold")
        tab.get_by_role("button", name="Unfold panel").wait_for(timeout=20_000)
        refolded = lambda: framing.view is not open_view and _at(camera, framing.view)  # noqa: E731
        _wait_until(refolded, what="the framing above the bar")
        time.sleep(1.0)
        sheet = _sheet(tab, app)
        assert sheet["height"] < 80 and sheet["top"] > 844 - 80, sheet  # the title bar alone
        points = _robot_on_page(tab, app)
        for x, y in points:
            assert 0 <= x <= 390 and PINNED_PX <= y <= sheet["top"], (x, y, sheet)
        # In the freed space: the robot's middle in the middle third of what is above the bar.
        middle = 0.5 * (points[:, 1].min() + points[:, 1].max())
        assert (844 - 80) / 3 < middle < 2 * (844 - 80) / 3, points
        estop_id = app.hardware.safety.estop._impl.uuid
        box = tab.locator(f'[id="{estop_id}"]').bounding_box()
        assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= 844, box
        centre = [box["x"] + box["width"] / 2, box["y"] + box["height"] / 2]
        ours = tab.evaluate(
            """([id, x, y]) => { const e = document.elementFromPoint(x, y);
                 return !!e && !!e.closest(`[id="${id}"]`); }""",
            [estop_id, *centre],
        )
        assert ours, "something covers E-STOP with the panel folded"
        taken = len(app.hardware.safety.taken)
        tab.mouse.click(*centre)
        _wait_until(lambda: len(app.hardware.safety.taken) > taken, what="E-STOP taken")
        button = tab.get_by_role("button", name="Unfold panel").bounding_box()
        tab.mouse.click(button["x"] + button["width"] / 2, button["y"] + button["height"] / 2)
        _wait_until(lambda: not fold.folded, what="the unfold")
        _wait_until(lambda: _sheet(tab, app)["height"] > 300, what="the sheet back")
        assert tab.get_by_role("button", name="Disarm").is_visible()
    app.hardware.safety.show_stopped(None)


def _from_above(camera) -> float:
    """The cosine of the camera's direction from the vertical."""
    direction = camera.position - camera.look_at
    return float(direction[2] / np.linalg.norm(direction))


def test_the_view_folder_turns_the_camera_and_frames_the_robot_again(page, app):
    """View → top looks straight down on the robot; after a zoom of the user's own, Frame the
    robot brings it back into the part of the canvas the panel leaves free, from above still."""
    clients = app.server.get_clients()
    client = clients[min(clients)]  # the module's page
    camera = client.camera
    page.get_by_text("View", exact=True).click()
    page.get_by_role("button", name="top", exact=True).click()
    _wait_until(lambda: _from_above(camera) > 0.99, what="the top view")
    page.mouse.move(200, 600)
    fitted = np.linalg.norm(camera.position - camera.look_at)
    for _ in range(5):
        page.mouse.wheel(0, 400)
        time.sleep(0.2)
    _wait_until(lambda: np.linalg.norm(camera.position - camera.look_at) > 1.2 * fitted, what="the zoom")
    page.get_by_role("button", name="Frame the robot").click()
    _wait_until(
        lambda: abs(np.linalg.norm(camera.position - camera.look_at) / fitted - 1) < 0.05, what="the refit"
    )
    time.sleep(1.0)  # drawn
    width, height = page.viewport_size["width"], page.viewport_size["height"]
    for x, y in _robot_on_page(page, app):
        assert 0 <= x <= width - 385 and PINNED_PX <= y <= height, (x, y)
    assert _from_above(camera) > 0.99
