"""What each simulated servo is told and how it answers: the boards' pulses back to shaft angles.

The walker's inputs go the way they go to a board: each leg's calibration turns them into pulse
widths (`app.hexapod.play.pulses_us`, clamped to [min_pulse_us, max_pulse_us]) carried in
quarter microseconds, changed by no more than the leg file's `slew_us_per_s` (the bridge's
slew limit), and the servo turns each pulse back into an angle through the same calibration.
So a calibration mistake (a trim, a direction, a gear ratio) shows in the sim as it would on
the robot. On top of that the leg file's `[servo]` keys model the servo itself:

- **dead band**: a pulse that differs from the one the servo last answered by no more than
  `deadband_us` leaves it where it is;
- **top speed**: the servo's set point moves toward the commanded angle at `top_speed_deg_s`
  at most.

Example:
    >>> from app.hexapod.robot import Robot
    >>> robot = Robot.default()
    >>> servos = ServoBank(robot)
    >>> q = np.zeros((6, 4)); q[0, 0] = math.radians(0.5)   # 5.6 µs: inside the dead band
    >>> _ = servos.command(q); float(servos.target[0, 0])
    0.0
    >>> q[0, 0] = math.radians(2.0); _ = servos.command(q); _ = servos.advance(0.001)
    >>> round(float(servos.sent_us[0, 0]), 2)   # the bridge's slew: 4000 µs/s
    1504.0
    >>> _ = servos.advance(0.01); round(math.degrees(servos.setpoint[0, 0]), 3)  # 22.25 µs
    2.003
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from app.hexapod.play import pulses_us
from app.hexapod.robot import Robot

__all__ = ["QUARTER_US", "ServoBank", "ServoBanks"]

Array = npt.NDArray[np.float64]

QUARTER_US = 0.25
"""The pulse resolution every supported board takes (quarter microseconds on the wire)."""


class ServoBank:
    """The 24 servos of a robot: commanded pulses, held pulses, set points (SI angles).

    Args:
        robot: the robot (each leg's calibration and `[servo]` keys).
        inputs: the shaft angles (6, 4) rad the servos rest at (default: the standing pose).
        rest_offset_us: (6, 4) where within its dead band each servo rests (µs, |·| ≤ band).
    """

    def __init__(
        self,
        robot: Robot,
        inputs: npt.ArrayLike | None = None,
        *,
        rest_offset_us: npt.ArrayLike | None = None,
    ) -> None:
        self.robot = robot
        self.deadband_us = np.array([[leg.spec.servo.deadband_us] * 4 for leg in robot.legs])
        self.speed = np.array([[math.radians(leg.spec.servo.top_speed_deg_s)] * 4 for leg in robot.legs])
        # Each servo's calibration, (6, 4): `Leg.inputs_from_pulses_us` is (pulse − centre) / gain
        # channel by channel, so one array operation gives every leg's angles to the bit.
        self._pulse_centre = np.empty((6, 4))
        self._pulse_gain = np.empty((6, 4))
        for leg, idx in robot.groups:
            self._pulse_centre[idx] = leg.pulse_centre_us
            self._pulse_gain[idx] = leg.pulse_gain_us_per_rad
        slew = np.array([[leg.spec.limits.slew_us_per_s] * 4 for leg in robot.legs])
        self.slew_us_per_s = np.where(slew > 0.0, slew, np.inf)  # 0: unlimited
        q = np.zeros((6, 4)) if inputs is None else np.asarray(inputs, dtype=float)
        offset = np.zeros((6, 4)) if rest_offset_us is None else np.asarray(rest_offset_us, dtype=float)
        self.wanted_us = _quarter(pulses_us(robot, q))
        self.sent_us = self.wanted_us.copy()
        self.held_us = self.sent_us + np.clip(offset, -self.deadband_us, self.deadband_us)
        self.target = self.angles(self.held_us)
        self.setpoint = self.target.copy()
        self._dt = math.nan
        self._slew_step = self._speed_step = np.zeros((6, 4))
        self.still = True
        """True while every pulse and set point has arrived (a physics step has nothing to move)."""

    def angles(self, pulses: Array) -> Array:
        """The shaft angles (6, 4) rad each leg's calibration gives these pulses (µs)."""
        return (pulses - self._pulse_centre) / self._pulse_gain

    def command(self, inputs: npt.ArrayLike) -> Array:
        """Send the walker's inputs (6, 4) rad as the boards would; returns the pulses asked (µs)."""
        self.wanted_us = _quarter(pulses_us(self.robot, inputs))
        self._hear()
        self.still = False
        return self.wanted_us

    def advance(self, dt: float) -> Array:
        """Slew the pulses toward the asked ones and the set points toward their angles by dt.

        Returns the set points (6, 4) rad.
        """
        if self.still:  # most physics steps of a tick: everything has arrived
            return self.setpoint
        if dt != self._dt:  # the steps of dt (the same every call of a walk)
            self._dt, self._slew_step, self._speed_step = dt, self.slew_us_per_s * dt, self.speed * dt
        if (self.sent_us != self.wanted_us).any():
            step = self._slew_step
            self.sent_us = self.sent_us + _clip(self.wanted_us - self.sent_us, step)
            self._hear()
        self.setpoint = self.setpoint + _clip(self.target - self.setpoint, self._speed_step)
        self.still = bool((self.sent_us == self.wanted_us).all() and (self.setpoint == self.target).all())
        return self.setpoint

    def plan(self, steps: int, dt: float) -> Array:
        """The set points (steps, 24) rad of the next `steps` physics steps of dt each.

        Row i is what `advance(dt)` returns at step i, to the bit; once everything has arrived
        the rows repeat the set point (nothing here depends on the simulated state: a walk's
        controls are known before it is stepped). The same arithmetic as `advance`, done in
        place on flat buffers, the set points written straight into the rows: a tick's steps
        cost a fraction of as many `advance` calls.
        """
        out = np.empty((steps, 24))
        i = 0
        if not self.still and steps > 0:
            if dt != self._dt:
                self._dt, self._slew_step, self._speed_step = dt, self.slew_us_per_s * dt, self.speed * dt
            slew, low_slew = self._slew_step.reshape(24), -self._slew_step.reshape(24)
            speed, low_speed = self._speed_step.reshape(24), -self._speed_step.reshape(24)
            band = self.deadband_us.reshape(24)
            wanted = self.wanted_us.reshape(24)
            sent = self.sent_us.reshape(24).copy()
            held = self.held_us.reshape(24).copy()
            target = self.target.reshape(24).copy()
            setpoint = self.setpoint.reshape(24)
            d = np.empty(24)
            moved = np.empty(24, dtype=bool)
            moving = bool((sent != wanted).any())
            still = False
            while i < steps and not still:
                if moving:
                    # sent + _clip(wanted − sent, slew), then `_hear`.
                    np.subtract(wanted, sent, out=d)
                    np.minimum(np.maximum(d, low_slew, out=d), slew, out=d)
                    np.add(sent, d, out=sent)
                    np.greater(np.abs(np.subtract(sent, held, out=d), out=d), band, out=moved)
                    if moved.any():
                        np.copyto(held, sent, where=moved)
                        target = self.angles(held.reshape(6, 4)).reshape(24)
                    moving = bool((sent != wanted).any())
                row = out[i]
                np.subtract(target, setpoint, out=d)
                np.minimum(np.maximum(d, low_speed, out=d), speed, out=d)
                np.add(setpoint, d, out=row)
                setpoint = row
                i += 1
                still = not moving and bool((setpoint == target).all())
            self.sent_us = sent.reshape(6, 4)
            self.held_us = held.reshape(6, 4)
            self.target = target.reshape(6, 4)
            self.setpoint = setpoint.reshape(6, 4).copy()
            self.still = still
        out[i:] = self.setpoint.reshape(24)
        return out

    def _hear(self) -> None:
        """The servo takes a new pulse only when it leaves the dead band around the last one."""
        moved = np.abs(self.sent_us - self.held_us) > self.deadband_us
        if moved.any():
            self.held_us = np.where(moved, self.sent_us, self.held_us)
            self.target = self.angles(self.held_us)


class ServoBanks:
    """Several robots' servo banks told the same commands and stepped together: a leading axis
    of banks (one per seed), so one numpy loop plans every bank's set points.

    Each bank's rows are what its own `ServoBank.plan` gives, to the bit: the same arithmetic
    on the same values, a bank that has arrived left as it is while the others still move.
    `store` writes the banks' state back into the `ServoBank`s they were taken from.

    Example:
        >>> from app.hexapod.robot import Robot
        >>> robot = Robot.default()
        >>> one, two = ServoBank(robot), ServoBank(robot, rest_offset_us=np.full((6, 4), 3.0))
        >>> banks = ServoBanks([one, two])
        >>> q = np.full((6, 4), math.radians(2.0))
        >>> banks.command(q); rows = banks.plan(40, 0.0005)
        >>> solo = ServoBank(robot, rest_offset_us=np.full((6, 4), 3.0)); _ = solo.command(q)
        >>> rows.shape, bool(np.array_equal(rows[1], solo.plan(40, 0.0005)))
        ((2, 40, 24), True)
    """

    def __init__(self, banks: list[ServoBank]) -> None:
        self.banks = banks
        first = banks[0]
        self.robot = first.robot
        self._centre, self._gain = first._pulse_centre.reshape(24), first._pulse_gain.reshape(24)
        self.deadband_us = np.stack([b.deadband_us.reshape(24) for b in banks])
        self.slew_us_per_s = np.stack([b.slew_us_per_s.reshape(24) for b in banks])
        self.speed = np.stack([b.speed.reshape(24) for b in banks])
        self.wanted_us = np.stack([b.wanted_us.reshape(24) for b in banks])
        self.sent_us = np.stack([b.sent_us.reshape(24) for b in banks])
        self.held_us = np.stack([b.held_us.reshape(24) for b in banks])
        self.target = np.stack([b.target.reshape(24) for b in banks])
        self.setpoint = np.stack([b.setpoint.reshape(24) for b in banks])
        self.still = np.array([b.still for b in banks])
        self._dt = math.nan
        self._slew_step = self._speed_step = np.zeros_like(self.speed)

    def command(self, inputs: npt.ArrayLike) -> None:
        """Send the same walker inputs (6, 4) rad to every bank (`ServoBank.command`)."""
        wanted = _quarter(pulses_us(self.robot, inputs)).reshape(24)
        self.wanted_us = np.broadcast_to(wanted, self.sent_us.shape).copy()
        moved = np.abs(self.sent_us - self.held_us) > self.deadband_us
        if moved.any():
            self.held_us = np.where(moved, self.sent_us, self.held_us)
            self.target = self._angles(self.held_us)
        self.still[:] = False

    def _angles(self, pulses: Array) -> Array:
        return (pulses - self._centre) / self._gain

    def plan(self, steps: int, dt: float) -> Array:
        """The set points (banks, steps, 24) rad of the next `steps` physics steps of dt each."""
        n = len(self.banks)
        out = np.empty((n, steps, 24))
        i = 0
        active = ~self.still
        if active.any() and steps > 0:
            if dt != self._dt:
                self._dt, self._slew_step, self._speed_step = dt, self.slew_us_per_s * dt, self.speed * dt
            slew, low_slew = self._slew_step, -self._slew_step
            speed, low_speed = self._speed_step, -self._speed_step
            band, wanted = self.deadband_us, self.wanted_us
            sent, held, target = self.sent_us.copy(), self.held_us.copy(), self.target
            setpoint = self.setpoint
            d = np.empty((n, 24))
            moved = np.empty((n, 24), dtype=bool)
            moving = (sent != wanted).any(axis=1).tolist()
            any_moving, all_moving = any(moving), all(moving)
            all_active = bool(active.all())
            hold = ~active[:, None]
            # Python bools between the steps: each numpy reduction costs more than the
            # arithmetic on these few values.
            while i < steps:
                if any_moving:
                    # A bank whose pulse has arrived moves by zero here: its values stay as they are.
                    np.subtract(wanted, sent, out=d)
                    np.maximum(d, low_slew, out=d)
                    np.minimum(d, slew, out=d)
                    np.add(sent, d, out=sent)
                    np.subtract(sent, held, out=d)
                    np.abs(d, out=d)
                    np.greater(d, band, out=moved)
                    if moved.any():
                        np.copyto(held, sent, where=moved)
                        target = self._angles(held)
                    np.not_equal(sent, wanted, out=moved)
                    moving = moved.any(axis=1).tolist()
                    any_moving, all_moving = any(moving), all(moving)
                row = out[:, i]
                np.subtract(target, setpoint, out=d)
                np.maximum(d, low_speed, out=d)
                np.minimum(d, speed, out=d)
                np.add(setpoint, d, out=row)
                if not all_active:
                    # A bank that had arrived keeps its set point as it was (not even −0 turned +0).
                    np.copyto(row, setpoint, where=hold)
                setpoint = row
                i += 1
                if not all_moving:
                    arrived = (setpoint == target).all(axis=1)
                    arrived &= ~np.array(moving)
                    if arrived.any():
                        active &= ~arrived
                        if not active.any():
                            break
                        all_active = False
                        hold = ~active[:, None]
            self.sent_us, self.held_us, self.target = sent, held, target
            self.setpoint = setpoint.copy()
            self.still = ~active
        out[:, i:] = self.setpoint[:, None, :]
        return out

    def store(self) -> None:
        """Write every bank's pulses, set points and stillness back into its `ServoBank`."""
        for k, b in enumerate(self.banks):
            b.wanted_us = self.wanted_us[k].reshape(6, 4).copy()
            b.sent_us = self.sent_us[k].reshape(6, 4).copy()
            b.held_us = self.held_us[k].reshape(6, 4).copy()
            b.target = self.target[k].reshape(6, 4).copy()
            b.setpoint = self.setpoint[k].reshape(6, 4).copy()
            b.still = bool(self.still[k])


def _clip(x: Array, limit: Array) -> Array:
    """`np.clip(x, -limit, limit)`, the same values, without its overhead on a (6, 4) array."""
    return np.minimum(np.maximum(x, -limit), limit)


def _quarter(pulses: Array) -> Array:
    return np.rint(pulses / QUARTER_US) * QUARTER_US
