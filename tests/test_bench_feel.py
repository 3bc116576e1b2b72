"""The feel benchmark's parts that need no browser (the section itself runs under `antleg bench`)."""

from __future__ import annotations

import math

import pytest

from app.bench.feel import MOVING_LINKS, PROBE_TIMEOUT_S, BaselineApp, Lens, _figures, _Tally, probe_script
from app.kinematics import Leg


def _record(scale: float) -> dict[str, float]:
    return {
        "slider_label_ms": 100.0 * scale,
        "slider_scene_ms": 110.0 * scale,
        "gizmo_label_ms": 90.0 * scale,
        "gizmo_scene_ms": 95.0 * scale,
        "drag_shown_per_s": 20.0 / scale,
        "missed": 0.0,
        "fps": 30.0,
    }


def test_targets_are_judged_against_the_baseline_of_the_same_run():
    met = {f.key: f for f in _figures(_record(1.2), _record(1.0))}
    assert (
        met["feel_slider_label_ms_ratio"].value == pytest.approx(1.2)
        and met["feel_slider_label_ms_ratio"].met
    )
    assert met["feel_drag_shown_share"].value == pytest.approx(1 / 1.2) and met["feel_drag_shown_share"].met
    missed = {f.key: f for f in _figures(_record(1.5), _record(1.0))}
    assert not missed["feel_gizmo_scene_ms_ratio"].met and not missed["feel_drag_shown_share"].met


def test_a_figure_the_page_never_showed_is_not_met():
    ours = dict(_record(1.0), slider_label_ms=math.nan)
    figures = {f.key: f for f in _figures(ours, _record(1.0))}
    assert not figures["feel_slider_label_ms_ratio"].met and not figures["feel_slider_label_ms"].measured


def test_the_baseline_moves_its_leg_and_writes_its_texts():
    lens = Lens((60.0, -100.0, 60.0), (0.0, 0.0, -20.0), math.radians(45.0), 1.0, 5000.0)
    app = BaselineApp(Leg(), camera=lens)
    try:
        app.slider.value = 12.0  # fires the callback as a page's slider does
        assert app.text.content == "ch1 12.0°"
        assert tuple(app.server.initial_camera.look_at) == pytest.approx(lens.look_at)
    finally:
        app.close()
    # The probe watches every moving link, so a move that leaves one link's frame as it was
    # (the femur's roll, for a foot moved along x at θ3 = 0) still shows.
    script = probe_script()
    assert all(f"|{link}|" in f"|{script.split('/(')[1].split(')$')[0]}|" for link in MOVING_LINKS)
    assert {"femur", "tibia", "shaft_1"} <= set(MOVING_LINKS)


def test_a_probe_the_page_never_showed_counts_as_its_timeout_and_is_reported():
    tally = _Tally()
    tally.samples["gizmo_scene_ms"] = [100.0, math.nan, math.nan]
    tally.samples["slider_label_ms"] = [100.0, 120.0, 140.0]
    got = tally.figures()
    # Dropped, the misses would leave a median of 100 ms; counted, the page is as slow as it was.
    assert got["gizmo_scene_ms"] == PROBE_TIMEOUT_S * 1e3 and got["slider_label_ms"] == 120.0
    assert got["missed"] == 2
    figures = {f.key: f for f in _figures(dict(_record(1.0), missed=2.0), _record(1.0))}
    assert figures["feel_missed"].value == 2 and not figures["feel_missed"].met
    assert {f.key: f for f in _figures(_record(1.0), _record(1.0))}["feel_missed"].met
