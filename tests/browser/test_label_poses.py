"""No two labels overlap on screen away from the home pose: 200 reachable poses, 100 in each of the ¾
and front views.

Poses are set through the controller; the labels' boxes are measured in the page
(tests/browser/labelboxes.py) once the server has placed the labels for the pose (the leg rested
`LABEL_REST_S`) and the page shows them where the server put them.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from labelboxes import label_boxes, label_positions, overlapping
from pages import app_page, leg_app, wait_until

from app.kinematics import Leg

pytestmark = pytest.mark.browser

PRESETS = {"¾ view": "three-quarter", "front": "front"}
POSES_PER_VIEW = 100


def _poses(leg: Leg, count: int, *, seed: int) -> list[np.ndarray]:
    # Mostly at the limits: stretched and abducted poses are where labels crowded.
    rng = np.random.default_rng(seed)
    poses: list[np.ndarray] = []
    while len(poses) < count:
        u = rng.choice([-1.0, -0.7, 0.7, 1.0], size=4) * rng.uniform(0.8, 1.0, size=4)
        q = leg.input_min + 0.5 * (u + 1.0) * (leg.input_max - leg.input_min)
        st = leg.fk(q)
        if bool(np.all(leg.ik(st.foot, st.theta3).reachable)):
            poses.append(q)
    return poses


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    with leg_app() as served:
        yield served


@pytest.fixture(scope="module")
def page(browser, app) -> Iterator[object]:
    with app_page(browser, app.server.url()) as page:
        wait_until(lambda: len(app.tabs) == 1)
        uuid = page.locator("label", has_text="joint labels").first.get_attribute("for")
        page.locator(f'[id="{uuid}"]').check()
        wait_until(lambda: len(label_boxes(page)) == 9, timeout=60.0)
        yield page


def _placed(page, app, client_id: int, q: tuple[float, ...]) -> list[dict]:
    """The label boxes once the server has placed the labels for pose `q` and the page has them."""

    def shown() -> bool:
        placed = app.scene.labels_placed(client_id)
        if placed is None or not np.allclose(placed[0], q, atol=1e-12):
            return False
        page_at = {k: v for k, v in label_positions(page).items() if k.startswith("/labels/")}
        names = sorted(page_at, key=lambda name: int(name.split("/")[2]))  # each tab's /labels/{i}/…
        at = np.array([page_at[name] for name in names], dtype=float)
        return at.shape == placed[1].shape and bool(np.allclose(at, placed[1], atol=1e-6))

    wait_until(shown, timeout=60.0)
    return label_boxes(page)


def test_labels_apart_in_stretched_and_abducted_poses(page, app):
    client = next(iter(app.server.get_clients().values()))
    crowded = []
    for k, (button, preset) in enumerate(PRESETS.items()):
        page.get_by_role("button", name=button, exact=True).click()
        expected = np.array(app.view.preset(preset, client.camera).direction)

        def looks_along(expected: np.ndarray = expected) -> bool:
            d = np.subtract(client.camera.position, client.camera.look_at)
            return bool(np.allclose(d / np.linalg.norm(d), expected, atol=1e-3))

        wait_until(looks_along, timeout=60.0)
        for q in _poses(app.leg, POSES_PER_VIEW, seed=28 + k):  # other poses in each view
            pose = tuple(float(v) for v in q)
            app.controller.set_inputs(pose, source="jog")
            boxes = _placed(page, app, client.client_id, app.controller.pose.inputs)
            assert len(boxes) == 9
            pairs = overlapping(boxes)
            if pairs:
                crowded.append((preset, np.round(np.degrees(q)).tolist(), pairs))
    assert crowded == []
