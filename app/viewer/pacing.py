"""Paced panels: during a drag the leg and the foot answer first, the other numbers 50 ms later.

A drag sends up to 60 poses a second. The 3-D leg and the foot's own fields must follow each
one; the other numbers (servo sliders and their pulses, θ3, the readout table) are read, not
watched. Measured in the page (`antleg bench --only feel`): a software-rendered page takes every
message that arrived since its last frame into the next one, so the frame that first shows a
drag event also re-renders every widget the event changed, and shows the leg later. So a pose
of a continuous kind reaches these panels `period_s` after it arrived, as the newest pose of the
stream by then: at most 1/`period_s` times a second, never more than `period_s` late, and the
last pose of a drag is always shown. A pose of any other kind (a jog, a typed target, Home) is
shown at once, so nothing a person types or clicks ever waits.

The hexapod app paces its whole display the same way (`app.viewer.hexapod.app`): a gait tick
is a continuous frame, so the scene and the panels follow the walk at most 1/`period_s` times
a second, while its clock and its boards keep their own rate.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, Protocol, TypeVar

__all__ = ["CONTINUOUS", "PANEL_PERIOD_S", "Pacer"]

PANEL_PERIOD_S = 0.05
"""Panels follow a drag 20 times a second, 50 ms behind it at most: faster than numbers are read."""

CONTINUOUS = frozenset({"drag"})
"""Pose sources that come as a stream (the gizmo); every other pose is shown at once."""


class _Sourced(Protocol):
    @property
    def source(self) -> str: ...


T = TypeVar("T", bound=_Sourced)
"""What is paced: a leg's `Pose` or a hexapod's `HexFrame` (anything that names its source)."""


class _Lock(Protocol):
    def __enter__(self) -> object: ...
    def __exit__(self, *exc: object) -> None: ...


class Pacer(Generic[T]):
    """Calls `show(pose)` at once for most poses, and a period after it for a continuous one
    (a source in `continuous`).

    `offer` is called under `lock` (the controller's), and the trailing pose is shown under it
    too, so panels see poses in order and never one older than what they already show.

    Example:
        >>> from app.kinematics import Leg
        >>> from app.viewer.controller import LegController
        >>> shown = []
        >>> c = LegController(Leg())
        >>> pacer = Pacer(lambda p: shown.append(p.source), lock=c.lock, period_s=10.0)
        >>> for source in ("jog", "drag", "drag", "drag"):
        ...     pacer.offer(c._make((0.0, 0.0, 0.0, 0.0), source=source, target=None, reason=""))
        >>> shown  # the jog at once; the drag poses held (the newest is shown a period later)
        ['jog']
        >>> pacer.flush(); shown
        ['jog', 'drag']
        >>> pacer.close()
    """

    def __init__(
        self,
        show: Callable[[T], None],
        *,
        lock: _Lock,
        period_s: float = PANEL_PERIOD_S,
        continuous: frozenset[str] = CONTINUOUS,
    ) -> None:
        self._show = show
        self._continuous = continuous
        self._outer = lock
        self.period_s = period_s
        """How long a continuous pose waits for newer ones before it is shown (0: at once)."""
        self._cv = threading.Condition()
        self._pending: T | None = None
        self._due = 0.0
        """When the held pose is shown: a period after the first pose the stream held."""
        self._closed = False
        self._thread = threading.Thread(target=self._run, daemon=True, name="antleg-panels")
        self._thread.start()

    def offer(self, pose: T) -> None:
        """Show `pose` now, or hold it as the stream's newest (called under the lock)."""
        with self._cv:
            if pose.source in self._continuous and self.period_s > 0.0:
                if self._pending is None:
                    self._due = time.monotonic() + self.period_s
                self._pending = pose
                self._cv.notify()
                return
            self._pending = None
        self._show(pose)

    def flush(self) -> None:
        """Show the held pose now, if any (called under the lock: the drag ended)."""
        with self._cv:
            pose, self._pending = self._pending, None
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
                delay = self._due - time.monotonic()
                if delay > 0.0:
                    self._cv.wait(delay)  # a newer pose, or one shown meanwhile, wakes it early
                    continue
            # The controller's lock first, as in `offer`; the held pose may have been shown
            # meanwhile, or replaced by the first of a new stream, not yet due.
            with self._outer:
                with self._cv:
                    due = self._pending is not None and self._due <= time.monotonic()
                if due:
                    self.flush()
