"""`--foxglove`: a run streamed live over the Foxglove WebSocket protocol, checked by a real client.

`antleg play --serial <simulated board> --arm --log FILE --foxglove 0` runs in a process; clients
speak `foxglove.websocket.v1` with the `websockets` package (server info, advertise, subscribe,
message data, fetch asset), decode what they get with mcap-ros2-support's ROS 2 decoder, and the
flight log of the same run is read back with the `mcap` reader: the live messages are the log's,
byte for byte. A client that connects mid-run gets the current state at once; the URDF's meshes
come through the asset handler, and nothing else does; a client that never reads loses messages
(counted) and the run's tick schedule stays what it is without it.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Coroutine, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
import websockets.asyncio.client
import websockets.exceptions
from boards import Board, make_board
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from app.cli import main
from app.commands._flightlog import leg_info
from app.commands._foxglove import foxglove_address
from app.flightlog.live import MAX_CLIENTS, LiveServer
from app.flightlog.recorder import Recorder
from app.flightlog.schemas import SCHEMAS, Topics
from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot
from app.kinematics import Leg
from app.model import resolve_urdf

ANTLEG = str(Path(sys.executable).with_name("antleg"))
SUBPROTOCOL = "foxglove.websocket.v1"
TIMEOUT = 30.0
TELEMETRY = "/boards/leg/telemetry"

T = TypeVar("T")


def run_async(coro: Coroutine[Any, Any, T]) -> T:
    """`asyncio.run(coro)` on a thread of its own: the suite's Playwright keeps an event loop running
    on the main thread once a browser test has run, and asyncio.run refuses to start under it."""
    out: dict[str, object] = {}

    def main() -> None:
        try:
            out["value"] = asyncio.run(coro)
        except BaseException as exc:  # handed back to the test's thread
            out["error"] = exc

    thread = threading.Thread(target=main)
    thread.start()
    thread.join()
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out["value"]  # type: ignore[return-value]


@dataclass
class Client:
    """What one client saw: channels, and per topic [(receive time ns, payload bytes)]."""

    channels: dict[int, dict] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    first_after_subscribe: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Topic → (the first message's stamp, the wall clock when the subscription was sent)."""
    assets: dict[int, tuple[int, bytes, bytes]] = field(default_factory=dict)
    """Request id → (status, error text, data)."""
    server_info: dict = field(default_factory=dict)

    def decoded(self, topic: str) -> list[tuple[int, object]]:
        spec = next(c for c in self.channels.values() if c["topic"] == topic)
        schema = Schema(
            id=1, name=spec["schemaName"], encoding=spec["schemaEncoding"], data=spec["schema"].encode()
        )
        decode = DecoderFactory().decoder_for(spec["encoding"], schema)
        assert decode is not None
        return [(t, decode(data)) for t, data in self.messages.get(topic, [])]


async def watch(
    url: str,
    client: Client,
    *,
    topics: tuple[str, ...] | None = None,
    until: asyncio.Event,
    fetch: dict[int, str] | None = None,
) -> None:
    """Subscribe to `topics` (None: every channel) as they are advertised; collect until `until`."""
    subscribed: dict[int, str] = {}
    async with websockets.asyncio.client.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        client.server_info = json.loads(await ws.recv())
        for request_id, uri in (fetch or {}).items():
            await ws.send(json.dumps({"op": "fetchAsset", "uri": uri, "requestId": request_id}))
        while not until.is_set():
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                return
            if isinstance(raw, str):
                message = json.loads(raw)
                if message["op"] == "advertise":
                    for spec in message["channels"]:
                        client.channels[spec["id"]] = spec
                        if topics is None or spec["topic"] in topics:
                            sub = 1000 + spec["id"]
                            subscribed[sub] = spec["topic"]
                            client.first_after_subscribe.setdefault(spec["topic"], (-1, time.time_ns()))
                            await ws.send(
                                json.dumps(
                                    {
                                        "op": "subscribe",
                                        "subscriptions": [{"id": sub, "channelId": spec["id"]}],
                                    }
                                )
                            )
                continue
            if raw[0] == 1:
                sub, stamp = struct.unpack_from("<IQ", raw, 1)
                topic = subscribed[sub]
                client.messages.setdefault(topic, []).append((stamp, bytes(raw[13:])))
                first = client.first_after_subscribe.get(topic)
                if first is not None and first[0] == -1:
                    client.first_after_subscribe[topic] = (stamp, first[1])
            elif raw[0] == 4:
                request_id, status, length = struct.unpack_from("<IBI", raw, 1)
                client.assets[request_id] = (status, bytes(raw[10 : 10 + length]), bytes(raw[10 + length :]))


def read_log(path: Path) -> dict[str, list[tuple[int, bytes, object]]]:
    """Topic → [(log time ns, raw payload, decoded)] with the mcap reader and the ROS 2 decoder."""
    out: dict[str, list[tuple[int, bytes, object]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, message.data, decoded))
    return out


@dataclass
class Run:
    stdout: str
    stderr: str
    code: int
    log: dict[str, list[tuple[int, bytes, object]]]
    clients: dict[str, Client]


def start_play(
    board: Board, log: Path, *extra: str, duration_s: float = 2.0
) -> tuple[subprocess.Popen[str], str]:
    """`antleg play circle-xz --serial … --arm --log … --foxglove 0`, and the URL it prints."""
    proc = subprocess.Popen(
        [
            ANTLEG,
            "play",
            "circle-xz",
            "--duration",
            str(duration_s),
            "--serial",
            board.path,
            "--arm",
            "--log",
            str(log),
            "--foxglove",
            "0",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("foxglove: ws://"):
            return proc, line.split()[1]
    proc.kill()
    raise AssertionError(f"no foxglove line; stderr: {proc.stderr.read() if proc.stderr else ''}")


def finish(proc: subprocess.Popen[str]) -> tuple[str, str, int]:
    out, err = proc.communicate(timeout=TIMEOUT)
    return out, err, proc.returncode


@pytest.fixture(scope="module")
def board() -> Iterator[Board]:
    b = make_board("python", "native")
    yield b
    b.close()


@pytest.fixture(scope="module")
def watched(board: Board, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """One run watched by a client from the start (every channel) and one that joins mid-run
    (joint states, the URDF and assets: a mesh the URDF names and paths it does not)."""
    log = tmp_path_factory.mktemp("fox") / "run.mcap"
    proc, url = start_play(board, log, duration_s=2.0)
    urdf_mesh = "package://antleg/femur.stl"
    fetch = {
        1: urdf_mesh,
        2: "package://antleg/../../../../etc/passwd",
        3: "package://antleg/%2e%2e/%2e%2e/etc/passwd",
        4: "file:///etc/passwd",
        5: "/etc/passwd",
        6: "package://antleg/../assets/femur.stl",
    }
    first, late = Client(), Client()

    async def both() -> None:
        done = asyncio.Event()
        task = asyncio.ensure_future(watch(url, first, until=done))
        deadline = time.monotonic() + TIMEOUT
        while len(first.messages.get("/joint_states", [])) < 30:  # well into the run
            assert time.monotonic() < deadline, "the first client got no joint states"
            await asyncio.sleep(0.02)
        late_done = asyncio.Event()
        late_task = asyncio.ensure_future(
            watch(url, late, topics=("/joint_states", "/robot_description"), until=late_done, fetch=fetch)
        )
        while len(late.assets) < len(fetch) or "/joint_states" not in late.messages:
            assert time.monotonic() < deadline, "the late client got nothing"
            await asyncio.sleep(0.02)
        late_done.set()
        await late_task
        await asyncio.get_running_loop().run_in_executor(None, proc.wait, TIMEOUT)
        done.set()
        await task

    try:
        run_async(both())
    finally:
        if proc.poll() is None:
            proc.kill()
    out, err, code = finish(proc)
    return Run(out, err, code, read_log(log), {"first": first, "late": late})


def test_the_live_messages_are_the_logs_byte_for_byte(watched: Run) -> None:
    assert watched.code == 0, watched.stderr
    first = watched.clients["first"]
    for topic in ("/joint_states", TELEMETRY, "/antleg/tick", "/tf", "/boards/leg/command"):
        live = first.messages.get(topic, [])
        logged = [(t, data) for t, data, _ in watched.log[topic]]
        assert len(live) >= 30, (topic, len(live))
        # Every message the client got is one the log holds, at the same stamp, with the same bytes.
        assert set(live) <= set(logged), topic
        # Subscribed from the start: from its first message on (the newest when it subscribed),
        # the client got every message the log holds, in the log's order.
        start = max(i for i, m in enumerate(logged) if m == live[0])
        assert live == logged[start:], topic


def test_joint_states_and_telemetry_decode_to_the_logs_values(watched: Run) -> None:
    first = watched.clients["first"]
    by_stamp = {t: m for t, _, m in watched.log["/joint_states"]}
    live = first.decoded("/joint_states")
    assert live
    for stamp, message in live:
        logged = by_stamp[stamp]
        assert list(message.name) == list(logged.name)
        assert list(message.position) == list(logged.position)
    moving = {round(m.position[0], 6) for _, m in live}
    assert len(moving) > 10  # the leg moved: these are not one pose repeated
    telemetry = first.decoded(TELEMETRY)
    assert len(telemetry) >= 30

    def values(t: int, m: object) -> tuple:
        return (t, m.seq, tuple(m.applied_us), m.state, m.crc_errors, m.clamp_hits)  # type: ignore[attr-defined]

    logged_telemetry = {values(t, m) for t, _, m in watched.log[TELEMETRY]}
    assert {values(t, m) for t, m in telemetry} <= logged_telemetry
    assert {m.state for _, m in telemetry} >= {"ACTIVE"}
    assert first.server_info["op"] == "serverInfo" and "assets" in first.server_info["capabilities"]


def test_a_client_joining_mid_run_gets_the_current_state_and_the_urdf_at_once(watched: Run) -> None:
    late = watched.clients["late"]
    stamp, _ = late.first_after_subscribe["/joint_states"]
    assert stamp in {t for t, _, _ in watched.log["/joint_states"]}
    # The URDF went out once, at the start of the run, long before this client came: it was held.
    (urdf_message,) = [m for _, m in late.decoded("/robot_description")]
    root = ET.fromstring(urdf_message.data)
    meshes = {m.get("filename") for m in root.iter("mesh")}
    assert meshes and all(uri.startswith("package://antleg/") for uri in meshes)
    assert "package://antleg/femur.stl" in meshes
    # The log keeps file:// URIs (a viewer opening the file on this machine finds them).
    (logged,) = [m for _, _, m in watched.log["/robot_description"]]
    assert all(m.get("filename", "").startswith("file://") for m in ET.fromstring(logged.data).iter("mesh"))


def test_a_client_connecting_after_the_last_tick_gets_it_at_once() -> None:
    """No tick comes after the client connects: what it gets is the state held for it."""
    info = leg_info(Leg(), rate_hz=50.0)
    live = LiveServer(host="127.0.0.1", port=0, admit=None)
    recorder = Recorder(None, info, command="test", sinks=[live])
    for k in range(5):
        recorder.tick(t_s=k * 0.02, inputs_rad=[[0.02 * k, -0.01 * k, 0.0, 0.01]])
    report = recorder.close(how="done")  # every message has gone to the stream
    assert report.messages == 5 * 3 + 1
    client = Client()

    async def look() -> None:
        until = asyncio.Event()
        task = asyncio.ensure_future(
            watch(live.address, client, topics=("/joint_states", "/antleg/tick"), until=until)
        )
        deadline = time.monotonic() + TIMEOUT
        while len(client.messages) < 2:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.2)  # nothing more comes
        until.set()
        await task

    try:
        run_async(look())
    finally:
        live.close()
    ((_, tick),) = client.decoded("/antleg/tick")
    assert tick.index == 4 and tick.inputs_deg[0] == pytest.approx(np.degrees(0.08))
    ((_, joints),) = client.decoded("/joint_states")
    expected = Leg().joint_positions(np.array([0.08, -0.04, 0.0, 0.01]))
    assert list(joints.position) == pytest.approx(list(expected.values()))


def test_the_asset_handler_serves_the_models_meshes_and_nothing_else(watched: Run) -> None:
    late = watched.clients["late"]
    model = resolve_urdf(Leg().spec)
    femur = (model.urdf.parent / "../assets/femur.stl").resolve().read_bytes()
    status, error, data = late.assets[1]
    assert (status, error) == (0, b"") and data == femur
    for request in (2, 3, 4, 5, 6):
        status, error, data = late.assets[request]
        assert status == 1 and data == b"" and b"not a file of this robot's model" in error, request


def test_the_run_reports_its_clients(watched: Run) -> None:
    line = [x for x in watched.stdout.splitlines() if x.startswith("foxglove: streamed")]
    assert line and re.search(r"to 2 clients \(\d+ messages sent, 0 dropped", line[0]), watched.stdout


def test_a_client_without_the_token_or_the_protocol_is_refused(board: Board, tmp_path: Path) -> None:
    proc, url = start_play(board, tmp_path / "r.mcap", "--loop")
    bare = url.split("/?")[0]

    async def attempt(target: str, protocols: list[str]) -> str:
        try:
            async with websockets.asyncio.client.connect(target, subprotocols=protocols) as ws:
                await ws.recv()
            return "admitted"
        except websockets.exceptions.InvalidStatus as exc:
            return f"status {exc.response.status_code}"
        except websockets.exceptions.InvalidHandshake as exc:
            return type(exc).__name__

    async def attempts() -> list[str]:
        out = [
            await attempt(bare, [SUBPROTOCOL]),
            await attempt(bare + "/?token=wrong" + "x" * 40, [SUBPROTOCOL]),
            await attempt(url, ["not.foxglove"]),
        ]
        # A client sending what the server does not take is told so, and stays connected.
        async with websockets.asyncio.client.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
            await ws.recv()
            bad = (
                "{",
                '{"op": "subscribe", "subscriptions": [{"id": -1, "channelId": 1}]}',
                '{"op": "setParameters", "parameters": []}',
                b"\x01\x00\x00\x00\x00junk",
                '{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999}]}',
            )
            for message in bad:
                await ws.send(message)
            statuses = 0
            while statuses < len(bad):
                raw = await asyncio.wait_for(ws.recv(), TIMEOUT)
                statuses += isinstance(raw, str) and json.loads(raw)["op"] == "status"
            await ws.send(
                json.dumps({"op": "fetchAsset", "uri": "package://antleg/body.stl", "requestId": 9})
            )
            while not (isinstance(raw := await asyncio.wait_for(ws.recv(), TIMEOUT), bytes) and raw[0] == 4):
                pass
            out.append(f"answered {struct.unpack_from('<I', raw, 1)[0]}")
        return out

    try:
        got = run_async(attempts())
    finally:
        proc.terminate()
        finish(proc)
    assert got[:2] == ["status 403", "status 403"], got
    assert got[2] != "admitted", got
    assert got[3] == "answered 9", got


def test_a_slow_client_loses_messages_not_the_runs_timing(board: Board, tmp_path: Path) -> None:
    log = tmp_path / "slow.mcap"
    proc, url = start_play(board, log, duration_s=3.0)
    host, port = foxglove_address(url.split("//")[1].split("/")[0])
    token = url.split("token=")[1]

    async def channel_ids() -> list[int]:
        seen: dict[str, int] = {}
        async with websockets.asyncio.client.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
            while TELEMETRY not in seen:
                message = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
                seen.update({c["topic"]: c["id"] for c in message.get("channels", [])})
        return list(seen.values())

    def never_reads(channels: list[int]) -> socket.socket:
        """Connect, subscribe to every channel and ask for meshes, then read nothing at all."""
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect((host, port))
        key = "dGhlIHNhbXBsZSBub25jZQ=="
        sock.sendall(
            (
                f"GET /?token={token} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
            ).encode()
        )
        response = b""
        while b"\r\n\r\n" not in response:
            response += sock.recv(1)
        assert b" 101 " in response, response
        for channel in channels:
            text = json.dumps({"op": "subscribe", "subscriptions": [{"id": channel, "channelId": channel}]})
            sock.sendall(_client_frame(text.encode()))
        for request in range(100):  # the replies (23 kB each) fill every buffer on the way
            text = json.dumps({"op": "fetchAsset", "uri": "package://antleg/tibia.stl", "requestId": request})
            sock.sendall(_client_frame(text.encode()))
        return sock

    try:
        slow = never_reads(run_async(channel_ids()))
    except BaseException:
        proc.kill()
        raise
    try:
        out, err, code = finish(proc)
    finally:
        slow.close()
    assert code == 0, err
    (line,) = [x for x in out.splitlines() if x.startswith("foxglove: streamed")]
    dropped = int(re.search(r"(\d+) dropped", line).group(1))
    assert dropped > 0, line
    # The ticks kept their schedule: each tick's log time is its planned time from the first
    # tick, within what a loaded machine's scheduler does to any thread.
    ticks = [(t, m.t_s) for t, _, m in read_log(log)["/antleg/tick"]]
    assert len(ticks) >= 100
    t0, s0 = ticks[0]
    lateness = [(t - t0) / 1e9 - (s - s0) for t, s in ticks]
    assert max(abs(x) for x in lateness) < 0.15, max(lateness)


def _client_frame(payload: bytes) -> bytes:
    """One masked text frame, as a client sends it (RFC 6455)."""
    mask = b"\x01\x02\x03\x04"
    n = len(payload)
    header = bytes([0x81, 0x80 | n]) if n < 126 else bytes([0x81, 0x80 | 126]) + struct.pack(">H", n)
    return header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


@pytest.mark.parametrize(
    ("command", "address", "says"),
    [
        (["play", "circle-xz", "--duration", "0.1"], "abc", "want [HOST:]PORT with a port number"),
        (["play", "circle-xz", "--duration", "0.1"], "99999", "must be 0..65535"),
        (["play", "circle-xz", "--duration", "0.1"], "::1:8765", "an IPv6 host in brackets"),
        (["play", "circle-xz", "--duration", "0.1"], ":8765", "want [HOST:]PORT"),
        (["play", "circle-xz", "--duration", "0.1", "--no-token"], "0.0.0.0:0", "loopback only"),
        (["play", "circle-xz", "--duration", "0.1", "--token", "short"], "0", "at least 16 characters"),
        (["hexapod", "play", "--duration", "0.1"], "nope", "want [HOST:]PORT"),
        (["serve", "--port", "0"], "[::1", "want [HOST:]PORT"),
    ],
)
def test_a_bad_address_is_one_line(
    command: list[str], address: str, says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*command, "--foxglove", address]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "error:" in err and says in err, err


def test_a_taken_port_is_one_line_and_nothing_plays(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["play", "circle-xz", "--duration", "0.1", "--foxglove", str(port)]) == 2
    captured = capsys.readouterr()
    assert (
        captured.err.strip()
        == f"antleg play: error: --foxglove: port {port} on 127.0.0.1 is in use (another antleg?)"
    )
    assert "played" not in captured.out


_SCHEMA_OF = {
    "/antleg/tick": "antleg_msgs/msg/Tick",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/physics": "antleg_msgs/msg/Physics",
    "/rosout": "rcl_interfaces/msg/Log",
    "/robot_description": "std_msgs/msg/String",
    "/tf": "tf2_msgs/msg/TFMessage",
}
_BOARD_SCHEMA = {
    "telemetry": "Telemetry",
    "command": "Command",
    "clamp": "Clamp",
    "pulses": "Pulses",
    "ack": "Ack",
}


def layout_topics(layout: dict) -> dict[str, set[str]]:
    """Every topic a layout's panels read → the fields they read of it."""
    out: dict[str, set[str]] = {}
    for config in layout["configById"].values():
        for path in config.get("paths", []):
            topic, _, rest = path["value"].partition(".")
            out.setdefault(topic, set()).add(re.split(r"[\[.]", rest)[0])
        for key in ("topicToRender", "topic"):
            if key in config:
                out.setdefault(config[key], set())
        for layer in config.get("layers", {}).values():
            if "topic" in layer:
                out.setdefault(layer["topic"], set())
    return out


def panels_of(tree: object) -> set[str]:
    return {tree} if isinstance(tree, str) else panels_of(tree["first"]) | panels_of(tree["second"])  # type: ignore[index]


@pytest.mark.parametrize("name", ["leg", "hexapod"])
def test_the_layouts_read_topics_and_fields_the_stream_has(name: str) -> None:
    layout = json.loads((Path(__file__).parents[1] / "docs" / f"foxglove-{name}.json").read_text())
    assert panels_of(layout["layout"]) == set(layout["configById"])
    kinds = {panel.split("!")[0] for panel in layout["configById"]}
    assert {"3D", "Plot", "Log", "StateTransitions"} <= kinds
    robot = Robot(load_robot(None))
    boards = {
        Topics.board(n, "x").rsplit("/", 1)[0] for n in (robot.names if name == "hexapod" else ("leg",))
    }
    for topic, fields in layout_topics(layout).items():
        if topic.startswith("/boards/"):
            board, what = topic.rsplit("/", 1)
            assert board in boards, topic
            schema = f"antleg_msgs/msg/{_BOARD_SCHEMA[what]}"
        else:
            schema = _SCHEMA_OF[topic]
        own = SCHEMAS[schema].split("=" * 80)[0].splitlines()
        for f in fields:
            assert any(line.split()[-1] == f for line in own if line.strip()), (topic, f)


def test_the_leg_layout_reads_what_a_run_sends(watched: Run) -> None:
    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove-leg.json").read_text())
    advertised = {c["topic"] for c in watched.clients["first"].channels.values()}
    # A clamp only appears when one happens; everything else a leg's layout reads was streamed.
    assert set(layout_topics(layout)) - {"/boards/leg/clamp"} <= advertised


def test_serve_streams_the_apps_pose_from_the_start() -> None:
    """`antleg serve --foxglove`: no board, nothing dragged, and Foxglove still has the leg."""
    proc = subprocess.Popen(
        [ANTLEG, "serve", "--port", "0", "--no-token", "--foxglove", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        url = next(line.split()[1] for line in proc.stdout if line.startswith("foxglove: ws://"))
        client = Client()

        async def look() -> None:
            until = asyncio.Event()
            task = asyncio.ensure_future(watch(url, client, until=until))
            deadline = time.monotonic() + TIMEOUT
            while not {"/joint_states", "/robot_description"} <= set(client.messages):
                assert time.monotonic() < deadline, client.messages.keys()
                await asyncio.sleep(0.02)
            until.set()
            await task

        run_async(look())
    finally:
        proc.terminate()
        proc.communicate(timeout=TIMEOUT)
    ((_, joints),) = client.decoded("/joint_states")
    home = Leg().joint_positions(np.zeros(4))
    assert list(joints.name) == list(home) and len(joints.position) == len(home)


def test_a_client_past_the_limit_is_refused_and_the_others_stay() -> None:
    live = LiveServer(host="127.0.0.1", port=0, admit=None)

    async def crowd() -> tuple[list[str], str]:
        connections = [
            await websockets.asyncio.client.connect(live.address, subprotocols=[SUBPROTOCOL])
            for _ in range(MAX_CLIENTS)
        ]
        for ws in connections:
            assert json.loads(await ws.recv())["op"] == "serverInfo"
        try:
            async with websockets.asyncio.client.connect(live.address, subprotocols=[SUBPROTOCOL]):
                extra = "admitted"
        except websockets.exceptions.InvalidStatus as exc:
            extra = f"status {exc.response.status_code}"
        still = []
        for ws in connections:
            await ws.ping()
            still.append(ws.state.name)
            await ws.close()
        return still, extra

    try:
        still, extra = run_async(crowd())
    finally:
        live.close()
    assert extra == "status 503"
    assert still == ["OPEN"] * MAX_CLIENTS
