"""The emulated board: the firmware's ELF on the emulated STM32C011, behind a pty.

Like `app.boards.simboard.SimBoard`, the board sits on the master end of a pseudo-terminal
(`os.openpty` + `tty.setraw`) and the slave end is a path `serial.Serial` opens like a real
port. A thread moves bytes between the pty and USART1 and runs the chip in chunks of emulated
time, paced so that emulated time keeps up with real time (`pace=1.0`) or runs as fast as the
host allows (`pace=None`). Bytes from the host reach USART1 at the emulated time their wall-clock
arrival maps to, so a board that falls behind for a moment (a busy machine) catches up by running
unpaced, and the firmware still sees the host's frames as far apart as they were sent, never
bunched (a bunch would cost it more work just when it has the least time). A board more than
`_MAX_LAG_S` behind gives up that much: emulated time dilates instead.

Example:
    >>> with EmulatedBoard(build_elf()) as board:
    ...     board.path.startswith("/dev/pts/")
    True
"""

from __future__ import annotations

import bisect
import collections
import contextlib
import dataclasses
import select
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from app.boards.emulator.cortexm import CPI
from app.boards.emulator.elf import load_segments
from app.boards.emulator.stm32c011 import FLASH_KB, PinSample, Stm32c011
from app.boards.pty import PtyBoard
from app.hardware import HardwareError

__all__ = ["CHUNK_S", "DEFAULT_VARIANT", "ELF", "EmulatedBoard", "EmulatorStats", "build_elf", "elf_path"]

FIRMWARE = Path(__file__).resolve().parents[3] / "firmware"
DEFAULT_VARIANT = "f4"
"""The variant `make -C firmware` builds when no CHIP is given (firmware/README: why)."""


def elf_path(variant: str = DEFAULT_VARIANT) -> Path:
    """The image `make -C firmware CHIP=<variant>` builds."""
    if variant not in FLASH_KB:
        raise HardwareError(f"variant is one of {', '.join(FLASH_KB)}, got {variant!r}")
    return FIRMWARE / "build" / variant / "antleg-stm32c011.elf"


ELF = elf_path()
"""The firmware image `make -C firmware` builds (the default variant's)."""

CHUNK_S = 0.002
"""Emulated time run between two looks at the pty."""
BOOT_S = 0.02
"""Emulated time run before the pty opens (at start and after a power cycle): a real board is
up before the host opens its port, and bytes that reach USART1 before the firmware has enabled
it are lost."""
_MAX_LAG_S = 0.1
"""A pacer this far behind real time gives up catching up (emulated time dilates instead): the
most a starved board delays the host's bytes (5 frames at 50 Hz), and what it lets go at once."""
_TX_BACKLOG = 65536
"""Bytes kept for a host that does not read; beyond this they are lost, as from a real UART."""


def build_elf(variant: str = DEFAULT_VARIANT) -> Path:
    """Cross-build the firmware if needed (`make -C firmware CHIP=<variant>`) and return the ELF.

    HardwareError names what is missing; with no cross compiler an ELF built before is used.
    """
    elf = elf_path(variant)
    firmware = FIRMWARE
    if not (firmware / "Makefile").is_file():
        raise HardwareError(f"firmware sources not found at {firmware}")
    make, gcc = shutil.which("make"), shutil.which("arm-none-eabi-gcc")
    if make is None or gcc is None:
        if elf.is_file():
            return elf
        missing = "make" if make is None else "arm-none-eabi-gcc"
        packages = "gcc-arm-none-eabi libnewlib-arm-none-eabi make"
        raise HardwareError(f"cannot build the firmware: no {missing} (apt-get install {packages})")
    result = subprocess.run(
        [make, "-s", "-C", str(firmware), f"CHIP={variant}", str(elf.relative_to(firmware))],
        capture_output=True,
        text=True,
    )
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines() or ["make failed"]
        raise HardwareError(f"firmware build failed: {lines[-1]}")
    return elf


@dataclasses.dataclass(frozen=True)
class EmulatorStats:
    """How the emulation is going."""

    emulated_s: float
    real_s: float
    """Wall-clock time the board thread has been running the chip."""
    instructions: int
    exceptions: int
    resets: dict[str, int]
    """Resets after power-on by cause: watchdog (IWDG), software (AIRCR)."""
    faults: tuple[str, ...]
    rx_overruns: int
    tx_overwritten: int
    """Bytes the firmware wrote over a full TDR (lost on the wire)."""

    @property
    def speed(self) -> float:
        """Emulated seconds per real second (with `pace=1.0` at most about 1)."""
        return self.emulated_s / self.real_s if self.real_s > 0 else 0.0


class EmulatedBoard(PtyBoard):
    """The firmware ELF running on an emulated STM32C011; `start()` returns the path to open.

    Args:
        elf: the firmware image (`make -C firmware` builds firmware/build/f4/antleg-stm32c011.elf).
        pace: emulated seconds per real second to hold to; None runs as fast as it can.
        link: keep a symlink at this path pointing to the current pty (stable across replugs).
        cpi: cycles per instruction of the emulated core (see `cortexm.CPI`).
        variant: "f4" or "f6": the flash the chip has (16 or 32 KB).
    """

    def __init__(
        self,
        elf: str | Path,
        *,
        pace: float | None = 1.0,
        link: str | Path | None = None,
        cpi: float = CPI,
        variant: str = DEFAULT_VARIANT,
    ) -> None:
        if pace is not None and not pace > 0:
            raise HardwareError(f"pace must be > 0 or None, got {pace}")
        self.elf = Path(elf)
        self._segments = load_segments(self.elf)
        self._options = {"cpi": cpi, "variant": variant}
        self.chip = self._boot()
        self.pace = pace
        super().__init__(link, what="emulated board")
        self._stalled = False
        self._held: bytearray | None = None
        self._tx_pending = b""
        self._real_s = 0.0
        self._inbox: collections.deque[tuple[float, bytes]] = collections.deque()
        """(emulated time due, bytes) read from the host, not yet at USART1."""

    # ------------------------------------------------------------------ lifecycle
    _thread_name = "emulated-board"

    def power_cycle(self) -> None:
        """Power off and on: a fresh chip (SRAM lost), the firmware boots again."""
        with self.lock:
            self.chip = self._boot(connected=self.chip.usart1.connected)

    def _reboot(self) -> None:
        self.power_cycle()

    def _boot(self, *, connected: bool = True) -> Stm32c011:
        chip = Stm32c011(self._segments, **self._options)  # type: ignore[arg-type]
        chip.usart1.set_connected(connected)
        chip.run(BOOT_S)
        return chip

    def stall(self, *, fill: bool = False) -> None:
        """Stop reading the pty; with `fill`, also fill the OS buffer so the host's writes find no room."""
        with self.lock:  # the board thread reads only while holding it
            self._stalled = True
            if fill:
                self._pty.fill()
        self._kick()

    def hold(self) -> None:
        """Keep what the host sends from here on back from the chip (`release` lets it go)."""
        with self.lock:
            self._held = bytearray()

    def held(self) -> int:
        """Bytes held back since `hold` (0 when not holding)."""
        with self.lock:
            return len(self._held or b"")

    def release(self) -> int:
        """Let the bytes held since `hold` reach USART1 at once, faster than the firmware can
        drain them (an overrun on demand); returns how many there were."""
        with self.lock:
            held, self._held = self._held, None
            if held:
                self.chip.usart1.burst(bytes(held))
        self._kick()
        return len(held or b"")

    def resume(self) -> None:
        """Read the pty again (any filler is discarded first)."""
        with self.lock:
            self._stalled = False
        self._kick()

    # ------------------------------------------------------------------ what the pins show
    def pins(self) -> PinSample:
        """PA0..PA3 now (high time per 20 ms frame)."""
        with self.lock:
            return self.chip.pins()

    def time_s(self) -> float:
        """The chip's emulated time."""
        with self.lock:
            return self.chip.core.time_s

    def pins_at(self, t_s: float) -> PinSample:
        """PA0..PA3 as they were at emulated time `t_s` (from the log of their changes)."""
        with self.lock:
            log = self.chip.pin_log
            i = bisect.bisect_right([s.t_s for s in log], t_s)
            return log[i - 1] if i else self.chip.pins()

    def pins_q_at(self, t_s: float) -> tuple[int, int, int, int]:
        """`pins_at` in quarter-µs per 20 ms frame (0 = no pulse), the unit TELEM speaks."""
        p = self.pins_at(t_s).pulses_us
        return (round(p[0] * 4), round(p[1] * 4), round(p[2] * 4), round(p[3] * 4))

    def pins_q_log(self) -> list[tuple[int, int, int, int]]:
        """Every change of PA0..PA3 since power-on, in quarter-µs per 20 ms frame."""
        return [
            (round(a * 4), round(b * 4), round(c * 4), round(d * 4))
            for a, b, c, d in (s.pulses_us for s in self.pin_log())
        ]

    def pin_log(self) -> list[PinSample]:
        """Every change of PA0..PA3 since power-on."""
        with self.lock:
            return list(self.chip.pin_log)

    def wait_pins(self, predicate: Callable[[PinSample], bool], timeout: float = 10.0) -> PinSample:
        """Poll until `predicate(pins())` holds; TimeoutError (with the last sample) after `timeout` s."""
        deadline = time.monotonic() + timeout
        while True:
            sample = self.pins()
            if predicate(sample):
                return sample
            if time.monotonic() > deadline:
                raise TimeoutError(f"the pins never reached the condition; last {sample}")
            time.sleep(0.005)

    def stats(self) -> EmulatorStats:
        """Emulated time, speed, instructions, exceptions, resets, faults."""
        with self.lock:
            core = self.chip.core
            return EmulatorStats(
                emulated_s=core.time_s,
                real_s=self._real_s,
                instructions=core.instructions,
                exceptions=core.exceptions_taken,
                resets=dict(self.chip.resets),
                faults=tuple(core.faults),
                rx_overruns=self.chip.usart1.overruns,
                tx_overwritten=self.chip.usart1.tx_overwritten,
            )

    # ------------------------------------------------------------------ pty
    def _plug(self) -> None:
        with self.lock:
            self._pty.plug()
            self._tx_pending = b""
            self._inbox.clear()
            self.chip.usart1.set_connected(True)

    def _unplug(self) -> None:
        with self.lock:
            self._pty.unplug()
            self._stalled = False
            self._tx_pending = b""
            self._inbox.clear()  # bytes on the wire when the cable came out are lost
            self.chip.usart1.set_connected(False)  # RX undriven: what PB7's pull makes of it

    def _write_host(self, data: bytes) -> None:
        if self._pty.master is None:
            return
        pending = (self._tx_pending + data)[-_TX_BACKLOG:]
        self._tx_pending = pending[self._pty.write(pending) :]

    # ------------------------------------------------------------------ the board thread
    def _run(self) -> None:
        real0 = time.monotonic()
        with self.lock:
            emu0 = self.chip.core.time_s
        started = real0
        inbox = self._inbox
        while not self._stopping.is_set():
            with self.lock:
                chip = self.chip
                master = self._pty.master if not self._stalled else None
                if master is not None:
                    data = self._pty.read()
                    if data and self._held is not None:
                        self._held += data
                    elif data:
                        # Due when emulated time reaches the moment they came in (now, mapped
                        # by the pacing); a board ahead of real time takes them at once.
                        due = chip.core.time_s
                        if self.pace is not None:
                            due = max(due, emu0 + (time.monotonic() - real0) * self.pace)
                        inbox.append((due, data))
                while inbox and inbox[0][0] <= chip.core.time_s:
                    chip.usart1.feed(inbox.popleft()[1])
                run_s = CHUNK_S
                if inbox:  # stop where the next bytes are due
                    run_s = min(run_s, max(inbox[0][0] - chip.core.time_s, 0.0))
                chip.run(run_s)
                now_emu = chip.core.time_s
                self._write_host(chip.usart1.take_tx(now_emu))
                if now_emu < emu0:  # a power cycle restarted the clock: what is waiting is due now
                    real0, emu0 = time.monotonic(), now_emu
                    self._shift_inbox(now_emu, float("inf"))
            now = time.monotonic()
            self._real_s = now - started
            if self.pace is None:
                continue
            ahead = (now_emu - emu0) / self.pace - (now - real0)
            if ahead < -_MAX_LAG_S:
                # Too far behind to catch up: give up the lag (emulated time dilates); the bytes
                # waiting came in before now, so under the new reference they are due at once.
                with self.lock:
                    self._shift_inbox(now_emu, -ahead * self.pace)
                real0, emu0 = now, now_emu
            elif ahead > 0:
                fds = [self._wake_r] + ([master] if master is not None else [])
                with contextlib.suppress(OSError, ValueError):
                    self._woken(select.select(fds, [], [], ahead)[0])
            # Behind: no sleep, the next chunk runs at once (catching up).

    def _shift_inbox(self, now_emu: float, by_s: float) -> None:
        """Bring the bytes waiting `by_s` earlier in emulated time, none before `now_emu`."""
        shifted = [(max(due - by_s, now_emu), data) for due, data in self._inbox]
        self._inbox.clear()
        self._inbox.extend(shifted)
