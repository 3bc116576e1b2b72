"""Emulated board benchmark: how fast the firmware's ARM binary runs against real time.

The product firmware (`make -C firmware`) runs unpaced on the emulated STM32C011 with no pty in
the way, in three loads: idle (the firmware's own 50 Hz TELEM), a host streaming SET_TARGETS at
50 Hz (the bridge's default), and a solid 115200-baud byte stream (an RX interrupt every 87 µs,
the worst the wire can do). The figure is emulated seconds per second of this process's CPU time,
so it says what one core gives whatever else the machine runs; 1 or more keeps real time. The
firmware sleeps (WFI) between interrupts and the emulator jumps to the next event, so how many
instructions run per emulated second is a figure too.

Last, the board as a host sees it: the emulated board behind its pty, paced to real time, with
two CPU-bound processes beside it and a host in this process streaming SET_TARGETS at 50 Hz: it
must keep real time (0.95 or more) and its TELEM at 45 Hz or more in wall-clock time. Whether it
can depends on the CPU it gets, so the share of a core its process got and the machine's load
average are reported beside those figures.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import multiprocessing
import os
import random
import statistics
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

import serial

from app.bench import Figure
from app.hardware import native
from app.kinematics import Leg

if TYPE_CHECKING:  # unicorn is optional: the chip's type only, for the hints
    from app.boards.emulator.stm32c011 import Stm32c011

__all__ = ["run"]

ARM = native.ARM_MAGIC.to_bytes(2, "little")


def _chip(*, check_alignment: bool = True) -> Stm32c011:
    # Imported late: these import unicorn, an optional dependency (`run` says when it is missing).
    from app.boards.emulator.board import build_elf
    from app.boards.emulator.elf import load_segments
    from app.boards.emulator.stm32c011 import Stm32c011

    chip = Stm32c011(load_segments(build_elf()), check_alignment=check_alignment)
    chip.run(0.1)  # boot and warm the translation cache
    chip.usart1.feed(native.encode_frame(native.MsgType.ARM, 0, ARM))
    chip.run(0.05)
    return chip


def _speed(seconds: float, traffic: str, *, check_alignment: bool = True) -> tuple[float, float]:
    """(emulated s per CPU s, instructions run per emulated s) under a load."""
    chip = _chip(check_alignment=check_alignment)
    rng = random.Random(7)
    frame = 1
    t_emu, i0 = chip.core.time_s, chip.core.instructions
    t0 = time.process_time()
    while chip.core.time_s - t_emu < seconds:
        if traffic == "targets":
            body = native.targets_body((6000 + frame % 400,) * 4)
            chip.usart1.feed(native.encode_frame(native.MsgType.SET_TARGETS, frame, body))
            frame += 1
        elif traffic == "bytes" and len(chip.usart1.rx_queue) < 64:
            chip.usart1.feed(bytes(rng.randrange(256) for _ in range(256)))
        chip.run(0.02)
        chip.usart1.take_tx()
    cpu = time.process_time() - t0
    emulated = chip.core.time_s - t_emu
    return emulated / cpu, (chip.core.instructions - i0) / emulated


def _spin(stop: float) -> None:
    """Busy work until `stop` (time.time()), free to run on any core (the bench pins itself)."""
    os.sched_setaffinity(0, range(os.cpu_count() or 1))
    x = 0
    while time.time() < stop:
        x += 1


@contextlib.contextmanager
def _busy(n: int, seconds: float) -> Iterator[None]:
    """`n` processes spinning, for `seconds` (or until the block ends)."""
    stop = time.time() + seconds
    procs = [multiprocessing.get_context("spawn").Process(target=_spin, args=(stop,)) for _ in range(n)]
    for p in procs:
        p.start()
    try:
        yield
    finally:
        for p in procs:
            p.terminate()
            p.join(timeout=5)


@contextlib.contextmanager
def _any_core() -> Iterator[None]:
    """Free to run on every core for the block (the bench pins itself to one): the paced board
    is measured as it runs in a process of its own, where the scheduler puts it."""
    try:
        pinned = os.sched_getaffinity(0)
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (AttributeError, OSError):
        pinned = None
    try:
        yield
    finally:
        if pinned is not None:
            os.sched_setaffinity(0, pinned)


@dataclasses.dataclass(frozen=True)
class _Paced:
    """The paced board under load, as its host saw it."""

    realtime: float
    """Emulated s per wall-clock s (1 keeps real time)."""
    telem_hz: float
    """TELEM frames per wall-clock s (the firmware's 50 Hz and one after each SET_TARGETS)."""
    max_gap_ms: float
    """The longest wall-clock gap between two TELEM frames."""
    lag_frames: float
    """SET_TARGETS sent but not yet acknowledged in TELEM, the median over the run."""
    cpu_share: float
    """CPU s per wall-clock s this process (the board's thread and its host) got."""
    load: float
    """The machine's one-minute load average at the end (the two busy processes included)."""


def _paced_loaded(seconds: float) -> _Paced:
    """The emulated board paced to real time beside two CPU-bound processes, its host (this
    process, as the bridge is) streaming SET_TARGETS at 50 Hz and reading TELEM."""
    from app.boards.emulator.board import EmulatedBoard, build_elf  # late: unicorn is optional

    with _any_core(), EmulatedBoard(build_elf()) as board, serial.Serial(board.path, timeout=0.005) as port:
        decoder = native.FrameDecoder()
        port.write(native.encode_frame(native.MsgType.ARM, 1, ARM))
        with _busy(2, seconds + 2.0):
            time.sleep(0.5)  # let the spinners start
            port.reset_input_buffer()
            emu0, t0, cpu0 = board.time_s(), time.monotonic(), time.process_time()
            seq, next_send, acked = 1, t0, 0
            telem_at: list[float] = []
            lags: list[int] = []
            while (now := time.monotonic()) - t0 < seconds:
                if now >= next_send:
                    seq += 1
                    body = native.targets_body((6000 + seq % 400,) * 4)
                    port.write(native.encode_frame(native.MsgType.SET_TARGETS, seq, body))
                    next_send += 0.02
                for f in decoder.feed(port.read(4096)):
                    if f.type == native.MsgType.TELEM:
                        telem_at.append(time.monotonic())
                        acked = native.Telemetry.decode(f.body).acked_seq
                        lags.append(seq - acked)
            wall = time.monotonic() - t0
            emulated = board.time_s() - emu0
            cpu = time.process_time() - cpu0
            load = os.getloadavg()[0]
    gaps = [b - a for a, b in itertools.pairwise(telem_at)] or [wall]
    return _Paced(
        realtime=emulated / wall,
        telem_hz=len(telem_at) / wall,
        max_gap_ms=1e3 * max(gaps),
        lag_frames=float(statistics.median(lags)) if lags else float("inf"),
        cpu_share=cpu / wall,
        load=load,
    )


def run(leg: Leg, *, quick: bool) -> list[Figure]:
    """Emulated speed under three loads and the paced board under load (~15 s quick, ~40 s full)."""
    try:
        import unicorn  # noqa: F401  (late: the probe of an optional dependency)
    except ImportError:
        label = "unicorn is not installed (pip install -e '.[emulate]'): not run"
        return [Figure("emu_missing", label, 0.0, "")]
    seconds = 2.0 if quick else 8.0
    idle, idle_ips = _speed(seconds, "idle")
    targets, _ = _speed(seconds, "targets")
    stream, _ = _speed(seconds / 2, "bytes")
    unchecked, _ = _speed(seconds, "targets", check_alignment=False)
    paced = _paced_loaded(3.0 if quick else 10.0)
    return [
        Figure(
            "emu_idle_speed",
            "emulated s per CPU s (one core), firmware idle (its 50 Hz TELEM)",
            idle,
            "x",
            ">= 8",
            idle >= 8.0,
        ),
        Figure(
            "emu_targets_speed",
            "emulated s per CPU s (one core), SET_TARGETS at 50 Hz",
            targets,
            "x",
            ">= 4",
            targets >= 4.0,
        ),
        Figure("emu_stream_speed", "emulated s per CPU s, 115200-baud byte stream", stream, "x"),
        Figure(
            "emu_targets_speed_no_alignment_check",
            "the same at 50 Hz SET_TARGETS without the unaligned-access check (what the check costs)",
            unchecked,
            "x",
        ),
        Figure(
            "emu_idle_minstr_per_emulated_s",
            "instructions counted per emulated s, idle (a busy core at 48 MHz: 32 M)",
            idle_ips / 1e6,
            "M",
        ),
        Figure(
            "emu_paced_realtime_loaded",
            "paced board, two busy processes, 50 Hz host: emulated s per wall-clock s",
            paced.realtime,
            "x",
            ">= 0.95",
            paced.realtime >= 0.95,
        ),
        Figure(
            "emu_telem_hz_loaded",
            "paced board under that load: TELEM per wall-clock s (50 Hz and one per SET_TARGETS)",
            paced.telem_hz,
            "Hz",
            ">= 45",
            paced.telem_hz >= 45.0,
        ),
        Figure(
            "emu_telem_max_gap_ms_loaded",
            "paced board under that load: the longest wall-clock gap between two TELEM",
            paced.max_gap_ms,
            "ms",
        ),
        Figure(
            "emu_ack_lag_frames_loaded",
            "paced board under that load: SET_TARGETS not yet acknowledged in TELEM (median)",
            paced.lag_frames,
            "frames",
        ),
        Figure(
            "emu_paced_cpu_share_loaded",
            "paced board under that load: CPU s per wall-clock s its process got (board and host)",
            paced.cpu_share,
            "core",
        ),
        Figure(
            "emu_paced_load_average",
            "paced board under that load: the machine's load average (the two busy processes in it)",
            paced.load,
            "",
        ),
    ]
