"""A raw websocket client that speaks viser's wire format: what a hostile page can send.

It connects as the app's own page would (its Origin, the token, viser's subprotocol), sends a
first camera message so viser counts it as a client, and then sends whatever message dicts a
test builds (msgpack, as viser's client does). Everything the server sends is drained in the
background and thrown away.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import msgspec
import viser
import websockets.exceptions
import websockets.sync.client

SUBPROTOCOL = f"viser-v{viser.__version__}"

CAMERA: dict[str, Any] = {
    "type": "ViewerCameraMessage",
    "wxyz": [1.0, 0.0, 0.0, 0.0],
    "position": [0.3, -0.3, 0.2],
    "fov": 1.0,
    "near": 0.01,
    "far": 100.0,
    "image_height": 600,
    "image_width": 800,
    "look_at": [0.0, 0.0, 0.0],
    "up_direction": [0.0, 0.0, 1.0],
}


def wait_for(predicate: Callable[[], bool], what: str, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.01)


class Page:
    """One raw client of `server` (a `GuardedViserServer`)."""

    def __init__(self, server: Any) -> None:
        port = server.get_port()
        token = server.policy.token
        path = f"/?token={token}" if token else "/"
        before = {c.client_id for c in server.get_clients().values()}
        self._ws = websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}{path}",
            additional_headers={"Origin": f"http://127.0.0.1:{port}"},
            subprotocols=[SUBPROTOCOL],
            origin=None,
            open_timeout=10,
            max_queue=None,
            max_size=None,
        )
        self.closed = threading.Event()
        self._drain = threading.Thread(target=self._drain_loop, daemon=True)
        self._drain.start()
        self.send(CAMERA)
        wait_for(lambda: set(server.get_clients()) - before, "the page to count as a client")
        (self.client_id,) = set(server.get_clients()) - before
        self.client = server.get_clients()[self.client_id]

    def _drain_loop(self) -> None:
        with contextlib.suppress(websockets.exceptions.ConnectionClosed, OSError):
            while True:
                self._ws.recv()
        self.closed.set()

    def send(self, message: dict[str, Any]) -> None:
        self._ws.send(msgspec.msgpack.encode(message))

    def barrier(self, timeout: float = 120.0) -> None:
        """Until the server has taken every message this page sent so far: viser handles one
        page's messages in order, so a camera message with a new field of view, once seen,
        comes after all of them."""
        self._fov = getattr(self, "_fov", CAMERA["fov"]) * 0.999
        self.send({**CAMERA, "fov": self._fov})
        wait_for(lambda: abs(self.client.camera.fov - self._fov) < 1e-12, "the server to catch up", timeout)

    def send_raw(self, data: bytes | str) -> None:
        self._ws.send(data)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._ws.close()
        self._drain.join(timeout=5)


@contextlib.contextmanager
def page(server: Any) -> Iterator[Page]:
    p = Page(server)
    try:
        yield p
    finally:
        p.close()


def update(uuid: str, **updates: Any) -> dict[str, Any]:
    return {"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates}


def click(uuid: str) -> dict[str, Any]:
    return update(uuid, value=True)


NAN, INF = math.nan, math.inf
