"""The hexapod app's Physics view: the walker's commands driving MuJoCo, drawn live.

Features:
- a **Physics** switch: the robot drawn is the simulated one (`app.physics.sim.Simulator`,
  stepped on its own thread at the gait clock's rate with exactly the targets the boards would
  get), the commanded robot a faint ghost (hips, knees and feet as lines)
- the ground's force on each foot as an arrow (`FORCE_MM_PER_N`)
- every servo as a dot on its leg's servo stack, tinted amber while it gives its full torque
- a plot of the static margin (the commanded centre of mass) beside the dynamic one (the centre
  of pressure of the contact forces against the loaded feet's polygon)
- a status line: simulated time, the simulated seconds it achieves per wall-clock second (a
  loaded machine runs the physics slower than real time: the status says so, beside what the
  physics alone could do), the loop gap, servos at their limit; a fall is named there ("FELL
  at 1.2 s: belly on the ground")
- a restart button that assembles the robot again where the walker stands

The physics steps every tick; the pages see it at `DISPLAY_HZ` at most, as they see the walk
(a software-rendered page busy with frames takes an E-STOP click late).

`app.viewer.hexapod.simrecording` draws a simulated walk the same way into a `.viser` file.
"""

from __future__ import annotations

import collections
import collections.abc
import math
import threading
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import viser

from app.hexapod.frames import BodyPose
from app.hexapod.polygon import support_polygon
from app.hexapod.robot import Robot
from app.model.urdf import ROOT_LINK, collision_boxes
from app.physics.sim import SimulationDiverged, Simulator
from app.physics.walk import FALL_TILT, LOADED_SHARE, dynamic_margin
from app.viewer.hexapod.clock import Clock
from app.viewer.hexapod.controller import HexapodController, HexFrame
from app.viewer.hexapod.scene import DISPLAY_PERIOD_S, MARGIN_COLOURS, HexapodScene, ScenePose, hex_colour
from app.viewer.panels.plots import PLOT_SECONDS
from app.viewer.scene import MM

__all__ = [
    "FORCE_MM_PER_N",
    "PhysicsDrawing",
    "PhysicsView",
    "ghost_segments",
    "scene_pose_of",
    "simulated_per_wall_s",
    "status_text",
]

Array = npt.NDArray[np.float64]

FORCE_MM_PER_N = 60.0
"""Arrow length per newton of ground force (a standing foot carries about 0.2 N)."""
GHOST = (150, 160, 175)
SERVO_IDLE = (110, 110, 120)
SERVO_LIMIT = (245, 150, 20)
FORCE = (30, 110, 220)
STATUS_EVERY = 5
"""Ticks between status-line updates (10 Hz at the 50 Hz clock)."""
RATE_WINDOW_S = 3.0
"""Wall-clock seconds over which the achieved simulated time per second is measured."""


def simulated_per_wall_s(samples: collections.abc.Sequence[tuple[float, float]]) -> float | None:
    """Simulated seconds per wall-clock second over `samples` of (wall s, simulated s); None
    until they span any wall time.

    Example:
        >>> simulated_per_wall_s([(10.0, 0.0), (11.0, 0.27), (12.0, 0.54)])
        0.27
    """
    if len(samples) < 2 or samples[-1][0] <= samples[0][0]:
        return None
    (w0, s0), (w1, s1) = samples[0], samples[-1]
    return round((s1 - s0) / (w1 - w0), 12)


def status_text(*, t_s: float, achieved: float | None, capacity: float, gap_m: float, saturated: int) -> str:
    """The Physics status line: simulated time, the simulated seconds per wall second achieved,
    what the physics alone could do, the loop gap and the servos at their limit.

    Example:
        >>> status_text(t_s=3.21, achieved=0.54, capacity=1.9, gap_m=2e-6, saturated=0).split(" · ")[:2]
        ['t = 3.2 s', '0.54 s simulated per wall second (slower than real time; the physics alone: 1.9×)']
    """
    if achieved is None:
        pace = "measuring its pace"
    else:
        lag = "real time" if achieved >= 0.98 else "slower than real time"
        pace = f"{achieved:.2f} s simulated per wall second ({lag}; the physics alone: {capacity:.1f}×)"
    return (
        f"t = {t_s:.1f} s · {pace} · loop gap {gap_m * 1e6:.1f} µm · "
        f"{saturated} of 24 servos at their torque limit"
    )


def servo_points_leg(robot: Robot) -> Array:
    """(6, 4, 3) a dot per servo along each leg's servo stack, in the body frame."""
    out = np.empty((6, 4, 3))
    for k, leg in enumerate(robot.legs):
        centre, size = collision_boxes(leg)[ROOT_LINK]
        ys = np.linspace(centre[1] - 0.35 * size[1], centre[1] + 0.35 * size[1], 4)
        local = np.column_stack([np.full(4, centre[0]), ys, np.full(4, centre[2] + size[2] / 2)])
        out[k] = local @ robot.mount_rotation[k].T + robot.mount_position[k]
    return out


class PhysicsDrawing:
    """The Physics view's own scene nodes: the ghost, the force arrows, the servo dots."""

    def __init__(self, server: viser.ViserServer, robot: Robot) -> None:
        self.robot = robot
        scene = server.scene
        self._servo_body = servo_points_leg(robot).reshape(24, 3)
        # A parent of our own under the scene's world, so that the view's follow shift moves it.
        self.root = scene.add_frame("/world/physics", show_axes=False)
        self.ghost = scene.add_line_segments(
            "/world/physics/ghost",
            np.zeros((1, 2, 3), np.float32),
            GHOST,
            thickness=2.0,
            thickness_units="screen",
            visible=False,
        )
        self.forces = scene.add_line_segments(
            "/world/physics/forces",
            np.zeros((1, 2, 3), np.float32),
            FORCE,
            thickness=4.0,
            thickness_units="screen",
            visible=False,
        )
        self.servos = scene.add_point_cloud(
            "/world/hexapod/body/physics_servos",
            points=(self._servo_body * MM).astype(np.float32),
            colors=np.tile(np.array(SERVO_IDLE, np.uint8), (24, 1)),
            point_size=2.5,
            point_shape="circle",
            visible=False,
        )

    @property
    def visible(self) -> bool:
        """Whether the nodes are shown."""
        return bool(self.ghost.visible)

    @visible.setter
    def visible(self, on: bool) -> None:
        for handle in (self.ghost, self.forces, self.servos):
            handle.visible = on

    def show(self, commanded: BodyPose, inputs: Array, feet: Array, forces: Array, saturated: Array) -> None:
        """Draw the ghost of the commanded robot, the foot forces and the servos' tint."""
        self.ghost.points = (ghost_segments(self.robot, commanded, inputs) * MM).astype(np.float32)
        tips = feet + forces * (FORCE_MM_PER_N / MM)
        self.forces.points = (np.stack([feet, tips], axis=1) * MM).astype(np.float32)
        colours = np.where(np.asarray(saturated).reshape(24, 1), SERVO_LIMIT, SERVO_IDLE).astype(np.uint8)
        self.servos.colors = colours


def ghost_segments(robot: Robot, pose: BodyPose, inputs: Array) -> Array:
    """(6·2 + 6, 2, 3) hip→knee and knee→foot of every leg and the body's rim, in the world (m)."""
    hips = robot.mount_position
    knees = np.empty((6, 3))
    feet = np.empty((6, 3))
    for leg, idx in robot.groups:
        state = leg.fk(np.asarray(inputs)[idx])
        knees[idx] = state.d1 * leg.femur
        feet[idx] = state.foot
    knees_w = pose.to_world(robot.to_body(knees))
    feet_w = pose.to_world(robot.to_body(feet))
    hips_w = pose.to_world(hips)
    order = np.argsort(np.arctan2(hips[:, 1], hips[:, 0]))
    rim = np.stack([hips_w[order], np.roll(hips_w[order], -1, axis=0)], axis=1)
    legs = np.concatenate([np.stack([hips_w, knees_w], 1), np.stack([knees_w, feet_w], 1)])
    return np.concatenate([legs, rim])


def scene_pose_of(sim: Simulator, margin: float) -> ScenePose:
    """What the hexapod scene draws of the simulated robot now: its links, its feet, the
    polygon of the loaded feet and its centre of mass, coloured by the dynamic margin."""
    return simulated_pose(
        sim.body_pose(), sim.joint_values(), sim.feet(), sim.foot_forces(), sim.centre_of_mass(), margin
    )


def simulated_pose(
    pose: BodyPose, joints: dict[str, Array], feet: Array, forces: Array, com: Array, margin: float
) -> ScenePose:
    """A `ScenePose` of a simulated state (see `scene_pose_of`)."""
    loaded = forces[:, 2] > 0.01
    return ScenePose(
        body=pose.matrix(),
        joints=joints,
        reachable=[True] * 6,
        feet=feet,
        contact=loaded,
        support=support_polygon(feet[loaded, :2]) if loaded.sum() >= 3 else np.zeros((0, 2)),
        com=com,
        margin=margin,
    )


class PhysicsView:
    """The Physics folder: the switch, the status line, the margin plot, restart.

    `commanded(frame)` is what the app draws of a frame (shown again when the switch goes off).

    While on, a clock of its own (the gait clock's rate) reads the controller's newest frame,
    sends its inputs to the simulator, steps one tick of physics and draws the result; the app
    then leaves the robot to it (`active`).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        robot: Robot,
        controller: HexapodController,
        scene: HexapodScene,
        commanded: Callable[[HexFrame], ScenePose],
        *,
        rate_hz: float = 50.0,
    ) -> None:
        self.server = server
        self._commanded = commanded
        self.robot = robot
        self.controller = controller
        self.scene = scene
        self.rate_hz = rate_hz
        self.drawing = PhysicsDrawing(server, robot)
        self.sim: Simulator | None = None
        self.fell = ""
        self.error = ""
        self._lock = threading.Lock()
        self._history: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=2000)
        self._ticks = 0
        self._busy_s = 0.0
        self._drawn_at = -math.inf
        """When (monotonic s) the simulated robot was last drawn."""
        self._pace: collections.deque[tuple[float, float]] = collections.deque()
        """(wall s, simulated s) at each status update over the last `RATE_WINDOW_S`."""
        gui = server.gui
        with gui.add_folder("Physics"):
            self.switch = gui.add_checkbox(
                "Physics", initial_value=False, hint="draw the robot MuJoCo simulates"
            )
            self.status = gui.add_html(_status_html("off: the robot drawn is the commanded one"))
            self.restart = gui.add_button("Restart physics", disabled=True)
            self.plot = gui.add_uplot(
                (np.zeros(2), np.zeros(2), np.zeros(2)),
                (
                    viser.uplot.Series(label="t (s)"),
                    viser.uplot.Series(
                        label="static (mm)", stroke=hex_colour(MARGIN_COLOURS["safe"]), width=2
                    ),
                    viser.uplot.Series(label="dynamic (mm)", stroke="#1e6edc", width=2),
                ),
                title="stability margin: static (CoM) and dynamic (CoP) (mm; below 0 it tips)",
                aspect=2.0,
                scales={"x": viser.uplot.Scale(time=False, auto=True)},
            )

        @self.switch.on_update
        def _(event: viser.GuiEvent) -> None:
            self.set_active(bool(self.switch.value))

        @self.restart.on_click
        def _(event: viser.GuiEvent) -> None:
            if self.active:
                self.set_active(False)
                self.set_active(True)

        self._frame: HexFrame = controller.frame
        controller.subscribe(self._on_frame, replay=False)
        self.clock = Clock(self._on_tick, rate_hz=rate_hz)

    @property
    def active(self) -> bool:
        """True while the simulated robot is the one drawn."""
        return self.sim is not None

    def _on_frame(self, frame: HexFrame) -> None:
        self._frame = frame  # the newest command; the physics clock reads it

    def set_active(self, on: bool) -> None:
        """Switch the physics on (assembled where the walker stands) or off."""
        with self._lock:
            if on and self.sim is None:
                pose = self._frame.tick.pose
                self.sim = Simulator(self.robot, start=BodyPose(pose.x, pose.y, yaw=pose.yaw))
                self.fell, self.error = "", ""
                self._history.clear()
                self._ticks, self._busy_s = 0, 0.0
                self._drawn_at = -math.inf
                self._pace.clear()
                self._pace.append((time.monotonic(), self.sim.time))
                self.drawing.visible = True
                self.restart.disabled = False
                self.clock.start()
            elif not on and self.sim is not None:
                self.clock.stop()
                self.sim = None
                self.drawing.visible = False
                self.restart.disabled = True
                self.status.content = _status_html("off: the robot drawn is the commanded one")
        if self.switch.value != on:
            self.switch.value = on
        if not on:  # the commanded robot again at once, not at the next frame
            self.scene.show(self._commanded(self._frame))

    def step(self) -> None:
        """One tick: the newest command into the simulator, then draw (the clock calls this)."""
        sim = self.sim
        if sim is None:
            return
        frame = self._frame
        tick = frame.tick
        began = time.perf_counter()
        try:
            sim.drive(tick.solution.inputs, 1.0 / self.rate_hz)
        except SimulationDiverged as exc:
            self.error = str(exc)
            self.status.content = _status_html(f"STOPPED: {exc}", alarm=True)
            self.clock.stop()
            return
        self._busy_s += time.perf_counter() - began
        self._ticks += 1
        feet, forces = sim.feet(), sim.foot_forces()
        dynamic = dynamic_margin(feet, forces, loaded_n=LOADED_SHARE * sim.robot.weight_n)
        pose = sim.body_pose()
        if not self.fell:
            if sim.belly_down():
                self.fell = f"FELL at {sim.time:.2f} s: belly on the ground"
            elif abs(pose.roll) > FALL_TILT or abs(pose.pitch) > FALL_TILT:
                self.fell = f"FELL at {sim.time:.2f} s: tipped over"
        now = time.monotonic()
        if now - self._drawn_at >= DISPLAY_PERIOD_S:
            self._drawn_at = now
            with self.server.atomic():
                self.scene.show(scene_pose_of(sim, dynamic))
                self.drawing.show(tick.pose, tick.solution.inputs, feet, forces, sim.saturated())
        self._history.append((sim.time, float(tick.stability.margin), dynamic))
        if self._ticks % STATUS_EVERY == 0:
            self._show_status(sim)
            self._draw_plot()

    def _on_tick(self, dt: float) -> None:
        del dt  # fixed steps: the simulated time advances by one tick whatever the wall clock did
        self.step()

    def _show_status(self, sim: Simulator) -> None:
        # What the physics alone could do (its own CPU time) is not what the view achieves: the
        # clock, the drawing and a loaded machine come on top. The status says both.
        capacity = (self._ticks / self.rate_hz) / self._busy_s if self._busy_s > 0 else float("inf")
        now = time.monotonic()
        self._pace.append((now, sim.time))
        while len(self._pace) > 2 and now - self._pace[1][0] >= RATE_WINDOW_S:
            self._pace.popleft()
        text = status_text(
            t_s=sim.time,
            achieved=simulated_per_wall_s(self._pace),
            capacity=capacity,
            gap_m=sim.max_gap,
            saturated=int(sim.saturated().sum()),
        )
        self.status.content = _status_html(
            f"{self.fell} · {text}" if self.fell else text, alarm=bool(self.fell)
        )

    def _draw_plot(self) -> None:
        recent = [h for h in self._history if self._history[-1][0] - h[0] <= PLOT_SECONDS]
        if len(recent) < 2:
            return
        h = np.array(recent)
        t = h[:, 0] - h[-1, 0]
        static = np.nan_to_num(h[:, 1] * 1e3, nan=0.0, neginf=0.0)
        dynamic = np.nan_to_num(h[:, 2] * 1e3, nan=0.0, neginf=0.0)
        self.plot.data = (t, static, dynamic)

    def close(self) -> None:
        """Stop the physics clock."""
        self.clock.stop()


def _status_html(text: str, *, alarm: bool = False) -> str:
    colour = "#c62828" if alarm else "#444"
    weight = "600" if alarm else "400"
    return f'<div style="font-size:0.85em;color:{colour};font-weight:{weight}">{_escape(text)}</div>'


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
