"""Hardware bridge benchmark over a pty paced like a 115200-baud UART.

Measures the bridge's sustained frame rate, its command-to-board latency (median and p99) and
what `command()` costs the caller, against two baselines from the same run: the theoretical
wire time of one frame, and the synchronous approach (write a frame, wait for its TELEM).

The stall figure: the board stops reading for 0.8 s while the leg keeps moving (a new target
every tick: past the board's 250 ms hold, short of the bridge's 1 s silence limit, after which
it E-STOPs the board instead); when it resumes, how many old targets reach it before the newest, and how long
the newest takes, in frame periods. The baseline writes every tick's frame regardless, as the
bridge did before its flow window: the OS buffer keeps them all.
"""

from __future__ import annotations

import contextlib
import random
import statistics
import time

import numpy as np
import serial

from app.bench import Figure
from app.boards.simboard import SimBoard
from app.hardware import native
from app.hardware.bridge import Bridge
from app.hardware.drivers import NativeDriver
from app.hardware.sender import WINDOW
from app.kinematics import Leg

__all__ = ["run"]

BAUD = 115200
RATE_HZ = 200.0


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def _bridge_phase(leg: Leg, seconds: float) -> tuple[float, list[float], list[float]]:
    """Frames/s the board received, command→board latencies (s), command() call times (s)."""
    board = SimBoard("native", baud=BAUD, channels=[c.controller_channel for c in leg.spec.channel.all()])
    path = board.start()
    bridge = Bridge(leg, rate_hz=RATE_HZ, slew_us_per_s=0.0)
    try:
        bridge.connect(path)
        deadline = time.monotonic() + 10.0
        while bridge.status().rtt_ms is None and time.monotonic() < deadline:
            time.sleep(0.005)
        bridge.arm()
        board.wait_for(lambda s: s.state == "ACTIVE", 10.0)
        lo, hi = int(bridge.limits.min_q[0]), int(bridge.limits.max_q[0])
        home = leg.pulses_us(np.zeros(4))
        rng = random.Random(1)
        sent: dict[int, float] = {}
        calls: list[float] = []
        start_frames = board.snapshot().frames.get("SET_TARGETS", 0)
        t_start = time.monotonic()
        k = 0
        while time.monotonic() - t_start < seconds:
            # A distinct channel-1 pulse per command identifies it on the board.
            q = lo + 1 + (k % (hi - lo - 1))
            pulses = home.copy()
            pulses[0] = q / 4.0
            t0 = time.perf_counter()
            bridge.command_pulses_us(pulses)
            t1 = time.perf_counter()
            calls.append(t1 - t0)
            sent[q] = time.monotonic()
            k += 1
            # Commands slower than the tick, jittered, so that each one reaches the board.
            time.sleep(rng.uniform(1.2, 2.5) / RATE_HZ)
        elapsed = time.monotonic() - t_start
        frames = board.snapshot().frames.get("SET_TARGETS", 0) - start_frames
        time.sleep(5.0 / RATE_HZ)
        first_seen: dict[int, float] = {}
        for t, raw in list(board.target_log):
            first_seen.setdefault(raw[0], t)
        latencies = [first_seen[q] - t for q, t in sent.items() if q in first_seen and first_seen[q] >= t]
        return frames / elapsed, latencies, calls
    finally:
        bridge.close()
        board.stop()


def _sync_phase(leg: Leg, seconds: float) -> tuple[float, list[float]]:
    """The baseline: write SET_TARGETS and block until its TELEM; frames/s and per-call times."""
    board = SimBoard("native", baud=BAUD)
    path = board.start()
    probe = Bridge(leg)  # only for the calibrated limits the real bridge would send
    driver = NativeDriver(probe.limits, rate_hz=RATE_HZ)
    probe.close()
    decoder = native.FrameDecoder()
    try:
        with serial.Serial(path, timeout=1.0) as port:
            port.write(b"".join(o.data for o in driver.hello()) + driver.arm().data)
            board.wait_for(lambda s: s.state == "ACTIVE", 10.0)
            port.reset_input_buffer()
            home = driver.limits.home_q
            calls: list[float] = []
            t_start = time.monotonic()
            while time.monotonic() - t_start < seconds:
                t0 = time.perf_counter()
                out = driver.targets(home)
                port.write(out.data)
                done = False
                while not done:
                    chunk = port.read(max(1, port.in_waiting))
                    if not chunk:
                        raise TimeoutError("the simulated board did not answer")
                    for frame in decoder.feed(chunk):
                        if frame.type == native.MsgType.TELEM and frame.seq is not None:
                            done = done or native.Telemetry.decode(frame.body).acked_seq == out.token
                calls.append(time.perf_counter() - t0)
            elapsed = time.monotonic() - t_start
        return len(calls) / elapsed, calls
    finally:
        board.stop()


STALL_RATE_HZ = 50.0


def _sweep(command, seconds: float) -> int:
    """A new channel-1 target every tick for `seconds`; returns the last, in quarter-µs."""
    end = time.monotonic() + seconds
    q = 4800
    while time.monotonic() < end:
        q = 4800 + (q - 4799) % 2400
        command([q / 4.0, 1500.0, 1500.0, 1500.0])
        time.sleep(1.0 / STALL_RATE_HZ)
    return q


def _stale_after(board: SimBoard, resumed: float, newest: int) -> tuple[int, float]:
    """Old targets the board received after `resumed`, and when the newest came (s after)."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        log = [(t, raw) for t, raw in list(board.target_log) if t >= resumed]
        first = next((i for i, (_, raw) in enumerate(log) if raw[0] == newest), None)
        if first is not None:
            return first, log[first][0] - resumed
        time.sleep(0.005)
    return len(board.target_log), float("nan")


def _stall_phase(leg: Leg, stall_s: float) -> tuple[int, float]:
    """The bridge: stale targets after a stall, and the newest's delay (s)."""
    board = SimBoard("native", baud=BAUD)
    path = board.start()
    bridge = Bridge(leg, rate_hz=STALL_RATE_HZ, slew_us_per_s=0.0)
    try:
        bridge.connect(path)
        bridge.command_pulses_us([1500.0] * 4)
        bridge.arm()
        board.wait_for(lambda s: s.state == "ACTIVE" and s.applied_us[0] == 1500.0, 10.0)
        board.stall()
        newest = _sweep(bridge.command_pulses_us, stall_s)
        resumed = time.monotonic()
        board.resume()
        return _stale_after(board, resumed, newest)
    finally:
        bridge.close()
        board.stop()


def _stall_baseline(leg: Leg, stall_s: float) -> int:
    """Writing every tick's frame regardless of the board: the stale targets after the stall."""
    board = SimBoard("native", baud=BAUD)
    path = board.start()
    probe = Bridge(leg)
    driver = NativeDriver(probe.limits, rate_hz=STALL_RATE_HZ)
    probe.close()
    try:
        with serial.Serial(path, timeout=0, write_timeout=0) as port:
            port.write(b"".join(o.data for o in driver.hello()) + driver.arm().data)
            board.wait_for(lambda s: s.state == "ACTIVE", 10.0)
            board.stall()

            def write(pulses_us: list[float]) -> None:
                q = tuple(round(p * 4) for p in pulses_us)
                # (A full OS buffer loses this one; the rest wait.)
                with contextlib.suppress(serial.SerialTimeoutException):
                    port.write(driver.targets(q).data)  # type: ignore[arg-type]

            newest = _sweep(write, stall_s)
            resumed = time.monotonic()
            board.resume()
            return _stale_after(board, resumed, newest)[0]
    finally:
        board.stop()


def run(leg: Leg, *, quick: bool) -> list[Figure]:
    """Bridge figures against the synchronous baseline and the wire time (~3 s quick, ~14 s full)."""
    bridge_s, sync_s = (2.0, 0.8) if quick else (10.0, 3.0)
    stall_s = 0.8  # (longer, and the bridge stops the silent board: no newest target to time)
    frames_per_s, latencies, calls = _bridge_phase(leg, bridge_s)
    sync_fps, sync_calls = _sync_phase(leg, sync_s)
    stale, newest_s = _stall_phase(leg, stall_s)
    stale_baseline = _stall_baseline(leg, stall_s)
    newest_periods = newest_s * STALL_RATE_HZ

    frame_bytes = len(native.encode_frame(native.MsgType.SET_TARGETS, 0xFFFF, bytes(8)))
    wire_ms = frame_bytes * 10.0 / BAUD * 1e3
    median_ms = statistics.median(latencies) * 1e3 if latencies else float("nan")
    p99_ms = _percentile(latencies, 99) * 1e3
    period_ms = 1e3 / RATE_HZ
    call_us = statistics.median(calls) * 1e6
    sync_call_us = statistics.median(sync_calls) * 1e6
    one_tick, two_ticks = period_ms + wire_ms, 2 * period_ms + wire_ms
    speedup = sync_call_us / call_us
    return [
        Figure(
            "hw_frames_per_s",
            f"bridge frames/s reaching the board (set {RATE_HZ:g} Hz, 115200 baud)",
            frames_per_s,
            "1/s",
            f">= {0.95 * RATE_HZ:g}",
            frames_per_s >= 0.95 * RATE_HZ,
        ),
        Figure(
            "hw_wire_frames_per_s",
            f"wire limit: {frame_bytes}-byte frame at 115200 baud",
            1e3 / wire_ms,
            "1/s",
        ),
        Figure("hw_sync_frames_per_s", "baseline: synchronous write + wait for TELEM", sync_fps, "1/s"),
        Figure(
            "hw_latency_median_ms",
            "command → board latency, median",
            median_ms,
            "ms",
            f"<= {one_tick:.1f} (one tick + wire)",
            median_ms <= one_tick,
        ),
        Figure(
            "hw_latency_p99_ms",
            "command → board latency, p99",
            p99_ms,
            "ms",
            f"<= {two_ticks:.1f} (two ticks + wire)",
            p99_ms <= two_ticks,
        ),
        Figure("hw_latency_over_wire", "median latency / wire time of one frame", median_ms / wire_ms, "x"),
        Figure(
            "hw_command_call_us",
            "caller cost of bridge.command_pulses_us(), median (board simulated in-process)",
            call_us,
            "µs",
            "<= 100",
            call_us <= 100,
        ),
        Figure(
            "hw_sync_call_us", "baseline: caller blocked per synchronous frame, median", sync_call_us, "µs"
        ),
        Figure("hw_caller_speedup", "synchronous / bridge caller cost", speedup, "x", ">= 10", speedup >= 10),
        Figure(
            "hw_stall_stale_targets",
            f"old targets reaching a board after it stalled {stall_s:g} s (new target every tick)",
            stale,
            "frames",
            f"<= {WINDOW}",
            stale <= WINDOW,
        ),
        Figure(
            "hw_stall_newest_periods",
            f"newest target after the stall, in {STALL_RATE_HZ:g} Hz frame periods",
            newest_periods,
            "periods",
            "<= 2",
            newest_periods <= 2,
        ),
        Figure(
            "hw_stall_stale_baseline",
            "baseline: old targets when every tick's frame is written regardless",
            stale_baseline,
            "frames",
        ),
    ]
