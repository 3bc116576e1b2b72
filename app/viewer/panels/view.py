"""The View folder: what one browser tab looks at.

Every setting here is the tab's own (viser's per-client handles): the camera (presets,
"Frame the leg", "Frame the workspace"), the highlighted subsystem, the joint labels, which
workspace cloud is drawn and how it is coloured. The leg itself (pose, θ3, demos, teach list,
hardware) is shared by every tab. Framing fits the part of the canvas the panel leaves free,
and keeps a refused target (the red marker) in view.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np
import viser

from app.kinematics.channels import describe_motion, foot_motion
from app.viewer.camera import PRESETS, Preset, View, bounding_sphere
from app.viewer.controller import LegController, Pose
from app.viewer.framing import Framer, initial_view
from app.viewer.panels.presets import CameraButtons
from app.viewer.panels.workspace import CloudView, WorkspacePanel
from app.viewer.scene import HIGHLIGHTS, MM, Highlight, LegScene

__all__ = ["MOTION_CHOICES", "OPENING", "TabView", "ViewPanel"]

NO_WORKSPACE = "the workspace is still being computed (Workspace folder)"
OPENING: Preset = "three-quarter"
"""The view a new tab opens on."""


class ViewPanel:
    """The View folder; its camera buttons move the clicking tab's camera only, and each tab's
    camera is kept framed by the rule it was last framed by as its canvas changes shape, until
    the user moves it (`app.viewer.framing`)."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: LegScene,
        *,
        pose: Callable[[], Pose],
    ) -> None:
        self._scene = scene
        self._pose = pose
        self._workspace: WorkspacePanel | None = None
        self.framer = Framer(self.sphere, home=initial_view(server))
        """Every tab's framing of the leg."""
        gui = server.gui
        self.folder = gui.add_folder("View")
        with self.folder:
            self.buttons = CameraButtons(gui, self.framer, subject="leg")
            self.frame_workspace = gui.add_button("Frame the workspace", disabled=True, hint=NO_WORKSPACE)
        self.presets, self.frame = self.buttons.presets, self.buttons.frame

        @self.frame_workspace.on_click
        def _(event: viser.GuiEvent) -> None:
            ws = self._workspace.result if self._workspace is not None else None
            if event.client is not None and ws is not None:
                sphere = bounding_sphere(ws.points_free * MM)
                self.framer.refit(event.client, subject=lambda: sphere)

    def open(self, client: viser.ClientHandle) -> None:
        """A new tab: the opening view, framed for its own canvas and kept so."""
        self.framer.look_from(client, PRESETS[OPENING])

    def watch(self, workspace: WorkspacePanel) -> None:
        """Frame the workspace once it is computed (the Workspace folder comes after this one)."""
        self._workspace = workspace
        workspace.subscribe(self._workspace_ready)

    def sphere(self) -> tuple[np.ndarray, float]:
        """What framing keeps in view: the leg, and a refused target (the red marker)."""
        pose = self._pose()
        centre, radius = self._scene.leg_sphere(pose.inputs)
        if pose.target_reachable:
            return centre, radius
        target = np.asarray(pose.target) * MM
        return _enclose(centre, radius, target, margin=0.05 * radius)

    def preset(self, name: Preset, camera: viser.CameraHandle, *, folded: bool = False) -> View:
        """The camera of preset `name` that frames the leg for this client's lens and panel
        (`folded`: a phone's sheet folded to a bar)."""
        if name not in PRESETS:
            raise ValueError(f"unknown view {name!r}")
        return self.framer.view(PRESETS[name], camera, folded=folded)

    def _workspace_ready(self) -> None:
        ready = self._workspace is not None and self._workspace.result is not None
        self.frame_workspace.disabled = not ready
        self.frame_workspace.hint = "fit the θ3-free workspace in view" if ready else NO_WORKSPACE


class TabView:
    """One tab's own view settings, under the View folder (with the server as `target`: every
    tab's, as the benchmarks and the tests without a browser use it)."""

    def __init__(
        self,
        target: viser.ViserServer | viser.ClientHandle,
        *,
        panel: ViewPanel,
        scene: LegScene,
        workspace: WorkspacePanel,
        controller: LegController,
    ) -> None:
        self._target = target
        self._scene = scene
        client = target if isinstance(target, viser.ClientHandle) else None
        self._client = client
        gui = target.gui
        with panel.folder:
            self.highlight = gui.add_dropdown(
                "highlight",
                tuple(HIGHLIGHTS),
                initial_value="none",
                hint="draw one subsystem, fade the rest: the femur five-bar (ch1, ch2), "
                "the crank five-bar (ch3, ch4) or the parallelogram",
            )
            self.joint_labels = gui.add_checkbox(
                "joint labels", False, hint="A1 hip, B1 knee, B2, C2, C1 foot"
            )
            self.motion = gui.add_dropdown(
                "foot motion of",
                MOTION_CHOICES,
                initial_value="none",
                hint="an arrow at the foot: where it goes when this channel alone turns by +1° "
                "(from the leg's Jacobian at the pose shown)",
            )
            self.motion_text = gui.add_html("")
            self.clouds = CloudView(target, workspace, controller)
        self._controller = controller
        self._motion_lock = threading.Lock()
        self._arrow: viser.ArrowsHandle | None = None

        @self.highlight.on_update
        def _(_: viser.GuiEvent) -> None:
            which: Highlight = self.highlight.value  # type: ignore[assignment]
            scene.highlight(which, client=client)

        @self.joint_labels.on_update
        def _(_: viser.GuiEvent) -> None:
            scene.show_joint_labels(bool(self.joint_labels.value), client=client)

        @self.motion.on_update
        def _(_: viser.GuiEvent) -> None:
            with controller.lock:
                self._show_motion(controller.pose)

    @property
    def motion_channel(self) -> int | None:
        """The channel whose foot motion the arrow shows (None: no arrow)."""
        value = self.motion.value
        return int(value[2:]) if value in MOTION_CHOICES[1:] else None

    def show(self, pose: Pose) -> None:
        """Follow the pose where this tab's view depends on it (the current-θ3 slice, the arrow)."""
        self.clouds.show(pose)
        if self.motion_channel is not None:
            self._show_motion(pose)

    def _show_motion(self, pose: Pose) -> None:
        channel = self.motion_channel
        with self._motion_lock:
            if channel is None:
                if self._arrow is not None:
                    self._arrow.visible = False
                if self.motion_text.content:
                    self.motion_text.content = ""
                return
            v = foot_motion(self._controller.leg, pose.inputs, channel)
            speed = float(np.linalg.norm(v))
            text = f'<div style="font-size:13px">ch{channel}: {describe_motion(v)}</div>'
            if text != self.motion_text.content:
                self.motion_text.content = text
            if speed < 1e-9:
                if self._arrow is not None:
                    self._arrow.visible = False
                return
            if self._arrow is None:
                reach_mm = (self._controller.leg.femur + self._controller.leg.tibia) * MM
                self._arrow = self._target.scene.add_arrows(
                    "/foot_motion",
                    points=np.array([[[0.0, 0.0, 0.0], [ARROW_LENGTH * reach_mm, 0.0, 0.0]]]),
                    colors=ARROW_COLOUR,
                    shaft_radius=0.008 * reach_mm,
                    head_radius=0.02 * reach_mm,
                    head_length=0.06 * reach_mm,
                )
            self._arrow.position = tuple(c * MM for c in pose.foot)
            self._arrow.wxyz = _turn_x_to(v / speed)
            self._arrow.visible = True

    def close(self) -> None:
        """The tab has gone: forget its variants and stop listening."""
        self.clouds.close()
        if self._client is not None:
            self._scene.forget(self._client.client_id)


MOTION_CHOICES = ("none", "ch1", "ch2", "ch3", "ch4")
ARROW_LENGTH = 0.4
"""The foot-motion arrow's length, as a fraction of the leg's reach (it shows a direction)."""
ARROW_COLOUR = (90, 30, 170)
"""Violet: apart from the gizmo's red, green and blue and the trail's orange."""


def _turn_x_to(u: np.ndarray) -> tuple[float, float, float, float]:
    """The (w, x, y, z) quaternion that turns +x onto the unit vector `u`."""
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, u))
    if c < -1.0 + 1e-12:
        return (0.0, 0.0, 0.0, 1.0)  # half a turn about z
    axis = np.cross(x, u)
    w = math.sqrt(0.5 * (1.0 + c))
    axis = axis / (2.0 * w)
    return (w, float(axis[0]), float(axis[1]), float(axis[2]))


def _enclose(
    centre: np.ndarray, radius: float, point: np.ndarray, *, margin: float
) -> tuple[np.ndarray, float]:
    """The smallest sphere holding the sphere (centre, radius) and a ball of `margin` at `point`."""
    d = float(np.linalg.norm(point - centre))
    if d + margin <= radius:
        return centre, radius
    r = 0.5 * (d + margin + radius)
    return centre + (point - centre) * ((r - radius) / d), r
