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
    >>> from app.kinematics import Leg
    >>> ws = compute(Leg(), step=2e-3)
    >>> round(ws.v_fixed_mm3 / 1e3, 1), round(ws.v_free_mm3 / 1e3, 1)  # 10³ mm³
    (15.9, 23.3)
    >>> bool(Leg().ik(ws.points_free, ws.theta3_free).reachable.all())
    True
"""

from __future__ import annotations

from app.workspace.cache import cache_dir, clear_cache
from app.workspace.colouring import (
    METRICS,
    ColourBar,
    Metric,
    colour_bar,
    colour_range,
    colours,
    point_values,
    quantile_bar,
    quantile_colours,
)
from app.workspace.display import (
    DEFAULT_CMAP,
    Legend,
    boundary_mesh,
    export_ply,
    legend,
    ply_bytes,
    shell,
    slice_at,
    theta3_colours,
)
from app.workspace.job import Job, start
from app.workspace.progress import Cancelled
from app.workspace.result import (
    PAPER_V_FIXED_MM3,
    PAPER_V_FREE_MM3,
    READINGS,
    Convergence,
    Reading,
    Workspace,
)
from app.workspace.scan import DEFAULT_THETA3_STEP, LIPSCHITZ, MIN_THETA3_STEP, default_theta3_step
from app.workspace.volume import compute, convergence, step_range

__all__ = [
    "DEFAULT_CMAP",
    "DEFAULT_THETA3_STEP",
    "LIPSCHITZ",
    "METRICS",
    "MIN_THETA3_STEP",
    "PAPER_V_FIXED_MM3",
    "PAPER_V_FREE_MM3",
    "READINGS",
    "Cancelled",
    "ColourBar",
    "Convergence",
    "Job",
    "Legend",
    "Metric",
    "Reading",
    "Workspace",
    "boundary_mesh",
    "cache_dir",
    "clear_cache",
    "colour_bar",
    "colour_range",
    "colours",
    "compute",
    "convergence",
    "default_theta3_step",
    "export_ply",
    "legend",
    "ply_bytes",
    "point_values",
    "quantile_bar",
    "quantile_colours",
    "shell",
    "slice_at",
    "start",
    "step_range",
    "theta3_colours",
]
