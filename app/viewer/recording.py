"""Recordings that play in a browser without Python: a demo or a taught sequence as a `.viser` file.

A recording holds the 3-D scene only (the leg, the ground, the foot trail), not the GUI. It is
made offline on a private viser server that nobody connects to: every frame of the
trajectory is drawn through the same `LegScene` the app uses and viser's scene serializer
stores it with the time between frames. viser's wheel ships a single-file static client
(`viser/client/build/index.html`) that plays such a file from `?playbackPath=<url>`;
`serve_recording` serves the two on loopback (`antleg recording FILE.viser`).

Example:
    >>> from app import demos
    >>> from app.kinematics import Leg
    >>> from app.model import resolve_urdf
    >>> leg = Leg()
    >>> traj = demos.DEMOS["phase1-abduction"].trajectory(leg, duration_s=0.5)
    >>> data = record(leg, resolve_urdf(leg.spec), traj, fps=10.0)
    >>> len(data) > 10_000
    True
"""

from __future__ import annotations

import contextlib
import functools
import http.server
import io
import threading
from pathlib import Path

import numpy as np
import viser

from app.demos import Trajectory
from app.kinematics import Leg
from app.model import ModelFiles
from app.textfile import write_file
from app.viewer.camera import preset_view
from app.viewer.controller import LegController
from app.viewer.scene import LegScene

__all__ = ["DEFAULT_FPS", "RecordingServer", "record", "static_client", "write_recording"]

DEFAULT_FPS = 30.0
"""Frames a second in a recording: smooth in the player, a few hundred kB a minute."""
RECORDING_URL = "/recording.viser"


def record(leg: Leg, model: ModelFiles, traj: Trajectory, *, fps: float = DEFAULT_FPS) -> bytes:
    """The `.viser` bytes of `traj` drawn at `fps` frames a second (inputs interpolated)."""
    if not 1.0 <= fps <= 120.0:
        raise ValueError(f"fps must be within 1..120, got {fps}")
    if traj.first_problem is not None:
        raise ValueError(f"{traj.name or 'the motion'} leaves the workspace at {traj.first_problem}")
    with _quiet():  # viser prints a banner for every server; this one is private
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = LegScene(
            server, leg, model.urdf, joint_names=model.joints, on_drag=_ignore, generated=model.generated
        )
        scene.gizmo.visible = False  # nothing to drag in a recording
        # A recording is watched from any camera, so there is no view to place the labels for:
        # the channel labels stand on their shaft points.
        for label in scene.channel_labels:
            label.visible = True
        scene.trail_period_s = 0.0  # frames are virtual time: draw the trail on every one
        controller = LegController(leg)
        centre, radius = scene.leg_sphere(controller.pose.inputs)
        view = preset_view("three-quarter", centre=centre, radius=radius, fov=np.radians(45.0), aspect=1.6)
        server.initial_camera.fov = float(np.radians(45.0))
        server.initial_camera.look_at = view.look_at
        server.initial_camera.position = view.position
        serializer = server.get_scene_serializer()
        controller.subscribe(scene.show, replay=False)
        dt = 1.0 / fps
        times = np.arange(0.0, float(traj.t_s[-1]) + 0.5 * dt, dt)
        inputs = np.stack([np.interp(times, traj.t_s, traj.inputs[:, i]) for i in range(4)], axis=-1)
        for q in inputs:
            controller.set_inputs(q, source="recording")
            serializer.insert_sleep(dt)
        scene.close_labels()  # its thread places labels for tabs; a recording has none
        return serializer.serialize()
    finally:
        with _quiet():
            server.stop()


def _quiet() -> contextlib.AbstractContextManager[object]:
    return contextlib.redirect_stdout(io.StringIO())


def write_recording(path: str | Path, leg: Leg, model: ModelFiles, traj: Trajectory, **kwargs: float) -> Path:
    """`record` into a file; raises `OSError` when it cannot be written."""
    out = Path(path)
    write_file(out, record(leg, model, traj, **kwargs))
    return out


def static_client() -> Path:
    """viser's single-file static client (it plays `?playbackPath=<url>`)."""
    return Path(viser.__file__).parent / "client" / "build" / "index.html"


class RecordingServer:
    """Serves the static client and one recording on `host:port` (port 0: a free one)."""

    def __init__(self, recording: str | Path, *, host: str = "127.0.0.1", port: int = 0) -> None:
        self.recording = Path(recording)
        if not self.recording.is_file():
            raise FileNotFoundError(f"no such recording: {self.recording}")
        handler = functools.partial(_Handler, client=static_client(), recording=self.recording)
        self._httpd = http.server.ThreadingHTTPServer((host, port), handler)
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, daemon=True, name="antleg-recording"
        )
        self._thread.start()

    @property
    def url(self) -> str:
        """Where a browser plays the recording."""
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}/?playbackPath={RECORDING_URL}"

    def close(self) -> None:
        """Stop serving."""
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=2.0)


class _Handler(http.server.BaseHTTPRequestHandler):
    def __init__(self, *args: object, client: Path, recording: Path, **kwargs: object) -> None:
        self._files = {"/": (client, "text/html"), "/index.html": (client, "text/html")}
        self._files[RECORDING_URL] = (recording, "application/octet-stream")
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        if path not in self._files:
            self.send_error(404)
            return
        file, kind = self._files[path]
        data = file.read_bytes()
        self.send_response(200)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, format: str, *args: object) -> None:
        pass  # quiet: one line per request is noise in a terminal


def _ignore(*_: object) -> None:
    pass
