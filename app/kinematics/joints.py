"""Every joint of the leg's URDF tree, in closed form from the four input angles.

The URDF (see `app.model`) is a tree: each closed loop is cut at one joint, and every other
passive joint is computed here so that a viewer can publish the whole joint vector. All link
frames of the tree coincide with the body frame in the neutral pose (every joint is zero there),
so each value below is the angle between two successive frames:

- `input_i` (body → shaft_i, about +y): the input angle q_i itself.
- `arc_i` (shaft_i → distal_i, about the revolute axis w of that branch): turns the 90° distal
  arc from its neutral end x⁰ onto the output direction d. In the five-bar's own frame, with
  Δ = (q_a − q_b)/2, the end of the distal arc seen from the turned shaft is
  (cos Δ, ∓sin Δ, √3 sin Δ)/n, whence arc_a = −atan2(2 sin Δ, cos Δ) = −arc_b.
- `femur_roll` (distal_1 → femur, about d1) and `crank_roll` (distal_4 → crank, about d2): the
  output link's roll about its own axis that turns the knee axis onto the leg-plane normal
  n ∝ d1 × d2. Measured in the distal arc's basis (w, d × w), n's angle is
  atan2(n·(d × w), n·w), and n = d1 × d2 may stay unnormalised (atan2 does not care). The
  neutral value of both is −120° for any leg (n⁰ = −e_y), so the roll is that angle + 120°.
- `knee` (femur → tibia, about n⁰ at B1): θ4 = ψ − ψ0, ψ the angle between d1 and d2.

Where the leg is straight (ψ = 180°, the paper's singularity, inside the stroke box) the leg
plane is undefined: a path through it turns the femur, crank and the parallelogram over by 180°
about their axes, as the core's θ3 jumps by 180° there. Everywhere else every value is a smooth
function of the inputs, and `knee` is the core's θ4.
- `coupler_pivot` (crank → coupler, about n⁰ at B2): −θ4 (the parallelogram; a `<mimic>` in
  the URDF).

The cuts: SFB-F between distal_2 and the femur on d1, SFB-C between distal_3 and the crank on
d2, the parallelogram between tibia and coupler at C2.

Example:
    >>> from app.kinematics import Leg
    >>> q = joint_positions(Leg(), np.radians([10, -10, 10, -10]))
    >>> round(math.degrees(q["arc_1"]), 4), round(math.degrees(q["knee"]), 4)
    (-19.4254, 2.0042)
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from app.kinematics.leg import Leg

__all__ = ["ACTUATED_JOINT_NAMES", "JOINT_NAMES", "MIMIC_JOINTS", "joint_positions"]

JOINT_NAMES: tuple[str, ...] = (
    "input_1",
    "input_2",
    "input_3",
    "input_4",
    "arc_1",
    "arc_2",
    "arc_3",
    "arc_4",
    "femur_roll",
    "crank_roll",
    "knee",
    "coupler_pivot",
)
"""Every non-fixed joint of the generated URDF, in the URDF's order."""

MIMIC_JOINTS: dict[str, tuple[str, float]] = {"coupler_pivot": ("knee", -1.0)}
"""Joints the URDF writes as `<mimic>`: name → (mimicked joint, multiplier)."""

ACTUATED_JOINT_NAMES: tuple[str, ...] = tuple(n for n in JOINT_NAMES if n not in MIMIC_JOINTS)
"""The joints a URDF loader treats as actuated (yourdfpy's `actuated_joint_names`), in order."""

_K = math.sqrt(3.0) / 2.0
_SQRT3 = math.sqrt(3.0)
# Rolls are measured from their common neutral angle atan2(−√3/2, −1/2) = −120°:
# γ = atan2(S, C) − (−120°) = atan2(S·cos120° + C·sin120°, C·cos120° − S·sin120°).
_COS_120, _SIN_120 = -0.5, _K

_LEG_SINGULAR_SIN = 1e-9
"""|d1 × d2| below this: the leg is straight or folded and its plane undefined (as in `Leg`)."""

_SCALAR = SimpleNamespace(
    sin=math.sin, cos=math.cos, sqrt=math.sqrt, atan2=math.atan2, where=lambda c, a, b: a if c else b
)
_ARRAY = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt=np.sqrt, atan2=np.arctan2, where=np.where)


def joint_positions(leg: Leg, inputs: npt.ArrayLike) -> dict[str, Any]:
    """Every non-fixed URDF joint's value (rad) for input angles (4,) or (…, 4) rad.

    One pose gives plain floats (cheap enough for every drag event); a batch gives arrays of
    the batch shape.

    Example:
        >>> from app.kinematics import Leg
        >>> q = joint_positions(Leg(), np.zeros(4))
        >>> list(q) == list(JOINT_NAMES), max(abs(v) for v in q.values())
        (True, 0.0)
    """
    arr = np.asarray(inputs, dtype=float)
    if arr.shape == (4,):
        return _joint_values(*arr.tolist(), leg.phi0, leg.psi0, _SCALAR)
    if arr.shape[-1:] != (4,):
        raise ValueError(f"inputs must have shape (4,) or (..., 4), got {arr.shape}")
    # A copy, so that the returned input arrays do not alias the caller's.
    return _joint_values(*np.array(np.moveaxis(arr, -1, 0)), leg.phi0, leg.psi0, _ARRAY)


def _joint_values(q1: Any, q2: Any, q3: Any, q4: Any, phi0: float, psi0: float, m: Any) -> dict[str, Any]:
    """The closed form, written once for floats (`math`) and arrays (`numpy`) alike."""
    # Frame rows of the two five-bars: x_s = (c, 0, s), y_s = (s, 0, −c), z_s = e_y.
    c0, s0 = math.cos(phi0), math.sin(phi0)
    c1, s1 = math.cos(phi0 + psi0), math.sin(phi0 + psi0)

    def output(qa: Any, qb: Any, c: float, s: float) -> tuple[Any, tuple[Any, Any, Any], tuple]:
        # d ∝ (cos σ, sin σ, √3 sin Δ) and w_a = (−k sin q_a, k cos q_a, ½) in the SFB frame.
        sigma, sin_delta, cos_delta = 0.5 * (qa + qb), m.sin(0.5 * (qa - qb)), m.cos(0.5 * (qa - qb))
        z = _SQRT3 * sin_delta
        inv = 1.0 / m.sqrt(1.0 + z * z)
        x, y, z = m.cos(sigma) * inv, m.sin(sigma) * inv, z * inv
        wx, wy = -_K * m.sin(qa), _K * m.cos(qa)
        d = (x * c + y * s, z, x * s - y * c)
        w = (wx * c + wy * s, 0.5, wx * s - wy * c)
        arc_a = -m.atan2(2.0 * sin_delta, cos_delta)
        return arc_a, d, w

    arc_1, d1, w1 = output(q1, q2, c0, s0)
    arc_4, d2, w4 = output(q4, q3, c1, s1)
    # N = d1 × d2, the (unnormalised) leg-plane normal, as the kinematic core's θ3 takes it.
    nx = d1[1] * d2[2] - d1[2] * d2[1]
    ny = d1[2] * d2[0] - d1[0] * d2[2]
    nz = d1[0] * d2[1] - d1[1] * d2[0]
    norm = m.sqrt(nx * nx + ny * ny + nz * nz)
    knee = m.atan2(norm, d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]) - psi0
    # Exactly straight (or folded), the plane is undefined: take the one through d1 and e_y
    # (θ3 = 0) rather than rounding noise.
    flat = norm < _LEG_SINGULAR_SIN
    nx = m.where(flat, d1[1] * d1[0], nx)
    ny = m.where(flat, d1[1] * d1[1] - 1.0, ny)
    nz = m.where(flat, d1[1] * d1[2], nz)

    def roll(s: Any, c: Any) -> Any:
        return m.atan2(s * _COS_120 + c * _SIN_120, c * _COS_120 - s * _SIN_120)

    def along_w_and_across(d: tuple, w: tuple) -> tuple[Any, Any]:
        # N·(d × w) and N·w: N's coordinates in the distal arc's basis (w, d × w).
        ux = d[1] * w[2] - d[2] * w[1]
        uy = d[2] * w[0] - d[0] * w[2]
        uz = d[0] * w[1] - d[1] * w[0]
        return nx * ux + ny * uy + nz * uz, nx * w[0] + ny * w[1] + nz * w[2]

    femur_roll = roll(*along_w_and_across(d1, w1))
    crank_roll = roll(*along_w_and_across(d2, w4))
    return {
        "input_1": q1,
        "input_2": q2,
        "input_3": q3,
        "input_4": q4,
        "arc_1": arc_1,
        "arc_2": -arc_1,
        "arc_3": -arc_4,
        "arc_4": arc_4,
        "femur_roll": femur_roll,
        "crank_roll": crank_roll,
        "knee": knee,
        "coupler_pivot": -knee,
    }
