"""Hardware bridge benchmark over a pty paced like a 115200-baud UART.

Measures the bridge's sustained frame rate, its command-to-board latency (median and p99) and
what `command()` costs the caller, against two baselines from the same run: the theoretical
wire time of one frame, and the synchronous approach (write a frame, wait for its TELEM).
"""

from __future__ import annotations

import random
import statistics
import time

import numpy as np
import serial

from app.bench import Figure
from app.hardware import native
from app.hardware.bridge import Bridge
from app.hardware.drivers import NativeDriver
from app.hardware.simboard import SimBoard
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


def run(leg: Leg, *, quick: bool) -> list[Figure]:
    """Bridge figures against the synchronous baseline and the wire time (~3 s quick, ~14 s full)."""
    bridge_s, sync_s = (2.0, 0.8) if quick else (10.0, 3.0)
    frames_per_s, latencies, calls = _bridge_phase(leg, bridge_s)
    sync_fps, sync_calls = _sync_phase(leg, sync_s)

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
    ]
