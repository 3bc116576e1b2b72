"""The link: an open port that never blocks, and the handshake that proves a board is there.

- `Wire` is what the sender needs of a port. `Link` is a port of its own; a
  `SharedPort` endpoint (app.hardware.sharedport) is one leg's share of a big board's port.
- `Link` wraps a `serial.Serial` (a device, a pty or an allowed URL, see `ports.check_port`):
  reads and writes take what the OS has or has room for now, and never wait.
- `Handshake` asks the board the protocol's own question (native GET_INFO, then a TELEM;
  Maestro Get Errors, a 2-byte reply; SSC-32 `VER`, a line of text) and judges the answer. No
  valid answer means no ARM, and `reason` names the likely cause in one line: no board, the
  wrong protocol or the wrong baud rate.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import select
import time
from typing import TYPE_CHECKING, Protocol

import serial

from app.hardware import HardwareError, maestro, native
from app.hardware.drivers import Driver, Outgoing, Reply
from app.hardware.ports import open_port

if TYPE_CHECKING:
    from app.hardware.clock import Batch

__all__ = ["HANDSHAKE_S", "Handshake", "HandshakeResult", "Link", "LinkLost", "Wire"]

HANDSHAKE_S = 1.0
"""How long a board may take to answer the handshake."""
_QUIET_S = 0.1
"""After a Maestro's or SSC-32's answer, this long with nothing more: a streaming board is not one."""
_OTHER = {"native": "maestro or ssc32", "maestro": "native or ssc32", "ssc32": "native or maestro"}


class LinkLost(HardwareError):
    """The port failed under us (unplugged, board end closed): the bridge reconnects."""


class Wire(Protocol):
    """What the sender needs of a port: non-blocking bytes both ways; `LinkLost` when it fails."""

    port: str
    baud: int
    fd: int | None
    """What to select on for incoming bytes (None: poll)."""

    def write_some(self, data: bytes) -> int: ...

    def read_some(self) -> bytes: ...

    def out_waiting(self) -> int: ...

    def write_all(self, data: bytes, *, within_s: float) -> bool: ...

    def discard_input(self) -> None: ...

    def buffered(self) -> bool:
        """Bytes are waiting to be read that `fd` will not announce."""
        ...

    def batch(self) -> Batch | None:
        """The shared port that gathers a tick's writes (None: this port is the leg's own)."""
        ...

    def close(self) -> None: ...


class Link:
    """An open port: non-blocking reads and writes (pyserial's own write spins while full).

    Reads and writes raise `LinkLost` for any OS or serial error, so the bridge can tell a lost
    link (reconnect) from a bug (FAULT).
    """

    def __init__(self, port: str, *, baud: int) -> None:
        self.port = port
        self.baud = baud
        self.ser = open_port(port, baud=baud)
        try:
            fd = self.ser.fileno()
        except (AttributeError, NotImplementedError, OSError, ValueError, serial.SerialException):
            fd = None
        self.fd: int | None = fd if isinstance(fd, int) and fd >= 0 else None
        """The file descriptor to select on; None for URL handlers without one (loop://)."""

    def write_some(self, data: bytes) -> int:
        """Write what the OS takes now; returns how many bytes."""
        if not data:
            return 0
        try:
            if self.fd is None:
                try:
                    return int(self.ser.write(data) or 0)
                except serial.SerialTimeoutException:
                    return 0
            try:
                return os.write(self.fd, data)
            except BlockingIOError:
                return 0
        except (OSError, serial.SerialException) as exc:
            raise LinkLost(_one_line(exc)) from exc

    def read_some(self) -> bytes:
        """What has arrived (maybe nothing)."""
        try:
            if self.fd is None:
                return bytes(self.ser.read(4096))
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                return b""
        except (OSError, serial.SerialException) as exc:
            raise LinkLost(_one_line(exc)) from exc
        if not data:
            # select said readable and there is nothing: the other end has gone.
            raise LinkLost("the board's end of the link closed")
        return data

    def out_waiting(self) -> int:
        """Bytes the OS still holds for the wire (0 where the driver cannot tell, as on a pty)."""
        try:
            return int(self.ser.out_waiting)
        except (AttributeError, NotImplementedError, OSError, ValueError, serial.SerialException):
            return 0

    def write_all(self, data: bytes, *, within_s: float) -> bool:
        """Write all of `data`, waiting up to `within_s` for room; True when it all went out.

        The emergency path: it shares no code with `write_some`, so a failure there cannot
        also stop the outputs-off frame.
        """
        deadline = time.monotonic() + within_s
        try:
            while data:
                if self.fd is None:
                    data = data[int(self.ser.write(data) or 0) :]
                else:
                    with contextlib.suppress(BlockingIOError):
                        data = data[os.write(self.fd, data) :]
                if not data or time.monotonic() > deadline:
                    break
                if self.fd is not None:
                    select.select([], [self.fd], [], 0.01)
        except Exception:
            return False
        return not data

    def discard_input(self) -> None:
        """Drop what arrived before the handshake (a previous session's replies)."""
        with contextlib.suppress(AttributeError, NotImplementedError, OSError, serial.SerialException):
            self.ser.reset_input_buffer()

    def buffered(self) -> bool:
        """Never: the descriptor announces every byte."""
        return False

    def batch(self) -> None:
        """A port of its own: each frame goes out as it is written."""
        return None

    def close(self) -> None:
        """Close the port (never raises)."""
        with contextlib.suppress(Exception):
            self.ser.close()


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


@dataclasses.dataclass(frozen=True)
class HandshakeResult:
    """The verdict: `ok`, or `reason` in one line; what the board said about itself."""

    ok: bool
    reason: str | None = None
    firmware: str | None = None
    board_errors: int | None = None


class Handshake:
    """The board's answer to the protocol's question, judged; see the module docstring.

    The bridge writes `start()`'s frames, feeds every reply and raw byte count, and calls
    `verdict(now)` until it returns a result.
    """

    def __init__(self, driver: Driver, *, port: str, baud: int, timeout_s: float = HANDSHAKE_S) -> None:
        self._driver = driver
        self._port = port
        self._baud = baud
        self._timeout_s = timeout_s
        self._started: float | None = None
        self._bytes = 0
        self._answered_at: float | None = None
        self._bytes_at_answer = 0
        self._firmware: str | None = None
        self._errors: int | None = None
        self._telem = False
        self._failure: str | None = None
        self.extra: list[Outgoing] = []
        """Frames to send once the first answer is in (native: a PING for a TELEM)."""

    @property
    def started(self) -> bool:
        """The query has been written."""
        return self._started is not None

    def start(self, now: float) -> Outgoing:
        """The query to write."""
        self._started = now
        return self._driver.probe()

    def on_bytes(self, n: int) -> None:
        """Count raw bytes read (a board that streams unasked is not a Maestro or an SSC-32)."""
        self._bytes += n

    def on_reply(self, reply: Reply, now: float) -> None:
        """Judge one decoded reply."""
        name = self._driver.name
        if name == "native":
            if reply.info is not None:
                if reply.info.protocol != native.PROTOCOL_VERSION:
                    version = reply.info.protocol
                    self._failure = f"{self._port}: the board speaks native protocol {version}, this app 1"
                elif reply.info.channels != native.PROTOCOL_CHANNELS:
                    # Fewer cannot carry the leg's four servos; more would be outputs that protocol 1
                    # can neither set, limit nor report, so nothing could vouch for them.
                    self._failure = (
                        f"{self._port}: the board reports {reply.info.channels} channels; native protocol 1 "
                        f"drives exactly {native.PROTOCOL_CHANNELS} (one leg's servos), so it cannot carry "
                        "this leg"
                    )
                self._firmware = reply.info.firmware
                if self._answered_at is None:
                    self._answered_at = now
                    self.extra.append(self._driver.ping())
            if reply.telemetry is not None:
                self._telem = True
        elif name == "maestro" and reply.error_bits is not None and self._answered_at is None:
            self._answered_at, self._bytes_at_answer = now, self._bytes
            self._errors = reply.error_bits
            if reply.error_bits >> len(maestro.ERROR_BITS):
                self._failure = self._not_this(f"Get Errors answered {reply.error_bits:#06x}")
        elif name == "ssc32" and reply.text is not None and self._answered_at is None:
            self._answered_at, self._bytes_at_answer = now, self._bytes
            text = reply.text.strip()
            if not text or not text.isprintable() or not text.isascii():
                self._failure = self._not_this(f"VER answered {reply.text[:16]!r}")
            self._firmware = text

    def verdict(self, now: float) -> HandshakeResult | None:
        """The result, or None while still waiting."""
        if self._failure is not None:
            return HandshakeResult(False, self._failure)
        name = self._driver.name
        assert self._started is not None
        waited = now - self._started
        if name == "native":
            if self._firmware is not None and self._telem:
                return HandshakeResult(True, firmware=self._firmware)
        elif self._answered_at is not None:
            expected = 2 if name == "maestro" else len(self._firmware or "") + 1
            if self._bytes > expected + 1:  # (+1: an SSC-32 may end its line with CR LF)
                return HandshakeResult(False, self._not_this(f"{self._bytes} bytes came unasked"))
            if now - self._answered_at >= _QUIET_S:
                return HandshakeResult(True, firmware=self._firmware, board_errors=self._errors)
            return None
        if waited < self._timeout_s:
            return None
        question = {"native": "GET_INFO", "maestro": "Get Errors (0xA1)", "ssc32": "VER"}[name]
        if self._bytes == 0:
            return HandshakeResult(
                False,
                f"no answer on {self._port} to {name} {question} within {self._timeout_s:g} s: no board "
                f"there (or it is off), the wrong baud rate ({self._baud}), or the board speaks "
                f"another protocol (--protocol {_OTHER[name]})",
            )
        return HandshakeResult(False, self._not_this(f"{self._bytes} bytes came, none a valid answer"))

    def _not_this(self, what: str) -> str:
        name = self._driver.name
        return (
            f"the board on {self._port} does not answer in the {name} protocol ({what}): the wrong "
            f"protocol (try --protocol {_OTHER[name]}) or the wrong baud rate ({self._baud})"
        )
