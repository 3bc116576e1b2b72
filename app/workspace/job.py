"""The workspace computed in a background thread."""

from __future__ import annotations

import threading
from collections.abc import Callable

from app.kinematics import Leg
from app.workspace.result import Reading, Workspace
from app.workspace.scan import default_theta3_step
from app.workspace.volume import _check, compute


class Job:
    """`compute` in a background thread; `start` creates and starts one.

    `fraction` follows the progress; `cancel()` stops it (the result is then `Cancelled`);
    `on_done(job)` runs in the worker thread when it ends, however it ends.
    """

    def __init__(
        self,
        leg: Leg,
        *,
        step: float = 1e-3,
        theta3_step: float | None = None,
        reading: Reading = "theta3",
        progress: Callable[[float], None] | None = None,
        on_done: Callable[[Job], None] | None = None,
        disk_cache: bool = True,
    ) -> None:
        _check(step, default_theta3_step(leg) if theta3_step is None else theta3_step, reading)
        self.fraction = 0.0
        self._leg = leg
        self._kwargs = {
            "step": step,
            "theta3_step": theta3_step,
            "reading": reading,
            "disk_cache": disk_cache,
        }
        self._progress = progress
        self._on_done = on_done
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._result: Workspace | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="antleg-workspace", daemon=True)

    def start(self) -> Job:
        """Start the thread; returns self."""
        self._thread.start()
        return self

    def _report(self, fraction: float) -> None:
        self.fraction = fraction
        if self._progress is not None:
            self._progress(fraction)

    def _run(self) -> None:
        try:
            self._result = compute(self._leg, progress=self._report, cancel=self._cancel, **self._kwargs)
        except BaseException as exc:  # handed to result(): a worker thread has nobody else to tell
            self._error = exc
        finally:
            self._done.set()
            if self._on_done is not None:
                self._on_done(self)

    def cancel(self) -> None:
        """Ask the computation to stop at its next check (within a few tens of ms)."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        """True once `cancel()` was called."""
        return self._cancel.is_set()

    def done(self) -> bool:
        """True once the computation ended (result, error or cancelled)."""
        return self._done.is_set()

    def result(self, timeout: float | None = None) -> Workspace:
        """Wait for the result; re-raises the computation's error (`Cancelled` when cancelled).

        Raises:
            TimeoutError: not done within `timeout` seconds.
        """
        if not self._done.wait(timeout):
            raise TimeoutError("workspace computation still running")
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result


def start(
    leg: Leg,
    *,
    step: float = 1e-3,
    theta3_step: float | None = None,
    reading: Reading = "theta3",
    progress: Callable[[float], None] | None = None,
    on_done: Callable[[Job], None] | None = None,
    disk_cache: bool = True,
) -> Job:
    """Compute the workspace in a background thread and return the running `Job`.

    Example:
        >>> job = start(Leg(), step=2e-3, disk_cache=False)
        >>> round(job.result(timeout=60).v_free_mm3 / 1e3, 1)
        23.3
    """
    return Job(
        leg,
        step=step,
        theta3_step=theta3_step,
        reading=reading,
        progress=progress,
        on_done=on_done,
        disk_cache=disk_cache,
    ).start()
