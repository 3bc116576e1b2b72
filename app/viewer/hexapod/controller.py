"""The one object that owns the hexapod's state in the app, and its gait clock.

Every widget talks to the controller; the controller pushes a `HexFrame` to its listeners (the
scene, the panels, the plots, the boards). State changes from every browser and the gait clock
are serialised under one lock. The gait clock (`Clock`, 50 Hz by default) steps the
`app.hexapod.Walker` while walking; a body-pose change while standing is solved at once.

A body pose that some leg cannot reach is refused before anything moves: the body stays where
it was, the legs that cannot reach it are tinted red in the scene and the refusal names the
first of them. A walker that stops on a refused tick (its `fault`) stops the walk the same way.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from app.hexapod.bodyik import pose_ranges, solve_pose
from app.hexapod.frames import BodyPose
from app.hexapod.gait import Gait
from app.hexapod.robot import Robot
from app.hexapod.stability import analyse
from app.hexapod.walker import GAITS, Tick, Velocity, Walker
from app.viewer.hexapod.clock import Clock

__all__ = ["GAITS", "MARGIN_LOW_M", "VELOCITY_LIMITS", "HexFrame", "HexapodController"]

VELOCITY_LIMITS = (0.1, math.radians(90.0))
"""The largest |vx|, |vy| (m/s) and |yaw rate| (rad/s) the panel and the keys command."""

Array = npt.NDArray[np.float64]

MARGIN_LOW_M = 0.005
"""Below this static stability margin the polygon turns amber (red below zero)."""


@dataclasses.dataclass(frozen=True)
class HexFrame:
    """Everything the app shows at one moment (SI units)."""

    seq: int
    source: str
    """What caused it: `tick`, `pose`, `gait`, `velocity`, `start`, `stop`, `reset`, `estop`."""
    walking: bool
    tick: Tick
    """The walker's last good tick: body pose, feet, contact, inputs, stability."""
    gait: Gait
    """The gait table in force."""
    offset: BodyPose
    """The body's pose over its walking frame (standing height and attitude + the user's pose)."""
    command: Velocity
    """The commanded velocity (the walker approaches it, scaled down if a step is too long)."""
    reachable: npt.NDArray[np.bool_]
    """(6,) legs that reach the pose last asked for (False tints the leg red)."""
    refusal: str
    """Why the last pose asked for was refused, or why the walk stopped ('' when neither)."""
    joints: dict[str, Array]
    """Every URDF joint's value per leg, (6,) arrays, for the scene."""
    stroke_margin: Array
    """(6,) each leg's smallest stroke margin over its four channels (rad)."""
    min_margin_m: float | None
    """The smallest stability margin over the last gait cycle while walking."""
    standing_z: float

    @property
    def margin_m(self) -> float:
        """The static stability margin now (m)."""
        return float(self.tick.stability.margin)

    @property
    def margin_low_m(self) -> float:
        """The amber threshold of the margin."""
        return MARGIN_LOW_M

    @property
    def velocity(self) -> Velocity:
        """Alias of the commanded velocity, for the widgets."""
        return self.command

    @property
    def notes(self) -> tuple[str, ...]:
        """The walker's notice (a stride scaled down), if any."""
        return (self.tick.notice,) if self.tick.notice else ()

    @property
    def offset_mm_deg(self) -> tuple[float, ...]:
        """The user's body pose (offset from standing) in mm and degrees, as the panel shows it."""
        o = self.offset
        return BodyPose(o.x, o.y, o.z - self.standing_z, o.roll, o.pitch, o.yaw).mm_deg()

    @property
    def speed_text(self) -> str:
        """The body's speed now, for the velocity folder."""
        v = self.tick.velocity
        return f"now: {math.hypot(v.vx, v.vy) * 1e3:.1f} mm/s, {math.degrees(v.yaw_rate):.1f} °/s"


Listener = Callable[[HexFrame], None]


class HexapodController:
    """Owns the walker, the body pose, the gait and the command; publishes under one lock.

    Args:
        robot: the robot.
        rate_hz: the gait clock's rate.
        gait: the starting gait's name.
        policy: the θ3 policy (`app.hexapod.theta3.POLICIES`).
    """

    def __init__(
        self, robot: Robot, *, rate_hz: float = 50.0, gait: str = "tripod", policy: str = "force"
    ) -> None:
        self.robot = robot
        self.lock = threading.RLock()
        self._listeners: list[Listener] = []
        self._seq = 0
        self._policy = policy
        self._gait = GAITS[gait]
        self._command = Velocity(self._gait.speed_mm_s * 1e-3)
        self._walking = False
        self._stopping = False
        self._next_gait: Gait | None = None
        """A gait change waiting for the walk to stop (it then walks on if `_resume`)."""
        self._resume = False
        self._debt = 0.0
        self._margins: list[tuple[float, float]] = []
        self._walker = self._new_walker(robot.standing_pose)
        self._reachable = np.ones(6, dtype=bool)
        self._refusal = ""
        self._ranges: str | None = None
        self._frame = self._make(self._standing_tick(), source="reset")
        self.clock = Clock(self._on_tick, rate_hz=rate_hz)
        self.clock.start()

    # ------------------------------------------------------------------ state
    @property
    def frame(self) -> HexFrame:
        """The current frame."""
        return self._frame

    def subscribe(self, listener: Listener, *, replay: bool = True) -> Callable[[], None]:
        """Call `listener(frame)` after every change (under the lock); returns an unsubscribe."""
        with self.lock:
            self._listeners.append(listener)
            if replay:
                listener(self._frame)

        def unsubscribe() -> None:
            with self.lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def ranges_markdown(self) -> str:
        """The body-pose range of each axis reachable from the standing pose, the others held."""
        if self._ranges is None:
            rows = ["| axis | from | to |", "|---|---|---|"]
            for axis, r in pose_ranges(self.robot, policy="hold").items():
                lo, hi = r.in_units()
                unit = "mm" if axis in ("x", "y", "z") else "°"
                rows.append(f"| {axis} | {lo:+.1f} {unit} | {hi:+.1f} {unit} |")
            self._ranges = "\n".join(rows)
        return self._ranges

    def close(self) -> None:
        """Stop the gait clock."""
        self.clock.close()

    # ------------------------------------------------------------------ commands
    def start(self) -> HexFrame:
        """Start walking with the commanded velocity (after a stop on a fault: from where it stood)."""
        with self.lock:
            if self._walking:
                # Stopping for a gait change: let the stop finish (it walks on by itself).
                if self._next_gait is None:
                    self._stopping = False
                    self._walker.command(self._command)  # (ends the walker's stop)
                return self._frame
            # A fresh walker from where the body stands: every foot down, the clock at zero.
            old = self._walker
            self._walker = self._new_walker(old.offset, frame=old.frame, feet=old.feet, theta3=old.theta3)
            self._walker.command(self._command)
            self._walking, self._stopping = True, False
            self._debt = 0.0
            self._margins.clear()
            self._refusal = ""
            self._reachable = np.ones(6, dtype=bool)
            return self._publish(self._walker.step(0.0), source="start")

    def stop(self) -> HexFrame:
        """The walker's own stop (`Walker.stop`): slow to a halt, each leg one checked step to its
        standing point, then every foot down; the walk ends once the walker is `standing`."""
        with self.lock:
            if self._walking:
                self._stopping = True
                self._walker.stop()
                self._resume = False  # a gait change under way still applies, but it stands
            return self._frame

    def set_gait(
        self,
        *,
        name: str | None = None,
        duty: float | None = None,
        step_height_m: float | None = None,
        stride_m: float | None = None,
        period_s: float | None = None,
    ) -> HexFrame:
        """Change the gait table or its parameters; the command keeps its share of the nominal speed.

        Raises:
            ValueError: an unknown gait or a parameter out of range (one line).
        """
        with self.lock:
            gait = self._gait if self._next_gait is None else self._next_gait
            if name is not None and name != gait.name:
                if name not in GAITS:
                    raise ValueError(f"unknown gait {name!r}: use one of {', '.join(GAITS)}")
                # A gait is its whole table (period, duty, step height, stride), as the command
                # line walks it; only the parameters given here change it.
                gait = GAITS[name]
            changes: dict[str, float] = {}
            if duty is not None:
                changes["duty_factor"] = duty
            if step_height_m is not None:
                changes["step_height_mm"] = step_height_m * 1e3
            if stride_m is not None:
                changes["stride_mm"] = stride_m * 1e3
            if period_s is not None:
                changes["period_s"] = period_s
            gait = gait.with_params(**changes)
            old = (self._gait if self._next_gait is None else self._next_gait).speed_mm_s
            new = gait.speed_mm_s
            if old > 0:
                self._command = self._command.scaled(new / old)
            if self._walking and not _same_steps(gait, self._walker.gait):
                # New phases or step height under feet in mid-swing would make them jump: the
                # walk stops, the gait changes while standing, and the walk goes on.
                self._next_gait = gait
                self._resume = not self._stopping
                self._stopping = True
                self._walker.stop()
                return self._publish(self._frame.tick, source="gait")
            self._gait = gait
            self._next_gait = None
            self._walker.set_gait(gait)
            if self._walking and self._stopping:
                self._walker.stop()  # (a new table re-plans the steps; the stop goes on)
            else:
                self._walker.command(self._command if self._walking else Velocity())
            return self._publish(self._frame.tick, source="gait")

    def set_velocity(self, vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float) -> HexFrame:
        """Command a body velocity (walking frame); the walker approaches it smoothly."""
        values = (vx_m_s, vy_m_s, yaw_rate_rad_s)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"velocity must be finite, got {values}")
        with self.lock:
            self._command = Velocity(*values)
            if self._walking and not self._stopping:
                self._walker.command(self._command)
            return self._publish(self._frame.tick, source="velocity")

    def nudge(self, *, dvx_m_s: float = 0.0, dvy_m_s: float = 0.0, dyaw_rad_s: float = 0.0) -> HexFrame:
        """Step the commanded velocity (the keyboard's keys), within `VELOCITY_LIMITS`; a
        non-zero command while standing starts the walk."""
        with self.lock:
            c = self._command
            vx_max, yaw_max = VELOCITY_LIMITS
            self.set_velocity(
                _clamp(round(c.vx + dvx_m_s, 6), vx_max),
                _clamp(round(c.vy + dvy_m_s, 6), vx_max),
                _clamp(round(c.yaw_rate + dyaw_rad_s, 6), yaw_max),
            )
            if not self._walking and not _still(self._command):
                return self.start()
            return self._frame

    def emergency_stop(self, why: str) -> HexFrame:
        """Stop the walk where it is, at once (E-STOP, a board that stopped): no slowing down and no
        landing, so the drawn robot stands still as the servos went off; `why` is shown as the
        refusal. Start walks again from there, as after a refused tick."""
        with self.lock:
            if self._next_gait is not None:
                self._gait, self._next_gait = self._next_gait, None
            self._resume = False
            if not self._walking:
                return self._frame
            self._walking = self._stopping = False
            self._refusal = why
            return self._publish(dataclasses.replace(self._frame.tick, velocity=Velocity()), source="estop")

    def halt(self) -> HexFrame:
        """Stop the walk and zero the command (the keyboard's stop key)."""
        with self.lock:
            self._command = Velocity()
            self.stop()
            return self._publish(self._frame.tick, source="velocity")

    def set_offset(self, pose: BodyPose) -> HexFrame:
        """Move the body over its walking frame to `pose` (z is the height), feet planted.

        A pose some leg cannot reach is refused: nothing moves, those legs are marked.
        """
        if not all(math.isfinite(v) for v in pose.values()):
            raise ValueError(f"body pose must be finite, got {pose}")
        with self.lock:
            walker = self._walker
            saved = walker.offset
            walker.offset = pose
            world = walker.body_pose()
            walker.offset = saved
            sol = solve_pose(self.robot, world, walker.feet, policy=self._policy, theta3=walker.theta3)
            self._reachable = sol.reachable.copy()
            if not sol.ok:
                self._refusal = f"body pose refused: {sol.refusal()}"
                return self._publish(self._frame.tick, source="pose")
            self._refusal = ""
            walker.set_offset(pose)
            if not self._walking:
                return self._publish(self._standing_tick(), source="pose")
            return self._publish(self._frame.tick, source="pose")

    def set_offset_mm_deg(self, values: npt.ArrayLike) -> HexFrame:
        """`set_offset` from x, y, z (mm, z from the standing height) and roll, pitch, yaw (degrees)."""
        p = BodyPose.from_mm_deg(values)
        return self.set_offset(p.replace(z=p.z + self.robot.height))

    def set_offset_matrix(self, body_world: Array) -> HexFrame:
        """`set_offset` from the body's world transform (4, 4), as the pose gizmo gives it."""
        T = np.asarray(body_world, dtype=float)
        with self.lock:
            x, y, yaw = self._walker.frame
        c, s = math.cos(yaw), math.sin(yaw)
        d = T[:3, 3] - (x, y, 0.0)
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ T[:3, :3]  # into the walking frame
        roll, pitch, yaw_off = _rpy(R)
        return self.set_offset(
            BodyPose(c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2], roll, pitch, yaw_off)
        )

    def reset_pose(self) -> HexFrame:
        """Back to the standing pose on the spot (a walk stops)."""
        with self.lock:
            self._walking = self._stopping = False
            if self._next_gait is not None:
                self._gait, self._next_gait = self._next_gait, None
            self._walker = self._new_walker(self.robot.standing_pose)
            self._reachable = np.ones(6, dtype=bool)
            self._refusal = ""
            return self._publish(self._standing_tick(), source="reset")

    # ------------------------------------------------------------------ the clock
    def _on_tick(self, dt: float) -> None:
        with self.lock:
            if not self._walking:
                return
            walker = self._walker
            period = 1.0 / self.clock.rate_hz
            # The gait advances in whole clock periods: a late tick (a loaded machine) catches
            # up in a few regular steps instead of one long one, so the walk does not depend on
            # the machine's load; more than _CATCH_UP periods behind, the walk slows down instead.
            self._debt = min(self._debt + dt, _CATCH_UP * period)
            steps = max(1, int(self._debt / period + 1e-9))
            self._debt = max(0.0, self._debt - steps * period)
            for _ in range(steps):
                tick = walker.step(period)
                if tick.fault or (self._stopping and walker.standing):
                    break
            if tick.fault:
                self._walking = self._stopping = False
                self._refusal = tick.fault
                self._reachable = tick.solution.reachable.copy()
            elif self._stopping and walker.standing:
                # Every foot down on its standing point, at rest: the walk is over.
                self._walking = self._stopping = False
                self._publish(self._standing_tick(), source="stop")
                if self._next_gait is not None:
                    self._gait, self._next_gait = self._next_gait, None
                    if self._resume:
                        self.start()
                return
            self._publish(tick, source="tick")

    # ------------------------------------------------------------------ internals
    def _new_walker(
        self,
        offset: BodyPose,
        *,
        frame: Array | None = None,
        feet: Array | None = None,
        theta3: Array | None = None,
    ) -> Walker:
        walker = Walker(self.robot, self._gait, velocity=Velocity(), policy=self._policy, offset=offset)
        if frame is not None:
            walker.frame = frame.copy()
        if feet is not None:
            walker.feet = feet.copy()
        if theta3 is not None:
            walker.theta3 = theta3.copy()
        return walker

    def _standing_tick(self) -> Tick:
        """The body over its feet as they are, the feet on the ground in contact (the walker's own
        first tick would lift some)."""
        walker = self._walker
        sol = solve_pose(
            self.robot, walker.body_pose(), walker.feet, policy=self._policy, theta3=walker.theta3
        )
        if sol.ok:
            walker.theta3 = sol.theta3
        contact = walker.feet[:, 2] <= 0.0
        return Tick(
            t=walker.t,
            pose=sol.pose,
            contact=contact,
            solution=sol,
            stability=analyse(self.robot, sol, contact),
            velocity=Velocity(),
            scale=1.0,
            notice="",
            fault="",
        )

    def _publish(self, tick: Tick, *, source: str) -> HexFrame:
        self._frame = self._make(tick, source=source)
        for listener in list(self._listeners):
            listener(self._frame)
        return self._frame

    def _make(self, tick: Tick, *, source: str) -> HexFrame:
        q = tick.solution.inputs
        joints: dict[str, Array] = {}
        stroke = np.empty(6)
        for leg, idx in self.robot.groups:
            for name, values in leg.joint_positions(q[idx]).items():
                joints.setdefault(name, np.empty(6))[idx] = values
            stroke[idx] = leg.margins(q[idx]).stroke.min(axis=-1)
        margin = float(tick.stability.margin)
        low = None
        if self._walking:
            self._margins.append((tick.t, margin))
            horizon = tick.t - self._gait.period_s
            self._margins = [(t, m) for t, m in self._margins if t >= horizon]
            low = min(m for _, m in self._margins)
        self._seq += 1
        return HexFrame(
            seq=self._seq,
            source=source,
            walking=self._walking,
            tick=tick,
            gait=self._gait if self._next_gait is None else self._next_gait,
            offset=self._walker.offset,
            command=self._command,
            reachable=self._reachable.copy(),
            refusal=self._refusal,
            joints=joints,
            stroke_margin=stroke,
            min_margin_m=low,
            standing_z=self.robot.height,
        )


_CATCH_UP = 2
"""Most gait steps one clock tick may take to catch up after the machine fell behind."""
_STILL_M_S = 0.2e-3
_STILL_RAD_S = math.radians(0.2)


def _same_steps(a: Gait, b: Gait) -> bool:
    """The two gaits put every foot at the same place at every moment, for the same velocity."""
    return (a.lift_phase, a.duty_factor, a.period_s, a.step_height_mm) == (
        b.lift_phase,
        b.duty_factor,
        b.period_s,
        b.step_height_mm,
    )


def _clamp(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


def _still(v: Velocity) -> bool:
    """Slow enough to stand: the walker eases the velocity toward zero, never exactly reaching it."""
    return math.hypot(v.vx, v.vy) < _STILL_M_S and abs(v.yaw_rate) < _STILL_RAD_S


def _rpy(R: Array) -> tuple[float, float, float]:
    """Roll, pitch, yaw of `R = Rz(yaw)·Ry(pitch)·Rx(roll)` (`app.hexapod.frames.rotation_rpy`)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    return math.atan2(float(R[2, 1]), float(R[2, 2])), pitch, math.atan2(float(R[1, 0]), float(R[0, 0]))
