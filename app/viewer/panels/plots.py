"""One tab's live plots: the channels and the foot over the last seconds, shown on request.

The data are the leg's (shared); showing and pausing are this tab's own. A tab that does not
show its plots gets no plot data at all: measured in the page (`antleg bench --only feel`),
two plots redrawn ten times a second while the leg moves took 25–35 ms of the page's main
thread each time, even inside a closed folder, and delayed the frame after every move.
"""

from __future__ import annotations

import threading
from typing import TypeVar

import numpy as np
import viser
import viser.uplot

__all__ = ["PLOT_SECONDS", "STYLES", "ShowPlots", "TabPlots"]

PLOT_SECONDS = 10.0
"""How far back every live plot reaches (both apps)."""
STYLES = (
    # Widest first, drawn first: when traces coincide (Phase 3 drives all four alike) each
    # narrower, dashed one still shows on top of the one below.
    ("#1f77b4", 4.0, ()),
    ("#d62728", 2.6, (10.0, 5.0)),
    ("#2ca02c", 1.8, (2.0, 4.0)),
    ("#ff7f0e", 1.2, (12.0, 4.0, 2.0, 4.0)),
)
"""(colour, width px, dash pattern) per plotted channel."""


_Shown = TypeVar("_Shown", viser.GuiButtonHandle, viser.GuiUplotHandle)


class ShowPlots:
    """A tab's "show plots" checkbox and the widgets it shows while ticked. A hidden plot leaves
    the page (viser unmounts it), and the caller sends it nothing while `on` is False."""

    def __init__(self, gui: viser.GuiApi, *, hint: str) -> None:
        self.box = gui.add_checkbox("show plots", False, hint=hint)
        self._shown: list[viser.GuiButtonHandle | viser.GuiUplotHandle] = []

        @self.box.on_update
        def _(_: viser.GuiEvent) -> None:
            for handle in self._shown:
                handle.visible = self.on

    @property
    def on(self) -> bool:
        """The tab shows its plots."""
        return bool(self.box.value)

    def add(self, handle: _Shown) -> _Shown:
        """`handle`, shown only while the box is ticked."""
        handle.visible = self.on
        self._shown.append(handle)
        return handle


class TabPlots:
    """A show checkbox, a pause button and two plots on `target.gui`, in the caller's folder
    (hidden until the checkbox is ticked)."""

    def __init__(self, target: viser.ViserServer | viser.ClientHandle) -> None:
        gui = target.gui
        self.paused = threading.Event()
        self.shown = ShowPlots(gui, hint="draw the live plots in this tab (they redraw ten times a second)")
        self.show_plots = self.shown.box
        self.pause = self.shown.add(
            gui.add_button("Pause plots", hint="freeze the plots in this tab; the leg keeps moving")
        )
        self.plot_inputs = self.shown.add(_plot(gui, "inputs (deg)", ("ch1", "ch2", "ch3", "ch4")))
        self.plot_foot = self.shown.add(_plot(gui, "foot (mm)", ("x", "y", "z")))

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
        return self.shown.on and not self.paused.is_set()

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
    return gui.add_uplot(data, series, title=title, aspect=2.0, scales={"x": x})
