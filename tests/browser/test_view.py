"""The view, the overlays and the plots in a real browser: what a new user sees and clicks.

One server and one page for the module; each test clicks the widgets and reads the
answer from the page's text and the canvas's pixels.
"""

from __future__ import annotations

import io
import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import app_page, leg_app

from app import workspace
from app.viewer.labels import texts

pytestmark = pytest.mark.browser

ORANGE = (237, 140, 40)  # SFB-F
BLUE = (51, 127, 224)  # SFB-C
GREEN = (56, 168, 107)  # the parallelogram


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with leg_app(compute_workspace=True) as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    with app_page(browser, app.server.url()) as page:
        time.sleep(2.0)
        yield page


def _wait_until(predicate, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.1)


def _control_id(page, label: str) -> str:
    return page.locator("label", has_text=label).first.get_attribute("for")


def _choose(page, label: str, option: str) -> None:
    """Pick an option of a dropdown as a person does (open it, click the option)."""
    item = page.get_by_role("option", name=option, exact=True)
    for _ in range(3):
        page.locator(f'[id="{_control_id(page, label)}"]').click()
        try:
            item.wait_for(timeout=5000)
            break
        except Exception:
            page.keyboard.press("Escape")
    item.click()


def _tab(app):
    """The one page's own view and plots."""
    return next(iter(app.tabs.values()))


def _pixels(locator) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(locator.screenshot())).convert("RGB"), dtype=np.int16)


def _canvas(page, *, settle_s: float = 15.0) -> np.ndarray:
    """The canvas once two shots 0.5 s apart agree (the software renderer, a camera still
    moving or labels being placed again can take a few frames), or the last shot after `settle_s`.
    The pointer rests in the canvas's bottom-left corner first: a hint's tooltip under it would
    be counted as a dark shade of green."""
    page.mouse.move(2, page.viewport_size["height"] - 2)
    time.sleep(1.0)
    shot = _pixels(page.locator("canvas").first)
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        time.sleep(0.5)
        again = _pixels(page.locator("canvas").first)
        if np.array_equal(again, shot):
            break
        shot = again
    return shot


_UNSCROLLED = """(el) => {
    let scrolled = 0;
    for (let p = el.parentElement; p; p = p.parentElement) scrolled += p.scrollTop;
    const box = el.getBoundingClientRect();
    return [box.top + scrolled, box.height, scrolled];
}"""
"""An element's top and height in the page with every scrolling box at its top, and by how much they
were scrolled."""


def _count(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 45) -> int:
    """Pixels of this hue at any shading: the colour scaled to the pixel's brightness."""
    ref = np.asarray(rgb, dtype=float)
    scale = img.sum(axis=-1, keepdims=True) / ref.sum()
    return int((np.abs(img - ref * np.clip(scale, 0.4, 1.6)).max(axis=-1) < tol).sum())


_TREE = "(t => typeof t.getState === 'function' ? t.getState() : t)(window.__viserSceneTree)"
"""The page's scene tree: node name → its message and visibility (a zustand store in viser 1.1)."""


def _scene_has(page, name: str) -> bool:
    """The page's scene tree holds a visible node of this name."""
    return page.evaluate(
        f"(name) => {{ const n = {_TREE}[name]; return !!n && n.effectiveVisibility }}", name
    )


def _labels(page, kind: str) -> dict[str, bool]:
    """Text → visible, for the page's label nodes named `…/<kind>`."""
    return page.evaluate(
        f"""(kind) => Object.fromEntries(Object.entries({_TREE})
            .filter(([name, n]) => name.endsWith('/' + kind) && n && n.message)
            .map(([name, n]) => [n.message.props.text, n.effectiveVisibility]))""",
        kind,
    )


def test_opening_view_shows_both_five_bars_the_channels_and_no_overlay(page, app):
    img = _canvas(page)
    # Both five-bars and the parallelogram read at the opening zoom.
    assert _count(img, ORANGE) > 1500, "SFB-F arcs too small to read"
    assert _count(img, BLUE) > 300, "SFB-C hidden"
    assert _count(img, GREEN) > 5000
    # Every shaft labelled with its channel in 3-D; the joint labels start hidden.
    # The tab's own channel labels, each with its hint in brief (the shared ones stay hidden).
    hints = texts(app.controller.leg, joints=False).values()
    shown = _labels(page, "channel_label")
    assert {t: shown.get(t) for t in hints} == dict.fromkeys(hints, True), shown
    joints = _labels(page, "joint_label")
    assert set(joints) == {"A1 hip", "B1 knee", "B2", "C2", "C1 foot"} and not any(joints.values())
    # Overlays are off at start, though the workspace is being computed in the background.
    _wait_until(lambda: app.workspace._ws is not None, timeout=120)
    assert not any(_scene_has(page, f"/workspace/{n}") for n in ("free", "fixed", "slice", "surface"))


def test_view_presets_frame_the_leg_and_label_the_joints(page, app):
    client = next(iter(app.server.get_clients().values()))
    before = _canvas(page)
    page.get_by_role("button", name="top", exact=True).click()
    expected = app.view.preset("top", client.camera).position
    _wait_until(lambda: np.allclose(client.camera.position, expected, atol=1e-3))
    top = _canvas(page)
    assert np.abs(top - before).sum(axis=-1).astype(bool).sum() > 20_000
    # Zoom out with the wheel, then "Frame the leg" brings it back, looking the same way.
    fitted = np.linalg.norm(client.camera.position - client.camera.look_at)
    page.mouse.move(500, 500)
    for _ in range(5):
        page.mouse.wheel(0, 400)
        time.sleep(0.2)
    _wait_until(lambda: np.linalg.norm(client.camera.position - client.camera.look_at) > 1.2 * fitted)
    page.get_by_role("button", name="Frame the leg").click()
    _wait_until(
        lambda: abs(np.linalg.norm(client.camera.position - client.camera.look_at) / fitted - 1) < 0.02
    )
    direction = client.camera.position - client.camera.look_at
    assert direction[2] / np.linalg.norm(direction) > 0.99
    page.get_by_role("button", name="¾ view").click()
    plain = _canvas(page)
    page.locator(f'[id="{_control_id(page, "joint labels")}"]').check()
    _wait_until(lambda: all(_labels(page, "joint_label").values()))
    labelled = _canvas(page)
    assert np.abs(labelled - plain).sum(axis=-1).astype(bool).sum() > 500  # the labels are drawn
    page.locator(f'[id="{_control_id(page, "joint labels")}"]').uncheck()


def test_highlighting_a_subsystem_fades_the_others(page, app):
    page.get_by_role("button", name="¾ view").click()
    full = _canvas(page)
    _choose(page, "highlight", "SFB-F")
    _wait_until(lambda: _tab(app)[0].highlight.value == "SFB-F")
    faded = _canvas(page)
    # What stays green is the gizmo's arrows and the target marker, which are not the leg's.
    assert _count(faded, GREEN) < 0.75 * _count(full, GREEN)
    assert _count(faded, ORANGE) > 0.7 * _count(full, ORANGE)
    _choose(page, "highlight", "none")
    _wait_until(lambda: _count(_canvas(page), GREEN) > 0.8 * _count(full, GREEN))


def test_free_cloud_coloured_by_force_with_its_legend(page, app):
    _wait_until(lambda: app.workspace._ws is not None, timeout=120)
    page.locator("label", has_text="colour by").first.wait_for(state="visible")
    _choose(page, "cloud", "θ3 free (coloured)")
    _choose(page, "colour by", "downward force (N)")
    title = workspace.METRICS["force"].title
    _wait_until(lambda: title in page.inner_text("body"), timeout=60)
    assert _scene_has(page, "/workspace/free")
    img = _canvas(page)
    # viridis at both ends: dark purple (weak) and yellow (strong) points on the canvas.
    assert _count(img, (68, 1, 84), tol=30) > 50 and _count(img, (253, 231, 37), tol=40) > 50
    seen = workspace.shell(app.workspace._ws)  # the legend ranks the points on the cloud's outside
    bar = workspace.quantile_bar(app.workspace._values["force"][seen], "force")
    legend = page.get_by_text(title).locator("xpath=..").inner_text()
    assert bar.tick_labels[0] in legend and bar.tick_labels[-1] in legend and "by rank" in legend
    # The legend is in view with the cloud, without scrolling the panel: where it sits with the
    # panel at its top. (Under load an opening dropdown can scroll the panel to show its options;
    # that moves the page's view of the legend, not where the panel puts it.)
    top, height, scrolled = page.get_by_text(title).evaluate(_UNSCROLLED)
    assert top >= 0 and top + height <= 800, f"legend at {top:.0f} px, the panel scrolled {scrolled:.0f} px"
    _choose(page, "cloud", "none")
    _wait_until(lambda: not _scene_has(page, "/workspace/free"))


def test_plots_show_on_request_in_four_styles_pause_and_keep_an_honest_time_axis(page, app):
    page.get_by_text("Demos", exact=True).click()
    _choose(
        page, "demo", next(label for label, name in app.demos._by_label.items() if name == "phase3-pitch")
    )
    page.get_by_text("Plots", exact=True).click()
    # Hidden plots are not in the page at all (they would redraw ten times a second for nothing).
    assert page.locator(".uplot").count() == 0
    page.locator("label", has_text="show plots").first.click()
    _wait_until(lambda: page.locator(".uplot canvas").count() >= 2)
    page.locator("label", has_text="loop").first.click()
    page.get_by_role("button", name="Play", exact=True).click()
    plot = page.locator(".uplot canvas").first
    plot.scroll_into_view_if_needed()
    _wait_until(lambda: "playing" in page.inner_text("body"))
    time.sleep(3.0)
    img = _pixels(plot)
    # Phase 3 drives all four channels alike: every channel's colour still shows.
    for colour in ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"):
        rgb = tuple(int(colour[i : i + 2], 16) for i in (1, 3, 5))
        assert _count(img, rgb, tol=40) > 30, f"{colour} hidden"
    page.get_by_role("button", name="Pause plots").click()
    time.sleep(0.5)
    a = _pixels(plot)
    time.sleep(1.0)
    assert np.array_equal(a, _pixels(plot)), "a paused plot still moves"
    page.get_by_role("button", name="Resume plots").click()
    page.get_by_role("button", name="Stop", exact=True).click()
    time.sleep(2.0)
    # After Stop the traces run on to now: the time axis still ends at 0, lines reach the edge.
    t = _tab(app)[1].plot_inputs.data[0]
    assert t[-1] == 0.0 and t[0] >= -10.0
    img = _pixels(plot)
    right = img[:, int(0.82 * img.shape[1]) : int(0.9 * img.shape[1])]  # the plot area ends at ~0.92
    assert _count(right, (31, 119, 180), tol=40) > 3
