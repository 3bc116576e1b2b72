"""`DEMOS`: the one-click demos (`DemoSpec`) with their parameters (`Param`) and defaults."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Literal

import numpy as np

from app.demos.motions import Circle, FootMotion, InputMotion, Line, PhasePattern
from app.demos.sampling import DEFAULT_RATE_HZ, sample
from app.demos.trajectory import Array, Trajectory
from app.kinematics import Leg


@dataclasses.dataclass(frozen=True)
class Param:
    """One demo parameter, in display units (the unit is in the name)."""

    name: str
    label: str
    default: float | None
    """None: derived from the leg (see `DemoSpec.defaults`)."""
    low: float
    high: float
    step: float


_CENTRE_INSET = 5e-3
"""Default circle/line centre: the neutral foot point moved this far (m) toward the hip.

The neutral foot sits 45° of knee bend from full stretch, close to the edge of reach along the
leg; moving in a little leaves room on every side for the default radius."""


def default_centre(leg: Leg) -> Array:
    """The default centre (m) of the circle and line demos.

    Example:
        >>> np.round(default_centre(Leg()) * 1e3, 3).tolist()
        [15.764, 0.0, -38.058]
    """
    n = np.asarray(leg.fk(np.zeros(4)).foot, dtype=float)
    return n - _CENTRE_INSET * n / np.linalg.norm(n)


@dataclasses.dataclass(frozen=True)
class DemoSpec:
    """A one-click demo: its name, what it shows, and how to build it from parameters."""

    name: str
    label: str
    """One line for menus, e.g. "Phase 1: hip abduction (+ - + -), foot mostly in YZ"."""
    kind: Literal["phase", "circle", "line"]
    paper: str
    """Where the paper shows it."""
    params: tuple[Param, ...]
    _build: Callable[[Leg, Mapping[str, float]], InputMotion | FootMotion] = dataclasses.field(repr=False)

    def defaults(self, leg: Leg) -> dict[str, float]:
        """Default parameter values for `leg` (display units)."""
        centre = default_centre(leg) * 1e3
        out = {}
        for p in self.params:
            if p.default is None:  # the centre coordinates
                out[p.name] = round(float(centre["xyz".index(p.name[7])]), 3)
            else:
                out[p.name] = p.default
        return out

    def make(self, leg: Leg, **params: float) -> InputMotion | FootMotion:
        """The motion with `params` (display units) over the defaults."""
        values = self.defaults(leg)
        for key, value in params.items():
            if key not in values:
                raise ValueError(f"{self.name} has no parameter {key!r} (it has {', '.join(values)})")
            if not math.isfinite(float(value)):
                raise ValueError(f"{self.name}: {key} must be a finite number, got {value}")
            values[key] = float(value)
        for p in self.params:
            if p.low > 0.0 and not values[p.name] > 0.0:
                raise ValueError(f"{self.name}: {p.name} must be > 0, got {values[p.name]}")
        return self._build(leg, values)

    def trajectory(
        self,
        leg: Leg,
        *,
        duration_s: float | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        **params: float,
    ) -> Trajectory:
        """The demo sampled: one period unless `duration_s` says otherwise."""
        return sample(leg, self.make(leg, **params), duration_s=duration_s, rate_hz=rate_hz, name=self.name)


def _phase(signs: tuple[int, int, int, int]) -> Callable[[Leg, Mapping[str, float]], PhasePattern]:
    return lambda leg, v: PhasePattern(signs, math.radians(v["amplitude_deg"]), v["frequency_hz"])


def _centre(v: Mapping[str, float]) -> tuple[float, float, float]:
    return (v["centre_x_mm"] * 1e-3, v["centre_y_mm"] * 1e-3, v["centre_z_mm"] * 1e-3)


def _circle(plane: Literal["xy", "xz", "yz"]) -> Callable[[Leg, Mapping[str, float]], Circle]:
    return lambda leg, v: Circle(
        plane, _centre(v), v["radius_mm"] * 1e-3, v["period_s"], math.radians(v["theta3_deg"])
    )


def _line(axis: Literal["x", "y", "z"]) -> Callable[[Leg, Mapping[str, float]], Line]:
    return lambda leg, v: Line(
        axis, _centre(v), v["half_length_mm"] * 1e-3, v["period_s"], math.radians(v["theta3_deg"])
    )


_PHASE_PARAMS = (
    Param("amplitude_deg", "amplitude (deg)", 15.0, 0.0, 34.0, 0.5),
    Param("frequency_hz", "frequency (Hz)", 0.5, 0.05, 5.0, 0.05),
)
_CENTRE_PARAMS = tuple(Param(f"centre_{c}_mm", f"centre {c} (mm)", None, -60.0, 60.0, 0.1) for c in "xyz")
_PATH_TAIL = (
    Param("period_s", "period (s)", 4.0, 0.2, 60.0, 0.1),
    Param("theta3_deg", "theta3 (deg)", 0.0, -90.0, 90.0, 0.5),
)
_CIRCLE_PARAMS = (*_CENTRE_PARAMS, Param("radius_mm", "radius (mm)", 5.0, 0.1, 30.0, 0.1), *_PATH_TAIL)
_LINE_PARAMS = (
    *_CENTRE_PARAMS,
    Param("half_length_mm", "half length (mm)", 5.0, 0.1, 30.0, 0.1),
    *_PATH_TAIL,
)

DEMOS: dict[str, DemoSpec] = {
    spec.name: spec
    for spec in (
        DemoSpec(
            "phase1-abduction",
            "Phase 1: hip abduction (+ - + -), foot mostly in YZ",
            "phase",
            "Phase 1 (channels 1, 3 lead 2, 4 by pi): YZ",
            _PHASE_PARAMS,
            _phase((1, -1, 1, -1)),
        ),
        DemoSpec(
            "phase2-knee",
            "Phase 2: knee flexion/extension (+ + - -), foot in XZ",
            "phase",
            "Phase 2 (channels 1, 2 lead 3, 4 by pi): the paper says XY, its geometry gives XZ",
            _PHASE_PARAMS,
            _phase((1, 1, -1, -1)),
        ),
        DemoSpec(
            "phase3-pitch",
            "Phase 3: hip pitch (+ + + +), foot in XZ",
            "phase",
            "Phase 3 (all channels in phase): XZ",
            _PHASE_PARAMS,
            _phase((1, 1, 1, 1)),
        ),
        DemoSpec(
            "phase4-roll",
            "Phase 4: leg-plane roll theta3 (+ - - +), foot in XZ, small",
            "phase",
            "Phase 4 (channels 1, 4 against 2, 3): XZ",
            _PHASE_PARAMS,
            _phase((1, -1, -1, 1)),
        ),
        *(
            DemoSpec(
                f"circle-{pl}",
                f"IK circle in the {pl.upper()} plane",
                "circle",
                f"IK trajectory demonstration, {pl.upper()} plane",
                _CIRCLE_PARAMS,
                _circle(pl),
            )
            for pl in ("xy", "xz", "yz")
        ),
        *(
            DemoSpec(
                f"line-{ax}",
                f"IK straight line along {ax.upper()}",
                "line",
                f"IK trajectory demonstration, linear motion along {ax.upper()}",
                _LINE_PARAMS,
                _line(ax),
            )
            for ax in ("x", "y", "z")
        ),
    )
}
"""The one-click demos by name, in menu order."""
