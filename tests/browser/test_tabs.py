"""Two tabs on one leg: each keeps its own view, both see the one leg.

The camera, the highlight, the joint labels, the cloud and the plots' pause belong to the tab;
the pose (and so the sliders) and the teach list are shared.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from pages import close_notifications, leg_app, open_app, wait_until

pytestmark = pytest.mark.browser

_TREE = "(t => typeof t.getState === 'function' ? t.getState() : t)(window.__viserSceneTree)"


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with leg_app(compute_workspace=True) as served:
        yield served


@pytest.fixture(scope="module")
def tabs(browser, app) -> Iterator[tuple[object, object]]:
    url = app.server.url()
    pages = []
    for _ in range(2):
        page = browser.new_page()
        page.set_viewport_size({"width": 1280, "height": 800})
        open_app(page, url)
        close_notifications(page)
        pages.append(page)
    wait_until(lambda: len(app.tabs) == 2, timeout=30)
    yield pages[0], pages[1]
    for page in pages:
        page.close()


def _control(page, label: str):
    uuid = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'[id="{uuid}"]')


def _choose(page, label: str, option: str) -> None:
    item = page.get_by_role("option", name=option, exact=True)
    for _ in range(3):
        _control(page, label).click()
        try:
            item.wait_for(timeout=5000)
            break
        except Exception:
            page.keyboard.press("Escape")
    item.click()


def _opacity(page, link: str) -> float | None:
    """The opacity the page draws a link with (its own variant's, if it has one)."""
    return page.evaluate(
        f"""(link) => {{
            const tree = {_TREE};
            const name = Object.keys(tree).find(n => n.endsWith('/' + link + '_visual'));
            const obj = window.__viserMutable.nodeRefFromName[name];
            let found = null;
            obj && obj.traverse(o => {{ if (o.material && found === null) found = o.material.opacity; }});
            return found;
        }}""",
        link,
    )


def _joint_labels_shown(page) -> bool:
    """The tab draws its own joint labels (each tab's labels live under /labels/, placed for its camera)."""
    return page.evaluate(
        f"""() => {{
            const joints = Object.entries({_TREE}).filter(([name, n]) =>
                name.startsWith('/labels/') && name.endsWith('/joint_label') && n && n.message);
            return joints.length > 0 && joints.every(([, n]) => n.effectiveVisibility);
        }}"""
    )


def _has_node(page, name: str) -> bool:
    return page.evaluate(
        f"(name) => {{ const n = {_TREE}[name]; return !!n && n.effectiveVisibility }}", name
    )


def test_each_tab_keeps_its_view_and_both_see_one_leg(tabs, app):
    one, two = tabs
    view_one, view_two = (app.tabs[cid][0] for cid in sorted(app.tabs))
    # Highlight and joint labels in tab one only.
    _choose(one, "highlight", "SFB-F")
    wait_until(lambda: view_one.highlight.value == "SFB-F")
    wait_until(lambda: (_opacity(one, "femur") or 1.0) < 0.5)
    _control(one, "joint labels").check()
    wait_until(lambda: _joint_labels_shown(one))
    time.sleep(1.0)
    assert view_two.highlight.value == "none"
    assert _opacity(two, "femur") == pytest.approx(1.0)
    assert not _joint_labels_shown(two)
    # A cloud in tab two only.
    wait_until(lambda: app.workspace.result is not None, timeout=120)
    _choose(two, "cloud", "θ3 fixed")
    wait_until(lambda: _has_node(two, "/workspace/fixed"))
    assert "reachable with θ3 fixed" in two.inner_text("body")
    assert not _has_node(one, "/workspace/fixed")
    # The camera: a preset in tab one moves tab one's camera only.
    cam_one, cam_two = (app.server.get_clients()[cid].camera for cid in sorted(app.tabs))
    before = np.array(cam_two.position)
    one.get_by_role("button", name="top", exact=True).click()
    expected = app.view.preset("top", cam_one).position
    wait_until(lambda: np.allclose(cam_one.position, expected, atol=1e-3))
    time.sleep(1.0)
    assert np.allclose(cam_two.position, before, atol=1e-6)
    # Plots: showing and pausing them in tab one leaves tab two's as they were.
    plots_one, plots_two = (app.tabs[cid][1] for cid in sorted(app.tabs))
    one.get_by_text("Demos", exact=True).click()
    one.get_by_text("Plots", exact=True).click()
    one.locator("label", has_text="show plots").first.click()
    wait_until(lambda: plots_one.live)
    assert not plots_two.show_plots.value  # shown in tab one only
    one.get_by_role("button", name="Pause plots").click()
    wait_until(lambda: plots_one.paused.is_set())
    assert not plots_two.paused.is_set()
    # The leg is shared: a servo moved in tab two moves the leg tab one shows.
    slider = _control(two, "ch1").locator("[role='slider']")
    slider.focus()
    slider.press("End")
    wait_until(lambda: app.controller.pose.inputs[0] > 0.5)
    value = app.servos.sliders[0].value
    thumb = _control(one, "ch1").locator("[role='slider']")
    wait_until(lambda: abs(float(thumb.get_attribute("aria-valuenow")) - value) < 0.01)
    app.controller.home()


def test_a_new_tab_opens_on_its_own_defaults(browser, tabs, app):
    one, _ = tabs
    assert _joint_labels_shown(one)  # the first tab's choices stand …
    three = browser.new_page()
    three.set_viewport_size({"width": 1280, "height": 800})
    open_app(three, app.server.url())
    wait_until(lambda: len(app.tabs) == 3, timeout=30)
    time.sleep(1.5)
    # … and the new tab shows none of them: no highlight, no labels, no cloud.
    assert _opacity(three, "femur") == pytest.approx(1.0)
    assert not _joint_labels_shown(three)
    assert not _has_node(three, "/workspace/fixed")
    three.close()
    wait_until(lambda: len(app.tabs) == 2, timeout=30)
