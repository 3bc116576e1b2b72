"""The study's scatter as an SVG for viser's HTML panel: every point, the Pareto front, the chosen one.

An SVG rather than viser's uPlot: uPlot's aligned mode wants x sorted and shared by every
series, which a scatter of two arbitrary metrics is not. Each point is a `<circle>` carrying
its row index (`data-row`) and a tooltip; front points are `class="front"`, joined by the
front's staircase; the chosen point is ringed (`class="chosen"`).
"""

from __future__ import annotations

import html

import numpy as np

__all__ = ["scatter_svg"]

WIDTH, HEIGHT = 340.0, 260.0
LEFT, RIGHT, TOP, BOTTOM = 58.0, 12.0, 10.0, 40.0
GREY = "#8a94a6"
FRONT = "#e8590c"
CHOSEN = "#1c7ed6"


def _span(v: np.ndarray) -> tuple[float, float]:
    lo, hi = (float(np.min(v)), float(np.max(v))) if len(v) else (0.0, 1.0)
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = max(abs(lo) * 0.05, 0.5)
        return lo - pad, hi + pad
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


def _number(x: float) -> str:
    return f"{x:.4g}"


def scatter_svg(
    x: np.ndarray,
    y: np.ndarray,
    *,
    front: np.ndarray,
    chosen: int | None,
    x_label: str,
    y_label: str,
) -> str:
    """The scatter of rows (`x[i]`, `y[i]`); rows with a NaN are left out and counted below it."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    shown = np.isfinite(x) & np.isfinite(y)
    (x0, x1), (y0, y1) = _span(x[shown]), _span(y[shown])
    w, h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM

    def px(v: float) -> float:
        return LEFT + (v - x0) / (x1 - x0) * w

    def py(v: float) -> float:
        return TOP + (1.0 - (v - y0) / (y1 - y0)) * h

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="study-scatter" viewBox="0 0 {WIDTH:g} {HEIGHT:g}" '
        'width="100%" style="font: 10px sans-serif">',
        f'<rect x="{LEFT}" y="{TOP}" width="{w}" height="{h}" fill="#f8f9fa" stroke="#ced4da"/>',
    ]
    for v, anchor in ((x0, "start"), (x1, "end")):
        parts.append(f'<text x="{px(v):.1f}" y="{TOP + h + 12}" text-anchor="{anchor}">{_number(v)}</text>')
    for v, base in ((y0, "auto"), (y1, "hanging")):
        parts.append(
            f'<text x="{LEFT - 4}" y="{py(v):.1f}" text-anchor="end" dominant-baseline="{base}">'
            f"{_number(v)}</text>"
        )
    parts.append(
        f'<text x="{LEFT + w / 2:.1f}" y="{HEIGHT - 6}" text-anchor="middle">{html.escape(x_label)}</text>'
    )
    parts.append(
        f'<text transform="translate(12 {TOP + h / 2:.1f}) rotate(-90)" text-anchor="middle">'
        f"{html.escape(y_label)}</text>"
    )
    on_front = np.flatnonzero(front & shown)
    if len(on_front) > 1:
        order = on_front[np.lexsort((y[on_front], x[on_front]))]
        line = " ".join(f"{px(x[i]):.1f},{py(y[i]):.1f}" for i in order)
        parts.append(
            f'<polyline points="{line}" fill="none" stroke="{FRONT}" stroke-width="1" opacity="0.6"/>'
        )
    # The front drawn last, on top of the others.
    ordered = [*np.flatnonzero(shown & ~front), *on_front]
    for i in ordered:
        is_front = bool(front[i])
        colour = FRONT if is_front else GREY
        tip = f"row {i}: {x_label} {_number(x[i])}, {y_label} {_number(y[i])}"
        parts.append(
            f'<circle class="{"front" if is_front else "point"}" data-row="{i}" cx="{px(x[i]):.1f}" '
            f'cy="{py(y[i]):.1f}" r="{3.5 if is_front else 2.8}" fill="{colour}" fill-opacity="0.85">'
            f"<title>{html.escape(tip)}</title></circle>"
        )
    if chosen is not None and 0 <= chosen < len(x) and shown[chosen]:
        parts.append(
            f'<circle class="chosen" data-row="{chosen}" cx="{px(x[chosen]):.1f}" cy="{py(y[chosen]):.1f}" '
            f'r="7" fill="none" stroke="{CHOSEN}" stroke-width="2"/>'
        )
    parts.append("</svg>")
    hidden = int(len(x) - shown.sum())
    note = f"{len(on_front)} of {int(shown.sum())} points on the front"
    if hidden:
        note += f"; {hidden} without both values not drawn"
    if not shown.any():
        note = "no point has both values"
    return "".join(parts) + f'<div style="font-size: 0.8em; color: #666">{html.escape(note)}</div>'
