"""Paced panels: during a drag, the numbers follow at a reading rate while the leg follows every event.

A drag sends up to 60 poses a second. The 3-D leg must follow each one, but the panel's numbers
(foot fields, servo sliders and their pulses, θ3, the readout table) are read, not watched:
measured in the page (`antleg bench --only feel`), every GUI message costs the page's main
thread about as much as any other, whatever the widget, and a software-rendered page spends
on them the time it needs to redraw the leg. So while poses of a continuous kind arrive
faster than `period_s`, the panels show the newest of them at most once per `period_s`, and
the last pose of a drag is always shown. A pose of any other kind (a jog, a typed target,
Home) is shown at once, so nothing a person types or clicks ever waits.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from app.viewer.controller import Pose

__all__ = ["CONTINUOUS", "PANEL_PERIOD_S", "Pacer"]

PANEL_PERIOD_S = 0.05
"""Panels follow a drag at most 20 times a second: faster than numbers can be read."""

CONTINUOUS = frozenset({"drag"})
"""Pose sources that come as a stream (the gizmo); every other pose is shown at once."""


class _Lock(Protocol):
    def __enter__(self) -> object: ...
    def __exit__(self, *exc: object) -> None: ...


class Pacer:
    """Calls `show(pose)` for every pose, except inside a fast stream of continuous poses.

    `offer` is called under `lock` (the controller's), and the trailing pose is shown under it
    too, so panels see poses in order and never one older than what they already show.

    Example:
        >>> import threading
        >>> from app.kinematics import Leg
        >>> from app.viewer.controller import LegController
        >>> shown = []
        >>> c = LegController(Leg())
        >>> pacer = Pacer(lambda p: shown.append(p.source), lock=c.lock, period_s=10.0)
        >>> for source in ("jog", "drag", "drag", "drag"):
        ...     pacer.offer(c._make((0.0, 0.0, 0.0, 0.0), source=source, target=None, reason=""))
        >>> shown  # the first drag pose at once, the next two held back
        ['jog', 'drag']
        >>> pacer.flush(); shown
        ['jog', 'drag', 'drag']
        >>> pacer.close()
    """

    def __init__(
        self, show: Callable[[Pose], None], *, lock: _Lock, period_s: float = PANEL_PERIOD_S
    ) -> None:
        self._show = show
        self._outer = lock
        self.period_s = period_s
        """The shortest time between two shown poses of one stream (0: show every pose)."""
        self._cv = threading.Condition()
        self._pending: Pose | None = None
        self._last_source = ""
        self._last_at = -float("inf")
        self._closed = False
        self._thread = threading.Thread(target=self._run, daemon=True, name="antleg-panels")
        self._thread.start()

    def offer(self, pose: Pose) -> None:
        """Show `pose` now, or hold it as the stream's newest (called under the lock)."""
        now = time.monotonic()
        with self._cv:
            streaming = pose.source in CONTINUOUS and self._last_source in CONTINUOUS
            if streaming and now - self._last_at < self.period_s:
                self._pending = pose
                self._cv.notify()
                return
            self._pending = None
            self._last_source, self._last_at = pose.source, now
        self._show(pose)

    def flush(self) -> None:
        """Show the held pose now, if any (called under the lock: the drag ended)."""
        with self._cv:
            pose, self._pending = self._pending, None
            if pose is not None:
                self._last_source, self._last_at = pose.source, time.monotonic()
        if pose is not None:
            self._show(pose)

    def close(self) -> None:
        """Stop the thread (a held pose is dropped with the app)."""
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout=1.0)

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._closed and self._pending is None:
                    self._cv.wait()
                if self._closed:
                    return
                due = self._last_at + self.period_s
            delay = due - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            # The controller's lock first, as in `offer`: a pose shown meanwhile clears the held one.
            with self._outer:
                self.flush()
