"""The recorder: a run's messages queued where they happen, written to MCAP by a thread of its own.

- Every producer call (`tick`, `event`, `physics`, and each `BoardLog` method a bridge calls)
  takes the run's clock (`time.monotonic_ns`, anchored once to the wall clock so viewers show
  the real date) and appends a tuple to a bounded deque: no lock, no I/O, never a wait. A full
  queue drops the message and counts it.
- The writer thread hands the tuples to `messages.RunWriter` (ROS 2 messages, CDR, MCAP) and
  closes a chunk every `flush_s`: a crash or a full disk leaves a file readable up to its last
  complete chunk. A write that fails (ENOSPC) stops the writing; the report says the log was
  cut short and how many messages were dropped.
- `sinks` (the live stream) get each message as the file does, encoded once; a recorder may
  have sinks and no file (`output=None`). The caller ends its sinks after `close`.

Example:
    >>> import io
    >>> from app.kinematics import Leg
    >>> rec = Recorder(io.BytesIO(), RobotInfo.one_leg(Leg(), rate_hz=50.0), command="doctest")
    >>> rec.tick(t_s=0.0, inputs_rad=[[0.0, 0.0, 0.0, 0.0]])
    >>> report = rec.close(how="done")
    >>> report.messages >= 3, report.dropped, report.error
    (True, 0, None)
"""

from __future__ import annotations

import collections
import dataclasses
import os
import threading
import time
from collections.abc import Sequence
from typing import Any, BinaryIO

import numpy.typing as npt

from app.flightlog.messages import MessageSink, RunWriter
from app.flightlog.robot import LogError, RobotInfo
from app.hardware.drivers import Reply
from app.textfile import open_for_writing, shown

__all__ = ["FLUSH_S", "QUEUE_MAX", "BoardLog", "LogReport", "Recorder"]

QUEUE_MAX = 65536
"""Messages waiting for the writer at most (about 20 s of a hexapod at 50 Hz); more are dropped."""
FLUSH_S = 0.5
"""A chunk is closed and written at least this often: a crash loses at most this much."""
_BATCH = 32
"""Messages the writer encodes before it lets other threads run (it would hold the GIL for up to
the interpreter's 5 ms switch interval otherwise, and a command would wait that long)."""
_POLL_S = 0.005
"""The writer's sleep when the queue is empty (producers never signal it: that would take a lock)."""


@dataclasses.dataclass(frozen=True)
class LogReport:
    """What the recorder wrote."""

    path: str
    messages: int
    dropped: int
    """Messages that never reached the file: the queue was full, or writing had stopped."""
    bytes: int
    error: str | None
    """Why the log was cut short (None: it was closed whole)."""

    @property
    def line(self) -> str:
        """One line for people."""
        size = f"{self.bytes / 1024:.0f} KiB"
        if self.error is not None:
            return (
                f"log {shown(self.path)} cut short: {self.error} ({self.messages} messages, {size} "
                f"readable; {self.dropped} dropped)"
            )
        return f"wrote log {shown(self.path)} ({self.messages} messages, {size}, {self.dropped} dropped)"


class BoardLog:
    """One bridge's observer (`app.hardware.observer.BoardObserver`): queues, returns at once."""

    def __init__(self, recorder: Recorder, index: int, name: str) -> None:
        self.name = name
        self._put = recorder._put
        self._i = index

    def on_command(self, inputs_rad: Sequence[float] | None, target_us: Sequence[float]) -> None:
        """A command and its target pulses."""
        self._put(("command", time.monotonic_ns(), self._i, inputs_rad, target_us))

    def on_clamp(self, requested_us: Sequence[float], applied_us: Sequence[float]) -> None:
        """Pulses the clamp moved."""
        self._put(("clamp", time.monotonic_ns(), self._i, requested_us, applied_us))

    def on_pulses(self, seq: int | None, pulses_q: Sequence[int]) -> None:
        """A target frame written."""
        self._put(("pulses", time.monotonic_ns(), self._i, seq, pulses_q))

    def on_replies(self, replies: Sequence[Reply]) -> None:
        """Replies, stamped on arrival."""
        self._put(("replies", time.monotonic_ns(), self._i, replies))

    def on_handshake(
        self,
        *,
        ok: bool,
        reason: str | None,
        firmware: str | None,
        board_errors: int | None,
        port: str,
        protocol: str,
    ) -> None:
        """The handshake's verdict."""
        self._put(
            ("handshake", time.monotonic_ns(), self._i, ok, reason, firmware, board_errors, port, protocol)
        )

    def on_event(self, level: str, text: str) -> None:
        """A bridge event (the text's first word says which: connected, armed, FAULT, ...)."""
        self._put(("event", time.monotonic_ns(), self._i, level, text))


class Recorder:
    """A flight log being written; see the module docstring.

    Args:
        output: the path of the `.mcap` file (a regular file: a FIFO, device or folder is
            refused), an open binary stream, or None (no file: the sinks only).
        robot: what is driven.
        command: the command line's name, kept in the file.
        queue_max, flush_s: see `QUEUE_MAX`, `FLUSH_S`.
        ticks_from_commands: the first board's commands are the run's ticks (`antleg serve`:
            the browser produces them, and only the bridge sees them all).
        sinks: where every message also goes (`RunWriter`'s sinks).

    Raises:
        LogError: the file cannot be opened or its start written (one line).
    """

    def __init__(
        self,
        output: str | os.PathLike[str] | BinaryIO | None,
        robot: RobotInfo,
        *,
        command: str,
        queue_max: int = QUEUE_MAX,
        flush_s: float = FLUSH_S,
        ticks_from_commands: bool = False,
        sinks: Sequence[MessageSink] = (),
    ) -> None:
        self.robot = robot
        self.has_file = output is not None
        self.ticks_from_commands = ticks_from_commands
        self.sinks: tuple[MessageSink, ...] = tuple(sinks)
        """Where every message also goes; the caller ends them after `close`."""
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._queue_max = queue_max
        self._flush_s = flush_s
        self._dropped = 0
        self._drop_lock = threading.Lock()
        self._error: str | None = None
        self._stopping = threading.Event()
        self._closed = False
        self._boards: list[str] = []
        stream: BinaryIO | None
        if output is None:
            self.path, stream, self._owns_stream = "<none>", None, False
        elif isinstance(output, str | os.PathLike):
            self.path = os.fspath(output)
            try:
                stream = open_for_writing(output)
            except OSError as exc:
                raise LogError(f"--log {shown(self.path)}: {exc.strerror or exc}") from None
            self._owns_stream = True
        else:
            self.path, stream, self._owns_stream = "<stream>", output, False
        self._stream = stream
        try:
            self._run_writer = RunWriter(
                stream,
                robot,
                command=command,
                mono0_ns=time.monotonic_ns(),
                wall0_ns=time.time_ns(),
                boards=self._boards,
                ticks_from_commands=ticks_from_commands,
                sinks=sinks,
            )
        except OSError as exc:
            self._close_stream()
            raise LogError(f"--log {shown(self.path)}: {exc.strerror or exc}") from None
        self._last_flush = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="antleg-flightlog", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ producers (any thread)
    def board(self, name: str) -> BoardLog:
        """The observer for one bridge, named as the run names it (`leg`, `front right`)."""
        self._boards.append(name)
        return BoardLog(self, len(self._boards) - 1, name)

    def tick(
        self,
        *,
        t_s: float,
        inputs_rad: npt.ArrayLike,
        foot_m: npt.ArrayLike | None = None,
        pose: npt.ArrayLike | None = None,
        at_ns: int | None = None,
    ) -> None:
        """One tick as its producer made it: inputs (legs, 4) rad, foot targets (legs, 3) m,
        body pose (6,) x, y, z m and roll, pitch, yaw rad (None: the leg's own frame).

        `at_ns`: when the tick is planned to happen on the run's clock (`now_ns()` plus its
        offset), for ticks made ahead of time; None: now."""
        self._put(("tick", time.monotonic_ns() if at_ns is None else at_ns, t_s, inputs_rad, foot_m, pose))

    def event(self, level: str, text: str, *, source: str = "antleg") -> None:
        """An event of the run (arm, walk end, ...): `level` INFO, WARN, ERROR or FATAL."""
        self._put(("event", time.monotonic_ns(), source, level, text))

    def physics(
        self,
        *,
        t_s: float,
        body_position_m: npt.ArrayLike,
        body_orientation_xyzw: npt.ArrayLike,
        contact_force_n: npt.ArrayLike,
        torque_nm: npt.ArrayLike,
        saturated: npt.ArrayLike,
        at_ns: int | None = None,
    ) -> None:
        """One physics step: the simulated body, each foot's contact force (feet, 3) N, each
        servo's torque (servos,) N·m and whether it saturated (servos,); `at_ns` as for `tick`."""
        self._put(
            (
                "physics",
                time.monotonic_ns() if at_ns is None else at_ns,
                t_s,
                body_position_m,
                body_orientation_xyzw,
                contact_force_n,
                torque_nm,
                saturated,
            )
        )

    @staticmethod
    def now_ns() -> int:
        """The run's clock now (the clock every message is stamped with)."""
        return time.monotonic_ns()

    def _put(self, item: tuple[Any, ...]) -> None:
        # deque.append is atomic: producers never take a lock unless they drop.
        if self._closed:
            return  # (a thread still winding down after the run's end was written)
        if len(self._queue) >= self._queue_max or self._error is not None:
            with self._drop_lock:
                self._dropped += 1
            return
        self._queue.append(item)

    # ------------------------------------------------------------------ end
    @property
    def dropped(self) -> int:
        """Messages dropped so far."""
        return self._dropped

    def close(self, *, how: str) -> LogReport:
        """Write what is queued, then `how` the run ended, and close the file (idempotent)."""
        if not self._stopping.is_set():
            self.event("INFO", f"run ended: {how}", source="antleg")
            self._stopping.set()
            self._thread.join()
            self._closed = True
            if self._error is None:
                try:
                    self._run_writer.finish(how=how, dropped=self._dropped)
                    if self._stream is not None:
                        self._stream.flush()
                except OSError as exc:
                    self._error = exc.strerror or str(exc)
            self._close_stream()
        return LogReport(self.path, self._run_writer.messages, self._dropped, self._size(), self._error)

    def _size(self) -> int:
        try:
            return os.stat(self.path).st_size if self._owns_stream else 0
        except OSError:
            return 0

    def _close_stream(self) -> None:
        if self._owns_stream and self._stream is not None:
            try:
                self._stream.close()
            except OSError as exc:
                self._error = self._error or exc.strerror or str(exc)

    # ------------------------------------------------------------------ the writer thread
    def _run(self) -> None:
        writer = self._run_writer
        handlers = writer.handlers
        queue = self._queue
        while True:
            stopping = self._stopping.is_set()
            done = 0
            while queue and self._error is None:
                done += 1
                if done % _BATCH == 0:
                    time.sleep(0)  # hand the interpreter to the bridge's threads between batches
                item = queue.popleft()
                try:
                    handlers[item[0]](*item[1:])
                except OSError as exc:  # the disk: nothing more can be written
                    self._error = exc.strerror or str(exc)
                except Exception:  # a value the schema cannot carry: lose the message, not the run
                    with self._drop_lock:
                        self._dropped += 1
            if self._error is not None:
                with self._drop_lock:
                    self._dropped += len(queue)
                queue.clear()
                if stopping:
                    return
                time.sleep(_POLL_S)
                continue
            try:
                writer.watch_silence(time.monotonic_ns())
                if time.monotonic() - self._last_flush >= self._flush_s:
                    writer.flush()
                    self._last_flush = time.monotonic()
            except OSError as exc:
                self._error = exc.strerror or str(exc)
            writer.hand_off()  # the sinks send what this round encoded, as one batch
            if stopping and not queue:
                return
            time.sleep(_POLL_S)
