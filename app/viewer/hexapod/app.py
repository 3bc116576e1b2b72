"""antleg's hexapod app: six legs on a body walking in the browser.

Features:
- the body and every link of all six legs (one batched mesh per link), the ground, the feet
- a body-pose gizmo (translation and rotation) with the feet planted; a pose some leg cannot
  reach is refused and those legs turn red
- gait (tripod, ripple, wave), duty factor, step height, stride, period; velocity vx, vy, yaw
  rate; start and stop; a fixed-rate gait clock (50 Hz by default)
- the support polygon and the centre-of-mass projection on the ground, coloured by the static
  stability margin; plots of the margin and of each leg's stroke margin
- a Hardware folder for the robot's boards as one body, E-STOP and Disarm above every folder
- a Physics switch: the robot MuJoCo simulates, driven by the walker (`physics.PhysicsView`)

The gait clock drives the boards on every tick, but the pages see the walk at `DISPLAY_HZ` at
most: a tick's frame is held `DISPLAY_PERIOD_S` for newer ones (`app.viewer.pacing.Pacer`), then
the newest is drawn in one batch. A frame of six walking legs is some 35 messages; at the gait's
rate (~1,800 a second at 50 Hz) a software-rendered page spent seconds on each animation frame
and took an E-STOP click that late. Every other frame (E-STOP, stop, a pose, a gait) is drawn at
once, and drops the tick held before it.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np
import viser

from app.hardware.observer import BoardObserver
from app.hexapod.robot import Robot
from app.model import resolve_urdf
from app.viewer.camera import View, bounding_sphere
from app.viewer.framing import Framer, initial_view
from app.viewer.hexapod.controller import MARGIN_LOW_M, HexapodController, HexFrame
from app.viewer.hexapod.hardware import HexHardwarePanel
from app.viewer.hexapod.links import LinkChain
from app.viewer.hexapod.panels import GaitPanel, PlotPanel, PosePanel, StatusPanel
from app.viewer.hexapod.physics import PhysicsView
from app.viewer.hexapod.scene import DISPLAY_HZ, DISPLAY_PERIOD_S, HexapodScene, ScenePose
from app.viewer.pacing import Pacer
from app.viewer.panels.presets import BUTTONS, CameraButtons
from app.viewer.panels.sheet import SheetFold
from app.viewer.scene import MM

__all__ = ["DISPLAY_HZ", "DISPLAY_PERIOD_S", "HexapodApp", "mount_matrices"]

TICK_SOURCES = frozenset({"tick"})
"""The frames that come as a stream: the gait clock's."""


def mount_matrices(robot: Robot) -> np.ndarray:
    """(6, 4, 4) each leg's frame in the body frame (a mirrored leg's has a reflection)."""
    T = np.tile(np.eye(4), (6, 1, 1))
    T[:, :3, :3] = robot.mount_rotation
    T[:, :3, 3] = robot.mount_position
    return T


class HexapodApp:
    """The whole hexapod app on one viser server (which may already be running)."""

    def __init__(
        self,
        server: viser.ViserServer,
        robot: Robot,
        *,
        rate_hz: float = 50.0,
        board_observers: Sequence[BoardObserver | None] | None = None,
    ) -> None:
        self.server = server
        self.robot = robot
        files = {id(leg): resolve_urdf(leg.spec) for leg in robot.legs}
        if len({f.urdf for f in files.values()}) != 1:
            # One batch per link needs one model; legs from different leg files would need one each.
            raise ValueError("the hexapod view needs one leg file shared by all six legs")
        model = next(iter(files.values()))
        self.chain = LinkChain.load(model.urdf, joint_names=model.joints)
        self.controller = HexapodController(robot, rate_hz=rate_hz)
        # No share button: a public tunnel would hand the robot to anyone with the link.
        server.gui.configure_theme(
            control_width="large", dark_mode=False, show_logo=False, show_share_button=False
        )
        label = f"antleg · {robot.name}"
        server.gui.set_panel_label(label)
        radius_mm = float(np.max(np.linalg.norm(robot.mount_position[:, :2], axis=1))) * MM
        height_mm = robot.height * MM
        server.initial_camera.look_at = (0.0, 0.0, 0.5 * height_mm)
        server.initial_camera.position = (1.45 * radius_mm, -1.9 * radius_mm, 0.95 * radius_mm + height_mm)
        server.initial_camera.near = 1.0
        server.initial_camera.far = 100.0 * radius_mm
        self._opening_direction = np.subtract(server.initial_camera.position, server.initial_camera.look_at)

        self.scene = HexapodScene(
            server,
            self.chain,
            mount_matrices(robot),
            body_height_m=robot.height,
            margin_low_m=MARGIN_LOW_M,
            on_pose_drag=self._on_pose_drag,
        )
        self.status = StatusPanel(server)
        self.gait = GaitPanel(server, self.controller)
        self.pose = PosePanel(server, self.controller)
        self.plots = PlotPanel(server, robot.names)
        self.hardware = HexHardwarePanel(
            server,
            robot,
            self.controller,
            rate_hz=rate_hz,
            board_observers=board_observers,
            panel_label=label,
        )
        # Physics: while on, its own clock draws the simulated robot (see `_show`).
        self.physics = PhysicsView(
            server, robot, self.controller, self.scene, self.scene_pose, rate_hz=rate_hz
        )
        self._stop = threading.Event()
        self.display = Pacer(
            self._draw, lock=self.controller.lock, period_s=DISPLAY_PERIOD_S, continuous=TICK_SOURCES
        )
        self.framer = Framer(self.robot_sphere, home=initial_view(server))
        """Every tab's framing of the robot, kept as its canvas changes shape."""
        with server.gui.add_folder("View", expand_by_default=False):
            self.camera = CameraButtons(
                server.gui,
                self.framer,
                subject="robot",
                directions={**BUTTONS, "¾ view": self._opening_direction},
            )
        self._tabs_lock = threading.Lock()
        self.folds: dict[int, SheetFold] = {}
        """Client id → that tab's fold of its phone panel to a bar."""
        self.controller.subscribe(self._show)
        server.on_client_connect(self._tab_opened)
        server.on_client_disconnect(self._tab_closed)

    def robot_sphere(self) -> tuple[np.ndarray, float]:
        """Centre and radius (mm) of a sphere round the robot where the page draws it (the world
        shifted under the body, `HexapodScene.follow`): its hips and its feet."""
        tick = self.controller.frame.tick
        hips = tick.pose.matrix()[:3, :3] @ self.robot.mount_position.T + tick.pose.matrix()[:3, 3:4]
        points = np.vstack([hips.T, tick.solution.feet_world]) * MM
        return bounding_sphere(points + self.scene.shift_mm)

    def opening_view(self, camera: viser.CameraHandle, *, folded: bool = False) -> View:
        """The opening direction, the robot framed in the part of this tab's canvas that the
        panel leaves free (at the right, or above a phone's bottom sheet; `folded`: the sheet
        folded to its bar)."""
        return self.framer.view(self._opening_direction, camera, folded=folded)

    def _tab_opened(self, client: viser.ClientHandle) -> None:
        self.plots.add_tab(client)
        fold = SheetFold(client, estop_id=self.hardware.safety.estop._impl.uuid, on_change=self.framer.fold)
        with self._tabs_lock:
            self.folds[client.client_id] = fold
        # Kept framed as the canvas changes shape (its first report can come before the page's
        # layout has settled), until the user moves the camera.
        self.framer.look_from(client, self._opening_direction)

    def _tab_closed(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            self.folds.pop(client.client_id, None)
        self.framer.close(client.client_id)
        self.plots.remove_tab(client)

    def _on_pose_drag(self, phase: str, body_world: np.ndarray) -> None:
        if phase == "end":
            self.scene.drag_ended(self.controller.frame.tick.pose.matrix())
            return
        self.controller.set_offset_matrix(body_world)

    def scene_pose(self, frame: HexFrame) -> ScenePose:
        """What the scene draws of `frame`."""
        tick = frame.tick
        return ScenePose(
            body=tick.pose.matrix(),
            joints=frame.joints,
            reachable=frame.reachable,
            feet=tick.solution.feet_world,
            contact=tick.contact,
            support=tick.stability.polygon,
            com=tick.stability.com,
            margin=frame.margin_m,
        )

    def _show(self, frame: HexFrame) -> None:
        # Under the controller's lock. The boards take every frame, at the gait's own rate; the
        # pages a tick's frame a display period later, as the newest by then.
        self.display.offer(frame)
        self.plots.show(frame)
        self.hardware.show(frame)

    def _draw(self, frame: HexFrame) -> None:
        # Under the controller's lock too: every client sees the same sequence of frames.
        pose = self.scene_pose(frame)
        with self.server.atomic():
            if not self.physics.active:  # physics: the simulated robot is drawn instead
                self.scene.show(pose)
            self.status.show(frame)
            self.gait.show(frame)
            self.pose.show(frame)

    def wait(self) -> None:
        """Serve until interrupted (Ctrl-C) or `stop()`."""
        try:
            while not self._stop.wait(0.5):
                pass
        finally:
            self.close()

    def close(self) -> None:
        """Stop the gait clock, the physics, the plot thread and the server."""
        self.physics.close()
        self.controller.close()
        self.display.close()
        self.plots.close()
        self.hardware.close()
        self.server.stop()

    def stop(self) -> None:
        """End `wait()`."""
        self._stop.set()
