"""The Study view in a real browser: the scatter, an axis switched, a point picked, its leg drawn,
and for a study that varies the robot, the point's hexapod beside the paper's.

A results folder of six points is written straight through `app.study.results.Store` (no Dask
run); the page shows one circle per point with the front marked, switches its y axis, and on
picking a point draws that point's leg, rebuilt from the study file, beside the paper's: the
leg's extent in the page's three.js scene equals the extent of that point's own URDF.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from functools import partial
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from pages import wait_until  # tests/browser/pages.py
from studyfolder import write_scale_study, write_study  # tests/studyfolder.py

from app.kinematics import Leg
from app.model import resolve_urdf
from app.study.points import point_of
from app.viewer.scene import MM
from app.viewer.study import StudyData, start
from app.viewer.study.app import PAPER_ROBOT, POINT, POINT_ROBOT

pytestmark = pytest.mark.browser

SHOTS = Path(os.environ.get("ANTLEG_SHOTS", "/tmp/antleg-shots"))


@pytest.fixture(scope="module")
def view(tmp_path_factory) -> Iterator[object]:
    tmp = tmp_path_factory.mktemp("study")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(tmp / "cache"))  # the points' generated URDFs
        study_view = start(StudyData.load(write_study(tmp)), host="127.0.0.1", port=0)
        yield study_view
        study_view.close()


def _label(page, text: str):
    return page.locator("label").filter(has_text=re.compile(rf"^{re.escape(text)}$")).first


def _choose(page, label: str, option: str) -> None:
    item = page.get_by_role("option", name=option, exact=True)
    for _ in range(3):
        # force: under load the software renderer's frames are too slow for playwright's
        # "stable" check (two equal frames), though the box has long stopped moving.
        page.locator(f'[id="{_label(page, label).get_attribute("for")}"]').click(force=True)
        try:
            item.wait_for(timeout=5000)
            break
        except Exception:
            page.keyboard.press("Escape")
    item.click(force=True)


def _page_extent(page, root: str) -> np.ndarray:
    """The size (mm) of the box round every mesh under `root`, as the page's scene places them,
    in the frame of `root`'s parent (z up, as antleg's scene: not three.js's y-up world)."""
    return np.array(
        page.evaluate(
            """(root) => {
              const node = window.__viserMutable.nodeRefFromName[root];
              if (!node) return null;
              node.updateWorldMatrix(true, true);
              const toParent = node.matrixWorld.clone().copy(node.parent.matrixWorld).invert();
              let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
              node.traverse(o => {
                if (!o.isMesh || !o.geometry) return;
                o.geometry.computeBoundingBox();
                const m = toParent.clone().multiply(o.matrixWorld);
                const b = o.geometry.boundingBox.clone().applyMatrix4(m);
                lo = [Math.min(lo[0], b.min.x), Math.min(lo[1], b.min.y), Math.min(lo[2], b.min.z)];
                hi = [Math.max(hi[0], b.max.x), Math.max(hi[1], b.max.y), Math.max(hi[2], b.max.z)];
              });
              return lo[0] === Infinity ? null : [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
            }""",
            root,
        )
        or [np.nan] * 3
    )


def _urdf_extent(view, row: int) -> np.ndarray:
    """The same size from the point's own URDF at the neutral pose (yourdfpy, not the page)."""
    data = view.data
    point = point_of(data.spec, data.base, data.rows[row])
    model = resolve_urdf(point.leg)
    urdf = yourdfpy.URDF.load(
        model.urdf, filename_handler=partial(yourdfpy.filename_handler_magic, dir=model.urdf.parent)
    )
    values = Leg(point.leg).joint_positions(np.zeros(4))
    ours = {theirs: mine for mine, theirs in model.joints.items()}
    urdf.update_cfg(np.array([values.get(ours.get(n, n), 0.0) for n in urdf.actuated_joint_names]))
    lo, hi = urdf.scene.bounds
    return (hi - lo) * MM


def test_scatter_axis_and_a_chosen_points_leg(browser, view):
    page = browser.new_page()
    try:
        page.goto(view.server.url())
        page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
        page.locator("svg.study-scatter").wait_for(timeout=60_000)
        # The software-WebGL notice covers the panel's corner (hidden, not clicked: quicker).
        page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")
        # Six points, the default axes (V_fixed and V_free, both maximised): the longest femur wins.
        assert page.locator("svg.study-scatter circle[data-row]:not(.chosen)").count() == 6
        assert view.chosen == 4  # the first front point in the rows' order (femur 30, seed 0)

        # y: the foot force, maximised: now a trade-off, so every femur has a point on the front.
        _choose(page, "y", "force.neutral_n")
        wait_until(lambda: view.y.value == "force.neutral_n")
        wait_until(lambda: page.locator("svg.study-scatter circle.front").count() == 3)
        fronts = sorted(
            int(c.get_attribute("data-row")) for c in page.locator("svg.study-scatter circle.front").all()
        )
        assert fronts == [1, 3, 5]  # at each femur seed 1's point has more of both

        # Pick row 0 (femur 18 mm) with the slider's own key: its leg replaces the last one.
        before = _page_extent(page, f"{POINT}/leg")
        slider = page.locator(f'[id="{_label(page, "point").get_attribute("for")}"] [role="slider"]')
        slider.press("Home")
        wait_until(lambda: view.chosen == 0)
        wait_until(lambda: "18" in page.locator("table.study-row").inner_text().split("seed")[0])
        expected = _urdf_extent(view, 0)
        wait_until(lambda: np.allclose(_page_extent(page, f"{POINT}/leg"), expected, rtol=0.01), timeout=30)
        assert not np.allclose(before, expected, rtol=0.01), "femur 18 and 30 mm legs differ in the page"
        paper = _page_extent(page, "/paper/leg")
        assert np.all(np.isfinite(paper)) and not np.allclose(paper, expected, rtol=0.01)
        # A study of the leg alone draws no robots.
        assert view.paper_robot is None
        assert np.all(np.isnan(_page_extent(page, PAPER_ROBOT))) and np.all(
            np.isnan(_page_extent(page, POINT_ROBOT))
        )

        SHOTS.mkdir(parents=True, exist_ok=True)
        page.wait_for_timeout(1500)  # a few frames of the software renderer
        page.screenshot(path=str(SHOTS / "study.png"))
    finally:
        page.close()


@pytest.fixture(scope="module")
def size_view(tmp_path_factory) -> Iterator[object]:
    tmp = tmp_path_factory.mktemp("size")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(tmp / "cache"))
        study_view = start(StudyData.load(write_scale_study(tmp)), host="127.0.0.1", port=0)
        yield study_view
        study_view.close()


def _origin_x(page, root: str) -> float:
    """The x (mm) of `root`'s frame in its parent, as the page's scene holds it."""
    return float(
        page.evaluate(
            "(root) => { const n = window.__viserMutable.nodeRefFromName[root]; "
            "return n ? n.position.x : NaN; }",
            root,
        )
    )


def test_a_study_of_sizes_draws_the_points_hexapod_beside_the_papers(browser, size_view):
    page = browser.new_page()
    try:
        page.goto(size_view.server.url())
        page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
        page.locator("svg.study-scatter").wait_for(timeout=60_000)
        page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")
        assert size_view.chosen == 1  # the larger leg is the front's first point (scale 0.75)

        # `scale` scales every length of the robot: the point's hexapod is the paper's at 0.75,
        # on every axis, as the page's scene holds the meshes.
        def ratio() -> np.ndarray:
            return _page_extent(page, f"{POINT_ROBOT}/robot") / _page_extent(page, f"{PAPER_ROBOT}/robot")

        wait_until(lambda: np.allclose(ratio(), 0.75, rtol=0.01), timeout=30)
        paper = _page_extent(page, f"{PAPER_ROBOT}/robot")
        assert paper[0] > 100.0  # the default hexapod, not a leg: over 100 mm across

        # Row 0 (0.5x): the robot is rebuilt at its size and moved to stand clear of the paper's.
        slider = page.locator(f'[id="{_label(page, "point").get_attribute("for")}"] [role="slider"]')
        slider.press("Home")
        wait_until(lambda: size_view.chosen == 0)
        wait_until(lambda: np.allclose(ratio(), 0.5, rtol=0.01), timeout=30)
        gap = (
            _origin_x(page, POINT_ROBOT)
            - 0.5 * paper[0]
            - 0.5 * _page_extent(page, f"{POINT_ROBOT}/robot")[0]
        )
        assert gap > 0.1 * paper[0]  # beside it, not overlapping

        SHOTS.mkdir(parents=True, exist_ok=True)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(SHOTS / "study-robot.png"))
    finally:
        page.close()
