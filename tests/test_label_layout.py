"""The label layout (app/viewer/labels.py): no two label boxes meet, in any reachable pose and preset."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from app.kinematics import Leg
from app.kinematics.channels import channel_roles
from app.model.meshes import Drawing
from app.viewer.camera import PRESETS, bounding_sphere, covered, preset_view
from app.viewer.labels import CHANNELS, JOINTS, NARROW_PX, anchors, box_size, place, project, texts, unproject
from app.viewer.panels.motion import channel_hint

LEG = Leg()
DRAWING = Drawing.of(LEG)
WIDTH, HEIGHT = 1280.0, 800.0
FOV = math.radians(50.0)


def _camera(preset: str) -> dict:
    # Framed on the neutral pose, as a preset click frames it; the pose then moves under it.
    points = np.array(list(anchors(LEG, DRAWING, np.zeros(4)).values())) * 1000.0
    centre, radius = bounding_sphere(points)
    view = preset_view(
        preset, centre=centre, radius=radius, fov=FOV, aspect=WIDTH / HEIGHT, covered=covered(WIDTH)
    )
    return {
        "position": view.position,
        "look_at": view.look_at,
        "fov": FOV,
        "width_px": WIDTH,
        "height_px": HEIGHT,
    }


CAMERAS = {p: _camera(p) for p in PRESETS}


def _overlap(a: np.ndarray, b: np.ndarray, sa: tuple[float, float], sb: tuple[float, float]) -> bool:
    return abs(a[0] - b[0]) < 0.5 * (sa[0] + sb[0]) and abs(a[1] - b[1]) < 0.5 * (sa[1] + sb[1])


reachable_inputs = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4).map(
    lambda u: LEG.input_min + 0.5 * (np.asarray(u) + 1.0) * (LEG.input_max - LEG.input_min)
)


@settings(max_examples=200, deadline=None)
@given(inputs=reachable_inputs, joints=st.booleans())
def test_no_two_placed_boxes_meet(inputs, joints):
    state = LEG.fk(inputs)
    solution = LEG.ik(state.foot, state.theta3)
    assume(bool(np.all(solution.reachable)))  # a pose the leg can hold
    shown = texts(LEG, joints=joints)  # the channels with their hints, as a wide canvas shows them
    words = list(shown.values())
    points = anchors(LEG, DRAWING, inputs)
    sizes = [box_size(t) for t in words]
    for camera in CAMERAS.values():
        px, depth = project(np.array([points[key] for key in shown]) * 1000.0, **camera)
        assert np.all(depth > 0)
        at = place(px, sizes)
        for (i, a), (j, b) in itertools.combinations(enumerate(at), 2):
            assert not _overlap(a, b, sizes[i], sizes[j]), (words[i], words[j])


def test_unproject_inverts_project():
    camera = CAMERAS["three-quarter"]
    points = np.array([[10.0, -5.0, -30.0], [0.0, 0.0, 0.0], [25.0, 10.0, -50.0]])
    px, depth = project(points, **camera)
    np.testing.assert_allclose(unproject(px, depth, **camera), points, atol=1e-9)


def test_each_channel_label_says_its_shaft_five_bar_and_link_as_its_slider_hint_does():
    """The scene's channel labels carry the hint's words (viser labels have no tooltip): the five-bar
    and branch of the shaft the label sits on, as the slider's hint opens with them. A phone's
    narrow canvas shows the bare names (NARROW_PX)."""
    wide, narrow = texts(LEG, joints=True), texts(LEG, joints=True, narrow=True)
    assert list(wide) == list(narrow) == list(CHANNELS + JOINTS)
    for ch in (1, 2, 3, 4):
        role = channel_roles(LEG)[ch - 1]
        tag = wide[f"ch{ch}"]
        assert tag == f"ch{ch} · {role.sfb} {role.branch}"
        assert f"{role.sfb}'s branch {role.branch}" in channel_hint(LEG, ch)
        assert narrow[f"ch{ch}"] == f"ch{ch}"
    assert [wide[j] for j in JOINTS] == list(JOINTS)
    # Readable: each hint fits a line the ring can hold on a 1280×800 canvas, under NARROW_PX wide.
    assert max(box_size(t)[0] for t in wide.values()) < 0.3 * NARROW_PX


def test_a_crowded_cluster_is_spread():
    # Nine anchors on one pixel: the old fixed offsets would stack them; the ring cannot.
    sizes = [box_size(t) for t in CHANNELS + JOINTS]
    at = place(np.full((9, 2), 400.0), sizes)
    for (i, a), (j, b) in itertools.combinations(enumerate(at), 2):
        assert not _overlap(a, b, sizes[i], sizes[j])
