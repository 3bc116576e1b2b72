"""Serial ports: list them with descriptions and open one by path or pyserial URL.

`serial.tools.list_ports.comports()` lists real ports only; a pty (such as `antleg simboard`'s)
or a URL like `socket://host:4000`, `rfc2217://host:port` or `loop://` can always be typed.
"""

from __future__ import annotations

import errno
import os

import serial
import serial.tools.list_ports

from app.hardware import HardwareError

__all__ = ["TYPED_PORT_HINT", "list_ports", "open_port"]

TYPED_PORT_HINT = (
    "ptys (e.g. antleg simboard) are not listed: type the path, or a pyserial URL such as "
    "socket://host:port or rfc2217://host:port"
)


def list_ports() -> list[tuple[str, str]]:
    """The serial ports the system knows, as `(device, description)`, sorted by device."""
    ports = serial.tools.list_ports.comports()
    return sorted((p.device, p.description or "") for p in ports)


def open_port(port: str, *, baud: int = 115200) -> serial.Serial:
    """Open `port` (a device path or pyserial URL) for non-blocking reads, exclusively.

    Raises:
        HardwareError: one line saying which port and why (missing, busy, no permission, ...).
    """
    if not port or not port.strip():
        raise HardwareError("no serial port given")
    try:
        # Reads never wait. Writes to a device are made with os.write by the bridge (pyserial's
        # non-blocking write spins while the buffer is full); URL handlers get a short timeout.
        ser = serial.serial_for_url(port, baudrate=baud, timeout=0, write_timeout=0.05, exclusive=True)
    except serial.SerialException as exc:
        raise HardwareError(f"cannot open serial port {port}: {_reason(exc)}") from None
    except (ValueError, OSError) as exc:
        raise HardwareError(f"cannot open serial port {port}: {exc}") from None
    return ser


def _reason(exc: serial.SerialException) -> str:
    code = exc.errno if isinstance(exc.errno, int) else None
    if code in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EBUSY):
        return "the port is busy (another program has it open)"
    if code == errno.EACCES:
        return "permission denied (on Linux, join the `dialout` group)"
    if code is not None:
        return os.strerror(code)
    return str(exc)
