"""Live stream benchmark: what `--foxglove` costs a run, against the same run logged without it.

A run's messages go through the recorder (producers only append to its queue; the writer thread
encodes each message once), then to the file and to the live stream, whose loop thread frames
and sends them. So the live stream adds nothing to the bridge's or the walker's path itself, and
its work is the writer's hand-off plus the loop thread's sending. Measured at the run's pace
(50 Hz), each phase once with a log only and once with a log and the live stream, one client
(another process, so its own work is not counted) reading every channel:

- CPU time per tick the live stream adds, for one leg on its board (a tick, its joints and
  frames, the command, the frame, one TELEM) and for a walking hexapod on six boards: the
  larger of the process's (live phase minus log-only phase) and the stream's loop thread's own
  (a per-thread clock); as a share of a 50 Hz tick (target ≤ 2 %).
- The producer calls per tick (what the bridge's and walker's threads do) with no client, with
  a reading client and with a client that never reads: the same, because no producer waits on
  a client; the stalled client's messages are dropped and counted.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from app.bench import Figure
from app.flightlog.live import LiveServer
from app.flightlog.recorder import BoardLog, Recorder
from app.flightlog.robot import RobotInfo
from app.hardware.drivers import Reply
from app.hardware.native import Telemetry
from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot
from app.kinematics import Leg

__all__ = ["run"]

RATE_HZ = 50.0
TARGET_SHARE = 2.0

_CLIENT = r"""
import asyncio, json, socket, struct, sys, time
import websockets.asyncio.client as ws_client
url, mode = sys.argv[1], sys.argv[2]
if mode == "read":
    async def main():
        async with ws_client.connect(url, subprotocols=["foxglove.websocket.v1"], max_size=None) as ws:
            print("ready", flush=True)
            async for raw in ws:
                if isinstance(raw, str):
                    for c in json.loads(raw).get("channels", []):
                        sub = {"op": "subscribe", "subscriptions": [{"id": c["id"], "channelId": c["id"]}]}
                        await ws.send(json.dumps(sub))
    asyncio.run(main())
else:  # a client that subscribes to every channel, then never reads
    host, port = url.split("//")[1].split(":")
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, int(port)))
    sock.sendall(("GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                  "Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n").encode())
    got = b""
    while b"\r\n\r\n" not in got:
        got += sock.recv(1)
    for channel in range(1, 64):
        sub = {"op": "subscribe", "subscriptions": [{"id": channel, "channelId": channel}]}
        text = json.dumps(sub).encode()
        sock.sendall(bytes([0x81, 0x80 | len(text)]) + b"\0\0\0\0" + text)
    print("ready", flush=True)
    time.sleep(3600)
"""


class _Workload:
    """One tick of a run as its producers make it: the ticker's call and each board's."""

    def __init__(self, robot: RobotInfo, recorder: Recorder) -> None:
        self.legs = len(robot.legs)
        self.recorder = recorder
        self.boards: list[BoardLog] = [recorder.board(name) for name in robot.leg_names]
        self.q = [[0.1, -0.1, 0.05, -0.05]] * self.legs
        self.target = [1500.0, 1510.0, 1490.0, 1500.0]
        self.frame = (6000, 6040, 5960, 6000)
        self.replies = [Reply(1, telemetry=Telemetry(1, self.frame, 1, 0, 0, 0), seq=1)]

    def tick(self, k: int) -> None:
        self.recorder.tick(t_s=k / RATE_HZ, inputs_rad=self.q)
        for board in self.boards:
            board.on_command(self.q[0], self.target)
            board.on_pulses(k, self.frame)
            board.on_replies(self.replies)


def _client(url: str, mode: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", _CLIENT, url, mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    proc.stdout.readline()  # "ready"
    return proc


def _phase(
    robot: RobotInfo, folder: Path, seconds: float, client: str | None
) -> tuple[float, float, list[float], int]:
    """One paced run: process CPU s per tick, the loop thread's CPU s per tick, producer call
    times (s) per tick, messages dropped for slow clients. `client`: None (log only), `none`
    (the live stream with no client), `read` or `stall`."""
    live = None if client is None else LiveServer(host="127.0.0.1", port=0, admit=None)
    recorder = Recorder(folder / "bench.mcap", robot, command="bench", sinks=() if live is None else (live,))
    work = _Workload(robot, recorder)
    work.tick(0)  # every channel exists before a client subscribes
    proc = None
    try:
        if live is not None and client in ("read", "stall"):
            time.sleep(0.1)
            proc = _client(live.address, client)
            time.sleep(0.2)
        loop_clock = _thread_clock("antleg-foxglove")
        ticks = int(seconds * RATE_HZ)
        calls: list[float] = []
        cpu0, loop0 = time.process_time(), loop_clock()
        next_t = time.monotonic()
        for k in range(1, ticks + 1):
            t0 = time.perf_counter()
            work.tick(k)
            calls.append(time.perf_counter() - t0)
            next_t += 1.0 / RATE_HZ
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(0.05)  # the writer and the loop finish the last tick
        cpu, loop = time.process_time() - cpu0, loop_clock() - loop0
    finally:
        recorder.close(how="bench")
        dropped = 0 if live is None else live.close().dropped
        if proc is not None:
            proc.kill()
            proc.wait()
    return cpu / ticks, loop / ticks, calls, dropped


def _thread_clock(name: str) -> Callable[[], float]:
    """The CPU clock (s) of the running thread named `name` (zero when there is none)."""
    for thread in threading.enumerate():
        if thread.name == name and thread.ident is not None:
            clock = time.pthread_getcpuclockid(thread.ident)
            return lambda: time.clock_gettime(clock)
    return lambda: 0.0


def _hexapod() -> RobotInfo:
    robot = Robot(load_robot(None))
    return RobotInfo("hexapod", robot.name, tuple(robot.legs), tuple(robot.names), RATE_HZ)


def run(leg: Leg, *, quick: bool) -> list[Figure]:
    """Live stream figures against log-only runs in the same run (~8 s quick, ~25 s full)."""
    seconds, rounds = (1.0, 1) if quick else (2.0, 2)
    tick_us = 1e6 / RATE_HZ
    figures: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix="antleg-bench-live-") as tmp:
        folder = Path(tmp)
        for kind, robot in (("leg", RobotInfo.one_leg(leg, rate_hz=RATE_HZ)), ("hexapod", _hexapod())):
            base, live, loop = [], [], []
            base_calls: list[float] = []
            live_calls: list[float] = []
            for _ in range(rounds):
                cpu, _, calls, _ = _phase(robot, folder, seconds, None)
                base.append(cpu)
                base_calls += calls
                cpu, loop_cpu, calls, _ = _phase(robot, folder, seconds, "read")
                live.append(cpu)
                loop.append(loop_cpu)
                live_calls += calls
            # The larger of the process's extra CPU and the loop thread's own: the difference of
            # two phases is noisy on a shared machine, the loop thread is the stream's alone.
            extra_us = max(statistics.median(live) - statistics.median(base), statistics.median(loop)) * 1e6
            share = extra_us / tick_us * 100.0
            what = "one leg on its board" if kind == "leg" else "a hexapod on six boards"
            figures += [
                Figure(
                    f"live_{kind}_log_only_cpu_us_per_tick",
                    f"{what}: CPU per tick, log only",
                    statistics.median(base) * 1e6,
                    "µs",
                ),
                Figure(
                    f"live_{kind}_cpu_us_per_tick",
                    f"{what}: CPU per tick, log and live stream (1 client)",
                    statistics.median(live) * 1e6,
                    "µs",
                ),
                Figure(
                    f"live_{kind}_extra_share_50hz",
                    f"{what}: the live stream's CPU, share of a 50 Hz tick",
                    share,
                    "%",
                    f"<= {TARGET_SHARE:g}",
                    share <= TARGET_SHARE,
                ),
                Figure(
                    f"live_{kind}_loop_cpu_us_per_tick",
                    f"{what}: the stream's loop thread alone, CPU per tick",
                    statistics.median(loop) * 1e6,
                    "µs",
                ),
                Figure(
                    f"live_{kind}_log_only_producer_us",
                    f"{what}: producer calls per tick, log only (median)",
                    statistics.median(base_calls) * 1e6,
                    "µs",
                ),
                Figure(
                    f"live_{kind}_producer_us",
                    f"{what}: producer calls per tick, live stream (median)",
                    statistics.median(live_calls) * 1e6,
                    "µs",
                ),
            ]
        _, _, none_calls, _ = _phase(_hexapod(), folder, seconds, "none")
        _, _, stalled_calls, dropped = _phase(_hexapod(), folder, seconds, "stall")
    p99_none = _p99(none_calls) * 1e6
    p99_stalled = _p99(stalled_calls) * 1e6
    figures += [
        Figure("live_noclient_producer_p99_us", "hexapod: producer calls p99, no client", p99_none, "µs"),
        Figure(
            "live_stalled_producer_p99_us",
            "hexapod: producer calls p99, a client that never reads",
            p99_stalled,
            "µs",
            "<= 1.5 x no client",
            p99_stalled <= 1.5 * max(p99_none, 1.0),
        ),
        Figure(
            "live_stalled_dropped",
            "messages the stalled client lost (counted)",
            dropped,
            "",
            "> 0",
            dropped > 0,
        ),
    ]
    return figures


def _p99(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
