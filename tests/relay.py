"""A relay pty between the host and a board that injects the faults a real link has.

`FaultRelay(board_path, protocol)` opens the board's end; the host opens `relay.path`. Bytes
flow both ways unchanged until `fault(mode)`:

- `kill`: the host's end closes (a USB adapter pulled out); nothing more is relayed.
- `stall`: nothing more is relayed either way (a hung board); what the host writes waits, in
  order, and `heal()` lets it through (so a test can see what the host sent meanwhile).
- `mute`: the host's bytes reach the board, the board's answers are dropped.
- `deaf`: the board's answers reach the host, the host's bytes are dropped (a broken TX wire).
- `garble`: the board's answers arrive with every byte flipped (line noise, a wrong baud rate).
- `drop_arm`: native ARM frames never reach the board.
- `refuse_config`: native CONFIG frames reach the board one byte short: it refuses them (ACK 1).

A native board that lies about what it does (its frames re-encoded, so every CRC checks out):

- `freeze`: it keeps acknowledging, but every TELEM reports the applied pulses of the moment
  the fault began (outputs frozen).
- `stick`: one channel's reported pulse stays where it was (`stick_channel`, board order).
- `offset`: every reported pulse is `offset_us` away from what the board applies (far from
  what it was sent).
- `channels`: its INFO says it has `channels` channels.
- `rearm`: the board E-STOPs itself now, and re-arms itself (an ARM it makes up) once the
  host's next E-STOP has reached it and it has reported being stopped; again, should a host
  E-STOP catch it before it has reported driving (at most 5 times).

And a port that goes away and comes back: `vanish` closes the host's end (as `kill` does) and,
`away_s` later, opens a new pty behind the same `path` (a symlink, like /dev/serial/by-id/), as a
USB adapter pulled out and plugged in again; `returned_at` says when. The board behind it
keeps running meanwhile, and what it says while the port is away is lost.

For a native board every valid frame either way is kept with its arrival time (`host_frames`,
`board_frames`), so a test can say when each board was armed and when its first target came.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import select
import tempfile
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

from app.hardware import native

__all__ = ["MODES", "FaultRelay"]

MODES = (
    "kill",
    "stall",
    "mute",
    "deaf",
    "garble",
    "drop_arm",
    "refuse_config",
    "freeze",
    "stick",
    "offset",
    "channels",
    "rearm",
    "vanish",
)
_LIES = ("freeze", "stick", "offset", "channels")


class FaultRelay:
    """See the module docstring."""

    def __init__(
        self,
        board_path: str,
        protocol: str = "native",
        *,
        stick_channel: int = 1,
        offset_us: float = 60.0,
        channels: int = 4,
        away_s: float = 0.4,
    ) -> None:
        self.protocol = protocol
        self.stick_channel = stick_channel
        self.offset_us = offset_us
        self.channels = channels
        self.away_s = away_s
        self._board = os.open(board_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._board)
        self._dir = tempfile.TemporaryDirectory(prefix="antleg-relay-")
        self.path = str(Path(self._dir.name) / "tty")
        """The host's end: a symlink to the relay's current pty."""
        self._master, self._slave = -1, -1
        self._open_host_end()
        self.mode = "pass"
        self._frozen: tuple[int, int, int, int] | None = None
        self._return_at: float | None = None
        self.returned_at: float | None = None
        """When the host's end came back after `vanish`."""
        self._rearm: str | None = None
        """`rearm`'s progress: waiting for the host's E-STOP, then for the board to report it."""
        self._rearms = 0
        self._last_host_seq = 0
        self._inject = b""
        """Bytes for the board that no host sent (under the lock)."""
        self._lock = threading.Lock()
        self._host_dec = native.FrameDecoder()
        self._board_dec = native.FrameDecoder()
        self.host_frames: list[tuple[float, native.Frame]] = []
        self.board_frames: list[tuple[float, native.Frame]] = []
        self.host_bytes: list[tuple[float, bytes]] = []
        """Every chunk the host wrote (any protocol), with its arrival time."""
        self._to_board = b""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fault-relay", daemon=True)
        self._thread.start()

    def fault(self, mode: str) -> None:
        """Start misbehaving (see the module docstring)."""
        if mode not in MODES:
            raise ValueError(f"unknown fault {mode!r}")
        with self._lock:
            self.mode = mode
            self._frozen = None
            if mode == "rearm":
                # The board stops itself: an E-STOP that no host sent.
                self._inject += native.encode_frame(native.MsgType.ESTOP, self._last_host_seq)
                self._rearm = "host"
                self.mode = "pass"
        if mode in ("kill", "vanish"):
            self._close_host_end()
            if mode == "vanish":
                with self._lock:
                    self._return_at = time.monotonic() + self.away_s

    def _open_host_end(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        link = Path(self.path)
        new = link.with_name("tty.new")
        with contextlib.suppress(FileNotFoundError):
            new.unlink()
        new.symlink_to(os.ttyname(slave))
        new.replace(link)  # atomically: the path never names a missing pty
        self._master, self._slave = master, slave

    def _close_host_end(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            Path(self.path).unlink()
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    def heal(self) -> None:
        """Relay again (after `stall`): the host's queued bytes go through in order."""
        with self._lock:
            self.mode = "pass"

    def host_types(self) -> list[tuple[float, int]]:
        """(time, type) of every native frame the host sent."""
        with self._lock:
            return [(t, f.type) for t, f in self.host_frames]

    def board_types(self) -> list[tuple[float, int]]:
        """(time, type) of every native frame the board sent."""
        with self._lock:
            return [(t, f.type) for t, f in self.board_frames]

    def close(self) -> None:
        """Stop relaying and close every end."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        for fd in (self._board, self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._dir.cleanup()

    def __enter__(self) -> FaultRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the relay
    def _from_host(self, data: bytes, now: float) -> bytes:
        with self._lock:
            self.host_bytes.append((now, data))
            mode = self.mode
        if self.protocol != "native":
            return b"" if mode == "deaf" else data
        frames = self._host_dec.feed(data)
        with self._lock:
            self.host_frames.extend((now, f) for f in frames)
            if frames:
                self._last_host_seq = frames[-1].seq
            if self._rearm == "host" and any(f.type == native.MsgType.ESTOP for f in frames):
                self._rearm = "board"
        if mode == "deaf":
            return b""
        if mode not in ("drop_arm", "refuse_config"):
            return data
        out = b""
        for f in frames:
            if f.type == native.MsgType.ARM and mode == "drop_arm":
                continue
            body = f.body[:-1] if f.type == native.MsgType.CONFIG and mode == "refuse_config" else f.body
            out += native.encode_frame(f.type, f.seq, body)
        return out

    def _from_board(self, data: bytes, now: float) -> bytes:
        mode = self.mode
        if self.protocol == "native":
            frames = self._board_dec.feed(data)
            with self._lock:
                self.board_frames.extend((now, f) for f in frames)
                telem = [native.Telemetry.decode(f.body) for f in frames if f.type == native.MsgType.TELEM]
                stopped = any(t.state == native.BoardState.ESTOP for t in telem)
                if self._rearm == "shown" and any(t.state == native.BoardState.ACTIVE for t in telem):
                    self._rearm = None  # it was seen driving again
                elif self._rearm in ("board", "shown") and stopped and self._rearms < 5:
                    # Stopped by the host, and saying so, the board arms itself again, unasked (again,
                    # if a host E-STOP caught up with it before it could report driving).
                    self._rearm, self._rearms = "shown", self._rearms + 1
                    arm = native.ARM_MAGIC.to_bytes(2, "little")
                    self._inject += native.encode_frame(native.MsgType.ARM, self._last_host_seq, arm)
            if mode in _LIES:
                return b"".join(native.encode_frame(f.type, f.seq, self._lie(mode, f)) for f in frames)
        if mode == "mute":
            return b""
        if mode == "garble":
            return bytes(b ^ 0x5A for b in data)
        return data

    def _lie(self, mode: str, f: native.Frame) -> bytes:
        """The body the board should have sent, as `mode` tells it."""
        if mode == "channels" and f.type == native.MsgType.INFO:
            info = native.Info.decode(f.body)
            return dataclasses.replace(info, channels=self.channels).encode()
        if f.type != native.MsgType.TELEM:
            return f.body
        t = native.Telemetry.decode(f.body)
        applied = list(t.applied_q)
        if self._frozen is None:
            self._frozen = t.applied_q
        if mode == "freeze":
            applied = list(self._frozen)
        elif mode == "stick":
            applied[self.stick_channel] = self._frozen[self.stick_channel]
        elif mode == "offset":
            applied = [min(0xFFFF, q + round(self.offset_us * 4)) if q else 0 for q in applied]
        a, b, c, d = applied
        return dataclasses.replace(t, applied_q=(a, b, c, d)).encode()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                mode, master = self.mode, self._master
                back = self._return_at is not None and time.monotonic() >= self._return_at
                inject, self._inject = self._inject, b""
            self._to_board += inject
            if back:
                self._open_host_end()
                self._host_dec = native.FrameDecoder()
                with self._lock:
                    self._return_at = None
                    self.returned_at = time.monotonic()
                    self.mode = "pass"
                continue
            if mode in ("kill", "vanish") or master < 0:
                if mode == "vanish":  # the board keeps talking into a cable that is not there
                    self._to_board = b""
                    with contextlib.suppress(BlockingIOError, OSError):
                        os.read(self._board, 4096)
                time.sleep(0.01)
                continue
            readers = [self._board] if mode == "stall" else [master, self._board]
            if mode == "stall":
                readers = []
            writers = [self._board] if self._to_board and mode != "stall" else []
            try:
                readable, writable, _ = select.select(readers, writers, [], 0.01)
            except (OSError, ValueError):
                continue
            now = time.monotonic()
            if master in readable:
                with contextlib.suppress(BlockingIOError, OSError):
                    data = os.read(master, 4096)
                    self._to_board += self._from_host(data, now)
            if self._to_board and self._board in writable:
                with contextlib.suppress(BlockingIOError, OSError):
                    self._to_board = self._to_board[os.write(self._board, self._to_board) :]
            if self._board in readable:
                with contextlib.suppress(BlockingIOError, OSError):
                    data = self._from_board(os.read(self._board, 4096), now)
                    if data:
                        os.write(master, data)


def after_targets(
    relay: FaultRelay, action: Callable[[], None], *, n: int = 10, timeout_s: float = 15.0
) -> threading.Thread:
    """Run `action` on a thread once the host has sent the board through `relay` `n` SET_TARGETS."""

    def run() -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if sum(t == native.MsgType.SET_TARGETS for _, t in relay.host_types()) >= n:
                action()
                return
            time.sleep(0.005)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread
