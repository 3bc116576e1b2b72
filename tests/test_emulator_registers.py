"""The emulator's speed-ups change nothing the firmware sees: register reads and exception returns
in C (registers.c, exception.c) as through Python, the paced board's host bytes at their
wall-clock spacing."""

from __future__ import annotations

import itertools
import statistics
import time

import pytest

pytest.importorskip("unicorn")

from app.boards.emulator import board, cortexm
from app.boards.emulator.elf import load_segments
from app.boards.emulator.stm32c011 import Stm32c011
from app.hardware import native

ARM = native.ARM_MAGIC.to_bytes(2, "little")


Session = tuple[bytes, int, int, list[object], int, int]


def _session(*, python_only: bool, monkeypatch: pytest.MonkeyPatch) -> Session:
    """The firmware armed and driven at 50 Hz for 0.3 s: what it sent, how far it ran, the pins,
    and how many register reads and exception returns reached Python."""
    with monkeypatch.context() as patch:
        if python_only:
            patch.setattr(cortexm, "native_library", lambda source: None)
        reads = 0
        python_read = cortexm.Registers.mmio_read

        def counted(self: cortexm.Registers, uc: object, offset: int, size: int, data: object) -> int:
            nonlocal reads
            reads += 1
            return python_read(self, uc, offset, size, data)  # type: ignore[arg-type]

        patch.setattr(cortexm.Registers, "mmio_read", counted)
        returns = 0
        python_return = cortexm.CortexM0._interrupt_hook

        def counted_return(self: cortexm.CortexM0, uc: object, intno: int, data: object) -> None:
            nonlocal returns
            returns += 1
            python_return(self, uc, intno, data)  # type: ignore[arg-type]

        patch.setattr(cortexm.CortexM0, "_interrupt_hook", counted_return)
        chip = Stm32c011(load_segments(board.build_elf()))
        chip.run(0.05)
        chip.usart1.feed(native.encode_frame(native.MsgType.ARM, 1, ARM))
        out = bytearray()
        for seq in range(2, 17):
            body = native.targets_body((6000 + 40 * seq,) * 4)
            chip.usart1.feed(native.encode_frame(native.MsgType.SET_TARGETS, seq, body))
            chip.run(0.02)
            out += chip.usart1.take_tx()
        seen = (bytes(out), chip.core.instructions, chip.core.exceptions_taken, list(chip.pin_log))
        return *seen, reads, returns


def test_the_c_paths_change_nothing_the_firmware_sees(monkeypatch: pytest.MonkeyPatch) -> None:
    """Register reads (registers.c) and exception returns (exception.c) in C, against the same
    session all in Python: the same bytes, instructions, exceptions and pin changes, in time."""
    if cortexm.native_library(cortexm._REGISTERS_C) is None:
        pytest.skip("no C compiler: only the Python path exists")
    *fast, fast_reads, fast_returns = _session(python_only=False, monkeypatch=monkeypatch)
    *slow, slow_reads, slow_returns = _session(python_only=True, monkeypatch=monkeypatch)
    assert fast == slow
    frames = native.FrameDecoder().feed(fast[0])
    acked = [native.Telemetry.decode(f.body).acked_seq for f in frames if f.type == native.MsgType.TELEM]
    assert acked and acked[-1] >= 15  # the session did what it says: targets acknowledged
    assert fast_reads < slow_reads / 2  # CR1 and ISR, most of the reads, no longer call back
    assert fast_returns < slow_returns / 2  # most returns go back to Thread mode, chaining nothing


def test_a_board_behind_real_time_keeps_the_hosts_spacing() -> None:
    """A paced board that runs at half real time (a starved process) still delivers the host's
    frames as far apart in emulated time as they were written in wall-clock time, not bunched
    at the rate it happens to read them."""
    serial = pytest.importorskip("serial")
    fed: list[float] = []
    written: list[float] = []
    with board.EmulatedBoard(board.build_elf()) as b, serial.Serial(b.path, timeout=0.01) as port:
        with b.lock:
            chip = b.chip
            run, feed = chip.run, chip.usart1.feed

            def slow_run(seconds: float) -> None:
                run(seconds)
                time.sleep(seconds)  # as long again: half real time at best

            def timed_feed(data: bytes) -> None:
                fed.append(chip.core.time_s)
                feed(data)

            chip.run, chip.usart1.feed = slow_run, timed_feed  # type: ignore[method-assign]
        for seq in range(1, 9):  # 0.16 s: the lag stays within the pacing's bound
            body = native.targets_body((6000,) * 4)
            written.append(time.monotonic())
            port.write(native.encode_frame(native.MsgType.SET_TARGETS, seq, body))
            time.sleep(0.02)
        deadline = time.monotonic() + 5.0
        while len(fed) < len(written) and time.monotonic() < deadline:
            time.sleep(0.02)
    assert len(fed) >= len(written)
    ratios = [
        (f1 - f0) / (w1 - w0)
        for (f0, f1), (w0, w1) in zip(itertools.pairwise(fed), itertools.pairwise(written), strict=False)
    ]
    assert 0.8 < statistics.median(ratios) < 1.25  # bunched at the read rate: about 0.5
