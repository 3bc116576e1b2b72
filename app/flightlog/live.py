"""The live stream: a run's messages, as its flight log has them, served to Foxglove while it runs.

`LiveServer` speaks the Foxglove WebSocket protocol (subprotocol `foxglove.websocket.v1`) on a
`websockets` server in a thread of its own. The recorder's writer thread encodes each message
once (ROS 2 CDR) and hands the same bytes to the MCAP file and to `message` here, which only
appends to a deque and wakes the server's loop: the run's threads never wait for a client.

- **Channels.** One per topic, advertised when its first message arrives (`cdr`, `ros2msg`
  schemas, the flight log's own); each channel's newest message is kept and sent at once to a
  client that subscribes, so a client connecting mid-run sees the current state (and the URDF
  on `/robot_description`) without waiting for the next tick.
- **Slow clients.** Each client has a bounded backlog of messages; when it is full the oldest
  is dropped and counted (`LiveReport.dropped`). Control messages (advertise, asset replies)
  are never dropped; a client that lets `CONTROL_MAX` of them pile up is disconnected.
- **Assets.** `fetchAsset` serves the model's own files, each by the exact `package://antleg/`
  URI `live_description` wrote into the URDF; any other URI (a path, `..`) is refused.
- **Who may connect.** `admit` judges each handshake's path (the commands give it the app's
  own token rule, `?token=`); the stream is read-only (no client publishing, services or
  parameters), so nothing a client sends reaches the run.
- **Messages stamped ahead** (a walk sampled before it is played, a simulation) are sent when
  they are due, so the stream plays at the run's pace; `end` waits for the last of them.

Example:
    >>> text, assets = live_description('<robot name="r"><link name="a"><visual><geometry>'
    ...     '<mesh filename="file:///tmp/x/body.stl"/></geometry></visual></link></robot>')
    >>> 'package://antleg/body.stl' in text, assets.uris()
    (True, ('package://antleg/body.stl',))
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import errno
import heapq
import json
import socket
import struct
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import unquote, urlsplit

import msgspec
import websockets.asyncio.server
import websockets.exceptions
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

from app.flightlog.cdr import compile_encoder
from app.flightlog.schemas import SCHEMAS, Topics

__all__ = [
    "BACKLOG",
    "CONTROL_MAX",
    "MAX_CLIENTS",
    "SUBPROTOCOL",
    "Assets",
    "LiveError",
    "LiveReport",
    "LiveServer",
    "live_description",
]

SUBPROTOCOL = "foxglove.websocket.v1"
BACKLOG = 256
"""Messages waiting for one client at most (about 0.7 s of a leg's run at 50 Hz); older ones drop."""
MAX_CLIENTS = 16
"""Clients at once; more are refused (503): each costs the stream a copy of every message."""
CONTROL_MAX = 256
"""Control messages (advertise, asset replies, status) waiting for one client: more disconnects it."""
ASSET_MAX_BYTES = 64 * 1024 * 1024
"""A model file larger than this is not served."""
_PACKAGE = "package://antleg/"
_CLIENT_MESSAGE_MAX = 64 * 1024
_WRITE_LIMIT = 64 * 1024
"""Bytes the server buffers for a client's socket before its sender waits (and its backlog fills)."""
_SOCKET_BUFFER = 64 * 1024
"""The kernel's send buffer per client (else it grows to megabytes on loopback, and a client that
stopped reading would be weeks of messages behind before anything is dropped)."""
_CLOSE_S = 1.5
"""How long a client has to answer the closing handshake at the end of the run."""
_BATCH = 64
"""Frames written to a client's socket in one call at most."""
_POLL_S = 0.005
_DUE_SLACK_NS = 2_000_000
_MAX_REPORTS = 20
_U32 = Annotated[int, msgspec.Meta(ge=0, le=2**32 - 1)]


class LiveError(Exception):
    """The live stream cannot be served (one line: a taken port, a host not of this machine)."""


# ---------------------------------------------------------------------- the model's files
class Assets:
    """The files a live URDF names, by URI: only these are ever read."""

    def __init__(self, files: Mapping[str, Path]) -> None:
        self._files = dict(files)

    def uris(self) -> tuple[str, ...]:
        """The URIs served."""
        return tuple(self._files)

    def fetch(self, uri: str) -> bytes:
        """The file `uri` names.

        Raises:
            LookupError: `uri` is not one of the model's files (one line, shown to the client).
            OSError: the file cannot be read.
        """
        path = self._files.get(uri)
        if path is None:
            raise LookupError(f"not a file of this robot's model: {uri[:200]!r}")
        size = path.stat().st_size
        if size > ASSET_MAX_BYTES:
            raise LookupError(f"{uri} is larger than {ASSET_MAX_BYTES} bytes")
        return path.read_bytes()


def live_description(urdf: str) -> tuple[str, Assets]:
    """`urdf` (its meshes as `file://` URIs, as the flight log has it) with each mesh renamed
    `package://antleg/<file name>` (a number added when two files share a name), and the files."""
    root = ET.fromstring(urdf)
    by_path: dict[Path, str] = {}
    files: dict[str, Path] = {}
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        parts = urlsplit(name)
        if parts.scheme != "file":
            continue
        path = Path(unquote(parts.path)).resolve()
        uri = by_path.get(path)
        if uri is None:
            uri = f"{_PACKAGE}{path.name}"
            n = 1
            while uri in files:
                n += 1
                uri = f"{_PACKAGE}{n}/{path.name}"
            by_path[path] = uri
            files[uri] = path
        mesh.set("filename", uri)
    return ET.tostring(root, encoding="unicode"), Assets(files)


# ---------------------------------------------------------------------- what clients send
class _Subscription(msgspec.Struct):
    id: _U32
    channelId: _U32  # (the protocol's field names)


class _Subscribe(msgspec.Struct, tag_field="op", tag="subscribe"):
    subscriptions: list[_Subscription]


class _Unsubscribe(msgspec.Struct, tag_field="op", tag="unsubscribe"):
    subscriptionIds: list[_U32]


class _FetchAsset(msgspec.Struct, tag_field="op", tag="fetchAsset"):
    uri: Annotated[str, msgspec.Meta(max_length=4096)]
    requestId: _U32


_DECODER = msgspec.json.Decoder(_Subscribe | _Unsubscribe | _FetchAsset)


# ---------------------------------------------------------------------- the server
@dataclasses.dataclass(frozen=True)
class LiveReport:
    """What the live stream did."""

    url: str
    clients: int
    """Connections accepted over the run."""
    sent: int
    """Messages sent to clients (all clients together)."""
    dropped: int
    """Messages a slow client never got (its backlog was full)."""

    @property
    def line(self) -> str:
        """One line for people."""
        return (
            f"foxglove: streamed to {self.clients} client{'s' if self.clients != 1 else ''} "
            f"({self.sent} messages sent, {self.dropped} dropped for slow clients)"
        )


class _Client:
    """One connection (the server's loop thread only)."""

    def __init__(self, ws: ServerConnection) -> None:
        self.ws = ws
        self.subs: dict[int, int] = {}
        """Subscription id → channel id."""
        self.by_channel: dict[int, int] = {}
        """Channel id → subscription id."""
        self.data: collections.deque[bytes] = collections.deque()
        self.control: collections.deque[str | bytes] = collections.deque()
        self.wake = asyncio.Event()
        self.dropped = 0


class LiveServer:
    """The live stream of one run; see the module docstring.

    Args:
        host, port: where to listen (port 0: any free one).
        admit: the handshake's request path → why it is refused (None: admitted); None admits
            every connection.
        name: the server's name clients show.
        description: the URDF for `/robot_description` (from `live_description`).
        assets: the files `fetchAsset` serves.
        backlog: see `BACKLOG`.

    Raises:
        LiveError: the port is taken, or the host cannot be bound (one line).
    """

    def __init__(
        self,
        *,
        host: str,
        port: int,
        admit: Callable[[str], str | None] | None,
        name: str = "antleg",
        description: str | None = None,
        assets: Assets | None = None,
        backlog: int = BACKLOG,
        report: Callable[[str], None] | None = None,
    ) -> None:
        self.host = host
        self._admit_path = admit
        self._name = name
        self._description = description
        self._assets = assets
        self._backlog = backlog
        self._report = report or _to_stderr
        self._reported: set[str] = set()
        self._schemas: Mapping[str, str] = SCHEMAS
        self._now_ns: Callable[[], int] = time.time_ns
        self._inbox: collections.deque[tuple[str, str, int, bytes]] = collections.deque()
        self._wake_pending = False
        self._channels: dict[str, int] = {}
        self._advertised: list[dict[str, Any]] = []
        self._last: dict[int, tuple[int, bytes]] = {}
        self._clients: set[_Client] = set()
        self._due: list[tuple[int, int, str, str, bytes]] = []
        self._due_order = 0
        self._due_timer: asyncio.TimerHandle | None = None
        self._accepted = 0
        self._sent = 0
        self._dropped = 0
        self._session = str(time.time_ns())
        self._closed = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="antleg-foxglove", daemon=True)
        self._thread.start()
        try:
            self._server = asyncio.run_coroutine_threadsafe(self._serve(host, port), self._loop).result()
        except OSError as exc:
            self._stop_loop()
            if exc.errno == errno.EADDRINUSE:
                raise LiveError(f"--foxglove: port {port} on {host} is in use (another antleg?)") from None
            raise LiveError(f"--foxglove: cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        sock = next(iter(self._server.sockets))
        self.port: int = sock.getsockname()[1]

    @property
    def address(self) -> str:
        """`ws://host:port`, where Foxglove connects (Open connection → Foxglove WebSocket)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    # ------------------------------------------------------------------ the sink (writer thread)
    def begin(self, *, schemas: Mapping[str, str], now_ns: Callable[[], int]) -> None:
        """The run starts: its schemas (name → ros2msg text) and its clock (the log's stamps)."""
        self._schemas = schemas
        self._now_ns = now_ns
        if self._description is not None:
            name = "std_msgs/msg/String"
            data = compile_encoder(name, schemas[name])({"data": self._description})
            self.message(Topics.ROBOT_DESCRIPTION, name, now_ns(), data)
            self.flush()

    def message(self, topic: str, schema: str, log_time_ns: int, data: bytes) -> None:
        """One encoded message; returns at once (the loop sends it)."""
        if self._closed:
            return
        self._inbox.append((topic, schema, log_time_ns, data))

    def flush(self) -> None:
        """Wake the loop for what `message` queued (once per batch the writer hands over)."""
        if self._inbox and not self._wake_pending:
            self._wake_pending = True
            with contextlib.suppress(RuntimeError):  # the loop has stopped (the run is ending)
                self._loop.call_soon_threadsafe(self._drain)

    def end(self, *, timeout_s: float = 600.0) -> LiveReport:
        """Send what is still due (messages stamped ahead), then stop serving."""
        self.flush()
        deadline = time.monotonic() + timeout_s
        try:
            while (self._inbox or self._due) and time.monotonic() < deadline and self._thread.is_alive():
                time.sleep(0.02)
            # What clients still have queued goes out too (a client that reads nothing: not for long).
            deadline = min(deadline, time.monotonic() + 2 * _CLOSE_S)
            while self._backlogged() and time.monotonic() < deadline:
                time.sleep(0.02)
        except KeyboardInterrupt:  # Ctrl-C while the rest of a walk streams: stop it now
            self.close()
            raise
        return self.close()

    def _backlogged(self) -> bool:
        """A client has messages queued or unsent in its socket's buffer (asked on the loop)."""

        async def ask() -> bool:
            return any(c.data or c.control or c.ws.transport.get_write_buffer_size() for c in self._clients)

        try:
            return asyncio.run_coroutine_threadsafe(ask(), self._loop).result(timeout=1.0)
        except Exception:  # the loop has stopped: nothing more can be sent
            return False

    def close(self) -> LiveReport:
        """Stop serving now (idempotent): every client is disconnected."""
        if not self._closed:
            self._closed = True
            # A client that will not close in time: the loop stops anyway.
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(timeout=4 * _CLOSE_S)
            self._stop_loop()
        return self.report()

    def report(self) -> LiveReport:
        """The figures so far."""
        return LiveReport(self.address, self._accepted, self._sent, self._dropped)

    # ------------------------------------------------------------------ the loop thread
    async def _serve(self, host: str, port: int) -> websockets.asyncio.server.Server:
        return await websockets.asyncio.server.serve(
            self._handle,
            host,
            port,
            subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
            process_request=self._admit,
            compression=None,
            max_size=_CLIENT_MESSAGE_MAX,
            write_limit=_WRITE_LIMIT,
            server_header=None,
            close_timeout=_CLOSE_S,
            logger=_QUIET,
        )

    async def _shutdown(self) -> None:
        if self._due_timer is not None:
            self._due_timer.cancel()
        self._server.close()
        try:
            await asyncio.wait_for(self._server.wait_closed(), _CLOSE_S)
        except TimeoutError:  # a client that reads nothing never answers the close
            for client in list(self._clients):
                client.ws.transport.abort()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._server.wait_closed(), _CLOSE_S)
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()

    def _admit(self, connection: ServerConnection, request: Request) -> Response | None:
        why = None if self._admit_path is None else self._admit_path(request.path)
        if why is not None:
            self._tell(f"refused a connection: {why}")
            return connection.respond(403, f"antleg: refused: {why}\n")
        if len(self._clients) >= MAX_CLIENTS:
            self._tell(f"refused a connection: {MAX_CLIENTS} clients are connected already")
            return connection.respond(503, f"antleg: {MAX_CLIENTS} clients at most\n")
        return None

    async def _handle(self, ws: ServerConnection) -> None:
        if ws.subprotocol != SUBPROTOCOL:
            await ws.close(1002, f"only {SUBPROTOCOL}")
            return
        sock = ws.transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _SOCKET_BUFFER)
        client = _Client(ws)
        self._accepted += 1
        capabilities = ["assets"] if self._assets is not None else []
        info = {
            "op": "serverInfo",
            "name": self._name,
            "capabilities": capabilities,
            "metadata": {"source": "antleg"},
            "sessionId": self._session,
        }
        client.control.append(json.dumps(info))
        if self._advertised:
            client.control.append(json.dumps({"op": "advertise", "channels": self._advertised}))
        self._clients.add(client)
        sender = asyncio.get_running_loop().create_task(self._send_loop(client))
        client.wake.set()
        try:
            async for raw in ws:
                await self._on_client_message(client, raw)
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            self._clients.discard(client)
            sender.cancel()

    async def _send_loop(self, client: _Client) -> None:
        ws = client.ws
        transport = ws.transport
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                while client.control or client.data:
                    frames: list[str | bytes] = []
                    while (client.control or client.data) and len(frames) < _BATCH:
                        frames.append(client.control.popleft() if client.control else client.data.popleft())
                    self._sent += _write_batch(ws, frames)
                    # The socket is full (a slow client): wait, and let its backlog drop the oldest.
                    while transport.get_write_buffer_size() > _WRITE_LIMIT and not transport.is_closing():
                        await asyncio.sleep(_POLL_S)
                    if transport.is_closing():
                        return
        except (websockets.exceptions.ConnectionClosed, websockets.exceptions.InvalidState):
            pass

    async def _on_client_message(self, client: _Client, raw: str | bytes) -> None:
        if isinstance(raw, bytes):
            self._status(client, 2, "this server takes no client messages in binary (no publishing)")
            return
        try:
            message = _DECODER.decode(raw)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            text = (str(exc).splitlines() or [""])[0][:200]
            self._status(client, 1, f"ignored a message this server does not take: {text}")
            return
        if isinstance(message, _Subscribe):
            known = set(self._channels.values())
            for sub in message.subscriptions:
                if sub.channelId not in known or sub.id in client.subs or sub.channelId in client.by_channel:
                    self._status(client, 2, f"subscription {sub.id} to channel {sub.channelId} refused")
                    continue
                client.subs[sub.id] = sub.channelId
                client.by_channel[sub.channelId] = sub.id
                last = self._last.get(sub.channelId)
                if last is not None:  # the current state at once
                    self._push(client, sub.id, *last)
        elif isinstance(message, _Unsubscribe):
            for sub_id in message.subscriptionIds:
                channel = client.subs.pop(sub_id, None)
                if channel is not None:
                    client.by_channel.pop(channel, None)
        else:
            await self._fetch_asset(client, message)

    async def _fetch_asset(self, client: _Client, request: _FetchAsset) -> None:
        assets = self._assets
        try:
            if assets is None:
                raise LookupError("this server has no assets")
            data = await asyncio.to_thread(assets.fetch, request.uri)
            status, error = 0, b""
        except (LookupError, OSError) as exc:
            data, status = b"", 1
            error = (exc.args[0] if isinstance(exc, LookupError) else f"cannot read: {exc}").encode()
        header = struct.pack("<BIBI", 4, request.requestId, status, len(error))
        self._control(client, header + error + data)

    def _status(self, client: _Client, level: int, text: str) -> None:
        self._control(client, json.dumps({"op": "status", "level": level, "message": text}))

    def _control(self, client: _Client, frame: str | bytes) -> None:
        if len(client.control) >= CONTROL_MAX:
            self._tell("dropped a client that reads nothing of what it asks for")
            self._loop.create_task(client.ws.close(1008, "too many requests unread"))
            return
        client.control.append(frame)
        client.wake.set()

    def _push(self, client: _Client, sub_id: int, log_time_ns: int, data: bytes) -> None:
        if len(client.data) >= self._backlog:
            client.data.popleft()
            client.dropped += 1
            self._dropped += 1
        client.data.append(struct.pack("<BIQ", 1, sub_id, log_time_ns) + data)
        client.wake.set()

    def _drain(self) -> None:
        self._wake_pending = False
        inbox = self._inbox
        now = self._now_ns()
        while inbox:
            topic, schema, log_time, data = inbox.popleft()
            if log_time > now + _DUE_SLACK_NS:
                self._due_order += 1
                heapq.heappush(self._due, (log_time, self._due_order, topic, schema, data))
            else:
                self._deliver(topic, schema, log_time, data)
        self._arm_due_timer()

    def _release_due(self) -> None:
        self._due_timer = None
        now = self._now_ns()
        while self._due and self._due[0][0] <= now + _DUE_SLACK_NS:
            log_time, _, topic, schema, data = heapq.heappop(self._due)
            self._deliver(topic, schema, log_time, data)
        self._arm_due_timer()

    def _arm_due_timer(self) -> None:
        if self._due and self._due_timer is None:
            delay = max(0.0, (self._due[0][0] - self._now_ns()) / 1e9)
            self._due_timer = self._loop.call_later(delay, self._release_due)

    def _deliver(self, topic: str, schema: str, log_time: int, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._advertise(topic, schema)
        self._last[channel] = (log_time, data)
        for client in self._clients:
            sub = client.by_channel.get(channel)
            if sub is not None:
                self._push(client, sub, log_time, data)

    def _advertise(self, topic: str, schema: str) -> int:
        channel = len(self._channels) + 1
        self._channels[topic] = channel
        spec = {
            "id": channel,
            "topic": topic,
            "encoding": "cdr",
            "schemaName": schema,
            "schema": self._schemas[schema],
            "schemaEncoding": "ros2msg",
        }
        self._advertised.append(spec)
        text = json.dumps({"op": "advertise", "channels": [spec]})
        for client in list(self._clients):
            self._control(client, text)
        return channel

    def _tell(self, text: str) -> None:
        # Once per reason, and a few reasons at most: a client retrying in a loop must not flood.
        if text in self._reported or len(self._reported) > _MAX_REPORTS:
            return
        self._reported.add(text)
        self._report(f"antleg: foxglove: {text}")


def _write_batch(ws: ServerConnection, frames: list[str | bytes]) -> int:
    """Frame `frames` with websockets' Sans-I/O protocol and write them in one call (one system
    call for a tick's messages, not one each: the sends were most of the stream's CPU time).
    Returns how many were message data."""
    protocol = ws.protocol
    data = 0
    for frame in frames:
        if isinstance(frame, str):
            protocol.send_text(frame.encode())
        else:
            protocol.send_binary(frame)
            data += frame[0] == 1
    chunks = protocol.data_to_send()
    ws.transport.write(b"".join(chunks))
    if chunks and not chunks[-1] and ws.transport.can_write_eof():  # the protocol ended the stream
        ws.transport.write_eof()
    return data


class _Quiet:
    """websockets' logger: a failed handshake or a dropped client is not a traceback."""

    def __getattr__(self, name: str) -> Callable[..., None]:
        return lambda *args, **kwargs: None


_QUIET: Any = _Quiet()


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
