"""One spherical five-bar (SFB): two coaxial inputs set the direction of one output link.

Coordinates are those of the SFB's own frame: x is the neutral output direction, z the common
input axis, y = z × x. Branch a turns by `q_a` and carries the revolute axis
`w_a = Rot(z, q_a)·(0, √3/2, 1/2)`, branch b by `q_b` with `w_b = Rot(z, q_b)·(0, −√3/2, 1/2)`
(60° proximal and 90° distal arcs). The output direction is `d = normalize(w_a × w_b)`.

Written out, `d ∝ (½ cos σ, ½ sin σ, (√3/2) sin Δ)` with `σ = (q_a + q_b)/2`, `Δ = (q_a − q_b)/2`:
the output azimuth is the mean input, and `tan(el) = √3 sin Δ`. Every function here uses that
closed form; `axes` gives the revolute axes themselves for drawing and checks.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "SINGULAR_ELEVATION",
    "SQRT3",
    "axes",
    "direction",
    "direction_derivatives",
    "elevation",
    "inputs",
    "inputs_of",
]

SQRT3 = float(np.sqrt(3.0))
SINGULAR_ELEVATION = float(np.pi / 3.0)
"""At |el| = 60° the two revolute axes coincide: the SFB is singular."""

Array = npt.NDArray[np.float64]


def axes(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> tuple[Array, Array]:
    """The revolute axes `w_a`, `w_b` (…, 3) carried by the two proximal arcs.

    Example:
        >>> w_a, w_b = axes(0.0, 0.0)
        >>> np.round(np.cross(w_a, w_b), 4).tolist()
        [0.866, 0.0, 0.0]
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    k, h = SQRT3 / 2.0, 0.5
    w_a = np.stack([-k * np.sin(q_a), k * np.cos(q_a), np.full_like(q_a, h)], axis=-1)
    w_b = np.stack([k * np.sin(q_b), -k * np.cos(q_b), np.full_like(q_b, h)], axis=-1)
    return w_a, w_b


def direction(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> Array:
    """Forward kinematics: the unit output direction (…, 3) for inputs `q_a`, `q_b` (rad).

    Example:
        >>> np.round(direction(0.2, 0.2), 6).tolist()  # in phase: pure azimuth
        [0.980067, 0.198669, 0.0]
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    sigma = 0.5 * (q_a + q_b)
    s_delta = np.sin(0.5 * (q_a - q_b))
    # (½ cos σ, ½ sin σ, (√3/2) sin Δ) scaled by 2: (cos σ, sin σ, √3 sin Δ).
    z = SQRT3 * s_delta
    norm = np.sqrt(1.0 + z * z)
    return np.stack([np.cos(sigma) / norm, np.sin(sigma) / norm, z / norm], axis=-1)


def elevation(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> Array:
    """The output elevation `el = atan(√3 sin((q_a − q_b)/2))` (rad).

    Example:
        >>> round(float(np.degrees(elevation(np.radians(10), np.radians(-10)))), 4)
        16.7396
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    return np.arctan(SQRT3 * np.sin(0.5 * (q_a - q_b)))


def inputs(azimuth: npt.ArrayLike, sin_el: npt.ArrayLike) -> tuple[Array, Array, Array]:
    """Inverse kinematics from the output's azimuth and the sine of its elevation.

    KINEMATICS.md writes it as `t = asin(−(2/√3) sin el)`, `δ = atan(tan t / 2)`,
    `q_a = az − δ`, `q_b = az + δ`; that δ equals `−asin(tan(el)/√3)`, which is what is
    computed here (one square root and one arcsine).

    Returns:
        `(q_a, q_b, ok)`; `ok` is False where |el| ≥ 60° (singular), and the inputs there are NaN.

    Example:
        >>> q_a, q_b, ok = inputs(0.0, np.sin(np.radians(16.7396)))
        >>> np.round(np.degrees([q_a, q_b]), 3).tolist(), bool(ok)
        ([10.0, -10.0], True)
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        return inputs_of(np.asarray(azimuth, dtype=float), np.asarray(sin_el, dtype=float))


def inputs_of(azimuth: Array, s: Array) -> tuple[Array, Array, Array]:
    """`inputs` of float arrays, for a caller that has already silenced numpy's invalid and
    divide warnings (the leg's IK): the same values, without the conversions and the context."""
    # |tan(el)/√3| ≥ 1 exactly when |el| ≥ 60°: arcsin then gives NaN by itself.
    arg = s / (SQRT3 * np.sqrt(1.0 - s * s))
    ok = np.abs(arg) < 1.0
    half = np.arcsin(np.where(ok, arg, np.nan))
    return azimuth + half, azimuth - half, ok


def direction_derivatives(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> tuple[Array, Array]:
    """Exact partial derivatives ∂d/∂q_a and ∂d/∂q_b (…, 3) of `direction`.

    Example:
        >>> da, db = direction_derivatives(0.0, 0.0)
        >>> np.round(da + 0.0, 4).tolist(), np.round(db + 0.0, 4).tolist()
        ([0.0, 0.5, 0.866], [0.0, 0.5, -0.866])
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    sigma = 0.5 * (q_a + q_b)
    delta = 0.5 * (q_a - q_b)
    cs, ss = np.cos(sigma), np.sin(sigma)
    z = SQRT3 * np.sin(delta)
    dz = SQRT3 * np.cos(delta)
    n2 = 1.0 + z * z
    n = np.sqrt(n2)
    # d = (cos σ, sin σ, z)/n with n = √(1 + z²); z depends on Δ only.
    # (Filled in place where `np.stack` would build them: the same values, less per-call cost.)
    d_sigma = np.empty((*z.shape, 3))
    d_sigma[..., 0], d_sigma[..., 1], d_sigma[..., 2] = -ss / n, cs / n, 0.0
    dn = z * dz / n  # ∂n/∂Δ
    d_delta = np.empty((*z.shape, 3))
    d_delta[..., 0], d_delta[..., 1], d_delta[..., 2] = -cs * dn / n2, -ss * dn / n2, (dz * n - z * dn) / n2
    return 0.5 * (d_sigma + d_delta), 0.5 * (d_sigma - d_delta)
