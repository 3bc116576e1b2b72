"""The label layout (app/viewer/labels.py): no two label boxes meet, in any reachable pose and preset."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from app.kinematics import Leg
from app.model.meshes import Drawing
from app.viewer.camera import PRESETS, bounding_sphere, covered, preset_view
from app.viewer.labels import CHANNELS, JOINTS, anchors, box_size, place, project, unproject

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
    texts = CHANNELS + (JOINTS if joints else ())
    points = anchors(LEG, DRAWING, inputs)
    sizes = [box_size(t) for t in texts]
    for camera in CAMERAS.values():
        px, depth = project(np.array([points[t] for t in texts]) * 1000.0, **camera)
        assert np.all(depth > 0)
        at = place(px, sizes)
        for (i, a), (j, b) in itertools.combinations(enumerate(at), 2):
            assert not _overlap(a, b, sizes[i], sizes[j]), (texts[i], texts[j])


def test_unproject_inverts_project():
    camera = CAMERAS["three-quarter"]
    points = np.array([[10.0, -5.0, -30.0], [0.0, 0.0, 0.0], [25.0, 10.0, -50.0]])
    px, depth = project(points, **camera)
    np.testing.assert_allclose(unproject(px, depth, **camera), points, atol=1e-9)


def test_a_crowded_cluster_is_spread():
    # Nine anchors on one pixel: the old fixed offsets would stack them; the ring cannot.
    sizes = [box_size(t) for t in CHANNELS + JOINTS]
    at = place(np.full((9, 2), 400.0), sizes)
    for (i, a), (j, b) in itertools.combinations(enumerate(at), 2):
        assert not _overlap(a, b, sizes[i], sizes[j])
