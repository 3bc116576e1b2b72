"""The Demos folder: the paper's phase patterns and IK paths, teach and replay, CSV, live plots.

The player ticks on its own thread and feeds the controller like any other input, so whatever
plays reaches the scene, the GUI and (when mirroring) the board through the same path.
"""

from __future__ import annotations

import collections
import html
import threading
import time

import numpy as np
import viser

from app import demos
from app.model import ModelFiles
from app.player import Player, UnplayableError
from app.viewer import recording
from app.viewer.controller import LegController, Pose
from app.viewer.panels.plots import PLOT_SECONDS, STYLES, TabPlots

__all__ = ["STYLES", "DemoPanel", "plot_data"]


class DemoPanel:
    """Pick a demo, check it, play it; capture poses and replay them; plots of the last seconds."""

    def __init__(
        self,
        server: viser.ViserServer,
        controller: LegController,
        *,
        model: ModelFiles | None = None,
        plot_hz: float = 10.0,
    ) -> None:
        self._server = server
        self._controller = controller
        self._taught: list[demos.Pose] = []
        self._last: demos.Trajectory | None = None
        self._history: collections.deque[tuple[float, Pose]] = collections.deque(maxlen=2000)
        self.player = Player(self._on_sample, rate_hz=50.0, on_finish=self._on_finish)
        gui = server.gui
        labels = {spec.label: name for name, spec in demos.DEMOS.items()}
        self._by_label = labels
        with gui.add_folder("Demos", expand_by_default=False):
            self.choice = gui.add_dropdown("demo", tuple(labels), initial_value=next(iter(labels)))
            self._params_folder = gui.add_folder("parameters")
            self._params: dict[str, viser.GuiNumberHandle] = {}
            self.loop = gui.add_checkbox("loop", False)
            self.play = gui.add_button_group("play", ("Check", "Play", "Stop"))
            self.status = gui.add_html("")
            with gui.add_folder("Teach and replay", expand_by_default=False):
                self.teach = gui.add_button_group("poses", ("Capture", "Replay", "Clear"))
                self.segment = gui.add_number("seconds per pose", 1.0, min=0.1, max=10.0, step=0.1)
                self.taught = gui.add_markdown("no poses captured")
                self.download = gui.add_button("Download CSV of the last motion")
                self.record = gui.add_button(
                    "Download recording (.viser)",
                    disabled=model is None,
                    hint="the last motion as a 3-D recording that plays in a browser without Python "
                    "(antleg recording FILE)",
                )
                self.upload = gui.add_upload_button("Play a CSV", mime_type="text/csv")
            # Each tab adds its own plots and pause here (`add_plots`).
            self.plots_folder = gui.add_folder("Plots", expand_by_default=False)
        self._params_lock = threading.Lock()  # a quick second choice must not build into the first's
        self._build_params()
        self._tab_plots: list[TabPlots] = []
        self._plots_lock = threading.Lock()

        @self.choice.on_update
        def _(_: viser.GuiEvent) -> None:
            self._build_params()

        @self.play.on_click
        def _(event: viser.GuiEvent) -> None:
            if self.play.value == "Stop":
                self.player.stop()
                self._say("stopped")
                return
            traj = self._trajectory()
            if traj is None:
                return
            if traj.first_problem is not None:
                self._say(f"leaves the workspace at {traj.first_problem}", error=True)
                return
            if self.play.value == "Check":
                self._say(f"all {len(traj)} samples reachable ({traj.duration_s:.1f} s)")
                return
            self._start(traj)

        @self.teach.on_click
        def _(_: viser.GuiEvent) -> None:
            if self.teach.value == "Capture":
                self._taught.append(demos.Pose.capture(controller.leg, controller.pose.inputs))
            elif self.teach.value == "Clear":
                self._taught.clear()
            elif len(self._taught) >= 2:
                replay = demos.Replay.of(self._taught, segment_s=float(self.segment.value))
                traj = demos.sample(controller.leg, replay, name="taught")
                if traj.first_problem is not None:
                    self._say(f"replay leaves the workspace at {traj.first_problem}", error=True)
                else:
                    self._start(traj)
            else:
                self._say("capture at least two poses first", error=True)
            self.taught.content = f"{len(self._taught)} pose(s) captured"

        @self.download.on_click
        def _(event: viser.GuiEvent) -> None:
            if self._last is None or event.client is None:
                self._say("play something first", error=True)
                return
            text = demos.to_csv(self._last, controller.leg)
            event.client.send_file_download(f"{self._last.name or 'motion'}.csv", text.encode())

        @self.record.on_click
        def _(event: viser.GuiEvent) -> None:
            if self._last is None or event.client is None or model is None:
                self._say("play something first", error=True)
                return
            self._say(f"recording {self._last.name or 'the motion'}…")
            data = recording.record(controller.leg, model, self._last)
            event.client.send_file_download(f"{self._last.name or 'motion'}.viser", data)
            self._say(
                f"recorded {self._last.name} ({len(data) / 1024:.0f} KiB): antleg recording FILE plays it"
            )

        @self.upload.on_upload
        def _(_: viser.GuiEvent) -> None:
            file = self.upload.value
            try:
                traj = demos.parse_csv(file.content.decode("utf-8"), controller.leg, source=file.name)
            except (demos.CsvError, UnicodeDecodeError) as exc:
                self._say(str(exc), error=True)
                return
            self._start(traj)

        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._plot_loop, args=(1.0 / plot_hz,), daemon=True, name="antleg-plots"
        )
        self._thread.start()

    def show(self, pose: Pose) -> None:
        """Record the pose for the plots."""
        self._history.append((time.monotonic(), pose))

    def add_plots(self, target: viser.ViserServer | viser.ClientHandle) -> TabPlots:
        """A tab's own plots (with the server: every tab's), fed by this panel's plot thread."""
        with self.plots_folder:
            plots = TabPlots(target)
        with self._plots_lock:
            self._tab_plots.append(plots)
        return plots

    def remove_plots(self, plots: TabPlots) -> None:
        """Stop feeding a closed tab's plots."""
        with self._plots_lock:
            if plots in self._tab_plots:
                self._tab_plots.remove(plots)

    def close(self) -> None:
        """Stop the player and the plot thread."""
        self.player.close()
        self._stop.set()
        self._thread.join(timeout=2.0)

    # ------------------------------------------------------------------ internals
    def _build_params(self) -> None:
        with self._params_lock:
            for handle in self._params.values():
                handle.remove()
            spec = demos.DEMOS[self._by_label[self.choice.value]]
            values = spec.defaults(self._controller.leg)
            with self._params_folder:
                self._params = {
                    p.name: self._server.gui.add_number(
                        p.label, float(values[p.name]), min=p.low, max=p.high, step=p.step
                    )
                    for p in spec.params
                }

    def _trajectory(self) -> demos.Trajectory | None:
        spec = demos.DEMOS[self._by_label[self.choice.value]]
        try:
            return spec.trajectory(
                self._controller.leg, **{k: float(h.value) for k, h in self._params.items()}
            )
        except ValueError as exc:
            self._say(str(exc), error=True)
            return None

    def _start(self, traj: demos.Trajectory) -> None:
        try:
            self.player.play(traj, loop=bool(self.loop.value))
        except UnplayableError as exc:
            self._say(str(exc), error=True)
            return
        self._last = traj
        self._say(f"playing {traj.name} ({traj.duration_s:.1f} s)")

    def _on_sample(self, t_s: float, inputs: np.ndarray) -> None:
        self._controller.set_inputs(inputs, source="demo")

    def _on_finish(self, *_: object) -> None:
        self._say("finished")

    def _say(self, text: str, *, error: bool = False) -> None:
        colour = "#c62828" if error else "#333"
        self.status.content = f'<div style="color:{colour}">{html.escape(text)}</div>'

    def _plot_loop(self, period: float) -> None:
        drawn_still: tuple[Pose, frozenset[int]] | None = None
        while not self._stop.wait(period):
            with self._plots_lock:
                tabs = [p for p in self._tab_plots if p.live]
            if not tabs:
                continue  # nobody looks: no data computed, no message sent
            pose = self._controller.pose
            data = plot_data(list(self._history), pose, now=time.monotonic())
            if data is None:
                continue
            # A leg that held still for the whole window draws flat lines to now: once drawn,
            # sending them again changes no pixel but costs every page a redraw (in one feel run
            # an idle antleg page drew 31 frames/s, the baseline's 55, with only the plots moving).
            still = bool(np.all(data[1] == data[1][-1]))
            key = (pose, frozenset(map(id, tabs)))  # a tab that starts showing gets its first picture
            if still and drawn_still == key:
                continue
            drawn_still = key if still else None
            for plots in tabs:
                try:
                    plots.show(*data)
                except Exception:  # a tab closing as it is drawn; the others carry on
                    if self._stop.is_set():
                        return


def plot_data(
    history: list[tuple[float, Pose]], current: Pose, *, now: float, seconds: float = PLOT_SECONDS
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Time (s, ≤ 0, ending at 0), inputs (°) and foot (mm) of the last `seconds`.

    The leg holds its pose when nothing moves it (after Stop, say): the traces run on flat to
    now rather than ending where the last change was.

    Example:
        >>> from app.kinematics import Leg
        >>> from app.viewer.controller import LegController
        >>> pose = LegController(Leg()).pose
        >>> t, q, f = plot_data([(95.0, pose)], pose, now=100.0)
        >>> t.tolist(), q.shape, f.shape
        ([-5.0, 0.0], (2, 4), (2, 3))
    """
    recent = [(t, p) for t, p in history if now - t <= seconds]
    recent.append((now, current))
    if len(recent) < 2:
        return None
    t = np.array([t - now for t, _ in recent])
    q = np.degrees(np.array([p.inputs for _, p in recent]))
    f = np.array([p.foot for _, p in recent]) * 1e3
    return t, q, f
