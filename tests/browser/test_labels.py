"""No two 3-D labels overlap on screen, in any camera preset, with the joint labels on.

The boxes are measured in the page (tests/browser/labelboxes.py): each label's anchor point
through the page's own camera, sized by its text in viser's label font.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from labelboxes import label_boxes, overlapping
from pages import app_page, leg_app, wait_until

from app.viewer.labels import texts

pytestmark = pytest.mark.browser

PRESETS = {"¾ view": "three-quarter", "front": "front", "side": "side", "top": "top"}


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
        wait_until(lambda: len(label_boxes(page)) == 9)
        yield page


@pytest.mark.parametrize("button", list(PRESETS))
def test_no_two_labels_overlap(page, app, button):
    client = next(iter(app.server.get_clients().values()))
    page.get_by_role("button", name=button, exact=True).click()
    # The preset's direction, not its exact position: the page reports its canvas in device
    # pixels, which viser's adaptive resolution changes under load, and the framing (how much
    # the panel covers) is computed from them at the click. So: wait until the page's camera
    # looks from the preset's direction, then until it has stopped moving.
    expected = np.array(app.view.preset(PRESETS[button], client.camera).direction)

    def direction() -> np.ndarray:
        d = np.subtract(client.camera.position, client.camera.look_at)
        return d / np.linalg.norm(d)

    wait_until(lambda: np.allclose(direction(), expected, atol=1e-3), timeout=60.0)
    settled = [np.array(client.camera.position)]

    def still() -> bool:
        time.sleep(0.5)
        now = np.array(client.camera.position)
        moved = not np.allclose(now, settled[-1], atol=1e-3)
        settled.append(now)
        return not moved

    wait_until(still, timeout=60.0)
    time.sleep(1.0)  # the page has drawn the new camera
    boxes = label_boxes(page)
    # The channels with their hints (`ch1 · SFB-F a`) and the joints.
    assert sorted(b["text"] for b in boxes) == sorted(texts(app.controller.leg, joints=True).values())
    assert overlapping(boxes) == []
    # Every label is on the canvas left of the panel, where it can be read.
    for b in boxes:
        assert b["left"] >= 0 and b["left"] + b["width"] <= 1280 - 385, b["text"]
        assert b["top"] >= 0 and b["top"] + b["height"] <= 800, b["text"]
