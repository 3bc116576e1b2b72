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
import viser.uplot

from app import demos
from app.player import Player, UnplayableError
from app.viewer.controller import LegController, Pose

__all__ = ["DemoPanel"]

PLOT_SECONDS = 10.0


class DemoPanel:
    """Pick a demo, check it, play it; capture poses and replay them; plots of the last seconds."""

    def __init__(
        self, server: viser.ViserServer, controller: LegController, *, plot_hz: float = 10.0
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
                self.upload = gui.add_upload_button("Play a CSV", mime_type="text/csv")
            with gui.add_folder("Plots", expand_by_default=False):
                self.plot_inputs = self._plot("inputs (deg)", ("ch1", "ch2", "ch3", "ch4"))
                self.plot_foot = self._plot("foot (mm)", ("x", "y", "z"))
        self._build_params()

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

    def close(self) -> None:
        """Stop the player and the plot thread."""
        self.player.close()
        self._stop.set()
        self._thread.join(timeout=2.0)

    # ------------------------------------------------------------------ internals
    def _plot(self, title: str, names: tuple[str, ...]) -> viser.GuiUplotHandle:
        colours = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e")
        series = (
            viser.uplot.Series(label="t (s)"),
            *(viser.uplot.Series(label=n, stroke=c, width=1.5) for n, c in zip(names, colours, strict=False)),
        )
        data = tuple(np.zeros(2) for _ in range(len(names) + 1))
        return self._server.gui.add_uplot(
            data, series, title=title, aspect=2.0, scales={"x": viser.uplot.Scale(time=False, auto=True)}
        )

    def _build_params(self) -> None:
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
        while not self._stop.wait(period):
            history = list(self._history)
            if len(history) < 2:
                continue
            now = time.monotonic()
            recent = [(t, p) for t, p in history if now - t <= PLOT_SECONDS]
            if len(recent) < 2:
                continue
            t = np.array([t - now for t, _ in recent])
            q = np.degrees(np.array([p.inputs for _, p in recent]))
            f = np.array([p.foot for _, p in recent]) * 1e3
            try:
                self.plot_inputs.data = (t, *q.T)
                self.plot_foot.data = (t, *f.T)
            except Exception:
                if self._stop.is_set():
                    return
