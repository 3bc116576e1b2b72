"""Progress reports and cancel checks of a workspace computation."""

from __future__ import annotations

import threading
from collections.abc import Callable

CancelLike = threading.Event | Callable[[], bool] | None


class Cancelled(Exception):
    """The computation was cancelled through its `cancel` argument."""


class _Ticker:
    """Maps the progress of a sub-task onto a range of the whole, and checks cancel."""

    def __init__(self, progress: Callable[[float], None] | None, cancel: CancelLike) -> None:
        self._progress = progress
        self._cancel = cancel
        self.lo, self.hi = 0.0, 1.0

    def span(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi
        self(0.0)

    def __call__(self, fraction: float) -> None:
        c = self._cancel
        if c is not None and (c.is_set() if isinstance(c, threading.Event) else c()):
            raise Cancelled("workspace computation cancelled")
        if self._progress is not None:
            self._progress(self.lo + (self.hi - self.lo) * min(max(fraction, 0.0), 1.0))
