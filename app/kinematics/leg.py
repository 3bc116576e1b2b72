"""The four-input parallel leg: forward and inverse kinematics, Jacobian, force and margins.

Two nested spherical five-bars centred at the hip A1 set the femur direction `d1` (SFB-F,
channels 1, 2) and the crank direction `d2` (SFB-C, channels 4, 3); a spatial parallelogram
puts the foot at `p = L1·d1 − L2·d2`. The virtual serial chain

    R = Rot(e_y, θ1)·Rot(a2, θ2)·Rot(d1⁰, θ3),   d1 = R·d1⁰,   d2 = R·Rot(e_y, −(θ4 + ψ0))·d1⁰

names the four DoF: hip pitch θ1, abduction θ2, leg-plane roll θ3 (redundant), knee θ4.
Everything here is SI (metres, radians) and vectorised over any leading batch shape. The
rotations are written out in the orthonormal basis (d1⁰, e_y, a2) rather than as matrix
products: it is the same mathematics at a fraction of numpy's per-call cost.

Example:
    >>> leg = Leg()
    >>> st = leg.fk(np.radians([10, -10, 10, -10]))
    >>> np.round(st.foot * 1e3, 4).tolist(), np.round(np.degrees(st.virtual), 4).tolist()
    ([16.9286, 14.4011, -40.8692], [0.0, 16.7396, 6.8034, 2.0042])
    >>> sol = leg.ik(np.array([10.0, 5.0, -40.0]) * 1e-3, 0.0)
    >>> np.round(np.degrees(sol.inputs), 4).tolist(), bool(sol.reachable)
    ([1.6999, -8.0023, 21.5529, 17.9032], True)
"""

from __future__ import annotations

import dataclasses
import enum
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from app.kinematics import joints, sfb
from app.legfile import LegFile, load_leg

__all__ = ["IKPoint", "IKSolution", "Leg", "LegState", "Margins", "Reason", "straight_margin"]

Array = npt.NDArray[np.float64]
_TAU = 2.0 * np.pi
_LEG_SINGULAR_SIN = 1e-9
"""sin ψ below this counts as femur ∥ crank: the leg plane, and θ3, are undefined."""
_STROKE_TOL = 1e-9
"""Slack (rad) on the stroke test, so that a pose exactly at its limit survives the round trip."""
_CHUNK = 16384
"""Batch size per pass of the vectorised formulas; its temporaries stay in the CPU cache."""
DEFAULT_FORCE_N = 0.5
"""Downward foot force the neutral pose gives when the leg file sets no torque (the paper's peak)."""


class Reason(enum.IntEnum):
    """Why a target is (not) reachable; `reason` arrays hold these codes."""

    OK = 0
    NOT_FINITE = 1
    OUT_OF_REACH = 2
    NOT_AT_THIS_THETA3 = 3
    LEG_SINGULAR = 4
    SFB_F_SINGULAR = 5
    SFB_C_SINGULAR = 6
    STROKE_1 = 7
    STROKE_2 = 8
    STROKE_3 = 9
    STROKE_4 = 10

    @property
    def message(self) -> str:
        """A short human-readable sentence."""
        if self >= Reason.STROKE_1:
            return f"channel {self - Reason.STROKE_1 + 1} beyond its stroke or pulse limit"
        return _MESSAGES[self]


# Plain words first; the mathematics behind each is in docs/concepts.md ("Why a pose is refused").
_MESSAGES = {
    Reason.OK: "reachable",
    Reason.NOT_FINITE: "target is not a finite number",
    Reason.OUT_OF_REACH: "out of reach: too far from the hip or too close to it",
    Reason.NOT_AT_THIS_THETA3: "out of reach at this theta3: too far to the side (another theta3 may do)",
    Reason.LEG_SINGULAR: "the leg is straight: femur and crank in line, so theta3 is undefined",
    Reason.SFB_F_SINGULAR: "the femur five-bar is at its limit (elevation 60 deg or more)",
    Reason.SFB_C_SINGULAR: "the crank five-bar is at its limit (elevation 60 deg or more)",
}


def _messages(codes: npt.NDArray[np.uint8]) -> str | list:
    if codes.ndim == 0:
        return Reason(int(codes)).message
    return [_messages(c) for c in codes]


@dataclasses.dataclass(frozen=True)
class LegState:
    """Result of forward kinematics (metres, radians; batch shape `…`)."""

    foot: Array
    """(…, 3) foot point C1 in the body frame."""
    theta3: Array
    """(…,) roll of the leg plane about the femur."""
    virtual: Array
    """(…, 4) the virtual chain θ1 (hip pitch), θ2 (abduction), θ3 (roll), θ4 (knee)."""
    d1: Array
    """(…, 3) unit femur direction A1→B1."""
    d2: Array
    """(…, 3) unit crank direction A1→B2."""


@dataclasses.dataclass(frozen=True)
class IKSolution:
    """Result of inverse kinematics (batch shape `…`)."""

    inputs: Array
    """(…, 4) input-shaft angles, channels 1..4 (rad); NaN where a step is undefined."""
    reason: npt.NDArray[np.uint8]
    """(…,) a `Reason` code per target."""
    virtual: Array
    """(…, 4) θ1..θ4 (rad)."""

    @property
    def reachable(self) -> npt.NDArray[np.bool_]:
        """(…,) every step defined, both five-bars regular and every input within its stroke."""
        return self.reason == Reason.OK

    def messages(self) -> str | list:
        """The reason(s) as text: a str for one target, nested lists for a batch."""
        return _messages(self.reason)


class IKPoint(NamedTuple):
    """Inverse kinematics of one target (`Leg.ik_one`): plain floats, no arrays.

    A NamedTuple rather than a frozen dataclass: it is as immutable and builds several times
    faster, which matters on the GUI's per-drag-event path.
    """

    inputs: tuple[float, float, float, float]
    reachable: bool
    reason: Reason
    virtual: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class Margins:
    """Distances to the limits (rad); negative means violated."""

    stroke: Array
    """(…, 4) distance of each input to the nearer end of its usable range (`Leg.input_min`..`input_max`)."""
    sfb: Array
    """(…, 2) 60° minus |elevation| for SFB-F and SFB-C."""
    leg: Array
    """(…,) angle between femur and crank to the nearer of 0 and 180° (the paper's singularity)."""


class Leg:
    """One leg, built from a leg file (the built-in default when none is given).

    Attributes are SI: `femur`, `tibia`, `crank` (m), `phi0`, `psi0` (rad), `stroke` (4,) rad,
    `torque` (4,) N·m; `frame_f`, `frame_c` hold each five-bar's frame as rows (x_s, y_s, z_s).
    `input_min`, `input_max` (4,) rad are each channel's usable input range: the stroke limit
    intersected with the angles whose pulse lies in [min_pulse_us, max_pulse_us]. Every
    reachability verdict (`ik`, `ik_one`, `pose_reason`, `margins`) uses them, so a reachable
    pose never needs its pulse clamped.
    """

    def __init__(self, spec: LegFile | None = None) -> None:
        self.spec = load_leg() if spec is None else spec
        g = self.spec.geometry
        self.femur = g.femur_mm * 1e-3
        self.tibia = g.tibia_mm * 1e-3
        self.crank = g.crank_mm * 1e-3
        self.phi0 = math.radians(g.femur_neutral_deg)
        self.psi0 = math.radians(g.knee_neutral_deg)
        self.stroke = np.radians(self.spec.limits.strokes_deg())
        self._c0, self._s0 = math.cos(self.phi0), math.sin(self.phi0)
        self._cp0, self._sp0 = math.cos(self.psi0), math.sin(self.psi0)
        # d2⁰ = Rot(e_y, −ψ0)·d1⁰ lies at the xz-angle φ0 + ψ0.
        self._c1, self._s1 = math.cos(self.phi0 + self.psi0), math.sin(self.phi0 + self.psi0)
        self.frame_f = np.array([[self._c0, 0.0, self._s0], [self._s0, 0.0, -self._c0], [0.0, 1.0, 0.0]])
        self.frame_c = np.array([[self._c1, 0.0, self._s1], [self._s1, 0.0, -self._c1], [0.0, 1.0, 0.0]])
        cal = self.spec.channel.all()
        self._pulse_gain = np.array(
            [c.direction * c.us_per_servo_deg * c.gear_ratio * 180.0 / math.pi for c in cal]
        )
        self._pulse_centre = np.array([c.centre_pulse_us + c.trim_us for c in cal])
        self.pulse_min_us = np.array([c.min_pulse_us for c in cal])
        self.pulse_max_us = np.array([c.max_pulse_us for c in cal])
        torques = self.spec.limits.torques_nm()
        if torques is None:
            # Scale so that the neutral pose pushes DEFAULT_FORCE_N straight down.
            jt = self.jacobian(np.zeros(4)).T @ np.array([0.0, 0.0, -1.0])
            self.torque = np.full(4, DEFAULT_FORCE_N * float(np.max(np.abs(jt))))
        else:
            self.torque = np.array(torques, dtype=float)
        lo_p, hi_p = self._pulse_inputs()
        self.input_min = np.maximum(-self.stroke, lo_p)
        self.input_max = np.minimum(self.stroke, hi_p)
        # The stroke side gets the round-trip slack; the pulse side none, so that a pose the
        # test admits never asks for a pulse past [min_pulse_us, max_pulse_us].
        self._lo_t = np.maximum(-self.stroke - _STROKE_TOL, lo_p)
        self._hi_t = np.minimum(self.stroke + _STROKE_TOL, hi_p)
        self._limits_t = tuple(zip(self._lo_t.tolist(), self._hi_t.tolist(), strict=True))

    @classmethod
    def from_file(cls, path: str | Path) -> Leg:
        """A leg from a leg file (raises `LegFileError` with one clear line)."""
        return cls(load_leg(path))

    @property
    def d1_neutral(self) -> Array:
        """d1⁰, the femur direction at zero inputs."""
        return self.frame_f[0].copy()

    @property
    def d2_neutral(self) -> Array:
        """d2⁰, the crank direction at zero inputs."""
        return self.frame_c[0].copy()

    # ------------------------------------------------------------------ forward kinematics
    def fk(self, inputs: npt.ArrayLike) -> LegState:
        """Forward kinematics of input angles (…, 4) rad.

        Example:
            >>> st = Leg().fk(np.zeros(4))
            >>> np.round(st.foot * 1e3, 4).tolist(), abs(float(st.theta3))
            ([17.6777, 0.0, -42.6777], 0.0)
        """
        q = np.asarray(inputs, dtype=float)
        if q.shape[-1:] != (4,):
            raise ValueError(f"inputs must have shape (..., 4), got {q.shape}")
        q1, q2, q3, q4 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        # SFB-F: azimuth σ = θ1, elevation atan(z) = θ2 (in its own frame).
        sig_f = 0.5 * (q1 + q2)
        z_f = sfb.SQRT3 * np.sin(0.5 * (q1 - q2))
        n_f = np.sqrt(1.0 + z_f * z_f)
        sig_c = 0.5 * (q4 + q3)
        z_c = sfb.SQRT3 * np.sin(0.5 * (q4 - q3))
        n_c = np.sqrt(1.0 + z_c * z_c)
        d1 = self._to_world(np.cos(sig_f) / n_f, np.sin(sig_f) / n_f, z_f / n_f, self._c0, self._s0)
        d2 = self._to_world(np.cos(sig_c) / n_c, np.sin(sig_c) / n_c, z_c / n_c, self._c1, self._s1)
        foot = self.femur * d1 - self.tibia * d2
        # Undo Rot(e_y, θ1)·Rot(a2, θ2) on d2: the rest is Rot(d1⁰, θ3)·Rot(e_y, −ψ)·d1⁰.
        lam = sig_c - self.psi0 - sig_f
        ce, se = 1.0 / n_c, z_c / n_c
        x, y, z = np.cos(lam) * ce, np.sin(lam) * ce, se
        c2, s2 = 1.0 / n_f, z_f / n_f
        alpha = x * c2 + z * s2  # along d1⁰
        beta = -x * s2 + z * c2  # along e_y
        gamma = -y  # along a2
        psi = np.arctan2(np.hypot(beta, gamma), alpha)
        theta3 = np.arctan2(-beta, gamma)
        virtual = np.stack([sig_f, np.arctan(z_f), theta3, psi - self.psi0], axis=-1)
        return LegState(foot=foot, theta3=theta3, virtual=virtual, d1=d1, d2=d2)

    @staticmethod
    def _to_world(x: Array, y: Array, z: Array, c: float, s: float) -> Array:
        # SFB frame rows: x_s = (c, 0, s), y_s = e_y × x_s = (s, 0, −c), z_s = e_y.
        return np.stack([x * c + y * s, z, x * s - y * c], axis=-1)

    # ------------------------------------------------------------------ inverse kinematics
    def ik(
        self,
        foot: npt.ArrayLike,
        theta3: npt.ArrayLike = 0.0,
        *,
        near: npt.ArrayLike | None = None,
    ) -> IKSolution:
        """Closed-form inverse kinematics: foot (…, 3) m and θ3 (…,) rad → inputs (…, 4) rad.

        Args:
            foot: target foot points in the body frame.
            theta3: leg-plane roll; broadcasts against the foot's batch shape.
            near: previous inputs (…, 4). Of the two abduction branches, the one nearest
                these inputs is returned, so a dragged target never flips branch. Without it
                the branch with the smaller |θ2| (≤ 90°) is taken.
        """
        p = np.asarray(foot, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f"foot must have shape (..., 3), got {p.shape}")
        th3 = np.asarray(theta3, dtype=float)
        near_q = None if near is None else np.asarray(near, dtype=float)
        # (`np.broadcast` of one coordinate each: the shape without `np.broadcast_shapes`'s cost.)
        if near_q is None:
            shape = np.broadcast(p[..., 0], th3).shape
        else:
            shape = np.broadcast(p[..., 0], th3, near_q[..., 0]).shape
        n = math.prod(shape)
        if n <= _CHUNK:
            return self._ik_near(p, th3, near_q)
        # Long batches go through in cache-sized chunks: numpy then reuses its temporaries
        # instead of faulting in fresh pages for each of the ~80 intermediate arrays.
        flat_p = np.broadcast_to(p, (*shape, 3)).reshape(n, 3)
        flat_t = np.broadcast_to(th3, shape).reshape(n)
        flat_n = None if near_q is None else np.broadcast_to(near_q, (*shape, 4)).reshape(n, 4)
        inputs = np.empty((n, 4))
        virtual = np.empty((n, 4))
        reason = np.empty(n, dtype=np.uint8)
        for lo in range(0, n, _CHUNK):
            hi = min(lo + _CHUNK, n)
            part = self._ik_near(flat_p[lo:hi], flat_t[lo:hi], None if flat_n is None else flat_n[lo:hi])
            inputs[lo:hi], virtual[lo:hi], reason[lo:hi] = part.inputs, part.virtual, part.reason
        return IKSolution(
            inputs=inputs.reshape(*shape, 4),
            reason=reason.reshape(shape),
            virtual=virtual.reshape(*shape, 4),
        )

    def _ik_near(self, p: Array, th3: Array, near_q: Array | None) -> IKSolution:
        if near_q is None:
            return self._ik(p, th3, branch=None)
        a = self._ik(p, th3, branch=1.0)
        b = self._ik(p, th3, branch=-1.0)
        # NaN distances (undefined steps) must lose against any defined branch.
        da = np.nan_to_num(np.max(np.abs(a.inputs - near_q), axis=-1), nan=np.inf)
        db = np.nan_to_num(np.max(np.abs(b.inputs - near_q), axis=-1), nan=np.inf)
        take_b = (db < da) & (b.reachable | ~a.reachable)
        pick = lambda x, y, extra=0: np.where(take_b[(...,) + (None,) * extra], y, x)  # noqa: E731
        return IKSolution(
            inputs=pick(a.inputs, b.inputs, 1),
            reason=pick(a.reason, b.reason).astype(np.uint8),
            virtual=pick(a.virtual, b.virtual, 1),
        )

    def _ik(self, p: Array, th3: Array, *, branch: float | None) -> IKSolution:
        L1, L2 = self.femur, self.tibia
        px, py, pz = p[..., 0], p[..., 1], p[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            # 1. knee angle ψ from the law of cosines.
            cpsi = (L1 * L1 + L2 * L2 - (px * px + py * py + pz * pz)) / (2.0 * L1 * L2)
            reach = np.abs(cpsi) <= 1.0
            spsi = np.sqrt(1.0 - cpsi * cpsi)
            # 2. q3 = Rot(d1⁰, θ3)·(L1·d1⁰ − L2·Rot(e_y, −ψ)·d1⁰) in the basis (d1⁰, e_y, a2).
            c3, s3 = np.cos(th3), np.sin(th3)
            u = L1 - L2 * cpsi
            v = L2 * spsi * s3
            w = -L2 * spsi * c3
            # 3. θ2 = asin(p_y/ρ) − atan2(v, u), kept as its cosine and sine.
            rho = np.sqrt(u * u + v * v)
            sa = py / rho
            lateral = np.abs(sa) <= 1.0
            ca = np.sqrt(1.0 - sa * sa)
            cb, sb = u / rho, v / rho
            # Without a branch: the one with the larger cos θ2.
            ca = np.where(cb < 0.0, -ca, ca) if branch is None else branch * ca
            s2 = sa * cb - ca * sb
            c2 = ca * cb + sa * sb
            # 4. m = Rot(a2, θ2)·q3; θ1 turns m about e_y onto p.
            mu = u * c2 - v * s2
            mx = mu * self._c0 - w * self._s0
            mz = mu * self._s0 + w * self._c0
            theta1 = np.arctan2(px * mz - pz * mx, px * mx + pz * mz)
            # 5. Each five-bar's IK. d1 = Rot(e_y, θ1)·(c2·d1⁰ + s2·e_y).
            # c2 < 0: d1 points back past the input axis, its azimuth is θ1 + π.
            az_f = np.where(c2 < 0.0, theta1 - np.copysign(np.pi, theta1), theta1)
            q1, q2, ok_f = sfb.inputs_of(az_f, s2)
            # d2 before Rot(e_y, θ1), in SFB-F coordinates (x = d1⁰, y = −a2, z = e_y).
            alpha, beta, gamma = cpsi, -spsi * s3, spsi * c3
            x = alpha * c2 - beta * s2
            y = -gamma
            z = alpha * s2 + beta * c2
            # SFB-C's frame is SFB-F's turned by ψ0 about the input axis.
            xc = x * self._cp0 - y * self._sp0
            yc = x * self._sp0 + y * self._cp0
            az_c = _wrap(theta1 + np.arctan2(yc, xc))
            q4, q3, ok_c = sfb.inputs_of(az_c, z)
            # Filled in place where `np.stack(np.broadcast_arrays(...))` would build them: the
            # same values, without their per-call cost on a few dozen points.
            inputs = np.empty((*np.broadcast(q1, q2, q3, q4).shape, 4))
            inputs[..., 0], inputs[..., 1], inputs[..., 2], inputs[..., 3] = q1, q2, q3, q4
            virtual = np.empty_like(inputs)
            virtual[..., 0], virtual[..., 1], virtual[..., 2] = theta1, np.arctan2(s2, c2), th3
            virtual[..., 3] = np.arccos(cpsi) - self.psi0
            out_stroke = (inputs < self._lo_t) | (inputs > self._hi_t)  # `outside_inputs`
        # An infinite or NaN coordinate makes cpsi non-finite too.
        finite = np.isfinite(cpsi) & np.isfinite(th3)
        # Each step's test as (passed, True) or (failed, False): a passing test is looked at
        # with one `all`, and negated only where some point fails it.
        tests = [(finite, True), (reach, True), (lateral, True), (spsi < _LEG_SINGULAR_SIN, False)]
        tests += [(ok_f, True), (ok_c, True)]
        # (`np.count_nonzero` reads a mask for a third of what `any` and `all` cost.)
        if np.count_nonzero(out_stroke):  # else no channel's test need be looked at
            tests += [(out_stroke[..., c], False) for c in range(4)]
        # The first failing step names the reason (Reason's order is the order of the steps),
        # so apply them last to first.
        reason = np.zeros(inputs.shape[:-1], dtype=np.uint8)
        for code in range(len(tests), 0, -1):
            mask, passed = tests[code - 1]
            if np.count_nonzero(mask) == (mask.size if passed else 0):
                continue  # nearly always: no mask to broadcast
            failing = ~mask if passed else mask
            reason[np.broadcast_to(failing, reason.shape)] = code
        return IKSolution(inputs=inputs, reason=reason, virtual=virtual)

    def explain(self, reason: Reason, foot: tuple[float, float, float] | npt.ArrayLike | None = None) -> str:
        """`reason` in plain words, with this leg's numbers where they help (mm at the edge).

        Example:
            >>> Leg().explain(Reason.OUT_OF_REACH, (0.1, 0.0, 0.0))
            'too far from the hip: at most 50.0 mm'
        """
        if reason == Reason.OUT_OF_REACH and foot is not None:
            distance = math.sqrt(sum(float(c) ** 2 for c in foot))
            far, near = self.femur + self.tibia, abs(self.femur - self.tibia)
            if distance > far:
                return f"too far from the hip: at most {far * 1e3:.1f} mm"
            if distance < near:
                return f"too close to the hip: at least {near * 1e3:.1f} mm"
        return Reason(reason).message

    def ik_one(
        self,
        foot: tuple[float, float, float] | npt.ArrayLike,
        theta3: float = 0.0,
        *,
        near: tuple[float, float, float, float] | npt.ArrayLike | None = None,
    ) -> IKPoint:
        """`ik` for one target in plain Python floats: the GUI calls it on every drag event.

        It follows the same formulas as `ik` step for step and gives the same answer.

        Example:
            >>> pt = Leg().ik_one((0.010, 0.005, -0.040), math.radians(15))
            >>> [round(math.degrees(q), 4) for q in pt.inputs], pt.reason.name
            ([-2.7814, -0.8961, 27.5473, 11.9723], 'OK')
        """
        px, py, pz = (float(c) for c in foot)
        th3 = float(theta3)
        if near is None:
            return self._ik_one(px, py, pz, th3, None)
        nq = [float(c) for c in near]
        a = self._ik_one(px, py, pz, th3, 1.0)
        b = self._ik_one(px, py, pz, th3, -1.0)
        da = max(abs(x - y) for x, y in zip(a.inputs, nq, strict=True))
        db = max(abs(x - y) for x, y in zip(b.inputs, nq, strict=True))
        da = math.inf if math.isnan(da) else da
        db = math.inf if math.isnan(db) else db
        return b if db < da and (b.reachable or not a.reachable) else a

    def _ik_one(self, px: float, py: float, pz: float, th3: float, branch: float | None) -> IKPoint:
        nan4 = (math.nan,) * 4
        if not all(map(math.isfinite, (px, py, pz, th3))):
            return IKPoint(nan4, False, Reason.NOT_FINITE, nan4)
        L1, L2 = self.femur, self.tibia
        cpsi = (L1 * L1 + L2 * L2 - (px * px + py * py + pz * pz)) / (2.0 * L1 * L2)
        if abs(cpsi) > 1.0:
            return IKPoint(nan4, False, Reason.OUT_OF_REACH, nan4)
        spsi = math.sqrt(1.0 - cpsi * cpsi)
        c3, s3 = math.cos(th3), math.sin(th3)
        u = L1 - L2 * cpsi
        v = L2 * spsi * s3
        w = -L2 * spsi * c3
        rho = math.sqrt(u * u + v * v)
        if rho == 0.0:  # the foot on the hip (femur = tibia, folded): no θ2 (`ik` gives NaN, the same reason)
            return IKPoint(nan4, False, Reason.NOT_AT_THIS_THETA3, nan4)
        sa = py / rho
        if abs(sa) > 1.0:
            return IKPoint(nan4, False, Reason.NOT_AT_THIS_THETA3, nan4)
        ca = math.sqrt(1.0 - sa * sa)
        cb, sb = u / rho, v / rho
        ca = (-ca if cb < 0.0 else ca) if branch is None else branch * ca
        s2 = sa * cb - ca * sb
        c2 = ca * cb + sa * sb
        mu = u * c2 - v * s2
        mx = mu * self._c0 - w * self._s0
        mz = mu * self._s0 + w * self._c0
        theta1 = math.atan2(px * mz - pz * mx, px * mx + pz * mz)
        az_f = _wrap_one(theta1 + math.pi) if c2 < 0.0 else theta1
        beta, gamma = -spsi * s3, spsi * c3
        x = cpsi * c2 - beta * s2
        y = -gamma
        z = cpsi * s2 + beta * c2
        xc = x * self._cp0 - y * self._sp0
        yc = x * self._sp0 + y * self._cp0
        az_c = _wrap_one(theta1 + math.atan2(yc, xc))
        virtual = (theta1, math.atan2(s2, c2), th3, math.acos(cpsi) - self.psi0)
        ok_f, half_f = _sfb_half(s2)
        ok_c, half_c = _sfb_half(z)
        q = (az_f + half_f, az_f - half_f, az_c - half_c, az_c + half_c)
        if spsi < _LEG_SINGULAR_SIN:
            reason = Reason.LEG_SINGULAR
        elif not ok_f:
            reason = Reason.SFB_F_SINGULAR
        elif not ok_c:
            reason = Reason.SFB_C_SINGULAR
        else:
            reason = Reason.OK
            for i, (qi, (lo, hi)) in enumerate(zip(q, self._limits_t, strict=True)):
                if not lo <= qi <= hi:
                    reason = Reason(Reason.STROKE_1 + i)
                    break
        return IKPoint(q, reason is Reason.OK, reason, virtual)

    def ik_toward(
        self,
        start_foot: npt.ArrayLike,
        target_foot: npt.ArrayLike,
        theta3: float = 0.0,
        *,
        near: npt.ArrayLike,
        max_step: float = math.radians(10.0),
        samples: int = 33,
        iterations: int = 40,
        leg_margin: float = 0.0,
    ) -> tuple[float, IKPoint]:
        """The farthest point along the segment start → target that the leg reaches without a jump.

        The segment is sampled (`samples` points, one vectorised IK); the first sample that is
        unreachable, or whose inputs differ from the previous sample's by more than `max_step`
        (a branch flip or a pass through a singularity), or that comes closer than `leg_margin`
        (rad) to the straight leg (`straight_margin`), ends the walk, and bisection between it
        and the last good sample finds the boundary. `near` are the inputs at `start_foot`.
        A start already closer than `leg_margin` may walk away from the straight leg, never
        toward it: the margin is then the start's own.

        With `leg_margin` > 0 the walk stops that far short of the straight leg, where the leg
        plane and θ3 are undefined and the force along the leg is unbounded while the Jacobian
        loses rank: the returned point's `straight_margin(point.virtual, psi0=self.psi0)` is then `leg_margin`
        (to the bisection's precision), which is how a caller reports the stop.

        Returns:
            `(fraction, point)`: 1.0 and the target's solution when the whole segment is fine;
            otherwise the fraction of the segment reached and the solution there.

        Example:
            >>> leg = Leg()
            >>> start = leg.fk(np.zeros(4)).foot
            >>> f, pt = leg.ik_toward(start, start + [0.0, 0.0, -0.05], near=np.zeros(4))
            >>> 0.0 < f < 1.0 and pt.reachable
            True
            >>> f, pt = leg.ik_toward(start, 2 * start, near=np.zeros(4), leg_margin=math.radians(2))
            >>> round(math.degrees(straight_margin(pt.virtual, psi0=leg.psi0)), 3)
            2.0
        """
        s = np.asarray(start_foot, dtype=float)
        d = np.asarray(target_foot, dtype=float) - s
        prev = tuple(float(c) for c in np.asarray(near, dtype=float))
        fractions = np.linspace(0.0, 1.0, samples)
        sol = self.ik(s + fractions[:, None] * d, theta3, near=np.asarray(prev))

        def jump(a: tuple[float, ...], b: tuple[float, ...]) -> float:
            return max(abs(x - y) for x, y in zip(a, b, strict=True))

        # A walk that starts at or inside the margin (a stop on it, whose FK agrees with the IK
        # that found it only to rounding; a jog toward the straight leg) may leave it: it only
        # must not get straighter than it starts. Else a stop on the margin is a trap.
        floor = leg_margin
        if leg_margin > 0.0 and sol.reachable[0]:
            floor = min(leg_margin, straight_margin(tuple(sol.virtual[0]), psi0=self.psi0))

        def fine(pt_virtual: tuple[float, ...]) -> bool:
            return floor <= 0.0 or straight_margin(pt_virtual, psi0=self.psi0) >= floor

        lo, good = 0.0, None
        for k in range(samples):
            q = tuple(float(c) for c in sol.inputs[k])
            if not sol.reachable[k] or jump(q, prev) > max_step or not fine(tuple(sol.virtual[k])):
                break
            lo, prev = float(fractions[k]), q
            good = IKPoint(q, True, Reason.OK, tuple(float(c) for c in sol.virtual[k]))  # type: ignore[arg-type]
        else:
            assert good is not None
            return 1.0, good
        if good is None:
            # The start itself fails: report it as it is.
            return 0.0, self.ik_one(s, theta3, near=prev)
        hi = float(fractions[k])
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            pt = self.ik_one(s + mid * d, theta3, near=prev)
            if pt.reachable and jump(pt.inputs, prev) <= max_step and fine(pt.virtual):
                lo, good, prev = mid, pt, pt.inputs
            else:
                hi = mid
        return lo, good

    # ------------------------------------------------------------------ differential
    def jacobian(self, inputs: npt.ArrayLike) -> Array:
        """The exact foot Jacobian ∂p/∂q (…, 3, 4) in m/rad.

        Example:
            >>> np.round(Leg().jacobian(np.zeros(4)) * 1e3, 3)[2].tolist()  # ∂p_z/∂q
            [-8.839, -8.839, 0.0, 0.0]
        """
        q = np.asarray(inputs, dtype=float)
        # Both five-bars in one call: SFB-F's (q1, q2) and SFB-C's (q4, q3), element by element
        # the same arithmetic as one call each.
        da, db = sfb.direction_derivatives(q[..., 0::3], q[..., 1:3])
        da1, db1, da2, db2 = da[..., 0, :], db[..., 0, :], da[..., 1, :], db[..., 1, :]
        jac = np.empty((*q.shape[:-1], 3, 4))
        jac[..., 0] = self.femur * da1 @ self.frame_f
        jac[..., 1] = self.femur * db1 @ self.frame_f
        jac[..., 2] = -self.tibia * db2 @ self.frame_c
        jac[..., 3] = -self.tibia * da2 @ self.frame_c
        return jac

    def force_capability(self, inputs: npt.ArrayLike, direction: npt.ArrayLike = (0.0, 0.0, -1.0)) -> Array:
        """The largest foot force (N) along `direction` with every |τ_i| ≤ torque_i.

        Static duality τ = Jᵀf: f_max(u) = min_i torque_i / |(Jᵀu)_i|.

        Example:
            >>> round(float(Leg().force_capability(np.zeros(4))), 6)
            0.5
        """
        u = np.asarray(direction, dtype=float)
        u = u / np.linalg.norm(u)
        jt_u = np.einsum("...ij,i->...j", self.jacobian(inputs), u)
        with np.errstate(divide="ignore"):
            return np.min(self.torque / np.abs(jt_u), axis=-1)

    def margins(self, inputs: npt.ArrayLike, *, state: LegState | None = None) -> Margins:
        """Distances to the stroke limits and the two singularities.

        `state`, the FK of these inputs if the caller has it, saves computing it again.

        Example:
            >>> m = Leg().margins(np.zeros(4))
            >>> np.round(np.degrees(m.stroke), 1).tolist(), np.round(np.degrees(m.sfb), 1).tolist()
            ([34.0, 34.0, 34.0, 34.0], [60.0, 60.0])
        """
        q = np.asarray(inputs, dtype=float)
        el_f = sfb.elevation(q[..., 0], q[..., 1])
        el_c = sfb.elevation(q[..., 3], q[..., 2])
        psi = (self.fk(q) if state is None else state).virtual[..., 3] + self.psi0
        return Margins(
            stroke=self.input_margin(q),
            sfb=sfb.SINGULAR_ELEVATION - np.abs(np.stack([el_f, el_c], axis=-1)),
            leg=np.minimum(psi, np.pi - psi),
        )

    def pose_reason(self, inputs: npt.ArrayLike) -> npt.NDArray[np.uint8]:
        """A `Reason` code (…,) for a pose given by its inputs: the first channel beyond its
        stroke, else a singularity, else OK — the same verdict `ik` gives for that pose's foot.

        Example:
            >>> Reason(int(Leg().pose_reason(np.radians([0, 40, 0, 0])))).name
            'STROKE_2'
        """
        q = np.asarray(inputs, dtype=float)
        m = self.margins(q)
        reason = np.zeros(q.shape[:-1], dtype=np.uint8)
        checks = (
            ~np.all(np.isfinite(q), axis=-1),
            m.leg < _LEG_SINGULAR_SIN,
            m.sfb[..., 0] <= 0.0,
            m.sfb[..., 1] <= 0.0,
            *np.moveaxis(self.outside_inputs(q), -1, 0),
        )
        codes = (
            Reason.NOT_FINITE,
            Reason.LEG_SINGULAR,
            Reason.SFB_F_SINGULAR,
            Reason.SFB_C_SINGULAR,
            Reason.STROKE_1,
            Reason.STROKE_2,
            Reason.STROKE_3,
            Reason.STROKE_4,
        )
        for check, code in reversed(list(zip(checks, codes, strict=True))):
            reason[check] = code
        return reason

    def in_stroke(self, inputs: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """True where every input lies within its usable range (stroke and pulse limits)."""
        return ~np.any(self.outside_inputs(inputs), axis=-1)

    # ------------------------------------------------------------------ the usable input range
    def _pulse_inputs(self) -> tuple[Array, Array]:
        """The input angles (rad) whose pulse lies in [min_pulse_us, max_pulse_us], per channel."""
        a = (self.pulse_min_us - self._pulse_centre) / self._pulse_gain
        b = (self.pulse_max_us - self._pulse_centre) / self._pulse_gain
        return np.minimum(a, b), np.maximum(a, b)

    def outside_inputs(self, inputs: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(…, 4) True where an input lies outside its usable range: the one test of reach per channel.

        NaN counts as inside here; callers report undefined inputs under their own reason.

        Example:
            >>> Leg().outside_inputs(np.radians([0, 35, -34, 0])).tolist()
            [False, True, False, False]
        """
        q = np.asarray(inputs, dtype=float)
        with np.errstate(invalid="ignore"):
            return (q < self._lo_t) | (q > self._hi_t)

    def input_margin(self, inputs: npt.ArrayLike) -> Array:
        """(…, 4) distance (rad) of each input to the nearer end of its usable range; < 0 outside."""
        q = np.asarray(inputs, dtype=float)
        return np.minimum(q - self.input_min, self.input_max - q)

    def binding_limits(self) -> tuple[str, str, str, str]:
        """Per channel, which limit sets its usable range: "stroke", "pulse" or "both".

        Example:
            >>> Leg().binding_limits()
            ('stroke', 'stroke', 'stroke', 'stroke')
        """
        out = []
        for lo, hi, s in zip(*self._pulse_inputs(), self.stroke, strict=True):
            pulse = lo > -s or hi < s
            stroke = lo <= -s or hi >= s
            out.append("both" if pulse and stroke else "pulse" if pulse else "stroke")
        return tuple(out)  # type: ignore[return-value]

    # ------------------------------------------------------------------ servo calibration
    def pulses_us(self, inputs: npt.ArrayLike) -> Array:
        """Servo pulse widths (…, 4) µs for input angles (…, 4) rad, clamped to the calibration.

        Example:
            >>> Leg().pulses_us(np.radians([0, 10, -10, 90])).round(1).tolist()
            [1500.0, 1611.1, 1388.9, 1900.0]
        """
        raw = self._pulse_centre + self._pulse_gain * np.asarray(inputs, dtype=float)
        return np.clip(raw, self.pulse_min_us, self.pulse_max_us)

    @property
    def pulse_centre_us(self) -> Array:
        """(4,) each channel's pulse at input zero (centre plus trim, µs)."""
        return self._pulse_centre.copy()

    @property
    def pulse_gain_us_per_rad(self) -> Array:
        """(4,) each channel's pulse change per radian of input (signed by its direction)."""
        return self._pulse_gain.copy()

    def inputs_from_pulses_us(self, pulses_us: npt.ArrayLike) -> Array:
        """The input angles (rad) that `pulses_us` maps onto these pulses (inside the clamp)."""
        return (np.asarray(pulses_us, dtype=float) - self._pulse_centre) / self._pulse_gain

    @property
    def stroke_pulse_range_us(self) -> tuple[Array, Array]:
        """The pulses at the two ends of each channel's usable input range (low, high) µs."""
        ends = np.stack([self.pulses_us(self.input_min), self.pulses_us(self.input_max)])
        return ends.min(axis=0), ends.max(axis=0)

    # ------------------------------------------------------------------ URDF joints
    def joint_positions(self, inputs: npt.ArrayLike) -> dict[str, float]:
        """Every non-fixed joint of the generated URDF for inputs (4,) rad, in closed form.

        Plain floats for one pose, arrays for a batch (…, 4); see `app.kinematics.joints`.

        Example:
            >>> q = Leg().joint_positions(np.radians([10, 10, -10, -10]))
            >>> round(math.degrees(q["knee"]), 4), round(math.degrees(q["coupler_pivot"]), 4)
            (20.0, -20.0)
        """
        return joints.joint_positions(self, inputs)


def straight_margin(virtual: npt.ArrayLike, *, psi0: float) -> float:
    """Angle (rad) between femur and crank to the nearer of 0 and 180° (`Margins.leg`), from
    a pose's virtual chain θ1..θ4 (knee θ4 = ψ − ψ0; `psi0` is the leg's, `Leg.psi0`).

    Example:
        >>> round(math.degrees(straight_margin((0, 0, 0, math.radians(40)), psi0=math.radians(135))), 6)
        5.0
    """
    psi = float(np.asarray(virtual, dtype=float)[3]) + psi0
    return min(psi, math.pi - psi)


def _wrap(a: Array) -> Array:
    # a lies in (−2π, 2π] here: two comparisons are far cheaper than a floating modulo.
    return a - _TAU * (a > np.pi) + _TAU * (a <= -np.pi)


def _wrap_one(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _sfb_half(s: float) -> tuple[bool, float]:
    """Half the input difference, asin(tan(el)/√3), from sin(el); False when singular."""
    c2 = 1.0 - s * s
    if not 3.0 * c2 > s * s:
        return False, math.nan
    return True, math.asin(s / (sfb.SQRT3 * math.sqrt(c2)))
