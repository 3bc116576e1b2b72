"""What a workspace computation gives (`Workspace`, `Convergence`) and the readings of "θ3 fixed"."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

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
