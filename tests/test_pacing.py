"""Panels follow a drag a period behind it, show every other pose at once, and end on the newest."""

from __future__ import annotations

import math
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
    shown: list[tuple[float, Pose]] = []
    pacer = Pacer(lambda p: shown.append((time.monotonic(), p)), lock=controller.lock, period_s=0.05)
    try:
        poses = _poses(controller, ["drag"] * 120)
        offered_at = {}
        t0 = time.monotonic()
        for pose in poses:  # 120 events at about 600 Hz
            with controller.lock:
                offered_at[pose.seq] = time.monotonic()
                pacer.offer(pose)
            time.sleep(1 / 600)
        elapsed = time.monotonic() - t0
        _wait(lambda: shown and shown[-1][1] is poses[-1])  # the trailing pose arrives by itself
        assert 2 <= len(shown) <= elapsed / 0.05 + 2
        seqs = [p.seq for _, p in shown]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # in order, never twice
        # Never more than a period (and a scheduling slip) behind the pose it shows.
        oldest = {}
        for at, pose in shown:
            waiting = [s for s, t in offered_at.items() if s <= pose.seq and s not in oldest]
            for s in waiting:
                oldest[s] = at - offered_at[s]
        assert max(oldest.values()) < 0.05 + 0.05
    finally:
        pacer.close()


def test_anything_but_a_drag_is_shown_at_once_and_drops_a_held_drag_pose():
    controller = LegController(Leg())
    shown: list[str] = []
    pacer = Pacer(lambda p: shown.append(p.source), lock=controller.lock, period_s=30.0)
    try:
        for pose in _poses(controller, ["drag", "drag", "jog", "foot", "drag", "home"]):
            pacer.offer(pose)
        # The drag poses were held, then superseded: a drag pose is never shown after a newer pose.
        assert shown == ["jog", "foot", "home"]
        pacer.flush()
        assert shown == ["jog", "foot", "home"]
        (last,) = _poses(controller, ["drag"])
        pacer.offer(last)
        pacer.flush()  # the drag ended
        assert shown == ["jog", "foot", "home", "drag"]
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
            _wait(lambda: bool(shown) and shown[-1] is offered[-1])
        seqs = [p.seq for p in shown]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        # Every pose that is not part of a drag is shown.
        assert {p.seq for p in offered if p.source != "drag"} <= set(seqs)
    finally:
        pacer.close()


def test_the_app_shows_the_foot_at_once_and_the_other_panels_at_the_end_of_a_drag():
    from app.viewer.serve import start

    app = start(Leg(), host="127.0.0.1", port=0, compute_workspace=False)
    try:
        app.panels.period_s = 10.0  # nothing held reaches the panels by time in this test
        before = app.readouts.table.content
        app._on_drag("update", (0.012, 0.004, -0.041))
        first = app.controller.pose
        assert app.foot.xyz[0].value == round(first.foot[0] * 1e3, 3)  # with the leg
        assert app.readouts.table.content == before  # held
        app._on_drag("update", (0.013, 0.004, -0.041))
        last = app.controller.pose
        assert app.foot.xyz[0].value == round(last.foot[0] * 1e3, 3) != round(first.foot[0] * 1e3, 3)
        assert app.readouts.table.content == before
        app._on_drag("end", (0.013, 0.004, -0.041))
        assert f"{last.foot[0] * 1e3:.2f}" in app.readouts.table.content
        assert app.servos.sliders[0].value == round(math.degrees(last.inputs[0]), 2)
        app.controller.jog(1, math.radians(5.0))  # a jog is shown at once
        assert app.servos.sliders[0].label.startswith("ch1") and app.readouts.table.content != before
        assert f"{app.controller.pose.foot[0] * 1e3:.2f}" in app.readouts.table.content
    finally:
        app.close()
