"""antleg's browser app: the URDF leg with a draggable foot, servo sliders and live IK.

Features:
- translation gizmo at the foot; IK on every drag event; the leg stops at the workspace edge
- one slider per channel (deg) with its pulse (µs); FK moves the leg and the gizmo
- θ3 slider and policy (manual, hold, maximise force, maximise stroke margin)
- readouts: foot, θ1..θ4, stroke and singularity margins, force along −z
- several browsers share one leg; every update is serialised under one lock; what a tab
  looks at (camera, highlight, labels, clouds, plot pause) is its own
- E-STOP on the Escape key (viser's command palette); mirroring to a board starts off
"""

from __future__ import annotations

import math
import threading

import numpy as np
import viser

from app.hardware.bridge import Bridge
from app.kinematics import Leg
from app.model import ModelFiles
from app.viewer.camera import cover, preset_view
from app.viewer.controller import DEFAULT_STRAIGHT_MARGIN, LegController, Policy, Pose
from app.viewer.pacing import Pacer
from app.viewer.panels.demos import DemoPanel
from app.viewer.panels.hardware import HardwarePanel
from app.viewer.panels.motion import FootPanel, ServoPanel, Theta3Panel
from app.viewer.panels.plots import TabPlots
from app.viewer.panels.readouts import ReadoutPanel
from app.viewer.panels.sheet import SheetFold
from app.viewer.panels.view import OPENING, TabView, ViewPanel
from app.viewer.panels.workspace import WorkspacePanel
from app.viewer.scene import MM, LegScene

__all__ = ["OPENING_ASPECT", "OPENING_FOV", "SHARED_TAB", "LegApp"]

SHARED_TAB = -1
"""`LegApp.tabs` key of a view opened on the server itself (every tab's)."""

OPENING_FOV = math.radians(45.0)
"""Vertical field of view of a new tab: narrow enough that the hip is not distorted."""
OPENING_ASPECT = 1.6
"""The window the initial camera is framed for (1280×800); each tab is framed again for its own
canvas as it connects, and as that canvas changes shape (`app.viewer.framing`)."""


class LegApp:
    """The whole app on one viser server (which may already be running)."""

    def __init__(
        self,
        server: viser.ViserServer,
        leg: Leg,
        model: ModelFiles,
        *,
        policy: Policy = "manual",
        compute_workspace: bool = True,
        bridge: Bridge | None = None,
        straight_margin: float = DEFAULT_STRAIGHT_MARGIN,
    ) -> None:
        self.server = server
        self.controller = LegController(leg, policy=policy, straight_margin=straight_margin)
        # No share button: a public tunnel would hand the robot to anyone with the link.
        server.gui.configure_theme(
            control_width="large", dark_mode=False, show_logo=False, show_share_button=False
        )
        label = f"antleg · {leg.spec.name}"
        server.gui.set_panel_label(label)
        reach_mm = (leg.femur + leg.tibia) * MM
        self.scene = LegScene(
            server,
            leg,
            model.urdf,
            joint_names=model.joints,
            on_drag=self._on_drag,
            generated=model.generated,
        )
        # The opening view: three-quarter from the front left, the whole leg in frame.
        camera = server.initial_camera
        camera.fov = OPENING_FOV
        centre, radius = self.scene.leg_sphere(self.controller.pose.inputs)
        # A browser window is wider than tall, and the panel floats over its right edge (as at
        # 1280×800): the leg is framed in the part the panel and E-STOP leave free.
        right, below, above = cover(1280.0, 1280.0 / OPENING_ASPECT)
        opening = preset_view(
            OPENING,
            centre=centre,
            radius=radius,
            fov=OPENING_FOV,
            aspect=OPENING_ASPECT,
            covered=right,
            covered_below=below,
            covered_above=above,
        )
        camera.look_at = opening.look_at
        camera.position = opening.position
        camera.near = 1.0
        camera.far = 50.0 * reach_mm

        self.view = ViewPanel(server, self.scene, pose=lambda: self.controller.pose)
        self.foot = FootPanel(server, self.controller)
        self.servos = ServoPanel(server, self.controller, leg)
        self.theta3 = Theta3Panel(server, self.controller)
        self.readouts = ReadoutPanel(server)
        self.workspace = WorkspacePanel(server, self.controller, compute_now=compute_workspace)
        self.view.watch(self.workspace)
        self.demos = DemoPanel(server, self.controller, model=model)
        self.hardware = HardwarePanel(
            server, self.controller, on_leg_changed=self._leg_changed, bridge=bridge, panel_label=label
        )
        # During a drag the leg and the foot fields answer every event; the other numbers
        # follow 50 ms later, 20 times a second (app/viewer/pacing.py says why).
        self.panels = Pacer(self._show_panels, lock=self.controller.lock)
        self._stop = threading.Event()
        self._tabs_lock = threading.Lock()
        self.tabs: dict[int, tuple[TabView, TabPlots]] = {}
        """Client id → that tab's own view and plots."""
        self.folds: dict[int, SheetFold] = {}
        """Client id → that tab's fold of its phone panel to a bar."""
        server.on_client_connect(self._tab_opened)
        server.on_client_disconnect(self._tab_closed)
        self.controller.subscribe(self._show)

    @property
    def leg(self) -> Leg:
        """The leg as calibrated now (the controller's)."""
        return self.controller.leg

    def _on_drag(self, phase: str, target_m: np.ndarray) -> None:
        if phase == "end":
            with self.controller.lock:
                pose = self.controller.drag_end()
                self.scene.drag_ended(pose)
                self.panels.flush()
                self.theta3.show(pose, force=True)  # the window skipped during the drag
            return
        self.controller.drag_to(target_m)

    def open_tab(self, target: viser.ViserServer | viser.ClientHandle) -> tuple[TabView, TabPlots]:
        """A tab's own view and plots (the server as `target`: one view every tab shares, for
        the benchmarks and the tests without a browser)."""
        view = TabView(
            target, panel=self.view, scene=self.scene, workspace=self.workspace, controller=self.controller
        )
        plots = self.demos.add_plots(target)
        key = target.client_id if isinstance(target, viser.ClientHandle) else SHARED_TAB
        with self._tabs_lock:
            self.tabs[key] = (view, plots)
        return view, plots

    def _tab_opened(self, client: viser.ClientHandle) -> None:
        self.open_tab(client)
        fold = SheetFold(client, estop_id=self.hardware.estop._impl.uuid, on_change=self._sheet_folded)
        with self._tabs_lock:
            self.folds[client.client_id] = fold
        self.scene.attach_labels(client)
        self.scene.relabel(self.controller.pose)
        # Framed for this tab's own canvas (the initial camera is made for 1280×800), and kept
        # framed as the canvas changes shape until the user moves the camera.
        self.view.open(client)

    def _sheet_folded(self, client: viser.ClientHandle, folded: bool) -> None:
        self.view.framer.fold(client, folded)

    def _tab_closed(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self.tabs.pop(client.client_id, None)
            self.folds.pop(client.client_id, None)
        self.view.framer.close(client.client_id)
        if tab is not None:
            tab[0].close()
            self.demos.remove_plots(tab[1])

    def _show(self, pose: Pose) -> None:
        # Under the controller's lock: every client sees the same sequence of poses.
        with self.server.atomic():
            self.scene.show(pose)
            self.foot.show(pose)  # what a drag moves answers with the leg; the rest is paced
            self.panels.offer(pose)
            self.demos.show(pose)
            with self._tabs_lock:
                views = [view for view, _ in self.tabs.values()]
            for view in views:
                view.show(pose)
        # Last, outside the GUI batch: the bridge only takes the newest command and returns.
        self.hardware.show(pose)

    def _show_panels(self, pose: Pose) -> None:
        with self.server.atomic():
            self.servos.show(pose)
            self.theta3.show(pose)
            self.readouts.show(pose)
        self.scene.relabel(pose)  # labels follow the pose at the panels' pace, off the drag path

    def _leg_changed(self, leg: Leg) -> None:
        # A new calibration (trim, direction): same geometry, new pulses.
        with self.controller.lock:
            self.controller.leg = leg
            self.controller.set_inputs(self.controller.pose.inputs, source="calibration")

    def wait(self) -> None:
        """Serve until interrupted (Ctrl-C) or `stop()`."""
        try:
            while not self._stop.wait(0.5):
                pass
        finally:
            self.close()

    def close(self) -> None:
        """Stop the app's threads, the bridge and the server."""
        self.panels.close()
        self.scene.close_labels()
        self.workspace.close()
        self.demos.close()
        self.hardware.close()
        self.server.stop()

    def stop(self) -> None:
        """End `wait()`."""
        self._stop.set()
