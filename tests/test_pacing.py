"""Panels follow a drag at a reading rate, show every other pose at once, and end on the newest."""

from __future__ import annotations

import time

from hypothesis import given, settings
from hypothesis import strategies as st

from app.kinematics import Leg
from app.viewer.controller import LegController, Pose
from app.viewer.pacing import Pacer


def _poses(controller: LegController, sources: list[str]) -> list[Pose]:
    return [controller._make((0.0, 0.0, 0.0, 0.0), source=s, target=None, reason="") for s in sources]


def _wait(predicate, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.005)


def test_a_fast_drag_is_shown_at_most_once_a_period_and_ends_on_its_newest_pose():
    controller = LegController(Leg())
    shown: list[Pose] = []
    pacer = Pacer(shown.append, lock=controller.lock, period_s=0.05)
    try:
        poses = _poses(controller, ["drag"] * 120)
        t0 = time.monotonic()
        for pose in poses:  # 120 events at about 600 Hz
            with controller.lock:
                pacer.offer(pose)
            time.sleep(1 / 600)
        elapsed = time.monotonic() - t0
        _wait(lambda: shown and shown[-1] is poses[-1])  # the trailing pose arrives by itself
        assert len(shown) <= elapsed / 0.05 + 2
        assert len(shown) >= 2
        seqs = [p.seq for p in shown]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # in order, never twice
    finally:
        pacer.close()


def test_anything_but_a_drag_is_shown_at_once_and_drops_a_held_drag_pose():
    controller = LegController(Leg())
    shown: list[str] = []
    pacer = Pacer(lambda p: shown.append(p.source), lock=controller.lock, period_s=30.0)
    try:
        for pose in _poses(controller, ["drag", "drag", "jog", "foot", "drag", "home"]):
            pacer.offer(pose)
        # The second drag pose was held, then superseded by the jog: it is never shown late.
        assert shown == ["drag", "jog", "foot", "drag", "home"]
        pacer.flush()
        assert shown == ["drag", "jog", "foot", "drag", "home"]
    finally:
        pacer.close()


def test_a_period_of_zero_shows_every_pose():
    controller = LegController(Leg())
    shown: list[Pose] = []
    pacer = Pacer(shown.append, lock=controller.lock, period_s=0.0)
    try:
        poses = _poses(controller, ["drag"] * 20)
        for pose in poses:
            pacer.offer(pose)
        assert shown == poses
    finally:
        pacer.close()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.sampled_from(["drag", "jog", "foot", "home"]), st.floats(0.0, 0.004)), max_size=40)
)
def test_the_panels_always_end_on_the_newest_pose(events):
    controller = LegController(Leg())
    shown: list[Pose] = []
    pacer = Pacer(shown.append, lock=controller.lock, period_s=0.002)
    try:
        offered = []
        for source, pause in events:
            (pose,) = _poses(controller, [source])
            with controller.lock:
                pacer.offer(pose)
            offered.append(pose)
            time.sleep(pause)
        if offered:
            _wait(lambda: shown[-1] is offered[-1])
        seqs = [p.seq for p in shown]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        # Every pose that is not part of a drag is shown.
        assert {p.seq for p in offered if p.source != "drag"} <= set(seqs)
    finally:
        pacer.close()


def test_the_app_panels_follow_a_drag_and_show_its_end():
    from app.viewer.serve import start

    app = start(Leg(), host="127.0.0.1", port=0, compute_workspace=False)
    try:
        app.panels.period_s = 10.0  # nothing after the first drag event reaches the panels by time
        x0 = app.foot.xyz[0].value
        app._on_drag("update", (0.012, 0.004, -0.041))
        first = app.controller.pose
        assert app.foot.xyz[0].value == round(first.foot[0] * 1e3, 3) != x0
        app._on_drag("update", (0.013, 0.004, -0.041))
        last = app.controller.pose
        assert app.foot.xyz[0].value == round(first.foot[0] * 1e3, 3)  # held back
        assert last.foot != first.foot
        app._on_drag("end", (0.013, 0.004, -0.041))
        assert app.foot.xyz[0].value == round(last.foot[0] * 1e3, 3)
        assert f"{last.foot[0] * 1e3:.2f}" in app.readouts.table.content
    finally:
        app.close()
