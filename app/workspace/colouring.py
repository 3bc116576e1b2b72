"""Colouring the θ3-free cloud by what θ3 buys: θ3 itself, downward force, stroke or singularity margin.

The paper's claim is not only a larger volume: at a given foot point θ3 can be chosen for force
or for distance to the limits. Each point of V_free gets one value (vectorised over the whole
cloud): θ3 is the roll that reaches it nearest zero (as the scan found it); the other three are
the best over θ3, sampled every `theta3_step` across the cloud's θ3 range and at the point's own
θ3 (so every point has at least one reachable sample).

Example:
    >>> from app.kinematics import Leg
    >>> from app.workspace import compute
    >>> leg = Leg()
    >>> ws = compute(leg, step=3e-3)
    >>> force = point_values(ws, leg, "force")
    >>> bool(force.min() > 0.0), force.shape == (len(ws.points_free),)
    (True, True)
    >>> bar = colour_bar("force", float(force.min()), float(force.max()))
    >>> bar.title
    'best downward force over θ3 (N)'
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from app.kinematics import Leg
from app.workspace.display import DEFAULT_CMAP
from app.workspace.result import Array, Workspace

__all__ = [
    "METRICS",
    "RANK_TICKS",
    "ColourBar",
    "Metric",
    "MetricSpec",
    "colour_bar",
    "colour_range",
    "colours",
    "point_values",
    "quantile_bar",
    "quantile_colours",
]

Metric = Literal["theta3", "force", "stroke", "singularity"]


@dataclasses.dataclass(frozen=True)
class MetricSpec:
    """How one metric is named, measured and coloured."""

    label: str
    """For a dropdown."""
    title: str
    """For the colour bar, with the unit."""
    unit: str
    cmap: str
    symmetric: bool
    """Colour −limit..+limit about zero (θ3) rather than min..max."""


METRICS: dict[Metric, MetricSpec] = {
    "theta3": MetricSpec(
        "θ3 (°)", "θ3 (leg-plane roll) reaching the point, nearest zero (°)", "°", DEFAULT_CMAP, True
    ),
    "force": MetricSpec("downward force (N)", "best downward force over θ3 (N)", "N", "viridis", False),
    "stroke": MetricSpec(
        "stroke margin (°)", "best smallest stroke margin over θ3 (°)", "°", "viridis", False
    ),
    "singularity": MetricSpec(
        "singularity margin (°)",
        "best distance to the nearest singularity over θ3 (°): five-bars and straight leg",
        "°",
        "viridis",
        False,
    ),
}
"""Every metric the cloud can be coloured by."""


@dataclasses.dataclass(frozen=True)
class ColourBar:
    """A legend: title with unit, colour samples low → high, tick labels."""

    title: str
    colours: npt.NDArray[np.uint8]
    """(S, 3) RGB from the low end to the high end."""
    low: float
    high: float
    tick_labels: tuple[str, ...]
    by_rank: bool = False
    """Colours by rank (quantiles): equal lengths of the bar hold equal numbers of the points
    shown, and the ticks are the values at `tick_at` of them."""
    tick_at: tuple[float, ...] = ()
    """Where along the bar (0..1) each tick label sits; empty: evenly from end to end."""


def point_values(ws: Workspace, leg: Leg, metric: Metric, *, theta3_step: float = math.radians(5.0)) -> Array:
    """One value per point of the free cloud (N,), in the metric's unit (° or N)."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose from {', '.join(METRICS)}")
    if metric == "theta3" or len(ws.points_free) == 0:
        return np.degrees(ws.theta3_free)
    lim = float(np.max(np.abs(ws.theta3_free)))
    grid = np.linspace(-lim, lim, 2 * math.ceil(lim / theta3_step) + 1)
    theta3 = np.concatenate(
        [np.broadcast_to(grid[:, None], (len(grid), len(ws.points_free))), ws.theta3_free[None]]
    )
    points = np.broadcast_to(ws.points_free, (len(theta3), *ws.points_free.shape))
    sol = leg.ik(points, theta3)
    q = np.where(sol.reachable[..., None], sol.inputs, 0.0)
    if metric == "force":
        value = leg.force_capability(q)
    else:
        m = leg.margins(q)
        if metric == "stroke":
            value = np.degrees(np.min(m.stroke, axis=-1))
        else:
            value = np.degrees(np.minimum(np.min(m.sfb, axis=-1), m.leg))
    return np.max(np.where(sol.reachable, value, -np.inf), axis=0)


def colour_range(values: npt.ArrayLike, metric: Metric, *, clip: float = 2.0) -> tuple[float, float]:
    """The colour bar's ends for these values: θ3 symmetric about zero over all of them, the
    others from the `clip`-th to the (100 − `clip`)-th percentile, so that the few points next
    to a singularity (where the force capability grows without bound) do not wash out the rest.

    Example:
        >>> colour_range([-10.0, 5.0], "theta3")
        (-10.0, 10.0)
        >>> colour_range(np.r_[np.linspace(0.1, 0.5, 99), 50.0], "force", clip=1.0)[1] < 1.0
        True
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (-1.0, 1.0) if METRICS[metric].symmetric else (0.0, 1.0)
    if METRICS[metric].symmetric:
        return _range(metric, float(v.min()), float(v.max()))
    lo, hi = np.percentile(v, [clip, 100.0 - clip])
    return _range(metric, float(lo), float(hi))


def _range(metric: Metric, low: float, high: float) -> tuple[float, float]:
    if METRICS[metric].symmetric:
        lim = max(abs(low), abs(high), 1e-9)
        return -lim, lim
    return low, max(high, low + 1e-9)


def colours(values: npt.ArrayLike, metric: Metric, *, low: float, high: float) -> npt.NDArray[np.uint8]:
    """RGB (N, 3) uint8 for values of `metric` on the colour bar low..high.

    Example:
        >>> colours([0.1, 0.5], "force", low=0.0, high=1.0).shape
        (2, 3)
    """
    from cmap import Colormap

    lo, hi = _range(metric, low, high)
    x = np.clip((np.asarray(values, dtype=float).reshape(-1) - lo) / (hi - lo), 0.0, 1.0)
    rgba = np.asarray(Colormap(METRICS[metric].cmap)(x))
    return np.round(rgba[:, :3] * 255.0).astype(np.uint8)


def colour_bar(metric: Metric, low: float, high: float, *, samples: int = 32, ticks: int = 5) -> ColourBar:
    """The legend for `colours(..., metric, low=low, high=high)`.

    Example:
        >>> colour_bar("theta3", -40.0, 30.0).tick_labels
        ('-40°', '-20°', '0°', '20°', '40°')
    """
    lo, hi = _range(metric, low, high)
    spec = METRICS[metric]
    digits = 2 if spec.unit == "N" else 0
    labels = tuple(_tick(v, digits) + spec.unit for v in np.linspace(lo, hi, ticks))
    return ColourBar(
        title=spec.title,
        colours=colours(np.linspace(lo, hi, samples), metric, low=lo, high=hi),
        low=lo,
        high=hi,
        tick_labels=labels,
    )


def _tick(value: float, digits: int) -> str:
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def quantile_colours(
    values: npt.ArrayLike, metric: Metric, *, reference: npt.ArrayLike | None = None
) -> npt.NDArray[np.uint8]:
    """RGB (N, 3) uint8 by each value's rank among `reference` (default: the values): the
    colour map spans the reference points evenly, however skewed the values (the downward
    force is 0.33–1.78 N, but half of the points lie below 0.4 N). Pass the points a viewer
    sees (the cloud's outside, `display.shell`) as the reference, and what is seen is spread.

    Example:
        >>> c = quantile_colours([0.30, 0.31, 0.32, 1.8], "force")
        >>> c.shape, bool((c[0] != c[2]).any())
        ((4, 3), True)
    """
    from cmap import Colormap

    v = np.asarray(values, dtype=float).reshape(-1)
    ref = v if reference is None else np.asarray(reference, dtype=float).reshape(-1)
    ref = np.sort(ref[np.isfinite(ref)])
    rank = np.zeros(len(v))
    finite = np.isfinite(v)
    if len(ref) > 1:
        # The mid-rank of each value among the reference: equal values share one colour.
        first = np.searchsorted(ref, v[finite], side="left")
        last = np.searchsorted(ref, v[finite], side="right")
        rank[finite] = np.clip((0.5 * (first + last) - 0.5) / (len(ref) - 1), 0.0, 1.0)
    rgba = np.asarray(Colormap(METRICS[metric].cmap)(rank))
    return np.round(rgba[:, :3] * 255.0).astype(np.uint8)


RANK_TICKS = (10.0, 50.0, 90.0)
"""Where a by-rank legend labels its bar (% of the reference points below)."""


def quantile_bar(
    values: npt.ArrayLike, metric: Metric, *, samples: int = 32, ticks: tuple[float, ...] = RANK_TICKS
) -> ColourBar:
    """The legend for `quantile_colours(..., reference=values)`: the ticks are the values at
    `ticks` % of the points (the bar is linear in rank, so each sits `ticks` % along it).

    Example:
        >>> bar = quantile_bar(np.linspace(1.0, 5.0, 101), "force")
        >>> bar.tick_labels, bar.tick_at, bar.by_rank
        (('1.40N', '3.00N', '4.60N'), (0.1, 0.5, 0.9), True)
    """
    from cmap import Colormap

    spec = METRICS[metric]
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    qs = np.percentile(v, [0.0, *ticks, 100.0]) if len(v) else np.zeros(len(ticks) + 2)
    digits = 2 if spec.unit == "N" else 0
    rgba = np.asarray(Colormap(spec.cmap)(np.linspace(0.0, 1.0, samples)))
    return ColourBar(
        title=spec.title,
        colours=np.round(rgba[:, :3] * 255.0).astype(np.uint8),
        low=float(qs[0]),
        high=float(qs[-1]),
        tick_labels=tuple(_tick(float(q), digits) + spec.unit for q in qs[1:-1]),
        by_rank=True,
        tick_at=tuple(t / 100.0 for t in ticks),
    )
