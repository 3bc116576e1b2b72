"""The hexapod app's folders: gait, velocity, body pose, stability plots, status and hardware.

Every widget talks to the `HexapodController` only; the controller pushes each `HexFrame` back
through `show()`. Values assigned from code fire `on_update` with no client, and are ignored
there, so no widget ever feeds another.
"""

from __future__ import annotations

import collections
import html
import math
import threading
import time

import numpy as np
import numpy.typing as npt
import viser
import viser.uplot

from app.viewer.hexapod.controller import GAITS, VELOCITY_LIMITS, HexapodController, HexFrame
from app.viewer.hexapod.scene import MARGIN_COLOURS, hex_colour, margin_colour
from app.viewer.panels.plots import PLOT_SECONDS, ShowPlots

__all__ = [
    "KEYS",
    "GaitPanel",
    "PlotPanel",
    "PosePanel",
    "StabilityPlots",
    "StatusPanel",
    "pose_refusal_html",
    "worst_leg",
]

VX_STEP_M_S = 0.005
YAW_STEP_RAD_S = math.radians(5.0)
KEYS = {
    # key: (what it does, dvx, dvy, dyaw); None for the stop key.
    "W": ("faster ahead (+5 mm/s)", VX_STEP_M_S, 0.0, 0.0),
    "S": ("slower, then back (−5 mm/s)", -VX_STEP_M_S, 0.0, 0.0),
    "A": ("turn left (+5 °/s)", 0.0, 0.0, YAW_STEP_RAD_S),
    "D": ("turn right (−5 °/s)", 0.0, 0.0, -YAW_STEP_RAD_S),
    "Q": ("step left (+5 mm/s sideways)", 0.0, VX_STEP_M_S, 0.0),
    "E": ("step right (−5 mm/s sideways)", 0.0, -VX_STEP_M_S, 0.0),
}
"""Keyboard driving (viser's command palette hotkeys); space stops."""
STOP_KEY = "space"
LEG_COLOURS = ("#d62728", "#ff7f0e", "#bcbd22", "#2ca02c", "#1f77b4", "#9467bd")


def _from_user(event: viser.GuiEvent) -> bool:
    # Assigning .value from Python fires on_update too, with no client: those are our own pushes.
    return event.client is not None


class GaitPanel:
    """Gait, its parameters, the θ3 policy, the commanded velocity and start/stop."""

    def __init__(self, server: viser.ViserServer, controller: HexapodController) -> None:
        gui = server.gui
        g = controller.frame.gait
        v = controller.frame.command
        with gui.add_folder("Gait"):
            self.gait = gui.add_dropdown("gait", tuple(GAITS), initial_value=g.name, hint="leg phase pattern")
            self.duty = gui.add_slider(
                "duty factor",
                min=0.5,
                max=0.9,
                step=0.01,
                initial_value=g.duty_factor,
                hint="stance share of a cycle",
            )
            self.height = gui.add_slider(
                "step height (mm)", min=0.0, max=15.0, step=0.5, initial_value=g.step_height_mm
            )
            self.stride = gui.add_slider(
                "stride (mm)",
                min=0.0,
                max=40.0,
                step=0.5,
                initial_value=g.stride_mm,
                hint="body travel per stance at the nominal speed; the velocity keeps its share of it",
            )
            self.period = gui.add_slider("period (s)", min=0.4, max=4.0, step=0.05, initial_value=g.period_s)
            self.start = gui.add_button("Start", color="green", hint="walk with the velocity below")
            self.stop = gui.add_button(
                "Stop", color="red", hint="slow down, finish the steps, stand", visible=False
            )
        v_max, yaw_max = VELOCITY_LIMITS[0] * 1e3, math.degrees(VELOCITY_LIMITS[1])
        with gui.add_folder("Velocity"):
            self.vx = gui.add_slider("vx (mm/s)", min=-v_max, max=v_max, step=1.0, initial_value=v.vx * 1e3)
            self.vy = gui.add_slider("vy (mm/s)", min=-v_max, max=v_max, step=1.0, initial_value=v.vy * 1e3)
            self.yaw = gui.add_slider(
                "yaw rate (°/s)", min=-yaw_max, max=yaw_max, step=1.0, initial_value=math.degrees(v.yaw_rate)
            )
            self.speed = gui.add_markdown("")
            self.keys = gui.add_markdown(keys_markdown())
        self._shown: tuple[object, object] | None = None
        """The gait and command last pushed: a frame that changes neither pushes nothing, so a
        tick never overwrites a choice the user has just made and the controller not yet seen."""
        self.commands = [
            gui.add_command(f"Hexapod: {what}", hotkey=key)  # type: ignore[arg-type]
            for key, (what, *_) in KEYS.items()
        ]
        self.stop_command = gui.add_command("Hexapod: stop", hotkey=STOP_KEY)
        for command, (_, dvx, dvy, dyaw) in zip(self.commands, KEYS.values(), strict=True):
            command.on_trigger(
                lambda _, dvx=dvx, dvy=dvy, dyaw=dyaw: controller.nudge(
                    dvx_m_s=dvx, dvy_m_s=dvy, dyaw_rad_s=dyaw
                )
            )
        self.stop_command.on_trigger(lambda _: controller.halt())

        def gait_changed(event: viser.GuiEvent) -> None:
            if not _from_user(event):
                return
            if event.target is self.gait:
                # The whole table of the chosen gait (as `antleg hexapod check --gait` walks it).
                controller.set_gait(name=str(self.gait.value))
                return
            controller.set_gait(
                duty=float(self.duty.value),
                step_height_m=float(self.height.value) * 1e-3,
                stride_m=float(self.stride.value) * 1e-3,
                period_s=float(self.period.value),
            )

        def velocity_changed(event: viser.GuiEvent) -> None:
            if _from_user(event):
                controller.set_velocity(
                    float(self.vx.value) * 1e-3,
                    float(self.vy.value) * 1e-3,
                    math.radians(float(self.yaw.value)),
                )

        for handle in (self.gait, self.duty, self.height, self.stride, self.period):
            handle.on_update(gait_changed)
        for handle in (self.vx, self.vy, self.yaw):
            handle.on_update(velocity_changed)
        self.start.on_click(lambda _: controller.start())
        self.stop.on_click(lambda _: controller.stop())

    def show(self, frame: HexFrame) -> None:
        """Push a frame to the widgets."""
        g, v = frame.gait, frame.command
        if self._shown != (g, v):
            self._shown = (g, v)
            _set(self.gait, g.name)
            _set(self.duty, round(g.duty_factor, 3))
            _set(self.height, round(g.step_height_mm, 2))
            _set(self.stride, round(g.stride_mm, 2))
            _set(self.period, round(g.period_s, 3))
            _set(self.vx, round(v.vx * 1e3, 2))
            _set(self.vy, round(v.vy * 1e3, 2))
            _set(self.yaw, round(math.degrees(v.yaw_rate), 2))
        if self.start.visible == frame.walking:
            self.start.visible = not frame.walking
            self.stop.visible = frame.walking
        text = frame.speed_text
        if text != self.speed.content:
            self.speed.content = text


def keys_markdown() -> str:
    """The keyboard's keys, as the panel lists them."""
    rows = [f"**{key}** {what}" for key, (what, *_) in KEYS.items()]
    return "Keys (click the 3-D view first): " + " · ".join([*rows, "**space** stop"])


class PosePanel:
    """The body pose offset as numbers (the gizmo sets the same), and Reset."""

    AXES = ("x (mm)", "y (mm)", "z (mm)", "roll (°)", "pitch (°)", "yaw (°)")

    def __init__(self, server: viser.ViserServer, controller: HexapodController) -> None:
        gui = server.gui
        self._names = controller.robot.names
        with gui.add_folder("Body pose"):
            self.boxes = [gui.add_number(label, 0.0, step=0.5) for label in self.AXES]
            # Right under the fields: a refused pose says why where it was typed, not only in
            # the status line at the top of the panel.
            self.refused = gui.add_html("")
            self.reset = gui.add_button("Reset pose", hint="back to the standing pose")
            self.ranges = gui.add_markdown(controller.ranges_markdown())

        def changed(event: viser.GuiEvent) -> None:
            if _from_user(event):
                controller.set_offset_mm_deg([float(b.value) for b in self.boxes])

        for box in self.boxes:
            box.on_update(changed)
        self.reset.on_click(lambda _: controller.reset_pose())

    def show(self, frame: HexFrame) -> None:
        """Push a frame to the widgets."""
        for box, value in zip(self.boxes, frame.offset_mm_deg, strict=True):
            _set(box, round(value, 2))
        text = pose_refusal_html(frame.refusal, frame.reachable, self._names)
        if text != self.refused.content:
            self.refused.content = text


def pose_refusal_html(refusal: str, reachable: npt.ArrayLike, names: tuple[str, ...]) -> str:
    """The Body pose folder's note on a refused pose: the legs that cannot reach it (the legs
    drawn red) and why the first cannot; '' when no pose is refused.

    Example:
        >>> names = ("front right", "middle right", "rear right", "rear left", "middle left", "front left")
        >>> why = "body pose refused: leg 2 (middle right): channel 1 beyond its stroke"
        >>> pose_refusal_html(why, [1, 0, 1, 1, 1, 1], names).split(">")[1].removesuffix("</div")
        'refused: leg 2 (middle right) cannot reach it: channel 1 beyond its stroke'
        >>> pose_refusal_html(why, [1, 0, 1, 0, 1, 1], names).split(">")[1].removesuffix("</div")
        'refused: legs 2 and 4 cannot reach it; leg 2 (middle right): channel 1 beyond its stroke'
    """
    prefix = "body pose refused: "
    if not refusal.startswith(prefix):
        return ""
    why = refusal.removeprefix(prefix)
    bad = [k for k, ok in enumerate(np.asarray(reachable, dtype=bool)) if not ok]
    if len(bad) == 1:
        head = f"leg {bad[0] + 1} ({names[bad[0]]})"
        text = f"refused: {head} cannot reach it: {why.removeprefix(head + ': ')}"
    elif bad:
        numbers = [str(k + 1) for k in bad]
        which = "all six legs" if len(bad) == 6 else f"legs {', '.join(numbers[:-1])} and {numbers[-1]}"
        text = f"refused: {which} cannot reach it; {why}"
    else:
        text = f"refused: {why}"
    return f'<div class="antleg-pose-refused" style="color:#c62828;font-weight:600">{html.escape(text)}</div>'


class StatusPanel:
    """One coloured line: walking or standing, the margin, and any refusal or scaling."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.line = server.gui.add_html("", order=-1)

    def show(self, frame: HexFrame) -> None:
        """Push a frame to the widgets."""
        text = status_html(frame)
        if text != self.line.content:
            self.line.content = text


def status_html(frame: HexFrame) -> str:
    """The status line: state, stability margin (coloured), and the reason of any refusal."""
    rgb = margin_colour(frame.margin_m, low_m=frame.margin_low_m)
    colour = hex_colour(rgb)
    state = f"walking · {frame.gait.name}" if frame.walking else "standing"
    margin = "no support" if not math.isfinite(frame.margin_m) else f"{frame.margin_m * 1e3:.1f} mm"
    parts = [
        '<div class="antleg-hex-status" style="font-weight:600">',
        f'<span style="color:{colour}">● margin {margin}</span> · {state}',
    ]
    if frame.min_margin_m is not None:
        parts.append(f" · cycle min {frame.min_margin_m * 1e3:.1f} mm")
    parts.append("</div>")
    for note in frame.notes:
        parts.append(f'<div style="color:#b26a00">{html.escape(note)}</div>')
    if frame.refusal:
        parts.append(f'<div style="color:#c62828;font-weight:600">● {html.escape(frame.refusal)}</div>')
    return "".join(parts)


class StabilityPlots:
    """One tab's stability plots: a show checkbox and two uPlot charts on `target.gui`, in the
    caller's folder, hidden until the checkbox is ticked (a hidden plot leaves the page)."""

    def __init__(self, target: viser.ViserServer | viser.ClientHandle) -> None:
        gui = target.gui
        hint = "draw the stability plots in this tab (they redraw ten times a second)"
        self.shown = ShowPlots(gui, hint=hint)
        self.show_plots = self.shown.box
        self.margin = self.shown.add(
            _plot(
                gui,
                "static stability margin (mm; below 0 it tips)",
                viser.uplot.Series(label="margin (mm)", stroke=hex_colour(MARGIN_COLOURS["safe"]), width=2),
            )
        )
        # One line, not six: the smallest stroke margin of any leg, and which leg it is.
        self.stroke = self.shown.add(
            _plot(
                gui,
                "smallest stroke margin of any leg (°)",
                viser.uplot.Series(label="worst leg (°)", stroke="#d62728", width=2),
            )
        )

    @property
    def live(self) -> bool:
        """Whether this tab wants plot data now."""
        return self.shown.on


_UNDER_THE_PLOTS = 1e9
"""The worst-leg line's place in the Stability folder (viser shows smaller orders first)."""


def _tab_key(target: viser.ViserServer | viser.ClientHandle) -> int:
    return target.client_id if isinstance(target, viser.ClientHandle) else -1


def _plot(gui: viser.GuiApi, title: str, series: viser.uplot.Series) -> viser.GuiUplotHandle:
    return gui.add_uplot(
        (np.zeros(2), np.zeros(2)),
        (viser.uplot.Series(label="t (s)"), series),
        title=title,
        aspect=2.0,
        scales={"x": viser.uplot.Scale(time=False, auto=True)},
    )


class PlotPanel:
    """The Stability folder: the leg nearest a stroke limit, and each tab's plots of the last
    seconds (stability margin, and the smallest stroke margin), shown on request.

    The history is the robot's; showing the plots is each tab's own. A tab that does not show
    them gets no plot data at all: measured in a page drawing on the CPU while the robot walks,
    the two plots redrawn ten times a second made its frames about 1.5× as long, and a click
    (E-STOP's) waits for the frame it lands in. A thread of its own redraws them at `plot_hz`.
    """

    def __init__(self, server: viser.ViserServer, names: tuple[str, ...], *, plot_hz: float = 10.0) -> None:
        self._history: collections.deque[tuple[float, float, np.ndarray]] = collections.deque(maxlen=2000)
        self._lock = threading.Lock()
        self._tabs: dict[int, StabilityPlots] = {}
        self.folder = server.gui.add_folder("Stability")
        with self.folder:
            # Under every tab's plots, which are added later (when the tab connects).
            self.worst = server.gui.add_markdown("", order=_UNDER_THE_PLOTS)
        self._names = names
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._loop, args=(1.0 / plot_hz,), name="antleg-hex-plots", daemon=True
        )
        self._thread.start()

    def add_tab(self, target: viser.ViserServer | viser.ClientHandle) -> StabilityPlots:
        """A tab's own plots (with the server: every tab's), fed by the plot thread."""
        with self.folder:
            plots = StabilityPlots(target)
        with self._lock:
            self._tabs[_tab_key(target)] = plots
        return plots

    def remove_tab(self, target: viser.ViserServer | viser.ClientHandle) -> None:
        """Stop feeding a closed tab's plots."""
        with self._lock:
            self._tabs.pop(_tab_key(target), None)

    def show(self, frame: HexFrame) -> None:
        """Record a frame (cheap; the plot thread draws)."""
        with self._lock:
            self._history.append((time.monotonic(), frame.margin_m, np.degrees(frame.stroke_margin)))

    def draw(self) -> bool:
        """Redraw the plots of every tab that shows them from the recent history; False when
        there is too little of it."""
        now = time.monotonic()
        with self._lock:
            recent = [h for h in self._history if now - h[0] <= PLOT_SECONDS]
            live = [plots for plots in self._tabs.values() if plots.live]
        if len(recent) < 2:
            return False
        t = np.array([h[0] - now for h in recent])
        stroke = np.array([h[2] for h in recent])
        if live:
            margin = np.nan_to_num(np.array([h[1] for h in recent]) * 1e3, nan=0.0)
            worst = np.min(stroke, axis=1)
            for plots in live:
                plots.margin.data = (t, margin)
                plots.stroke.data = (t, worst)
        text = worst_leg(stroke, self._names)
        if text != self.worst.content:
            self.worst.content = text
        return True

    def _loop(self, period: float) -> None:
        while not self._stop.wait(period):
            try:
                self.draw()
            except Exception:
                if self._stop.is_set():
                    return
                raise

    def close(self) -> None:
        """Stop the plot thread."""
        self._stop.set()
        self._thread.join(timeout=2.0)


def worst_leg(stroke_deg: np.ndarray, names: tuple[str, ...]) -> str:
    """Which leg is nearest a stroke limit now, and over the plotted seconds.

    Example:
        >>> worst_leg(np.array([[9.0, 4.0], [5.0, 8.0]]), ("front right", "middle right"))  # rows: time
        'nearest its stroke limit: **front right** 5.0° now; **middle right** 4.0° in the last 10 s'
    """
    now = int(np.argmin(stroke_deg[-1]))
    k, _ = np.unravel_index(int(np.argmin(stroke_deg)), stroke_deg.shape)
    low = int(np.argmin(stroke_deg[k]))
    return (
        f"nearest its stroke limit: **{names[now]}** {stroke_deg[-1, now]:.1f}° now; "
        f"**{names[low]}** {stroke_deg[k, low]:.1f}° in the last {PLOT_SECONDS:.0f} s"
    )


def _set(handle: viser.GuiInputHandle, value: object) -> None:
    # Assigning an unchanged value sends nothing, but the comparison is cheaper here.
    if handle.value != value:
        handle.value = value
