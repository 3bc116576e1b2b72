"""The viewer benchmark: its drag path, and one quick run against real browsers (no timing asserted)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from app.bench.viewer import RATE_HZ, drag_path, run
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


@pytest.mark.browser
@pytest.mark.skipif(
    not os.path.exists("/usr/bin/chromium") and os.environ.get("ANTLEG_REQUIRE_BROWSER") != "1",
    reason="chromium is not installed (apt-get install chromium)",
)
def test_quick_run_reports_every_figure_with_updates_reaching_all_clients():
    figures = {f.key: f for f in run(Leg(), quick=True)}
    for key in (
        "drag_event_ms",
        "drag_event_stock_ms",
        "drag_event_1client_ms",
        "live_delivered_per_s",
        "live_lag_start_ms",
        "live_lag_end_ms",
        "live_lag_growth_ms_per_s",
    ):
        assert math.isfinite(figures[key].value), key
    assert figures["drag_event_ms"].met == (figures["drag_event_ms"].value <= 2.0)
    # Marker positions reached the pages and map back to commands sent before they arrived.
    assert figures["live_delivered_per_s"].value > 0
    assert figures["live_lag_start_ms"].value > 0
