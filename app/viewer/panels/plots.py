"""One tab's live plots: the channels and the foot over the last seconds, shown on request.

The data are the leg's (shared); showing and pausing are this tab's own. A tab that does not
show its plots gets no plot data at all: measured in the page (`antleg bench --only feel`),
two plots redrawn ten times a second while the leg moves took 25–35 ms of the page's main
thread each time, even inside a closed folder, and delayed the frame after every move.
"""

from __future__ import annotations

import threading

import numpy as np
import viser
import viser.uplot

__all__ = ["PLOT_SECONDS", "STYLES", "TabPlots"]

PLOT_SECONDS = 10.0
STYLES = (
    # Widest first, drawn first: when traces coincide (Phase 3 drives all four alike) each
    # narrower, dashed one still shows on top of the one below.
    ("#1f77b4", 4.0, ()),
    ("#d62728", 2.6, (10.0, 5.0)),
    ("#2ca02c", 1.8, (2.0, 4.0)),
    ("#ff7f0e", 1.2, (12.0, 4.0, 2.0, 4.0)),
)
"""(colour, width px, dash pattern) per plotted channel."""


class TabPlots:
    """A show checkbox, a pause button and two plots on `target.gui`, in the caller's folder
    (hidden until the checkbox is ticked)."""

    def __init__(self, target: viser.ViserServer | viser.ClientHandle) -> None:
        gui = target.gui
        self.paused = threading.Event()
        self.show_plots = gui.add_checkbox(
            "show plots", False, hint="draw the live plots in this tab (they redraw ten times a second)"
        )
        self.pause = gui.add_button(
            "Pause plots", hint="freeze the plots in this tab; the leg keeps moving", visible=False
        )
        self.plot_inputs = _plot(gui, "inputs (deg)", ("ch1", "ch2", "ch3", "ch4"))
        self.plot_foot = _plot(gui, "foot (mm)", ("x", "y", "z"))

        @self.show_plots.on_update
        def _(_: viser.GuiEvent) -> None:
            # A hidden plot leaves the page (viser unmounts it); the plot thread then skips it.
            on = bool(self.show_plots.value)
            for handle in (self.pause, self.plot_inputs, self.plot_foot):
                handle.visible = on

        @self.pause.on_click
        def _(_: viser.GuiEvent) -> None:
            if self.paused.is_set():
                self.paused.clear()
                self.pause.label = "Pause plots"
            else:
                self.paused.set()
                self.pause.label = "Resume plots"

    @property
    def live(self) -> bool:
        """Whether this tab wants plot data now: its plots shown and not paused."""
        return bool(self.show_plots.value) and not self.paused.is_set()

    def show(self, t: np.ndarray, inputs_deg: np.ndarray, foot_mm: np.ndarray) -> None:
        """Draw the last seconds, unless this tab hides or paused its plots."""
        if not self.live:
            return
        self.plot_inputs.data = (t, *inputs_deg.T)
        self.plot_foot.data = (t, *foot_mm.T)


def _plot(gui: viser.GuiApi, title: str, names: tuple[str, ...]) -> viser.GuiUplotHandle:
    series = (
        viser.uplot.Series(label="t (s)"),
        *(
            viser.uplot.Series(label=n, stroke=colour, width=width, dash=dash)
            for n, (colour, width, dash) in zip(names, STYLES, strict=False)
        ),
    )
    data = (np.array([-PLOT_SECONDS, 0.0]), *(np.zeros(2) for _ in names))
    # The time axis is the last PLOT_SECONDS up to now, whatever plays or stops.
    x = viser.uplot.Scale(time=False, auto=False, range=(-PLOT_SECONDS, 0.0))
    return gui.add_uplot(data, series, title=title, aspect=2.0, scales={"x": x}, visible=False)
