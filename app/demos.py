"""The paper's experiments as demos, and motions people teach: all sampled into a `Trajectory`.

A demo maps time t (s) to the four input angles (rad). Two kinds of motion produce them:

- **input motions** give the inputs directly (`PhasePattern`: the paper's four sinusoid phase
  patterns); the foot and θ3 follow by forward kinematics;
- **foot motions** give a foot point and θ3 (`Circle`, `Line`, `Replay` of taught poses); the
  inputs follow by inverse kinematics, tracking one branch (`Leg.ik_one(..., near=previous)`).

`sample` turns either into a `Trajectory` (a frozen value the player, the viewer and the CSV
format share) and flags the first sample that leaves the workspace, with the IK's reason.
`DEMOS` is the registry of one-click demos with their labels and default parameters; every
default demo is entirely reachable for the default leg.

Example:
    >>> from app.kinematics import Leg
    >>> leg = Leg()
    >>> traj = DEMOS["circle-xz"].trajectory(leg)
    >>> len(traj), traj.first_problem is None, round(traj.duration_s, 3)
    (201, True, 4.0)
    >>> text = to_csv(traj, leg)
    >>> text.splitlines()[0] == CSV_HEADER
    True
    >>> to_csv(parse_csv(text, leg), leg) == text
    True
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from app.kinematics import Leg, Reason

__all__ = [
    "CSV_COLUMNS",
    "CSV_HEADER",
    "DEMOS",
    "Circle",
    "CsvError",
    "DemoSpec",
    "FootMotion",
    "InputMotion",
    "Line",
    "Param",
    "PhasePattern",
    "Pose",
    "Problem",
    "Replay",
    "Trajectory",
    "default_centre",
    "from_inputs",
    "parse_csv",
    "read_csv",
    "sample",
    "sample_times",
    "to_csv",
    "write_csv",
]

Array = npt.NDArray[np.float64]
DEFAULT_RATE_HZ = 50.0
"""Samples per second of a sampled demo: the servos' own frame rate."""
_LEG_SINGULAR = 1e-9
"""Femur-crank angle (rad) from 0 or 180° below which the leg counts as singular (as the IK)."""


# ---------------------------------------------------------------------------------- trajectory
@dataclasses.dataclass(frozen=True)
class Problem:
    """Where a trajectory first leaves the workspace."""

    index: int
    """Sample index."""
    t_s: float
    foot: tuple[float, float, float]
    """The foot point there (m): the target for a foot motion, FK of the inputs otherwise."""
    theta3: float
    """θ3 there (rad)."""
    reason: Reason
    message: str
    """The reason as a sentence."""

    def __str__(self) -> str:
        x, y, z = (1e3 * c for c in self.foot)
        return (
            f"t = {self.t_s:.3f} s, foot ({x:.2f}, {y:.2f}, {z:.2f}) mm, "
            f"theta3 {math.degrees(self.theta3):.1f} deg: {self.message}"
        )


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled motion: what the player plays and the CSV format stores (SI units).

    The arrays are read-only. `first_problem` is None exactly when every sample is reachable.
    """

    t_s: Array
    """(N,) sample times, strictly increasing, from 0."""
    inputs: Array
    """(N, 4) input angles, channels 1..4 (rad); NaN where the IK is undefined."""
    foot: Array
    """(N, 3) foot points (m)."""
    theta3: Array
    """(N,) leg-plane roll (rad)."""
    reachable: npt.NDArray[np.bool_]
    """(N,) the sample is inside the workspace and the calibrated pulse range."""
    first_problem: Problem | None
    """The first unreachable sample, or None."""
    name: str = ""
    """What it came from (a demo name, a file), for messages."""

    def __post_init__(self) -> None:
        for field in ("t_s", "inputs", "foot", "theta3", "reachable"):
            arr = np.array(getattr(self, field))
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)
        n = self.t_s.shape[0]
        shapes = (self.inputs.shape, self.foot.shape, self.theta3.shape, self.reachable.shape)
        if self.t_s.shape != (n,) or n == 0 or shapes != ((n, 4), (n, 3), (n,), (n,)):
            raise ValueError(f"inconsistent trajectory shapes: t_s {self.t_s.shape}, {shapes}")
        if n > 1 and not np.all(np.diff(self.t_s) > 0.0):
            raise ValueError("trajectory times must be strictly increasing")

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        """Time of the last sample."""
        return float(self.t_s[-1])

    @property
    def all_reachable(self) -> bool:
        """True when every sample can be played."""
        return self.first_problem is None

    def at(self, t_s: float) -> Array:
        """The inputs (4,) rad at time `t_s`, linear between samples, held beyond the ends.

        Example:
            >>> traj = DEMOS["phase3-pitch"].trajectory(Leg())
            >>> np.degrees(traj.at(0.5)).round(6).tolist()  # a quarter period: the peak
            [15.0, 15.0, 15.0, 15.0]
        """
        t = self.t_s
        if t_s <= t[0]:
            return self.inputs[0].copy()
        if t_s >= t[-1]:
            return self.inputs[-1].copy()
        i = int(np.searchsorted(t, t_s, side="right")) - 1
        f = (t_s - t[i]) / (t[i + 1] - t[i])
        return self.inputs[i] + f * (self.inputs[i + 1] - self.inputs[i])

    def pulses_us(self, leg: Leg) -> Array:
        """(N, 4) servo pulses of the samples under `leg`'s calibration (clamped)."""
        return leg.pulses_us(self.inputs)


def _reasons_from_inputs(leg: Leg, inputs: Array) -> npt.NDArray[np.uint8]:
    """Reason codes for given inputs, in the IK's order of steps (first failure wins)."""
    with np.errstate(invalid="ignore"):
        m = leg.margins(inputs)
        failures = (
            ~np.all(np.isfinite(inputs), axis=-1),
            np.zeros(inputs.shape[:-1], dtype=bool),  # OUT_OF_REACH: inputs always reach
            np.zeros(inputs.shape[:-1], dtype=bool),  # NOT_AT_THIS_THETA3: likewise
            ~(m.leg >= _LEG_SINGULAR),
            ~(m.sfb[..., 0] > 0.0),
            ~(m.sfb[..., 1] > 0.0),
            *np.moveaxis(~(m.stroke >= 0.0), -1, 0),
        )
    reason = np.zeros(inputs.shape[:-1], dtype=np.uint8)
    for code in range(len(failures), 0, -1):
        reason[failures[code - 1]] = code
    return reason


def _pulse_outside(leg: Leg, inputs: Array) -> npt.NDArray[np.bool_]:
    """(N, 4) True where the unclamped pulse falls outside the channel's calibrated range."""
    ends = np.stack(
        [leg.inputs_from_pulses_us(leg.pulse_min_us), leg.inputs_from_pulses_us(leg.pulse_max_us)]
    )
    lo, hi = ends.min(axis=0) - 1e-12, ends.max(axis=0) + 1e-12
    with np.errstate(invalid="ignore"):
        return (inputs < lo) | (inputs > hi)


def _finish(
    leg: Leg,
    t_s: Array,
    inputs: Array,
    foot: Array,
    theta3: Array,
    reason: npt.NDArray[np.uint8],
    *,
    name: str,
) -> Trajectory:
    messages = {i: Reason(int(c)).message for i, c in enumerate(reason) if c}
    # A pose inside the strokes can still need a pulse the calibration forbids: it would be
    # clamped, so the servo would not reach it. Flag it under that channel's stroke code.
    outside = _pulse_outside(leg, inputs) & (reason == 0)[:, None]
    for i, ch in zip(*np.nonzero(outside), strict=True):
        if i not in messages:
            reason[i] = Reason.STROKE_1 + ch
            messages[int(i)] = f"channel {ch + 1} pulse outside its calibrated range"
    reachable = reason == 0
    problem = None
    if not reachable.all():
        i = int(np.argmax(~reachable))
        problem = Problem(
            index=i,
            t_s=float(t_s[i]),
            foot=(float(foot[i, 0]), float(foot[i, 1]), float(foot[i, 2])),
            theta3=float(theta3[i]),
            reason=Reason(int(reason[i])),
            message=messages[i],
        )
    return Trajectory(t_s, inputs, foot, theta3, reachable, problem, name=name)


def from_inputs(leg: Leg, t_s: npt.ArrayLike, inputs: npt.ArrayLike, *, name: str = "") -> Trajectory:
    """A trajectory from sampled inputs (N, 4) rad: foot and θ3 by forward kinematics.

    This also records a live motion: append (t, inputs) while someone drives the leg.
    """
    t = np.asarray(t_s, dtype=float)
    q = np.asarray(inputs, dtype=float)
    st = leg.fk(q)
    return _finish(leg, t, q, st.foot, st.theta3, _reasons_from_inputs(leg, q), name=name)


# ---------------------------------------------------------------------------------- motions
@runtime_checkable
class InputMotion(Protocol):
    """A motion given as inputs: t (s) → inputs (…, 4) rad."""

    @property
    def duration_s(self) -> float: ...

    def inputs_at(self, t_s: Array) -> Array: ...


@runtime_checkable
class FootMotion(Protocol):
    """A motion given as a foot path: t (s) → foot (…, 3) m and θ3 (…,) rad."""

    @property
    def duration_s(self) -> float: ...

    @property
    def seed(self) -> Array:
        """Inputs (4,) the IK's branch tracking starts near."""
        ...

    def foot_at(self, t_s: Array) -> Array: ...

    def theta3_at(self, t_s: Array) -> Array: ...


@dataclasses.dataclass(frozen=True)
class PhasePattern:
    """The paper's sinusoid inputs: `q_i(t) = sign_i · amplitude · sin(2π f t)`.

    Example:
        >>> p = PhasePattern((1, -1, 1, -1), amplitude=math.radians(10), frequency_hz=0.5)
        >>> np.degrees(p.inputs_at(np.array([0.5]))).round(6).tolist()
        [[10.0, -10.0, 10.0, -10.0]]
    """

    signs: tuple[int, int, int, int]
    amplitude: float
    """Peak input angle (rad)."""
    frequency_hz: float

    @property
    def duration_s(self) -> float:
        """One period."""
        return 1.0 / self.frequency_hz

    def inputs_at(self, t_s: Array) -> Array:
        s = self.amplitude * np.sin(2.0 * np.pi * self.frequency_hz * np.asarray(t_s, dtype=float))
        return s[..., None] * np.asarray(self.signs, dtype=float)


def _unit(axis: str) -> Array:
    return np.eye(3)["xyz".index(axis)]


@dataclasses.dataclass(frozen=True)
class Circle:
    """A circle in a coordinate plane: `c + r (cos ωt · e_a + sin ωt · e_b)` for plane "ab"."""

    plane: Literal["xy", "xz", "yz"]
    centre: tuple[float, float, float]
    """(m)"""
    radius: float
    """(m)"""
    period_s: float
    theta3: float = 0.0
    """Leg-plane roll held along the path (rad)."""
    seed: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Inputs the IK's branch tracking starts near (neutral: the usual branch)."""

    @property
    def duration_s(self) -> float:
        """One turn."""
        return self.period_s

    def foot_at(self, t_s: Array) -> Array:
        ph = 2.0 * np.pi * np.asarray(t_s, dtype=float)[..., None] / self.period_s
        a, b = _unit(self.plane[0]), _unit(self.plane[1])
        return np.asarray(self.centre) + self.radius * (np.cos(ph) * a + np.sin(ph) * b)

    def theta3_at(self, t_s: Array) -> Array:
        return np.full(np.shape(t_s), self.theta3)


@dataclasses.dataclass(frozen=True)
class Line:
    """A straight back-and-forth along one axis: `c + h · sin(ωt) · e_axis` (smooth at the ends)."""

    axis: Literal["x", "y", "z"]
    centre: tuple[float, float, float]
    """(m)"""
    half_length: float
    """(m)"""
    period_s: float
    theta3: float = 0.0
    seed: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Inputs the IK's branch tracking starts near (neutral: the usual branch)."""

    @property
    def duration_s(self) -> float:
        """Out, back and return to the centre."""
        return self.period_s

    def foot_at(self, t_s: Array) -> Array:
        s = np.sin(2.0 * np.pi * np.asarray(t_s, dtype=float) / self.period_s)
        return np.asarray(self.centre) + self.half_length * s[..., None] * _unit(self.axis)

    def theta3_at(self, t_s: Array) -> Array:
        return np.full(np.shape(t_s), self.theta3)


# ---------------------------------------------------------------------------------- teach and replay
@dataclasses.dataclass(frozen=True, eq=False)
class Pose:
    """One taught pose: the inputs and, by forward kinematics, the foot and θ3 (SI)."""

    inputs: Array
    foot: Array
    theta3: float

    @classmethod
    def capture(cls, leg: Leg, inputs: npt.ArrayLike) -> Pose:
        """The pose of the leg at `inputs` (4,) rad.

        Example:
            >>> p = Pose.capture(Leg(), np.zeros(4))
            >>> np.round(p.foot * 1e3, 4).tolist(), abs(p.theta3) < 1e-12
            ([17.6777, 0.0, -42.6777], True)
        """
        q = np.array(inputs, dtype=float).reshape(4)
        st = leg.fk(q)
        return cls(inputs=q, foot=np.array(st.foot), theta3=float(st.theta3))


Interpolation = Literal["catmull-rom", "min-jerk"]


@dataclasses.dataclass(frozen=True, eq=False)
class Replay:
    """Taught poses replayed smoothly in foot space (θ3 interpolated alongside).

    - "catmull-rom": a C¹ cubic through every pose, tangents from the neighbours
      (`(p[i+1] − p[i−1]) / (t[i+1] − t[i−1])`), at rest at the first and last pose;
    - "min-jerk": straight segments, each with the minimum-jerk profile
      `10τ³ − 15τ⁴ + 6τ⁵`, at rest at every pose.

    Example:
        >>> leg = Leg()
        >>> poses = [Pose.capture(leg, np.radians(q)) for q in ([0, 0, 0, 0], [10, 10, 10, 10])]
        >>> r = Replay.of(poses, segment_s=2.0)
        >>> traj = sample(leg, r)
        >>> np.degrees(traj.inputs[[0, -1]]).round(9).tolist()
        [[0.0, 0.0, 0.0, 0.0], [10.0, 10.0, 10.0, 10.0]]
    """

    times_s: Array
    """(K,) time of each pose, strictly increasing from 0."""
    feet: Array
    """(K, 3) m."""
    theta3s: Array
    """(K,) rad."""
    seed: Array
    """The first pose's inputs: the replay keeps the branch it was taught on."""
    interpolation: Interpolation = "catmull-rom"

    @classmethod
    def of(
        cls,
        poses: Sequence[Pose],
        *,
        segment_s: float = 1.0,
        times_s: npt.ArrayLike | None = None,
        interpolation: Interpolation = "catmull-rom",
    ) -> Replay:
        """A replay of `poses`, `segment_s` apart unless `times_s` gives each pose's time."""
        if not poses:
            raise ValueError("a replay needs at least one pose")
        if interpolation not in ("catmull-rom", "min-jerk"):
            raise ValueError(f"unknown interpolation {interpolation!r} (catmull-rom or min-jerk)")
        if times_s is None:
            if not segment_s > 0.0:
                raise ValueError(f"segment_s must be > 0, got {segment_s}")
            t = segment_s * np.arange(len(poses), dtype=float)
        else:
            t = np.asarray(times_s, dtype=float) - float(np.asarray(times_s, dtype=float)[0])
            if t.shape != (len(poses),) or (len(t) > 1 and not np.all(np.diff(t) > 0.0)):
                raise ValueError("times_s must give one strictly increasing time per pose")
        return cls(
            times_s=t,
            feet=np.array([p.foot for p in poses], dtype=float),
            theta3s=np.array([p.theta3 for p in poses], dtype=float),
            seed=np.array(poses[0].inputs, dtype=float),
            interpolation=interpolation,
        )

    @classmethod
    def from_trajectory(
        cls, keyframes: Trajectory, *, interpolation: Interpolation = "catmull-rom"
    ) -> Replay:
        """The samples of `keyframes` (e.g. an imported CSV of taught poses) as poses to replay."""
        poses = [
            Pose(inputs=keyframes.inputs[i], foot=keyframes.foot[i], theta3=float(keyframes.theta3[i]))
            for i in range(len(keyframes))
        ]
        return cls.of(poses, times_s=keyframes.t_s, interpolation=interpolation)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def _at(self, t_s: Array) -> Array:
        """(…, 4): foot x, y, z and θ3 at the times `t_s`."""
        knots = np.concatenate([self.feet, self.theta3s[:, None]], axis=1)
        t = np.asarray(t_s, dtype=float)
        k = self.times_s
        if len(k) == 1:
            return np.broadcast_to(knots[0], (*t.shape, 4)).copy()
        tc = np.clip(t, k[0], k[-1])
        i = np.clip(np.searchsorted(k, tc, side="right") - 1, 0, len(k) - 2)
        h = k[i + 1] - k[i]
        tau = ((tc - k[i]) / h)[..., None]
        p0, p1 = knots[i], knots[i + 1]
        if self.interpolation == "min-jerk":
            return p0 + (p1 - p0) * (tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau))
        # Tangents (per second) from the neighbours; zero at both ends so the replay starts
        # and stops at rest.
        m = np.zeros_like(knots)
        m[1:-1] = (knots[2:] - knots[:-2]) / (k[2:] - k[:-2])[:, None]
        m0, m1 = m[i] * h[..., None], m[i + 1] * h[..., None]
        t2, t3 = tau * tau, tau * tau * tau
        return (
            (2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + tau) * m0 + (-2 * t3 + 3 * t2) * p1 + (t3 - t2) * m1
        )

    def foot_at(self, t_s: Array) -> Array:
        return self._at(t_s)[..., :3]

    def theta3_at(self, t_s: Array) -> Array:
        return self._at(t_s)[..., 3]

    def keyframes(self, leg: Leg) -> Trajectory:
        """The taught poses themselves as a trajectory (one sample per pose), e.g. to save as CSV."""
        sol = _track(leg, self.feet, self.theta3s, self.seed)
        return _finish(leg, self.times_s, sol[0], self.feet, self.theta3s, sol[1], name="keyframes")


# ---------------------------------------------------------------------------------- sampling
def _track(leg: Leg, feet: Array, theta3s: Array, seed: Array) -> tuple[Array, npt.NDArray[np.uint8]]:
    """IK along a sampled path, each sample near the previous solution (branch continuity)."""
    n = feet.shape[0]
    inputs = np.empty((n, 4))
    reason = np.empty(n, dtype=np.uint8)
    near = tuple(float(c) for c in seed)
    for i in range(n):
        pt = leg.ik_one(feet[i], float(theta3s[i]), near=near)
        inputs[i] = pt.inputs
        reason[i] = pt.reason
        if all(map(math.isfinite, pt.inputs)):
            near = pt.inputs
    return inputs, reason


def sample_times(duration_s: float, rate_hz: float = DEFAULT_RATE_HZ) -> Array:
    """Times 0, 1/rate, … up to and including `duration_s` (the last step may be shorter).

    Example:
        >>> sample_times(0.1, 50.0).round(6).tolist()
        [0.0, 0.02, 0.04, 0.06, 0.08, 0.1]
    """
    if not (math.isfinite(duration_s) and duration_s >= 0.0):
        raise ValueError(f"duration must be a finite number >= 0 s, got {duration_s}")
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
    n = math.floor(duration_s * rate_hz + 1e-9)
    t = np.arange(n + 1) / rate_hz
    if duration_s - t[-1] > 1e-9:
        t = np.append(t, duration_s)
    return t


def sample(
    leg: Leg,
    motion: InputMotion | FootMotion,
    *,
    duration_s: float | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    name: str = "",
) -> Trajectory:
    """Sample a motion at `rate_hz` over `duration_s` (default: the motion's own duration)."""
    t = sample_times(motion.duration_s if duration_s is None else duration_s, rate_hz)
    if isinstance(motion, FootMotion):
        feet = np.asarray(motion.foot_at(t), dtype=float)
        th3 = np.asarray(motion.theta3_at(t), dtype=float)
        inputs, reason = _track(leg, feet, th3, np.asarray(motion.seed, dtype=float))
        return _finish(leg, t, inputs, feet, th3, reason, name=name)
    return from_inputs(leg, t, motion.inputs_at(t), name=name)


# ---------------------------------------------------------------------------------- registry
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


# ---------------------------------------------------------------------------------- CSV
CSV_COLUMNS = (
    "t_s",
    "input1_deg",
    "input2_deg",
    "input3_deg",
    "input4_deg",
    "pulse1_us",
    "pulse2_us",
    "pulse3_us",
    "pulse4_us",
    "foot_x_mm",
    "foot_y_mm",
    "foot_z_mm",
    "theta3_deg",
)
CSV_HEADER = ",".join(CSV_COLUMNS)
_DECIMALS = (6, 6, 6, 6, 6, 3, 3, 3, 3, 6, 6, 6, 6)
"""Fixed decimals per column: 1 µs-of-time, µdeg, ms-of-µs and nm resolution."""
# How far an imported derived column may stray from what the inputs give: a few units of its
# last printed decimal, so a file from another tool passes but an edited column does not.
_TOLERANCE = (None, None, None, None, None, 0.01, 0.01, 0.01, 0.01, 1e-4, 1e-4, 1e-4, 1e-4)


class CsvError(ValueError):
    """A trajectory CSV that cannot be read; the one-line message names the line and column."""


def _fmt(x: float, decimals: int) -> str:
    # round() first so that −0.0000001 prints as 0.000000, not −0.000000.
    return f"{round(x, decimals) + 0.0:.{decimals}f}"


def _canonical(leg: Leg, t_s: Array, inputs: Array) -> tuple[list[str], list[str], Array]:
    """The printed times and inputs, and the inputs those strings stand for (rad)."""
    t_txt = [_fmt(float(t), _DECIMALS[0]) for t in t_s]
    q_txt = [_fmt(float(d), 6) for d in np.degrees(inputs).ravel()]
    q = np.radians(np.array([float(s) for s in q_txt]).reshape(-1, 4))
    return t_txt, q_txt, q


def to_csv(traj: Trajectory, leg: Leg) -> str:
    """The trajectory as CSV text (header `CSV_HEADER`, `\\n` line ends, fixed decimals).

    Pulses, foot and θ3 are recomputed from the inputs *as printed*, so exporting an imported
    file reproduces it byte for byte.

    Raises:
        ValueError: some inputs are undefined (the trajectory leaves the workspace there).
    """
    if not np.all(np.isfinite(traj.inputs)):
        i = int(np.argmax(~np.all(np.isfinite(traj.inputs), axis=1)))
        where = f" ({traj.first_problem})" if traj.first_problem else ""
        raise ValueError(f"cannot export: sample {i} has undefined inputs{where}")
    t_txt, q_txt, q = _canonical(leg, traj.t_s, traj.inputs)
    st = leg.fk(q)
    derived = np.concatenate([leg.pulses_us(q), st.foot * 1e3, np.degrees(st.theta3)[:, None]], axis=1)
    out = io.StringIO()
    out.write(CSV_HEADER + "\n")
    for i in range(len(traj)):
        fields = [t_txt[i], *q_txt[4 * i : 4 * i + 4]]
        fields += [_fmt(float(x), d) for x, d in zip(derived[i], _DECIMALS[5:], strict=True)]
        out.write(",".join(fields) + "\n")
    return out.getvalue()


def write_csv(path: str | Path, traj: Trajectory, leg: Leg) -> None:
    """Write `to_csv(traj, leg)` to `path`."""
    Path(path).write_text(to_csv(traj, leg), encoding="utf-8", newline="")


def parse_csv(text: str, leg: Leg, *, source: str = "<csv>") -> Trajectory:
    """Read a trajectory from CSV text (the format `to_csv` writes).

    The inputs are the truth; the pulse, foot and θ3 columns must agree with what `leg` makes
    of them (a file written for another leg's calibration is refused rather than replayed).

    Raises:
        CsvError: one line, e.g. "take.csv: line 7, column 3 (input2_deg): 'x' is not a number".
    """
    reader = csv.reader(io.StringIO(text), strict=True)
    rows: list[list[str]] = []
    lines: list[int] = []  # the line each row starts on: a quoted field may span lines
    try:
        for row in reader:
            rows.append(row)
            lines.append(reader.line_num - sum(f.count("\n") for f in row))
    except csv.Error as exc:
        raise CsvError(f"{source}: line {(lines[-1] if lines else 0) + 1}: {exc}") from None

    def fail(line: int, msg: str, col: int | None = None) -> CsvError:
        where = f"line {line}" if col is None else f"line {line}, column {col + 1} ({CSV_COLUMNS[col]})"
        return CsvError(f"{source}: {where}: {msg}")

    if not rows:
        raise fail(1, f"empty file: expected the header {CSV_HEADER}")
    header = rows[0]
    if tuple(header) != CSV_COLUMNS:
        for j, name in enumerate(CSV_COLUMNS):
            got = header[j] if j < len(header) else None
            if got != name:
                shown = "nothing" if got is None else repr(got)
                raise CsvError(f"{source}: line 1, column {j + 1}: expected {name!r}, got {shown}")
        raise CsvError(f"{source}: line 1: {len(header)} columns, expected {len(CSV_COLUMNS)}")
    if len(rows) < 2:
        raise fail(lines[0] + 1, "no samples after the header")
    values = np.empty((len(rows) - 1, len(CSV_COLUMNS)))
    for r, row in enumerate(rows[1:]):
        line = lines[r + 1]
        if not row:
            raise fail(line, "empty line")
        if len(row) != len(CSV_COLUMNS):
            raise fail(line, f"{len(row)} fields, expected {len(CSV_COLUMNS)}")
        for j, field in enumerate(row):
            try:
                x = float(field)
            except ValueError:
                raise fail(line, f"{field!r} is not a number", j) from None
            if not math.isfinite(x):
                raise fail(line, f"{field!r} is not a finite number", j)
            values[r, j] = x
        if r == 0 and values[r, 0] < 0.0:
            raise fail(line, f"time {row[0]} is negative", 0)
        if r > 0 and not values[r, 0] > values[r - 1, 0]:
            raise fail(line, f"time {row[0]} is not after the previous {rows[r][0]}", 0)
    t = values[:, 0]
    q = np.radians(values[:, 1:5])
    st = leg.fk(q)
    expected = np.concatenate([leg.pulses_us(q), st.foot * 1e3, np.degrees(st.theta3)[:, None]], axis=1)
    for j in range(5, len(CSV_COLUMNS)):
        bad = np.abs(values[:, j] - expected[:, j - 5]) > _TOLERANCE[j]
        if bad.any():
            r = int(np.argmax(bad))
            what = "this leg's calibration" if j < 9 else "the forward kinematics"
            raise fail(
                lines[r + 1],
                f"{rows[r + 1][j]} does not match the inputs under {what} "
                f"({expected[r, j - 5]:.{_DECIMALS[j]}f} expected)",
                j,
            )
    return from_inputs(leg, t, q, name=source)


def read_csv(path: str | Path, leg: Leg) -> Trajectory:
    """Read a trajectory CSV file (raises `CsvError` naming the file, line and column)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CsvError(f"{p}: cannot read: {exc}") from None
    return parse_csv(text, leg, source=str(p))
