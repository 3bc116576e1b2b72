"""The walking engine: a gait table, a commanded body velocity, and one tick at a time.

The body moves in a **walking frame** on the ground (x, y, heading in the world), which the
commanded velocity (vx, vy in that frame, and a yaw rate) drives; the body itself sits at an
offset pose over it (standing height, and whatever body pose is asked for). The commanded
velocity may change at any time: the walker approaches it at a bounded acceleration, so the
body never jerks.

- **Stance** feet are fixed points in the world: nothing moves them while the body moves.
- **Swing** feet follow a Bézier curve (`app.hexapod.gait.bezier_swing`) in the walking frame
  from where they lifted off to where they will next stand: the standing point, advanced half
  a stance along the current velocity, so that the stance that follows is centred on it.
- **Every step is checked before it is taken**: when a leg lifts off, its swing and the stance
  after it are sampled and solved in that leg's frame; when a velocity is commanded, a whole
  step of every leg is. A step that some leg cannot reach scales the velocity (and so the
  stride) down, by bisection, to the largest that every leg reaches, and `notice` says why.
- A tick that still cannot be solved (a pose refused) stops the walker where it was: the last
  good tick is kept and `fault` names the leg and the reason.

Example:
    >>> from app.hexapod.robot import Robot
    >>> walker = Walker(Robot.default(), GAITS["tripod"])
    >>> ticks = [walker.step(0.02) for _ in range(100)]
    >>> all(t.solution.ok for t in ticks), round(ticks[-1].velocity.vx * 1e3, 1)
    (True, 35.0)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt

from app.hexapod.bodyik import PoseSolution, solve_pose
from app.hexapod.frames import BodyPose
from app.hexapod.gait import GAITS, Gait, bezier_swing
from app.hexapod.robot import Robot
from app.hexapod.stability import Stability, analyse
from app.hexapod.theta3 import POLICIES
from app.kinematics import Reason

__all__ = ["GAITS", "Tick", "Velocity", "Walker", "plan_motion"]

Array = npt.NDArray[np.float64]

STILL_M_S = 5e-4
STILL_RAD_S = math.radians(0.05)
"""Slow enough to be at rest (the velocity eases toward zero and nearly never reaches it): a
stopping leg that lifts slower than this steps to its standing point and stays there."""
SCALE_MARGIN = 0.9
"""A scaled-down stride is this fraction of the longest one every leg reaches."""
_CHECK_SAMPLES = 9
"""Points per swing and per stance when a step is checked."""
_CHECK_THETA3 = np.radians(np.linspace(-90.0, 90.0, 37))
_MAX_SWING_TICKS = 400
"""Most ticks of one swing checked point by point (a slow gait at a high rate: uniform samples beyond)."""
"""θ3 grid of the reach check for policies that choose θ3 (some θ3 must reach)."""


@dataclasses.dataclass(frozen=True)
class Velocity:
    """A body velocity in the walking frame: vx, vy (m/s) and the yaw rate (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0

    def scaled(self, k: float) -> Velocity:
        """The same direction, k times as fast."""
        return Velocity(self.vx * k, self.vy * k, self.yaw_rate * k)

    @classmethod
    def from_mm_deg(cls, vx_mm_s: float, vy_mm_s: float = 0.0, yaw_rate_deg_s: float = 0.0) -> Velocity:
        """From mm/s and deg/s."""
        return cls(vx_mm_s * 1e-3, vy_mm_s * 1e-3, math.radians(yaw_rate_deg_s))


def _plan_arrays(vx: Array, vy: Array, yaw_rate: Array, dt: float) -> tuple[Array, Array, Array]:
    """`plan_motion` for one time and a velocity per point."""
    th = yaw_rate * dt
    small = np.abs(th) < 1e-9
    safe = np.where(small, 1.0, th)
    a = np.where(small, dt, np.sin(th) / safe * dt)
    b = np.where(small, 0.5 * yaw_rate * dt * dt, (1.0 - np.cos(th)) / safe * dt)
    return a * vx - b * vy, b * vx + a * vy, th


def plan_motion(v: Velocity, dt: npt.ArrayLike) -> tuple[Array, Array, Array]:
    """Where a frame moving at constant `v` is after `dt` (…,) s: (dx, dy, dyaw) in its start frame.

    The exact rigid motion of a constant twist (an arc, or a line when the yaw rate is 0).

    Example:
        >>> dx, dy, dth = plan_motion(Velocity(0.1, 0.0, math.pi / 2), 1.0)
        >>> round(float(dx), 6), round(float(dy), 6), round(float(dth), 6)
        (0.063662, 0.063662, 1.570796)
    """
    t = np.asarray(dt, dtype=float)
    th = v.yaw_rate * t
    small = np.abs(th) < 1e-9
    safe = np.where(small, 1.0, th)
    # ∫₀ᵗ Rz(ωτ) v dτ = [sin θ, −(1 − cos θ); 1 − cos θ, sin θ]/ω · v
    a = np.where(small, t, np.sin(th) / safe * t)
    b = np.where(small, 0.5 * v.yaw_rate * t * t, (1.0 - np.cos(th)) / safe * t)
    return a * v.vx - b * v.vy, b * v.vx + a * v.vy, th


def _advance(frame: Array, v: Velocity, dt: float) -> Array:
    """The walking frame (x, y, yaw) after dt at velocity v: `plan_motion` in plain floats."""
    x, y, yaw = (float(c) for c in frame)
    th = v.yaw_rate * dt
    if abs(th) < 1e-9:
        a, b = dt, 0.5 * v.yaw_rate * dt * dt
    else:
        a, b = math.sin(th) / th * dt, (1.0 - math.cos(th)) / th * dt
    dx, dy = a * v.vx - b * v.vy, b * v.vx + a * v.vy
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, yaw + th])


def _apply(frame: Array, dx: Array, dy: Array, dth: Array, points: Array) -> Array:
    """Points (…, 2) given in a frame moved by (dx, dy, dth) from `frame` (x, y, yaw) → world xy."""
    c, s = np.cos(frame[2]), np.sin(frame[2])
    px = dx + np.cos(dth) * points[..., 0] - np.sin(dth) * points[..., 1]
    py = dy + np.sin(dth) * points[..., 0] + np.cos(dth) * points[..., 1]
    return np.stack([frame[0] + c * px - s * py, frame[1] + s * px + c * py], axis=-1)


@dataclasses.dataclass(frozen=True)
class Tick:
    """One tick of the walker: everything the scene, the plots and the boards need."""

    t: float
    pose: BodyPose
    """The body in the world."""
    contact: npt.NDArray[np.bool_]
    """(6,) feet on the ground."""
    solution: PoseSolution
    """Feet, θ3 and inputs of the six legs."""
    stability: Stability
    velocity: Velocity
    """The velocity the body moves at now (after the acceleration limit)."""
    scale: float
    """The stride scale in force (1: the command as given)."""
    notice: str
    """Why the stride was scaled down ('' when it was not)."""
    fault: str
    """Why the walker stopped ('' while it walks)."""


class Walker:
    """Walk a gait with a robot, one tick at a time (not thread-safe: one owner calls `step`).

    Args:
        robot: the robot.
        gait: the gait table.
        velocity: the commanded velocity (default: the gait's nominal speed forward).
        policy: the θ3 policy (`app.hexapod.theta3.POLICIES`).
        offset: the body's pose over the walking frame (default: standing height, level).
    """

    def __init__(
        self,
        robot: Robot,
        gait: Gait,
        *,
        velocity: Velocity | None = None,
        policy: str = "force",
        offset: BodyPose | None = None,
    ) -> None:
        if policy not in POLICIES:
            raise ValueError(f"unknown theta3 policy {policy!r}: use one of {', '.join(POLICIES)}")
        self.robot = robot
        self.gait = gait
        self.policy = policy
        self.offset = robot.standing_pose if offset is None else offset
        self.t = 0.0
        self.frame = np.zeros(3)  # walking frame: x, y, yaw in the world
        self.velocity = Velocity()
        self.feet = robot.standing_feet_world.copy()
        self.contact = np.ones(6, dtype=bool)
        self._lift = np.zeros((6, 3))  # lift-off points in the walking frame
        self._touchdown = np.zeros((6, 3))  # where each swing sets its foot down, in the walking frame
        self._height = np.full(6, gait.step_height_mm * 1e-3)  # each swing's step height (m)
        self.stopping = False
        """A `stop` is under way (or done: `standing`)."""
        self._settled = np.zeros(6, dtype=bool)  # stopping: legs down after their step at rest
        self._lifted_still = np.zeros(6, dtype=bool)  # swings that lifted with the body at rest
        self.theta3 = np.zeros(6)
        self.scale = 1.0
        self.notice = ""
        self.fault = ""
        self._last: Tick | None = None
        self._targets_cache: tuple[object, Array] = (None, np.zeros((6, 3)))
        self._neutral = robot.standing_feet_body.copy()
        self._neutral[:, 2] = 0.0
        self.command(Velocity(gait.speed_mm_s * 1e-3) if velocity is None else velocity)

    # ------------------------------------------------------------------ commands
    def command(self, velocity: Velocity) -> None:
        """Set the commanded velocity; it is checked for every leg and scaled down if too long.
        (It ends a `stop` under way.)"""
        self.target = velocity
        self.scale, self.notice = self._feasible_scale(velocity)
        self.stopping = False
        self._settled[:] = False

    def stop(self) -> None:
        """Slow to a halt, then let each leg take one step to its standing point and stay down:
        `standing` turns True once every foot is down at rest. The steps under way finish where
        they were planned; every step after is checked as any other."""
        self.command(Velocity())
        self.stopping = True

    @property
    def standing(self) -> bool:
        """A `stop` is complete: the body at rest and every foot down on its standing point."""
        return self.stopping and bool(self._settled.all() and self.contact.all())

    def set_gait(self, gait: Gait) -> None:
        """Change the gait table (the phases follow from the current time)."""
        self.gait = gait
        self.command(self.target)

    def set_offset(self, offset: BodyPose) -> None:
        """Move the body over its walking frame (height and attitude), the feet planted."""
        self.offset = offset
        self.command(self.target)

    # ------------------------------------------------------------------ the tick
    def body_pose(self) -> BodyPose:
        """The body in the world now: the walking frame, then the offset."""
        x, y, yaw = self.frame
        c, s = math.cos(yaw), math.sin(yaw)
        o = self.offset
        return BodyPose(x + c * o.x - s * o.y, y + s * o.x + c * o.y, o.z, o.roll, o.pitch, yaw + o.yaw)

    def step(self, dt: float) -> Tick:
        """Advance by dt seconds and solve the new pose; a stopped walker repeats its last tick."""
        if self.fault and self._last is not None:
            return self._last
        self._approach(dt)
        self.frame = _advance(self.frame, self.velocity, dt)
        self.t += dt
        contact, progress = self.gait.state(self.t)
        if self.stopping:
            # A leg that has stepped at rest stays down: the stop ends with every foot standing.
            hold = self._settled & self.contact
            contact, progress = contact | hold, np.where(hold, 1.0, progress)
        lifting = self.contact & ~contact
        # (`np.count_nonzero` reads a mask for a third of what `any` costs.)
        if np.count_nonzero(lifting):
            self._lift[lifting] = self._in_frame(self.feet[lifting])
            self._check_step(np.flatnonzero(lifting))
            # Each swing goes to the point planned at its lift-off (the one its check saw): a
            # command that changes mid-swing (a stop) moves the steps still to come, never a
            # foot in the air onto a path nobody checked.
            planned = self._touchdown_targets(remaining=(1.0 - progress) * self.gait.swing_s)
            self._touchdown[lifting] = planned[lifting]
            self._check_swing(np.flatnonzero(lifting), progress=progress, dt=dt)
        target = self._touchdown
        swing = ~contact
        landing = contact & ~self.contact
        if np.count_nonzero(swing):
            path = bezier_swing(self._lift[swing], target[swing], self._height[swing], progress[swing])
            self.feet[swing] = self._to_world(path)
        if np.count_nonzero(landing):
            self.feet[landing] = self._to_world(target[landing])
        if self.stopping:
            v = self.velocity
            still = math.hypot(v.vx, v.vy) < STILL_M_S and abs(v.yaw_rate) < STILL_RAD_S
            self._lifted_still |= lifting & still
            self._settled |= landing & self._lifted_still
            self._lifted_still &= ~landing
        self.contact = contact
        pose = self.body_pose()
        sol = solve_pose(self.robot, pose, self.feet, policy=self.policy, theta3=self.theta3, contact=contact)
        if not sol.ok:
            self.fault = f"stopped at t = {self.t:.3f} s: {sol.refusal()}"
            self.velocity = Velocity()
            if self._last is not None:
                # The body stays where the last good tick put it, now at rest: what the tick
                # says of its speed follows (a panel showing it must not read the old speed).
                self._last = dataclasses.replace(self._last, fault=self.fault, velocity=self.velocity)
                return self._last
        else:
            self.theta3 = sol.theta3
        tick = Tick(
            t=self.t,
            pose=pose,
            contact=contact.copy(),
            solution=sol,
            stability=analyse(self.robot, sol, contact),
            velocity=self.velocity,
            scale=self.scale,
            notice=self.notice,
            fault=self.fault,
        )
        self._last = tick
        return tick

    @property
    def accel(self) -> tuple[float, float]:
        """The acceleration limits now (m/s², rad/s²): a change of speed (and of yaw rate) takes
        one gait period, from the faster of the present and the wanted velocity. So the feet
        standing when the body starts from rest travel at most `duty/2` of a stride."""
        want = self.target.scaled(self.scale)
        v = self.velocity
        period = self.gait.period_s
        speed = max(math.hypot(v.vx, v.vy), math.hypot(want.vx, want.vy), 1e-4)
        turn = max(abs(v.yaw_rate), abs(want.yaw_rate), 1e-3)
        return speed / period, turn / period

    def _approach(self, dt: float) -> None:
        """Move the velocity toward the (scaled) command at the bounded acceleration."""
        want = self.target.scaled(self.scale)
        accel, yaw_accel = self.accel
        v = self.velocity
        dvx, dvy = want.vx - v.vx, want.vy - v.vy
        dv = math.hypot(dvx, dvy)
        dw = want.yaw_rate - v.yaw_rate
        # Arrive exactly, so that a walker up to speed is recognised as such.
        if dv <= accel * dt:
            vx, vy = want.vx, want.vy
        else:
            k = accel * dt / dv
            vx, vy = v.vx + k * dvx, v.vy + k * dvy
        w = want.yaw_rate if abs(dw) <= yaw_accel * dt else v.yaw_rate + math.copysign(yaw_accel * dt, dw)
        self.velocity = Velocity(vx, vy, w)

    def _mean_velocities(self, start: Array, duration: float) -> tuple[Array, Array, Array]:
        """The mean velocity (vx, vy, yaw rate), each (n,), over [start, start + duration] from
        now, if the command stays as it is (the approach is linear until it arrives)."""
        want = self.target.scaled(self.scale)
        accel, yaw_accel = self.accel
        v = self.velocity
        dvx, dvy, dw = want.vx - v.vx, want.vy - v.vy, want.yaw_rate - v.yaw_rate
        end = start + duration

        def share(gap: float, rate: float) -> Array:
            # Mean over the window of min(1, τ/τ*), τ* = gap / rate the time to arrive.
            arrive = gap / rate if rate > 0.0 else 0.0
            if arrive <= 0.0:
                return np.ones_like(start)

            def integral(tau: Array) -> Array:
                return np.where(tau <= arrive, 0.5 * tau * tau / arrive, tau - 0.5 * arrive)

            return (integral(end) - integral(start)) / duration

        lin = share(math.hypot(dvx, dvy), accel)
        ang = share(abs(dw), yaw_accel)
        return v.vx + lin * dvx, v.vy + lin * dvy, v.yaw_rate + ang * dw

    # ------------------------------------------------------------------ frames
    def _in_frame(self, world: Array) -> Array:
        """World points (n, 3) → walking-frame coordinates."""
        x, y, yaw = self.frame
        c, s = math.cos(yaw), math.sin(yaw)
        d = world[:, :2] - (x, y)
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], world[:, 2]])

    def _to_world(self, local: Array) -> Array:
        """Walking-frame points (…, 3) → world."""
        x, y, yaw = self.frame
        c, s = math.cos(yaw), math.sin(yaw)
        out = np.array(local, dtype=float)
        out[..., 0] = x + c * local[..., 0] - s * local[..., 1]
        out[..., 1] = y + s * local[..., 0] + c * local[..., 1]
        return out

    def _touchdown_targets(self, velocity: Velocity | None = None, remaining: Array | None = None) -> Array:
        """(6, 3) where each swinging foot will stand, in the walking frame: the standing point
        advanced half a stance along the velocity of that stance.

        With no `velocity` given, it is the mean velocity the body will have over each leg's
        coming stance (`remaining` (6,) s of swing first), so a foot set down while the body
        speeds up still has its stance centred on the standing point.
        """
        half = 0.5 * self.gait.stance_s
        if velocity is None and self.velocity == self.target.scaled(self.scale):
            # Up to speed: every coming stance has this velocity (the common case, cached).
            velocity = self.velocity
        if velocity is not None:
            key = (velocity, half)
            if self._targets_cache[0] != key:
                dx, dy, dth = plan_motion(velocity, half)
                xy = _apply(np.zeros(3), dx, dy, dth, self._neutral[:, :2])
                self._targets_cache = (key, np.column_stack([xy, np.zeros(6)]))
            return self._targets_cache[1].copy()
        rem = np.zeros(6) if remaining is None else remaining
        vx, vy, w = self._mean_velocities(rem, self.gait.stance_s)
        dx, dy, dth = _plan_arrays(vx, vy, w, half)
        xy = _apply(np.zeros(3), dx, dy, dth, self._neutral[:, :2])
        return np.column_stack([xy, np.zeros(6)])

    # ------------------------------------------------------------------ checks
    def _step_points(self, velocity: Velocity, legs: npt.NDArray[np.intp], start: Array | None) -> Array:
        """The walking-frame foot path of a whole step of `legs`: swing then stance (n, 2S, 3).

        Seen from the body at its offset over the walking frame, the stance track of a foot
        set down at E(T/2)·n runs back to E(−T/2)·n (E the motion over that time).
        """
        half = 0.5 * self.gait.stance_s
        s = np.linspace(0.0, 1.0, _CHECK_SAMPLES)
        td = self._touchdown_targets(velocity)[legs]
        back = np.linspace(half, -half, _CHECK_SAMPLES)
        dx, dy, dth = plan_motion(velocity, back)
        stance_xy = _apply(np.zeros(3), dx[:, None], dy[:, None], dth[:, None], self._neutral[legs, :2][None])
        stance = np.concatenate([stance_xy, np.zeros((*stance_xy.shape[:-1], 1))], -1).swapaxes(0, 1)
        lo = stance[:, -1] if start is None else start
        swing = bezier_swing(lo[:, None], td[:, None], self.gait.step_height_mm * 1e-3, s[None, :])
        return np.concatenate([swing, stance], axis=1)

    def _unreachable(self, velocity: Velocity, legs: npt.NDArray[np.intp], start: Array | None) -> str:
        """'' when every sampled point of a step of `legs` is reachable; else the first failure."""
        return self._first_unreachable(self._step_points(velocity, legs, start), legs)

    def _first_unreachable(self, pts: Array, legs: npt.NDArray[np.intp]) -> str:
        """'' when every point of `pts` (n, m, 3) (walking frame; for each of `legs` its swing's
        `_CHECK_SAMPLES` points, then its stance's if any) is reachable; else the first failure."""
        n, m, _ = pts.shape
        body = self.offset.to_body(pts.reshape(-1, 3)).reshape(n, m, 3)
        for leg, idx in self.robot.groups:
            # (One leg file for all six, the usual robot: every leg is in it, without `np.isin`.)
            sel = np.ones(len(legs), dtype=bool) if len(idx) == 6 else np.isin(legs, idx)
            if not sel.any():
                continue
            k = legs[sel]
            p = body[sel] - self.robot.mount_position[k][:, None]
            local = np.einsum("kji,kmj->kmi", self.robot.mount_rotation[k], p)
            # The θ3 each leg holds now first: nearly always enough, and a fortieth of the work.
            sol = leg.ik(local, self.theta3[k][:, None])
            ok = sol.reason == 0
            reason = sol.reason
            if self.policy != "hold" and not ok.all():
                # A policy that chooses θ3 may use another: some θ3 must reach each point.
                i, j = np.nonzero(~ok)
                wide = leg.ik(local[i, j][:, None, :], _CHECK_THETA3)
                ok[i, j] = np.any(wide.reason == 0, axis=-1)
            if not ok.all():
                i, j = np.argwhere(~ok)[0]
                part = "swing" if j < _CHECK_SAMPLES else "stance"
                why = Reason(int(reason[i, j])).message
                return f"leg {k[i] + 1} ({self.robot.names[k[i]]}) in its {part}: {why}"
        return ""

    def _feasible_scale(self, velocity: Velocity) -> tuple[float, str]:
        """The largest scale (≤ 1) of `velocity` at which every leg's step is reachable."""
        legs = np.arange(6)
        why = self._unreachable(velocity, legs, None)
        if not why:
            return 1.0, ""
        lo, hi = 0.0, 1.0
        if self._unreachable(Velocity(), legs, None):
            return 0.0, f"no step is possible in place: {why}"
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            if self._unreachable(velocity.scaled(mid), legs, None):
                hi = mid
            else:
                lo = mid
        # Stay a tenth inside the edge: the check samples each path at a few points, and the
        # body speeds up and slows down between steady strides.
        lo *= SCALE_MARGIN
        stride = math.hypot(velocity.vx, velocity.vy) * self.gait.stance_s * 1e3
        if stride > 0.0:
            return lo, f"stride scaled to {lo:.0%} ({stride:.1f} -> {stride * lo:.1f} mm): {why}"
        turn = abs(math.degrees(velocity.yaw_rate))
        return lo, f"turn rate scaled to {lo:.0%} ({turn:.1f} -> {turn * lo:.1f} deg/s): {why}"

    def _check_swing(self, legs: npt.NDArray[np.intp], *, progress: Array, dt: float) -> None:
        """Check the swings the lifting legs will really take, from their lift-off to the point
        planned for them (while the body changes speed, a stop, that is not the steady step
        `_check_step` saw), at the very points the coming ticks of `dt` put the feet on. A
        swing that would leave the workspace is lowered, by bisection, to the highest step that
        stays inside (down to a shuffle along the ground); `notice` says so."""
        full = self.gait.step_height_mm * 1e-3
        self._height[legs] = full
        ticks = int(min(_MAX_SWING_TICKS, math.ceil(self.gait.swing_s / dt))) if dt > 0 else 0
        s = np.concatenate(
            [
                np.broadcast_to(np.linspace(0.0, 1.0, _CHECK_SAMPLES), (len(legs), _CHECK_SAMPLES)),
                np.minimum(progress[legs, None] + np.arange(ticks)[None, :] * dt / self.gait.swing_s, 1.0),
            ],
            axis=1,
        )
        start, end = self._lift[legs][:, None], self._touchdown[legs][:, None]

        def bad(height: Array) -> npt.NDArray[np.bool_]:
            pts = bezier_swing(start, end, height[:, None], s)
            return np.array(
                [bool(self._first_unreachable(pts[i : i + 1], legs[i : i + 1])) for i in range(len(legs))]
            )

        failing = bad(np.full(len(legs), full))
        if not failing.any():
            return
        lo, hi = np.zeros(len(legs)), np.full(len(legs), full)
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            worse = bad(mid)
            hi, lo = np.where(worse, mid, hi), np.where(worse, lo, mid)
        self._height[legs] = np.where(failing, lo, full)
        k = int(legs[np.argmax(failing)])
        self.notice = (
            f"step of leg {k + 1} ({self.robot.names[k]}) lowered to {self._height[k] * 1e3:.1f} mm: "
            "its full height would leave the workspace"
        )

    def _check_step(self, legs: npt.NDArray[np.intp]) -> None:
        """Check the step the lifting legs are about to take; scale the velocity if it fails."""
        why = self._unreachable(self.velocity, legs, self._lift[legs])
        if not why:
            return
        lo, hi = 0.0, 1.0
        for _ in range(10):
            mid = 0.5 * (lo + hi)
            if self._unreachable(self.velocity.scaled(mid), legs, self._lift[legs]):
                hi = mid
            else:
                lo = mid
        self.velocity = self.velocity.scaled(lo)
        self.scale *= lo
        self.notice = f"step of {why.split(' in its')[0]} scaled to {lo:.0%}: {why}"
