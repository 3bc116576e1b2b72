"""The reachable workspace: its volume with θ3 held fixed and with θ3 free, and clouds to show.

A foot point is *in* the workspace when the closed-form IK of `Leg.ik` is reachable for it:
`V_fixed` holds the points reachable with θ3 held fixed, `V_free` those reachable for some
θ3. Volumes are counted on a task-space grid anchored at the hip (point = index · step):
volume = step³ × (points in). Two readings of "θ3 held fixed" are offered, as the paper does
not say which it means (`READINGS`): the leg-plane roll θ3 = 0 (the default) and one input
channel (channel 3) held at neutral. Neither reproduces both of the paper's figures
(`PAPER_V_FIXED_MM3`, `PAPER_V_FREE_MM3`).

How the exact test avoids a brute-force scan over θ3 (every step is vectorised over points):

1. **Candidates.** Forward kinematics of a 17⁴ grid over the stroke box gives sample feet and
   their θ3. Any reachable foot lies within `r = ‖J‖max · (half-diagonal of one input cell)`
   of a sample foot (×1.25 on the sampled Jacobian norm), and any reachable θ3 within the
   samples' θ3 range widened the same way (near the straight leg θ3 takes every value: the
   whole circle). Grid points in or next to a cell (of size ≥ r) holding a sample are the
   candidates of the coarsest level.
2. **Lateral bound.** For a foot p the knee ψ is fixed, and the IK's abduction step is defined
   iff `p_y² ≤ u² + (L2 sin ψ)² sin² θ3` (u = L1 − L2 cos ψ): the feasible θ3 lie on the
   arcs `[a, π − a]` and `[−π + a, −a]`, `a = asin s*`, cut to θ3's range. Each arc is
   sampled with its own spacing ≤ `theta3_step` (10°, or a third of the smallest stroke).
3. **Scan nearest zero first.** θ3 = 0 is tried first (that is `V_fixed` of the θ3 reading);
   then one sample on each arc at a time in order of |θ3|, dropping each point as soon as a
   sample reaches it. The sample one spacing nearer zero did not, so bisection (14 steps)
   between the two gives the feasible θ3 nearest zero, which colours the point.
4. **Narrow windows.** Near the boundary the feasible θ3 window shrinks below the spacing.
   The stroke margin `m(θ3) = min_i (stroke_i − |q_i|)` is continuous in θ3 with
   `|dm/dθ3| ≤ max |dq_i/dθ3|` (≤ 1.41 inside the strokes of the default leg;
   `LIPSCHITZ = 2` is assumed), so m can reach 0 between samples a, b only if
   `(m_a + m_b)/2 + LIPSCHITZ·|b − a|/2 ≥ 0`. For points no sample reaches, such intervals
   go through branch and bound: halve, test the midpoint, keep the halves that still pass.
   On the default leg this finds every point a 0.5° brute-force scan finds, and the windows
   narrower than 0.5° that such a scan misses.
5. **Coarse to fine in task space.** Levels run from `step · 2^k` (about r / 2) down to
   `step`; each finer level tests exactly the grid points of the coarse cells that have at
   least one reachable corner. This assumes no part of `V_free` is thinner than the coarse
   step (true of the blob-shaped workspaces of this mechanism).
6. **Channel 3 at neutral.** For each point of `V_free` the roots of q3(θ3) are bracketed by
   the same samples: sign changes, and neighbours of one sign close enough to zero that q3
   may dip through it in between (found by golden section). Brackets where the margin bound
   leaves no room for a reachable root are dropped; the rest are bisected (16 steps) and
   the IK tested at the root. On the default leg it agrees point for point with a 0.05° scan.

The computation checks `cancel` and reports `progress(fraction)` as it goes; `start` runs it
in a background thread. Results are cached in memory per leg-file content
(`LegFile.digest`), step, θ3 step and reading, and on disk (opt-in) under
`$XDG_CACHE_HOME/antleg/`.

Example:
    >>> ws = compute(Leg(), step=2e-3)
    >>> round(ws.v_fixed_mm3 / 1e3, 1), round(ws.v_free_mm3 / 1e3, 1)  # 10³ mm³
    (15.9, 23.3)
    >>> bool(Leg().ik(ws.points_free, ws.theta3_free).reachable.all())
    True
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from app.kinematics import IKSolution, Leg

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "DEFAULT_CMAP",
    "DEFAULT_THETA3_STEP",
    "LIPSCHITZ",
    "PAPER_V_FIXED_MM3",
    "PAPER_V_FREE_MM3",
    "READINGS",
    "Cancelled",
    "Convergence",
    "Job",
    "Legend",
    "Reading",
    "Workspace",
    "boundary_mesh",
    "cache_dir",
    "clear_cache",
    "compute",
    "convergence",
    "default_theta3_step",
    "export_ply",
    "legend",
    "slice_at",
    "start",
    "theta3_colours",
]

Array = npt.NDArray[np.float64]
Reading = Literal["theta3", "channel3"]

PAPER_V_FIXED_MM3 = 7681.0
"""The paper's workspace with θ3 held fixed (mm³); it gives no link lengths or strokes."""
PAPER_V_FREE_MM3 = 22255.0
"""The paper's workspace with θ3 free (mm³)."""
READINGS: dict[str, str] = {
    "theta3": "leg-plane roll theta3 = 0",
    "channel3": "input channel 3 held at neutral",
}
"""The two readings of "θ3 held fixed", with a one-line description each."""
DEFAULT_THETA3_STEP = math.radians(10.0)
"""Largest θ3 sample spacing of the scan (narrow windows in between are refined); see
`default_theta3_step` for small strokes."""
LIPSCHITZ = 2.0
"""Assumed bound on |dq_i/dθ3| at a fixed foot (measured ≤ 1.41 inside the default strokes)."""
DEFAULT_CMAP = "crameri:vik"
"""Diverging scientific colour map (pale at θ3 = 0): the points θ3 adds stand out."""
MAX_GRID_POINTS = 40_000_000
"""Refuse steps that would test more grid points than this (memory)."""

_FORMAT = 1  # bump when the algorithm or the cached arrays change
_EDGE = 1e-9  # rad: keeps samples strictly inside the lateral arcs, where |sin θ2| ≤ 1 holds
_CHUNK = 65_536  # points per vectorised batch: bounds memory, paces progress and cancel
_COVER_SAMPLES = 17  # per input axis for the candidate cover
_BISECT_FREE = 14
_BISECT_ROOT = 16
_GOLDEN = 12
_WINDOW_LEVELS = 24  # halvings of a sample spacing: 10° / 2²⁴ ≈ 6e-7°
_WINDOW_CAP = 8  # live intervals per point, at most
_GOLDEN_RATIO = (math.sqrt(5.0) - 1.0) / 2.0


class Cancelled(Exception):
    """The computation was cancelled through its `cancel` argument."""


@dataclasses.dataclass(frozen=True, eq=False)
class Workspace:
    """A computed workspace on a grid anchored at the hip (metres, radians).

    Grid point `i` is at `index_free[i] · step`; `points_free` holds the same in metres.
    """

    reading: str
    """Which "θ3 fixed" reading `fixed` follows (a key of `READINGS`)."""
    step: float
    """Grid spacing (m)."""
    theta3_step: float
    """Largest θ3 sample spacing of the scan (rad)."""
    index_free: npt.NDArray[np.int32]
    """(N, 3) grid indices of the points reachable for some θ3."""
    points_free: Array
    """(N, 3) those points (m)."""
    theta3_free: Array
    """(N,) for each, the feasible θ3 nearest zero (rad): `leg.ik(p, θ3)` reaches p."""
    fixed: npt.NDArray[np.bool_]
    """(N,) True where the point is also reachable with θ3 held fixed (per `reading`)."""
    digest: str
    """The leg-file content this belongs to (`LegFile.digest`, or a hash of the values)."""
    elapsed_s: float = 0.0
    """Time the computation took (0 when it came from the cache)."""
    tested: int = 0
    """Grid points tested at this step (0 when it came from the cache)."""

    @property
    def points_fixed(self) -> Array:
        """(M, 3) the points reachable with θ3 held fixed (m)."""
        return self.points_free[self.fixed]

    @property
    def cell_m3(self) -> float:
        """Volume of one grid cell (m³)."""
        return self.step**3

    @property
    def v_free_m3(self) -> float:
        """Volume reachable for some θ3 (m³)."""
        return len(self.points_free) * self.cell_m3

    @property
    def v_fixed_m3(self) -> float:
        """Volume reachable with θ3 held fixed (m³)."""
        return int(np.count_nonzero(self.fixed)) * self.cell_m3

    @property
    def v_free_mm3(self) -> float:
        """`v_free_m3` in mm³."""
        return self.v_free_m3 * 1e9

    @property
    def v_fixed_mm3(self) -> float:
        """`v_fixed_m3` in mm³."""
        return self.v_fixed_m3 * 1e9

    @property
    def ratio(self) -> float:
        """V_free / V_fixed (inf when V_fixed is empty)."""
        return self.v_free_m3 / self.v_fixed_m3 if self.v_fixed_m3 > 0 else math.inf

    @property
    def bounds(self) -> tuple[Array, Array]:
        """Lower and upper corner (m) of the free cloud; zeros when it is empty."""
        if len(self.points_free) == 0:
            return np.zeros(3), np.zeros(3)
        return self.points_free.min(axis=0), self.points_free.max(axis=0)


@dataclasses.dataclass(frozen=True, eq=False)
class Convergence:
    """The figures at `step` and at `step / 2`, and how much they moved."""

    coarse: Workspace
    fine: Workspace
    tolerance: float
    """Relative change allowed for `converged` (0.01 = 1 %)."""

    @property
    def change_fixed(self) -> float:
        """(V_fixed(h/2) − V_fixed(h)) / V_fixed(h/2)."""
        return _relative(self.coarse.v_fixed_m3, self.fine.v_fixed_m3)

    @property
    def change_free(self) -> float:
        """(V_free(h/2) − V_free(h)) / V_free(h/2)."""
        return _relative(self.coarse.v_free_m3, self.fine.v_free_m3)

    @property
    def converged(self) -> bool:
        """Both figures moved by at most `tolerance` from h to h/2."""
        return abs(self.change_fixed) <= self.tolerance and abs(self.change_free) <= self.tolerance


def _relative(coarse: float, fine: float) -> float:
    if fine == 0.0:
        return 0.0 if coarse == 0.0 else math.inf
    return (fine - coarse) / fine


@dataclasses.dataclass(frozen=True)
class Legend:
    """What a viewer needs to draw the θ3 colour bar."""

    title: str
    values_rad: Array
    """(S,) θ3 at each colour sample, from −limit to +limit."""
    colours: npt.NDArray[np.uint8]
    """(S, 3) RGB of each sample."""
    tick_values_rad: Array
    """(T,) where the labelled ticks sit."""
    tick_labels: tuple[str, ...]
    """(T,) their labels, in degrees."""
    cmap: str


# ---------------------------------------------------------------------------------- progress
CancelLike = threading.Event | Callable[[], bool] | None


class _Ticker:
    """Maps the progress of a sub-task onto a range of the whole, and checks cancel."""

    def __init__(self, progress: Callable[[float], None] | None, cancel: CancelLike) -> None:
        self._progress = progress
        self._cancel = cancel
        self.lo, self.hi = 0.0, 1.0

    def span(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi
        self(0.0)

    def __call__(self, fraction: float) -> None:
        c = self._cancel
        if c is not None and (c.is_set() if isinstance(c, threading.Event) else c()):
            raise Cancelled("workspace computation cancelled")
        if self._progress is not None:
            self._progress(self.lo + (self.hi - self.lo) * min(max(fraction, 0.0), 1.0))


# ---------------------------------------------------------------------------------- the test
def _margin(leg: Leg, sol: IKSolution) -> Array:
    """min_i (stroke_i − |q_i|): ≥ 0 exactly where `sol` is reachable, −inf where undefined.

    The one failure the strokes do not measure, the leg singularity (femur ∥ crank at every
    θ3 of that foot), also counts as −inf: it gives no slope to follow.
    """
    slack = leg.stroke - np.abs(sol.inputs)
    # Pairwise minima: numpy's reduction over a length-4 last axis is several times slower.
    m = np.minimum(np.minimum(slack[..., 0], slack[..., 1]), np.minimum(slack[..., 2], slack[..., 3]))
    return np.where(np.isnan(m) | ((m >= 0.0) & ~sol.reachable), -np.inf, m)


def _lateral(leg: Leg, p: Array) -> tuple[Array, npt.NDArray[np.bool_]]:
    """The lower end `a` of the θ3 arcs where the IK's abduction step is defined, and where any is.

    Mirrors steps 1–3 of `Leg.ik`: |p_y| ≤ ρ(θ3) with ρ² = u² + (L2 sin ψ sin θ3)².
    """
    L1, L2 = leg.femur, leg.tibia
    cpsi = (L1 * L1 + L2 * L2 - np.einsum("ij,ij->i", p, p)) / (2.0 * L1 * L2)
    ok = np.abs(cpsi) <= 1.0
    k2 = (L2 * L2) * np.clip(1.0 - cpsi * cpsi, 0.0, None)
    u = L1 - L2 * cpsi
    need = p[:, 1] ** 2 - u * u
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.where(need <= 0.0, 0.0, need / k2)
    ok &= s2 < 1.0
    return np.arcsin(np.sqrt(np.clip(s2, 0.0, 1.0))), ok


@dataclasses.dataclass(frozen=True)
class _Arcs:
    """Per point, the θ3 arcs to scan, `count` samples each, end points included.

    Row 0 is the arc of θ3 ≥ 0 and runs up from its end nearest zero; row 1 the arc of θ3 ≤ 0,
    running down. The two meet at zero (and at ±π) where the lateral bound leaves all of θ3.
    """

    start: Array  # (2, n) first sample
    spacing: Array  # (2, n) signed spacing, away from zero
    valid: npt.NDArray[np.bool_]  # (2, n) the arc is not empty
    joined: npt.NDArray[np.bool_]  # (n,) the arcs meet at zero
    count: int

    def sample(self, k: int | Array) -> Array:
        return self.start + k * self.spacing

    def take(self, keep: npt.NDArray[np.bool_] | npt.NDArray[np.intp]) -> _Arcs:
        return _Arcs(
            self.start[:, keep],
            self.spacing[:, keep],
            self.valid[:, keep],
            self.joined[keep],
            self.count,
        )


def _arcs(a: Array, theta3_range: tuple[float, float], theta3_step: float) -> _Arcs:
    """The lateral arcs [a, π − a] and [−π + a, −a], cut to the range θ3 takes over the strokes."""
    lo, hi = theta3_range
    count = math.ceil(min(math.pi, hi - lo) / theta3_step) + 1
    p_lo, p_hi = np.maximum(a, lo), np.minimum(math.pi - a, hi)
    n_hi, n_lo = np.minimum(-a, hi), np.maximum(a - math.pi, lo)
    start = np.stack([p_lo + _EDGE, n_hi - _EDGE])
    span = np.stack([p_hi - p_lo, n_hi - n_lo]) - 2.0 * _EDGE
    valid = span >= 0.0
    spacing = np.stack([1.0, -1.0])[:, None] * np.maximum(span, 0.0) / (count - 1)
    return _Arcs(start, spacing, valid, (a == 0.0) & (lo < 0.0 < hi), count)


def _search_free(
    leg: Leg, p: Array, theta3_range: tuple[float, float], theta3_step: float, tick: _Ticker
) -> tuple[Array, npt.NDArray[np.bool_]]:
    """For each point, the feasible θ3 nearest zero (NaN where none) and reachability at θ3 = 0."""
    n = len(p)
    theta = np.full(n, np.nan)
    at_zero = leg.ik(p, 0.0).reachable
    theta[at_zero] = 0.0
    a, ok = _lateral(leg, p)
    todo = np.flatnonzero(~at_zero & ok)
    all_arcs = arcs = _arcs(a[todo], theta3_range, theta3_step)
    # Margins of every sample, kept for the points no sample reaches (column = first todo order).
    margins = np.full((2, arcs.count, len(todo)), -np.inf)
    col = np.arange(len(todo))
    pu = p[todo]
    brackets: list[tuple[npt.NDArray[np.intp], Array, Array]] = []
    for k in range(arcs.count):
        if len(todo) == 0:
            break
        tick(0.7 * k / arcs.count)
        t = arcs.sample(k)  # (2, n): one sample on each arc, at about the same |θ3|
        sol = leg.ik(pu, t)
        reach = sol.reachable & arcs.valid
        margins[:, k, col] = np.where(arcs.valid, _margin(leg, sol), -np.inf)
        hit = reach.any(axis=0)
        if not hit.any():
            continue
        for s in range(2):
            sel = reach[s]
            # The sample one spacing nearer zero did not reach the point: bisect in between.
            lo = t[s, sel] - arcs.spacing[s, sel] if k > 0 else t[s, sel]
            brackets.append((todo[sel], lo, t[s, sel]))
        keep = ~hit
        todo, pu, col = todo[keep], pu[keep], col[keep]
        arcs = arcs.take(keep)
    if brackets:
        idx = np.concatenate([b[0] for b in brackets])
        lo = np.concatenate([b[1] for b in brackets])
        hi = np.concatenate([b[2] for b in brackets])
        hi = _bisect_reachable(leg, p[idx], lo, hi, _BISECT_FREE)
        _keep_nearest_zero(theta, idx, hi)
    tick(0.75)
    # Narrow windows between samples, for the points no sample reaches.
    if len(todo):
        idx, lo, hi = _windows(leg, p[todo], margins[:, :, col], all_arcs.take(col), tick)
        if len(idx):
            hi = _bisect_reachable(leg, p[todo[idx]], lo, hi, _BISECT_FREE)
            _keep_nearest_zero(theta, todo[idx], hi)
    tick(1.0)
    return theta, at_zero


def _windows(
    leg: Leg, p: Array, margins: Array, arcs: _Arcs, tick: _Ticker
) -> tuple[npt.NDArray[np.intp], Array, Array]:
    """Branch and bound for feasible θ3 windows narrower than the sample spacing.

    A LIPSCHITZ-continuous margin can reach 0 between two samples a, b only if
    `(m_a + m_b)/2 + LIPSCHITZ·|b − a|/2 ≥ 0`. Such intervals are halved, the midpoint
    tested, and the halves that still pass kept, until a midpoint reaches the point or no
    interval is left. Returns (point, θ3 of an end that did not reach, θ3 that did) per find.
    """
    s_, k_, i_ = np.nonzero(
        0.5 * (margins[:, :-1] + margins[:, 1:]) + 0.5 * LIPSCHITZ * np.abs(arcs.spacing)[:, None, :] >= 0.0
    )
    ia = arcs.start[s_, i_] + k_ * arcs.spacing[s_, i_]
    ib = ia + arcs.spacing[s_, i_]
    ma, mb = margins[s_, k_, i_], margins[s_, k_ + 1, i_]
    found_i: list[npt.NDArray[np.intp]] = []
    found_lo: list[Array] = []
    found_hi: list[Array] = []
    best = np.full(len(p), np.inf)  # |θ3| of the nearest find so far, per point
    for level in range(_WINDOW_LEVELS):
        if len(i_) == 0:
            break
        tick(0.75 + 0.25 * level / _WINDOW_LEVELS)
        mid = 0.5 * (ia + ib)
        sol = leg.ik(p[i_], mid)
        mm = _margin(leg, sol)
        hit = sol.reachable
        if hit.any():
            # The end nearer zero did not reach the point: the window's edge lies in between.
            near_a = np.abs(ia[hit]) <= np.abs(ib[hit])
            found_i.append(i_[hit])
            found_lo.append(np.where(near_a, ia[hit], ib[hit]))
            found_hi.append(mid[hit])
            np.minimum.at(best, i_[hit], np.abs(mid[hit]))
        half = 0.5 * LIPSCHITZ * 0.5 * np.abs(ib - ia)
        # Both halves; keep those that may still hold a window nearer zero than any find.
        i2 = np.concatenate([i_, i_])
        a2 = np.concatenate([ia, mid])
        b2 = np.concatenate([mid, ib])
        ma2 = np.concatenate([ma, mm])
        mb2 = np.concatenate([mm, mb])
        live = np.concatenate([~hit, ~hit]) & (0.5 * (ma2 + mb2) + np.concatenate([half, half]) >= 0.0)
        live &= np.minimum(np.abs(a2), np.abs(b2)) < best[i2]
        i_, ia, ib, ma, mb = i2[live], a2[live], b2[live], ma2[live], mb2[live]
        if len(i_) > _WINDOW_CAP * len(p):
            # A margin that hugs zero from below keeps many halves alive: keep the most hopeful.
            keep = np.argsort(-(ma + mb))[: _WINDOW_CAP * len(p)]
            i_, ia, ib, ma, mb = i_[keep], ia[keep], ib[keep], ma[keep], mb[keep]
    if not found_i:
        empty = np.zeros(0)
        return np.zeros(0, dtype=np.intp), empty, empty
    return np.concatenate(found_i), np.concatenate(found_lo), np.concatenate(found_hi)


def _bisect_reachable(leg: Leg, p: Array, lo: Array, hi: Array, steps: int) -> Array:
    """Shrink [lo, hi] (hi reaches p, lo need not) toward the edge; returns the reaching end."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        r = leg.ik(p, mid).reachable
        hi = np.where(r, mid, hi)
        lo = np.where(r, lo, mid)
    return hi


def _keep_nearest_zero(theta: Array, idx: npt.NDArray[np.intp], values: Array) -> None:
    """theta[idx] = values, keeping the value of least |θ3| where an index repeats."""
    order = np.lexsort((np.abs(values), idx))
    idx, values = idx[order], values[order]
    first = np.ones(len(idx), dtype=bool)
    first[1:] = idx[1:] != idx[:-1]
    theta[idx[first]] = values[first]


def _golden(f: Callable[[Array], Array], x0: Array, x1: Array, steps: int) -> tuple[Array, Array]:
    """Vectorised golden-section search for the maximum of f on [x0, x1]; every x it tried and f."""
    c = x1 - _GOLDEN_RATIO * (x1 - x0)
    d = x0 + _GOLDEN_RATIO * (x1 - x0)
    fc, fd = f(c), f(d)
    xs, fs = [c, d], [fc, fd]
    for _ in range(steps):
        left = fc > fd
        x1 = np.where(left, d, x1)
        x0 = np.where(left, x0, c)
        c, d = (
            np.where(left, x1 - _GOLDEN_RATIO * (x1 - x0), d),
            np.where(left, c, x0 + _GOLDEN_RATIO * (x1 - x0)),
        )
        x = np.where(left, c, d)
        fx = f(x)
        fc, fd = np.where(left, fx, fd), np.where(left, fc, fx)
        xs.append(x)
        fs.append(fx)
    return np.stack(xs), np.stack(fs)


def _search_channel3(
    leg: Leg, p: Array, theta3_range: tuple[float, float], theta3_step: float, tick: _Ticker
) -> npt.NDArray[np.bool_]:
    """True where some θ3 puts channel 3 at neutral and reaches the point."""
    n = len(p)
    a, ok = _lateral(leg, p)
    arcs = _arcs(a, theta3_range, theta3_step)
    count = arcs.count
    k = np.arange(count)[:, None]
    # One ordered sequence per point: the lower arc from its far end up to zero, the upper
    # arc from zero up, then the lower arc's far end once more, one turn on (the wrap at ±π).
    lower = (arcs.start[1] + k * arcs.spacing[1])[::-1]
    upper = arcs.start[0] + k * arcs.spacing[0]
    whole = theta3_range[1] - theta3_range[0] >= 2.0 * math.pi
    t = np.concatenate([lower, upper, lower[:1] + 2.0 * math.pi])  # (2·count + 1, n)
    valid = (
        np.concatenate(
            [
                np.broadcast_to(arcs.valid[1], (count, n)),
                np.broadcast_to(arcs.valid[0], (count, n)),
                arcs.valid[1][None],
            ]
        )
        & ok
    )
    sol = leg.ik(p, t)
    q3 = np.where(valid, sol.inputs[..., 2], np.nan)
    m = np.where(valid, _margin(leg, sol), -np.inf)
    tick(0.5)
    # Neighbouring samples form an interval, except across the gap of the lateral bound and,
    # unless θ3 may take any value, across ±π.
    joined = arcs.joined
    pair = np.ones((2 * count, n), dtype=bool)
    pair[count - 1] = joined
    pair[2 * count - 1] = joined & whole
    width = np.abs(t[1:] - t[:-1])
    bound = LIPSCHITZ * width  # q3 and m change by at most this across an interval
    q_lo, q_hi = q3[:-1], q3[1:]
    room = pair & (0.5 * (m[:-1] + m[1:]) + 0.5 * bound >= 0.0)
    lo_list: list[Array] = []
    hi_list: list[Array] = []
    idx_list: list[npt.NDArray[np.intp]] = []
    with np.errstate(invalid="ignore"):
        # Sign changes of q3 where the margin leaves room for a reachable root.
        change = (np.sign(q_lo) != np.sign(q_hi)) & np.isfinite(q_lo) & np.isfinite(q_hi) & room
        # Two roots may hide between neighbours of one sign: q3 can only dip to zero there if
        # (|q_a| + |q_b|)/2 ≤ LIPSCHITZ·width/2. Minimise sign·q3 in such intervals.
        dip = (np.sign(q_lo) == np.sign(q_hi)) & (0.5 * (np.abs(q_lo) + np.abs(q_hi)) <= 0.5 * bound) & room
    j_, i_ = np.nonzero(change)
    lo_list.append(t[j_, i_])
    hi_list.append(t[j_ + 1, i_])
    idx_list.append(i_)
    j_, i_ = np.nonzero(dip)
    if len(i_):
        sgn = np.sign(q3[j_, i_])
        pp = p[i_]
        xs, fs = _golden(lambda th: -sgn * leg.ik(pp, th).inputs[..., 2], t[j_, i_], t[j_ + 1, i_], _GOLDEN)
        best = np.argmax(np.nan_to_num(fs, nan=-np.inf), axis=0)
        lane = np.arange(len(i_))
        crossed = fs[best, lane] >= 0.0
        lo_list.append(t[j_, i_][crossed])
        hi_list.append(xs[best, lane][crossed])
        idx_list.append(i_[crossed])
    tick(0.7)
    idx = np.concatenate(idx_list)
    lo = np.concatenate(lo_list)
    hi = np.concatenate(hi_list)
    pp = p[idx]
    q_at_lo = leg.ik(pp, lo).inputs[..., 2]
    for _ in range(_BISECT_ROOT):
        mid_t = 0.5 * (lo + hi)
        q_mid = leg.ik(pp, mid_t).inputs[..., 2]
        same = np.sign(q_mid) == np.sign(q_at_lo)
        lo = np.where(same, mid_t, lo)
        q_at_lo = np.where(same, q_mid, q_at_lo)
        hi = np.where(same, hi, mid_t)
    reach = leg.ik(pp, 0.5 * (lo + hi)).reachable
    out = np.zeros(n, dtype=bool)
    out[idx[reach]] = True
    tick(1.0)
    return out


# ---------------------------------------------------------------------------------- the grid
_CUBE8 = np.array([(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)])
_CUBE27 = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])
_CUBE27_FINE = _CUBE27 + 1  # the 27 fine points of one coarse cell, from its lower corner


@dataclasses.dataclass(frozen=True)
class _Cover:
    """Feet sampled over the stroke box, and what they bound."""

    feet: Array
    """(S, 3) sample feet."""
    radius: float
    """Every reachable foot lies within this of a sample foot (m)."""
    theta3_range: tuple[float, float]
    """Every reachable configuration has θ3 in this range; (−π, π) widened to 4π when unknown."""


def _cover(leg: Leg) -> _Cover:
    """Sample feet over the stroke box: the radius that holds every reachable foot, θ3's range."""
    n = _COVER_SAMPLES
    grids = np.meshgrid(*[np.linspace(-s, s, n) for s in leg.stroke], indexing="ij")
    q = np.stack(grids, axis=-1).reshape(-1, 4)
    st = leg.fk(q)
    half_cell = leg.stroke / (n - 1)
    half_diagonal = float(np.sqrt(np.sum(half_cell**2)))
    sub = q[:: max(1, len(q) // 4096)]
    j_max = 1.25 * float(np.max(np.linalg.norm(leg.jacobian(sub), ord=2, axis=(-2, -1))))
    # θ3 between samples: bound its gradient the same way (by central differences).
    eye = np.eye(4) * 1e-6
    # A difference across the wrap at ±π is taken the short way round.
    diff = [
        (leg.fk(sub + e).theta3 - leg.fk(sub - e).theta3 + math.pi) % (2 * math.pi) - math.pi for e in eye
    ]
    grad = np.stack(diff, axis=-1) / 2e-6
    g_max = 1.25 * float(np.max(np.linalg.norm(grad, axis=-1)))
    lo = float(np.min(st.theta3)) - g_max * half_diagonal
    hi = float(np.max(st.theta3)) + g_max * half_diagonal
    if hi - lo >= 1.5 * math.pi or not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -2.0 * math.pi, 2.0 * math.pi  # near the straight leg θ3 takes any value
    return _Cover(st.foot, j_max * half_diagonal, (lo, hi))


def _unique_rows(idx: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Unique integer triples, through a dense mask (faster than np.unique on rows)."""
    if len(idx) == 0:
        return idx.reshape(0, 3)
    lo = idx.min(axis=0)
    shape = idx.max(axis=0) - lo + 1
    if int(np.prod(shape)) > MAX_GRID_POINTS:
        raise ValueError("the grid step is too small for this leg (too many grid points)")
    mask = np.zeros(tuple(shape), dtype=bool)
    mask[tuple((idx - lo).T)] = True
    return np.argwhere(mask) + lo


def _base_candidates(step: float, cover: _Cover) -> npt.NDArray[np.int64]:
    """Grid indices at `step` that may be reachable: in or next to a cover cell holding a sample."""
    cell = max(cover.radius, step)
    marked = _unique_rows(np.floor(cover.feet / cell).astype(np.int64))
    marked = _unique_rows((marked[:, None, :] + _CUBE27[None]).reshape(-1, 3))
    # Every grid point of every marked cell.
    per = math.ceil(cell / step) + 1
    offsets = np.stack(np.meshgrid(*[np.arange(per + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    if len(marked) * len(offsets) > MAX_GRID_POINTS:
        raise ValueError("the grid step is too small for this leg (too many grid points)")
    first = np.floor(marked * cell / step).astype(np.int64)
    idx = _unique_rows((first[:, None, :] + offsets[None]).reshape(-1, 3))
    lo = marked.min(axis=0)
    mask = np.zeros(tuple(marked.max(axis=0) - lo + 1), dtype=bool)
    mask[tuple((marked - lo).T)] = True
    c = np.floor(idx * step / cell).astype(np.int64) - lo
    within = np.all((c >= 0) & (c < mask.shape), axis=1)
    keep = np.zeros(len(idx), dtype=bool)
    keep[within] = mask[tuple(c[within].T)]
    return idx[keep]


def _refined_candidates(coarse_in: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Fine indices (half the step) of the coarse cells with at least one reachable corner."""
    cells = _unique_rows((coarse_in[:, None, :] - _CUBE8[None]).reshape(-1, 3))
    return _unique_rows((2 * cells[:, None, :] + _CUBE27_FINE[None]).reshape(-1, 3))


# ---------------------------------------------------------------------------------- compute
_memory: dict[tuple, object] = {}
_memory_lock = threading.Lock()


def _digest(leg: Leg) -> str:
    return leg.spec.digest or hashlib.sha256(repr(leg.spec).encode()).hexdigest()[:16]


def _key(leg: Leg, step: float, theta3_step: float, what: str) -> tuple:
    return (_FORMAT, _digest(leg), float(f"{step:.9g}"), float(f"{theta3_step:.9g}"), what)


def _cached(key: tuple, make: Callable[[], object]) -> object:
    with _memory_lock:
        hit = _memory.get(key)
    if hit is None:
        hit = make()
        with _memory_lock:
            _memory[key] = hit
    return hit


def _cover_of(leg: Leg) -> _Cover:
    return _cached((_FORMAT, _digest(leg), "cover"), lambda: _cover(leg))  # type: ignore[return-value]


def _free_level(
    leg: Leg, step: float, theta3_step: float, levels: int, tick: _Ticker, lo: float, hi: float
) -> tuple[npt.NDArray[np.int64], Array, npt.NDArray[np.bool_], int]:
    """(indices in V_free, θ3 nearest zero, reachable at θ3 = 0, points tested) at `step`.

    `levels` coarser levels come first; each finer one tests only their boundary cells.
    """
    key = _key(leg, step, theta3_step, "free")
    with _memory_lock:
        hit = _memory.get(key)
    if hit is not None:
        return hit  # type: ignore[return-value]
    cover = _cover_of(leg)
    if levels > 0:
        # Each coarser level costs about an eighth: give it that share of the progress bar.
        split = lo + (hi - lo) / 8.0
        coarse_idx, *_ = _free_level(leg, 2.0 * step, theta3_step, levels - 1, tick, lo, split)
        candidates = _refined_candidates(coarse_idx)
        lo = split
    else:
        candidates = _base_candidates(step, cover)
    theta = np.empty(len(candidates))
    at_zero = np.empty(len(candidates), dtype=bool)
    chunks = range(0, len(candidates), _CHUNK)
    for i, first in enumerate(chunks):
        tick.span(lo + (hi - lo) * i / len(chunks), lo + (hi - lo) * (i + 1) / len(chunks))
        sl = slice(first, first + _CHUNK)
        theta[sl], at_zero[sl] = _search_free(
            leg, candidates[sl] * step, cover.theta3_range, theta3_step, tick
        )
    inside = ~np.isnan(theta)
    result = (candidates[inside], theta[inside], at_zero[inside], len(candidates))
    with _memory_lock:
        _memory[key] = result
    return result


def _levels(leg: Leg, step: float) -> int:
    """How many times coarser than `step` the first level is: about half the cover radius."""
    radius = _cover_of(leg).radius
    return max(0, math.floor(math.log2(radius / (2.0 * step)))) if radius > 2.0 * step else 0


def default_theta3_step(leg: Leg) -> float:
    """The θ3 sample spacing used when none is given: 10°, finer for strokes under 30°.

    A feasible θ3 window is about a stroke wide (|dq/dθ3| ≈ 1), so the spacing follows the
    smallest stroke.

    Example:
        >>> round(math.degrees(default_theta3_step(Leg())), 6)
        10.0
    """
    return min(DEFAULT_THETA3_STEP, float(np.min(leg.stroke)) / 3.0)


def compute(
    leg: Leg,
    *,
    step: float = 1e-3,
    theta3_step: float | None = None,
    reading: Reading = "theta3",
    progress: Callable[[float], None] | None = None,
    cancel: CancelLike = None,
    disk_cache: bool = False,
) -> Workspace:
    """The workspace of `leg` on a grid of spacing `step` (m).

    Args:
        leg: the leg (its leg file's content keys the cache).
        step: grid spacing (m), > 0.
        theta3_step: largest θ3 sample spacing (rad), in (0, π]; narrow windows in between are
            refined. None: `default_theta3_step(leg)`.
        reading: which "θ3 held fixed" `Workspace.fixed` follows (`READINGS`).
        progress: called with the fraction done, 0..1, from the computing thread.
        cancel: a `threading.Event` or a callable; once set/true the computation raises
            `Cancelled` at its next check.
        disk_cache: also read and write `cache_dir()`.

    Raises:
        ValueError: a step or reading out of range, or a step so small the grid would not fit.
        Cancelled: cancelled.
    """
    if theta3_step is None:
        theta3_step = default_theta3_step(leg)
    step, theta3_step = _check(step, theta3_step, reading)
    cover = _cover_of(leg)
    extent = np.ptp(cover.feet, axis=0) + 2.0 * cover.radius
    if float(np.prod(extent / step)) > MAX_GRID_POINTS:
        raise ValueError(
            f"the grid step is too small for this leg: {step * 1e3:g} mm would need over "
            f"{MAX_GRID_POINTS:.0e} grid points"
        )
    key = _key(leg, step, theta3_step, reading)
    with _memory_lock:
        hit = _memory.get(key)
    if hit is None and disk_cache:
        hit = _load(key)
    if hit is not None:
        if progress is not None:
            progress(1.0)
        return hit  # type: ignore[return-value]
    began = time.perf_counter()
    tick = _Ticker(progress, cancel)
    tick(0.0)
    share = 1.0 if reading == "theta3" else 0.5
    idx, theta, at_zero, tested = _free_level(leg, step, theta3_step, _levels(leg, step), tick, 0.0, share)
    points = idx * step
    if reading == "theta3":
        fixed = at_zero
    else:
        theta3_range = _cover_of(leg).theta3_range
        fixed = np.empty(len(points), dtype=bool)
        size = _CHUNK // 16  # the scan holds (2, count, size) arrays
        chunks = range(0, len(points), size)
        for i, first in enumerate(chunks):
            tick.span(share + (1 - share) * i / len(chunks), share + (1 - share) * (i + 1) / len(chunks))
            sl = slice(first, first + size)
            fixed[sl] = _search_channel3(leg, points[sl], theta3_range, theta3_step, tick)
    ws = Workspace(
        reading=reading,
        step=step,
        theta3_step=theta3_step,
        index_free=idx.astype(np.int32),
        points_free=points,
        theta3_free=theta,
        fixed=fixed,
        digest=_digest(leg),
        elapsed_s=time.perf_counter() - began,
        tested=tested,
    )
    with _memory_lock:
        _memory[key] = ws
    if disk_cache:
        _store(key, ws)
    tick.span(1.0, 1.0)
    return ws


def _check(step: float, theta3_step: float, reading: str) -> tuple[float, float]:
    step, theta3_step = float(step), float(theta3_step)
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step must be a finite number > 0, got {step}")
    if not (math.isfinite(theta3_step) and 0.0 < theta3_step <= math.pi):
        raise ValueError(f"theta3_step must be in (0, pi] rad, got {theta3_step}")
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")
    return step, theta3_step


def convergence(
    leg: Leg,
    *,
    step: float = 1e-3,
    theta3_step: float | None = None,
    reading: Reading = "theta3",
    tolerance: float = 0.01,
    progress: Callable[[float], None] | None = None,
    cancel: CancelLike = None,
    disk_cache: bool = False,
) -> Convergence:
    """The workspace at `step` and at `step / 2` (the finer one reuses the coarser one).

    Example:
        >>> c = convergence(Leg(), step=2e-3)
        >>> c.fine.step, abs(c.change_free) < 0.01
        (0.001, True)
    """
    coarse_share = 1.0 / 9.0
    sub = (lambda f: progress(f * coarse_share)) if progress else None
    coarse = compute(
        leg,
        step=step,
        theta3_step=theta3_step,
        reading=reading,
        progress=sub,
        cancel=cancel,
        disk_cache=disk_cache,
    )
    sub = (lambda f: progress(coarse_share + f * (1 - coarse_share))) if progress else None
    fine = compute(
        leg,
        step=step / 2.0,
        theta3_step=theta3_step,
        reading=reading,
        progress=sub,
        cancel=cancel,
        disk_cache=disk_cache,
    )
    return Convergence(coarse=coarse, fine=fine, tolerance=tolerance)


# ---------------------------------------------------------------------------------- cache
def cache_dir() -> Path:
    """Where `disk_cache=True` keeps results: `$XDG_CACHE_HOME/antleg` (default `~/.cache/antleg`)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "antleg"


def clear_cache() -> None:
    """Forget every result held in memory (files on disk stay)."""
    with _memory_lock:
        _memory.clear()


def _cache_file(key: tuple) -> Path:
    fmt, digest, step, theta3_step, reading = key
    name = f"workspace-v{fmt}-{digest}-{step:.6g}m-{math.degrees(theta3_step):.6g}deg-{reading}.npz"
    return cache_dir() / name


def _store(key: tuple, ws: Workspace) -> None:
    path = _cache_file(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.{threading.get_ident()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, index_free=ws.index_free, theta3_free=ws.theta3_free, fixed=ws.fixed)
        os.replace(tmp, path)
    except OSError:
        pass  # a cache that cannot be written is only a slower next start


def _load(key: tuple) -> Workspace | None:
    path = _cache_file(key)
    try:
        with np.load(path) as data:
            idx, theta, fixed = data["index_free"], data["theta3_free"], data["fixed"]
    except (OSError, KeyError, ValueError):
        return None
    _, digest, step, theta3_step, reading = key
    ws = Workspace(
        reading=reading,
        step=step,
        theta3_step=theta3_step,
        index_free=idx.astype(np.int32),
        points_free=idx * step,
        theta3_free=theta,
        fixed=fixed.astype(bool),
        digest=digest,
    )
    with _memory_lock:
        _memory[key] = ws
    return ws


# ---------------------------------------------------------------------------------- display
def slice_at(ws: Workspace, leg: Leg, theta3: float) -> Array:
    """The points of the free cloud reachable at this θ3 (rad): (K, 3) m.

    One vectorised IK over the cloud (a few ms for the default 1 mm cloud); every foot
    reachable at θ3 is in V_free, so nothing outside the cloud is missed.

    Example:
        >>> ws = compute(Leg(), step=2e-3)
        >>> len(slice_at(ws, Leg(), 0.0)) == int(ws.fixed.sum())
        True
    """
    if len(ws.points_free) == 0:
        return ws.points_free
    return ws.points_free[leg.ik(ws.points_free, float(theta3)).reachable]


def _colour_limit(theta3: Array, limit: float | None) -> float:
    if limit is None:
        limit = float(np.max(np.abs(theta3))) if len(theta3) else 0.0
    return max(float(limit), 1e-9)


def theta3_colours(
    theta3: npt.ArrayLike, *, limit: float | None = None, cmap: str = DEFAULT_CMAP
) -> npt.NDArray[np.uint8]:
    """RGB colours (N, 3) uint8 for θ3 values (rad), −limit..+limit across the colour map.

    `limit` defaults to the largest |θ3| given; pass the same to `legend`.

    Example:
        >>> theta3_colours([-1.0, 0.0, 1.0]).shape
        (3, 3)
    """
    from cmap import Colormap

    t = np.asarray(theta3, dtype=float).reshape(-1)
    lim = _colour_limit(t, limit)
    x = 0.5 + 0.5 * np.clip(t / lim, -1.0, 1.0)
    rgba = Colormap(cmap)(x)
    return np.round(np.asarray(rgba)[:, :3] * 255.0).astype(np.uint8)


def legend(limit: float, *, samples: int = 64, ticks: int = 5, cmap: str = DEFAULT_CMAP) -> Legend:
    """The colour bar for `theta3_colours(..., limit=limit)`: samples and degree labels.

    Example:
        >>> lg = legend(math.radians(40))
        >>> lg.tick_labels
        ('-40°', '-20°', '0°', '20°', '40°')
    """
    lim = max(float(limit), 1e-9)
    values = np.linspace(-lim, lim, samples)
    tick_values = np.linspace(-lim, lim, ticks)
    labels = tuple(f"{_plain(math.degrees(v))}°" for v in tick_values)
    return Legend(
        title="theta3 (leg-plane roll) reaching the point, nearest zero",
        values_rad=values,
        colours=theta3_colours(values, limit=lim, cmap=cmap),
        tick_values_rad=tick_values,
        tick_labels=labels,
        cmap=cmap,
    )


def _plain(deg: float) -> str:
    text = f"{deg:.0f}" if abs(deg) >= 10 or deg == round(deg) else f"{deg:.1f}"
    return "0" if text in ("-0", "-0.0") else text


def _dense(ws: Workspace, which: str) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    if which not in ("free", "fixed"):
        raise ValueError(f"which must be 'free' or 'fixed', got {which!r}")
    idx = ws.index_free if which == "free" else ws.index_free[ws.fixed]
    if len(idx) == 0:
        raise ValueError(f"the {which} workspace is empty")
    lo = idx.min(axis=0).astype(np.int64) - 1  # one empty layer around: closed surfaces
    vol = np.zeros(tuple(idx.max(axis=0) - lo + 2), dtype=bool)
    vol[tuple((idx - lo).T)] = True
    return vol, lo


def boundary_mesh(ws: Workspace, *, which: Literal["free", "fixed"] = "free") -> trimesh.Trimesh:
    """A closed boundary surface of the free (or fixed) set by marching cubes (metres).

    The surface passes half-way between grid points in and out, so its enclosed volume is
    close to the counted volume.
    """
    import trimesh
    from skimage import measure

    vol, lo = _dense(ws, which)
    verts, faces, normals, _ = measure.marching_cubes(
        vol.astype(np.float32), level=0.5, spacing=(ws.step,) * 3
    )
    return trimesh.Trimesh(vertices=verts + lo * ws.step, faces=faces, vertex_normals=normals, process=False)


def export_ply(
    ws: Workspace,
    path: str | Path,
    *,
    which: Literal["free", "fixed"] = "free",
    limit: float | None = None,
    cmap: str = DEFAULT_CMAP,
) -> Path:
    """Write a cloud as a PLY point cloud (metres) with colours; returns the path.

    "free" is coloured by the θ3 that reaches each point, "fixed" likewise (θ3 = 0 in the
    default reading). Raises `OSError` when the file cannot be written.
    """
    import trimesh

    if which not in ("free", "fixed"):
        raise ValueError(f"which must be 'free' or 'fixed', got {which!r}")
    sel = np.ones(len(ws.points_free), dtype=bool) if which == "free" else ws.fixed
    points, theta3 = ws.points_free[sel], ws.theta3_free[sel]
    rgb = theta3_colours(theta3, limit=_colour_limit(ws.theta3_free, limit), cmap=cmap)
    rgba = np.concatenate([rgb, np.full((len(rgb), 1), 255, dtype=np.uint8)], axis=1)
    cloud = trimesh.PointCloud(points, colors=rgba)
    out = Path(path)
    out.write_bytes(cloud.export(file_type="ply"))
    return out


# ---------------------------------------------------------------------------------- background
class Job:
    """`compute` in a background thread; `start` creates and starts one.

    `fraction` follows the progress; `cancel()` stops it (the result is then `Cancelled`);
    `on_done(job)` runs in the worker thread when it ends, however it ends.
    """

    def __init__(
        self,
        leg: Leg,
        *,
        step: float = 1e-3,
        theta3_step: float | None = None,
        reading: Reading = "theta3",
        progress: Callable[[float], None] | None = None,
        on_done: Callable[[Job], None] | None = None,
        disk_cache: bool = True,
    ) -> None:
        _check(step, default_theta3_step(leg) if theta3_step is None else theta3_step, reading)
        self.fraction = 0.0
        self._leg = leg
        self._kwargs = {
            "step": step,
            "theta3_step": theta3_step,
            "reading": reading,
            "disk_cache": disk_cache,
        }
        self._progress = progress
        self._on_done = on_done
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._result: Workspace | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="antleg-workspace", daemon=True)

    def start(self) -> Job:
        """Start the thread; returns self."""
        self._thread.start()
        return self

    def _report(self, fraction: float) -> None:
        self.fraction = fraction
        if self._progress is not None:
            self._progress(fraction)

    def _run(self) -> None:
        try:
            self._result = compute(self._leg, progress=self._report, cancel=self._cancel, **self._kwargs)
        except BaseException as exc:  # handed to result(): a worker thread has nobody else to tell
            self._error = exc
        finally:
            self._done.set()
            if self._on_done is not None:
                self._on_done(self)

    def cancel(self) -> None:
        """Ask the computation to stop at its next check (within a few tens of ms)."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        """True once `cancel()` was called."""
        return self._cancel.is_set()

    def done(self) -> bool:
        """True once the computation ended (result, error or cancelled)."""
        return self._done.is_set()

    def result(self, timeout: float | None = None) -> Workspace:
        """Wait for the result; re-raises the computation's error (`Cancelled` when cancelled).

        Raises:
            TimeoutError: not done within `timeout` seconds.
        """
        if not self._done.wait(timeout):
            raise TimeoutError("workspace computation still running")
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result


def start(
    leg: Leg,
    *,
    step: float = 1e-3,
    theta3_step: float | None = None,
    reading: Reading = "theta3",
    progress: Callable[[float], None] | None = None,
    on_done: Callable[[Job], None] | None = None,
    disk_cache: bool = True,
) -> Job:
    """Compute the workspace in a background thread and return the running `Job`.

    Example:
        >>> job = start(Leg(), step=2e-3, disk_cache=False)
        >>> round(job.result(timeout=60).v_free_mm3 / 1e3, 1)
        23.3
    """
    return Job(
        leg,
        step=step,
        theta3_step=theta3_step,
        reading=reading,
        progress=progress,
        on_done=on_done,
        disk_cache=disk_cache,
    ).start()
