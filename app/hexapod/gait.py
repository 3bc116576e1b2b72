"""Gaits as data, in the style of the Phoenix hexapod code: a table per gait, no code per gait.

A gait is each leg's lift-off phase, the duty factor (the fraction of a cycle a foot is on the
ground), the step height, the stride and the period. Leg k's phase since its lift-off is
`u = (t / period − lift_k) mod 1`: it swings while `u < 1 − duty` and stands for the rest.
The stride is how far the body moves during one stance at the gait's nominal speed,
`speed = stride / (duty · period)`.

| gait | lift-off phases (legs 1..6: FR, MR, RR, RL, ML, FL) | duty | feet on the ground |
|---|---|---|---|
| tripod | 0, ½, 0, ½, 0, ½ (FR, RR, ML together; then MR, RL, FL) | ½ | 3 |
| ripple | a wave back to front on each side, the sides half a cycle apart | ⅔ | 4 |
| wave | one leg at a time: RR, MR, FR, RL, ML, FL | ⅚ | 5 |

A swing follows a cubic Bézier curve in the walking frame from lift-off to touchdown: control
points at the lift-off point, above it, above the touchdown point, and the touchdown point,
raised by 4/3 of the step height so that the curve peaks at exactly the step height. The foot
leaves and meets the ground vertically.

Example:
    >>> g = GAITS["tripod"]
    >>> g.contact(0.0).tolist()
    [False, True, False, True, False, True]
    >>> round(g.speed_mm_s, 3), g.with_params(stride_mm=10).stride_mm
    (35.0, 10.0)
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import numpy.typing as npt

__all__ = ["GAITS", "PARAMS", "Gait", "bezier_swing"]

Array = npt.NDArray[np.float64]

PARAMS: dict[str, tuple[float, float, str]] = {
    "duty_factor": (0.05, 0.95, "fraction of a cycle each foot is on the ground"),
    "step_height_mm": (0.0, 50.0, "how high a swinging foot lifts"),
    "stride_mm": (0.0, 100.0, "how far the body moves during one stance at the nominal speed"),
    "period_s": (0.05, 60.0, "one cycle of every leg"),
}
"""Every gait parameter `--set` may change: (low, high, meaning)."""


_EVENT_DECIMALS = 12
"""Phases are compared to this many decimals of a cycle (about 1e-12 s at a 1 s period)."""


@dataclasses.dataclass(frozen=True)
class Gait:
    """One gait table (millimetres and seconds, as people give them)."""

    name: str
    lift_phase: tuple[float, float, float, float, float, float]
    """Each leg's lift-off phase in a cycle, [0, 1)."""
    duty_factor: float
    step_height_mm: float
    stride_mm: float
    period_s: float
    label: str = ""

    def __post_init__(self) -> None:
        for key, (lo, hi, _) in PARAMS.items():
            value = getattr(self, key)
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(
                    f"{self.name}: `{key}` must be a finite number in [{lo:g}, {hi:g}], got {value}"
                )
        if len(self.lift_phase) != 6 or not all(0.0 <= p < 1.0 for p in self.lift_phase):
            raise ValueError(f"{self.name}: `lift_phase` must be six phases in [0, 1)")

    def with_params(self, **changes: float) -> Gait:
        """A copy with some parameters changed (`PARAMS` names them).

        Raises:
            ValueError: an unknown name or a value out of its range, in one line.
        """
        for key in changes:
            if key not in PARAMS:
                raise ValueError(f"unknown gait parameter {key!r}: use {', '.join(PARAMS)}")
        return dataclasses.replace(self, **{k: float(v) for k, v in changes.items()})

    @property
    def stance_s(self) -> float:
        """How long each foot stands per cycle."""
        return self.duty_factor * self.period_s

    @property
    def swing_s(self) -> float:
        """How long each foot swings per cycle."""
        return (1.0 - self.duty_factor) * self.period_s

    @property
    def first_step_cycles(self) -> float:
        """The cycles until the first foot has lifted and touched down again: the shortest walk
        that takes a step (0.5 for the tripod, 1/6 for the wave)."""
        return min(self.lift_phase) + (1.0 - self.duty_factor)

    @property
    def speed_mm_s(self) -> float:
        """The nominal forward speed: one stride per stance."""
        return self.stride_mm / self.stance_s

    def phase(self, t: float) -> Array:
        """(6,) each leg's phase since its lift-off, in [0, 1)."""
        # A phase a rounding error away from a lift-off or a touchdown is that event: the ticks
        # of common rates land on those instants, and float dust must not keep one foot in the
        # air past its touchdown while the next has already lifted (three feet down in ripple).
        # (The array's own `round`: what `np.round` calls, without its wrapper.)
        return np.mod((t / self.period_s - self._lift_phases).round(_EVENT_DECIMALS), 1.0)

    @functools.cached_property
    def _lift_phases(self) -> Array:
        """`lift_phase` as an array, built once (the gait is frozen)."""
        return np.asarray(self.lift_phase)

    def contact(self, t: float) -> npt.NDArray[np.bool_]:
        """(6,) True for the legs on the ground at time t."""
        return self.state(t)[0]

    def swing_progress(self, t: float) -> Array:
        """(6,) how far each swing has gone, [0, 1) (stance legs: 1)."""
        return self.state(t)[1]

    def state(self, t: float) -> tuple[npt.NDArray[np.bool_], Array]:
        """`contact(t)` and `swing_progress(t)` from one evaluation of the phases."""
        u = self.phase(t)
        swing = 1.0 - self.duty_factor
        contact = (u - swing).round(_EVENT_DECIMALS) >= 0.0
        return contact, np.where(contact, 1.0, u / swing)


def bezier_swing(start: npt.ArrayLike, end: npt.ArrayLike, height: npt.ArrayLike, s: npt.ArrayLike) -> Array:
    """Points (…, 3) of the cubic Bézier swing from `start` to `end` (…, 3) at progress s (…,).

    Control points: start, start raised, end raised, end; raised by 4/3·height so the curve's
    top is `height` above the mean of the end heights. Horizontally the foot follows the
    smoothstep 3s² − 2s³ (zero speed at both ends).

    Example:
        >>> bezier_swing([0, 0, 0], [0.02, 0, 0], 0.01, 0.5).round(6).tolist()
        [0.01, 0.0, 0.01]
    """
    p0 = np.asarray(start, dtype=float)
    p3 = np.asarray(end, dtype=float)
    s = np.asarray(s, dtype=float)[..., None]
    h = np.asarray(height, dtype=float)  # one height, or one per swing (broadcast like the points)
    lift = np.zeros((*h.shape, 3))  # (0, 0, 4/3·h), built in place
    lift[..., 2] = 4.0 / 3.0 * h
    p1, p2 = p0 + lift, p3 + lift
    a = 1.0 - s
    return a**3 * p0 + 3.0 * a * a * s * p1 + 3.0 * a * s * s * p2 + s**3 * p3


GAITS: dict[str, Gait] = {
    "tripod": Gait(
        "tripod",
        (0.0, 0.5, 0.0, 0.5, 0.0, 0.5),
        duty_factor=0.5,
        step_height_mm=6.0,
        stride_mm=14.0,
        period_s=0.8,
        label="two alternating tripods, three feet always down: the fastest",
    ),
    "ripple": Gait(
        "ripple",
        (2 / 3, 1 / 3, 0.0, 0.5, 5 / 6, 1 / 6),
        duty_factor=2 / 3,
        step_height_mm=6.0,
        stride_mm=14.0,
        period_s=1.2,
        label="a back-to-front wave on each side, sides half a cycle apart: four feet down",
    ),
    "wave": Gait(
        "wave",
        (2 / 6, 1 / 6, 0.0, 3 / 6, 4 / 6, 5 / 6),
        duty_factor=5 / 6,
        step_height_mm=6.0,
        stride_mm=14.0,
        period_s=1.8,
        label="one leg at a time, back to front on the right, then the left: five feet down",
    ),
}
"""The built-in gaits by name."""
