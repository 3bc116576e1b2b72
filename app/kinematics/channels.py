"""What each servo channel turns, and what that does to the foot (pure numpy, SI units).

The channel map (KINEMATICS.md): channels 1 and 2 are branches a and b of SFB-F, the five-bar
that steers the femur A1B1; channels 3 and 4 are branches b and a of SFB-C, the five-bar that
steers the crank A1B2 (and through the parallelogram the tibia). What one channel alone does
to the foot is its column of the foot Jacobian at the pose.

Example:
    >>> from app.kinematics import Leg
    >>> role = channel_roles(Leg())[0]
    >>> role.sfb, role.branch, role.link
    ('SFB-F', 'a', 'femur')
    >>> describe_motion(foot_motion(Leg(), np.zeros(4), 1))
    'back 0.15, left 0.38, down 0.15 mm per +1°'
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt

from app.kinematics.leg import Leg

__all__ = ["ChannelRole", "channel_roles", "channel_tag", "describe_motion", "foot_motion"]


@dataclasses.dataclass(frozen=True)
class ChannelRole:
    """One channel's place in the mechanism."""

    channel: int
    sfb: str
    """`SFB-F` (the femur's five-bar) or `SFB-C` (the crank's)."""
    branch: str
    """The five-bar's branch the channel's input shaft drives: `a` or `b`."""
    link: str
    """The link whose direction that five-bar sets: `femur` or `crank`."""


_MAP = (
    (1, "SFB-F", "a", "femur"),
    (2, "SFB-F", "b", "femur"),
    (3, "SFB-C", "b", "crank"),
    (4, "SFB-C", "a", "crank"),
)
"""KINEMATICS.md's channel map: channel → five-bar, branch, the link it steers."""


def channel_roles(leg: Leg) -> tuple[ChannelRole, ...]:
    """The four channels' roles (the map is the mechanism's, the same for every leg file)."""
    del leg  # every leg of this mechanism has the same map; the argument keeps call sites honest
    return tuple(ChannelRole(ch, sfb, branch, link) for ch, sfb, branch, link in _MAP)


def channel_tag(leg: Leg, channel: int) -> str:
    """A channel's hint in a few words, for its label in the scene (the label sits on its input
    shaft, on a leader from it): the five-bar and the branch that shaft drives (SFB-F steers the
    femur, SFB-C the crank).

    Example:
        >>> [channel_tag(Leg(), ch) for ch in (1, 3)]
        ['ch1 · SFB-F a', 'ch3 · SFB-C b']
    """
    role = channel_roles(leg)[channel - 1]
    return f"ch{channel} · {role.sfb} {role.branch}"


def foot_motion(leg: Leg, inputs: npt.ArrayLike, channel: int) -> npt.NDArray[np.float64]:
    """The foot's velocity (3,) in m/rad when `channel` (1..4) alone turns, at `inputs` (rad)."""
    if channel not in (1, 2, 3, 4):
        raise ValueError(f"channel must be 1..4, got {channel}")
    return np.asarray(leg.jacobian(np.asarray(inputs, dtype=float))[:, channel - 1], dtype=float)


_AXES = (("forward", "back"), ("left", "right"), ("up", "down"))


def describe_motion(velocity_m_per_rad: npt.ArrayLike, *, floor: float = 0.1) -> str:
    """The foot's motion for +1° of a channel in words, body frame (x forward, y left, z up):
    the components of at least `floor` of the largest, in mm.

    Example:
        >>> describe_motion([0.0, 0.0, -0.01])
        'down 0.17 mm per +1°'
    """
    v = np.asarray(velocity_m_per_rad, dtype=float).reshape(3) * 1e3 * math.pi / 180.0  # mm/°
    biggest = float(np.max(np.abs(v)))
    if biggest < 1e-6:
        return "the foot does not move (singular pose)"
    parts = [
        f"{_AXES[i][0 if v[i] > 0 else 1]} {abs(v[i]):.2f}" for i in range(3) if abs(v[i]) >= floor * biggest
    ]
    return ", ".join(parts) + " mm per +1°"
