"""Motions a demo samples: input motions (`PhasePattern`) and foot motions (`Circle`, `Line`).

An input motion gives the four inputs directly; a foot motion gives a foot point and θ3, and the
inputs follow by inverse kinematics (see `app.demos.sampling.sample`).
"""

from __future__ import annotations

import dataclasses
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from app.demos.trajectory import Array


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
        >>> import math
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


class _PeriodicPath:
    """What `Circle` and `Line` share: one period long, θ3 held along the path."""

    period_s: float
    theta3: float

    @property
    def duration_s(self) -> float:
        """One period (`period_s`)."""
        return self.period_s

    def theta3_at(self, t_s: Array) -> Array:
        return np.full(np.shape(t_s), self.theta3)


@dataclasses.dataclass(frozen=True)
class Circle(_PeriodicPath):
    """A circle in a coordinate plane: `c + r (cos ωt · e_a + sin ωt · e_b)` for plane "ab"."""

    plane: Literal["xy", "xz", "yz"]
    centre: tuple[float, float, float]
    """(m)"""
    radius: float
    """(m)"""
    period_s: float
    """One turn (s)."""
    theta3: float = 0.0
    """Leg-plane roll held along the path (rad)."""
    seed: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Inputs the IK's branch tracking starts near (neutral: the usual branch)."""

    def foot_at(self, t_s: Array) -> Array:
        ph = 2.0 * np.pi * np.asarray(t_s, dtype=float)[..., None] / self.period_s
        a, b = _unit(self.plane[0]), _unit(self.plane[1])
        return np.asarray(self.centre) + self.radius * (np.cos(ph) * a + np.sin(ph) * b)


@dataclasses.dataclass(frozen=True)
class Line(_PeriodicPath):
    """A straight back-and-forth along one axis: `c + h · sin(ωt) · e_axis` (smooth at the ends)."""

    axis: Literal["x", "y", "z"]
    centre: tuple[float, float, float]
    """(m)"""
    half_length: float
    """(m)"""
    period_s: float
    """Out, back and return to the centre (s)."""
    theta3: float = 0.0
    seed: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Inputs the IK's branch tracking starts near (neutral: the usual branch)."""

    def foot_at(self, t_s: Array) -> Array:
        s = np.sin(2.0 * np.pi * np.asarray(t_s, dtype=float) / self.period_s)
        return np.asarray(self.centre) + self.half_length * s[..., None] * _unit(self.axis)
