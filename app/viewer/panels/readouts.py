"""The numbers a person tunes by: foot, virtual chain, margins and force capability."""

from __future__ import annotations

import html
import math

import viser

from app.viewer.controller import Pose

__all__ = ["ReadoutPanel", "readout_html", "readout_rows"]


def _fixed(value: float, digits: int) -> str:
    """`value` to `digits` decimals, never "-0.00" (a rounding residue is not a sign)."""
    return f"{round(value, digits) + 0.0:.{digits}f}"


_CELL = "padding:3px 6px;border-bottom:1px solid #dee2e6"
_TABLE = "border-collapse:collapse;font-size:13px;font-variant-numeric:tabular-nums;width:100%"


def readout_rows(pose: Pose) -> list[tuple[str, ...]]:
    """The readout table for one pose, row by row (mm, degrees, newtons).

    Example:
        >>> from app.kinematics import Leg
        >>> from app.viewer.controller import LegController
        >>> readout_rows(LegController(Leg()).pose)[0]
        ('foot (mm)', '17.68', '0.00', '-42.68')
    """
    deg = math.degrees
    return [
        ("foot (mm)", *(_fixed(c * 1e3, 2) for c in pose.foot)),
        ("θ1..θ4 (deg)", *(_fixed(deg(v), 2) for v in pose.virtual)),
        ("stroke margin (deg)", *(f"{deg(v):.1f}" for v in pose.stroke_margin)),
        (
            "singularity margin (deg)",
            f"SFB-F {deg(pose.sfb_margin[0]):.1f}",
            f"SFB-C {deg(pose.sfb_margin[1]):.1f}",
            f"leg {deg(pose.leg_margin):.1f}",
        ),
        ("force along −z (N)", f"{pose.force_down_n:.3f}"),
    ]


def readout_html(pose: Pose) -> str:
    """The readout table as HTML.

    HTML, not markdown: the page sets it as it is, where markdown is parsed and built into a
    tree of components on every change, and the table changes with every pose of a drag.
    """
    rows = readout_rows(pose)
    width = max(len(row) for row in rows)  # every row as wide as the widest: its rule runs across
    body = "".join(
        "<tr>"
        + "".join(f'<td style="{_CELL}">{html.escape(c)}</td>' for c in (*row, *("",) * (width - len(row))))
        + "</tr>"
        for row in rows
    )
    return f'<table style="{_TABLE}">{body}</table>'


class ReadoutPanel:
    """A table, rewritten on every pose."""

    def __init__(self, server: viser.ViserServer) -> None:
        with server.gui.add_folder("Readouts"):
            self.table = server.gui.add_html("")

    def show(self, pose: Pose) -> None:
        """Push a pose to the widgets."""
        text = readout_html(pose)
        if text != self.table.content:
            self.table.content = text
