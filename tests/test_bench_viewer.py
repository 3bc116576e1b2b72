"""The viewer benchmark's drag path (the benchmark itself runs under `antleg bench`, not in the suite)."""

from __future__ import annotations

import numpy as np

from app.bench.viewer import RATE_HZ, drag_path
from app.kinematics import Leg


def test_drag_path_starts_at_the_foot_stays_reachable_and_never_repeats():
    leg = Leg()
    q = np.radians([10.0, -5.0, 8.0, -12.0])
    st = leg.fk(q)
    path = drag_path(leg, st.foot, float(st.theta3))
    t = np.arange(0.0, 40.0, 1.0 / RATE_HZ)
    points = path(t)
    assert np.allclose(points[0], st.foot, atol=1e-15)
    assert np.all(leg.ik(points, np.full(len(t), float(st.theta3))).reachable)
    # Distinct commands: a position seen in a page names the event that sent it.
    assert len({tuple(np.round(p * 1e9)) for p in points}) == len(points)
    # Each event is a small step, like a hand on the gizmo: well under a millimetre at 60 Hz.
    assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) < 1e-3
