"""The robot in MuJoCo, stepped: assemble at rest, drive the servos, read pose, feet and forces.

`Simulator` owns one `MjModel`/`MjData` pair (not thread-safe: one owner steps it). It starts
the robot in its standing pose with every joint at the value the kinematics gives, lets the
loops settle with gravity off and the body held (a model started with open loops snaps shut
and throws itself), then releases it. `drive(inputs, dt)` sends one walker tick to the servos
(`ServoBank`) and steps the physics for dt seconds (the Physics view's tick); `step_ticks`
steps several ticks' set points in one `mujoco.rollout` call and hands back what each tick
left (`Ticks`: time, `qpos`, sensor data), which `read` turns into the figures' readings
(a walk: `app.physics.walk`).

Example:
    >>> from app.hexapod.robot import Robot
    >>> sim = Simulator(Robot.default())
    >>> sim.drive(sim.standing_inputs, 0.1)
    >>> sim.loop_gap() < 1e-6, abs(sim.body_pose().z - 0.042) < 0.003
    (True, True)
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import mujoco.rollout
import numpy as np
import numpy.typing as npt

from app.hexapod.bodyik import solve_pose
from app.hexapod.frames import BodyPose
from app.hexapod.robot import Robot
from app.kinematics.joints import JOINT_NAMES
from app.model.urdf import FOOT_LINK, ROOT_LINK
from app.physics.mjcf import FOOT_RADIUS, GROUND_TOUCH, ModelOptions, mjcf_text, name_of
from app.physics.servo import ServoBank

__all__ = ["ASSEMBLE_S", "STEPPINGS", "Readings", "SimulationDiverged", "Simulator", "Ticks", "body_pose_of"]

Array = npt.NDArray[np.float64]

ASSEMBLE_S = 0.05
"""Time (s) the loops settle with gravity off and the body held, before release."""
STEPPINGS = ("rollout", "loop")
"""How `Simulator.drive` steps a tick: in C through `mujoco.rollout`, or from Python."""
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CTRL = mujoco.mjtState.mjSTATE_CTRL.value
_BAD_WARNINGS = np.array(
    [
        int(w)
        for w in (
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQPOS,
        )
    ]
)
"""The warnings of a state MuJoCo found non-finite (and reset)."""
SATURATED = 0.999
"""A servo whose force is at this share of its limit counts as saturated."""


@dataclasses.dataclass(frozen=True)
class Ticks:
    """What a run of walker ticks left at the end of each tick: the raw state and sensor data.

    Row i is the simulated time, `qpos` and `sensordata` after tick i's last physics step (the
    sensor data, like `MjData`'s positions and contacts after `mj_step`, are those that step
    computed at its start), and how many of the tick's steps had a servo at its torque limit.
    """

    time: Array
    """(T,) simulated seconds since release."""
    qpos: Array
    """(T, nq)"""
    sensors: Array
    """(T, nsensordata)"""
    saturated: npt.NDArray[np.int64]
    """(T,) physics steps of the tick after which any servo gave its full torque."""

    def __len__(self) -> int:
        return len(self.time)


@dataclasses.dataclass(frozen=True)
class Readings:
    """`Ticks` read as the figures need them (T ticks, SI, world frame)."""

    inputs: Array
    """(T, 6, 4) the simulated input-shaft angles (rad)."""
    feet: Array
    """(T, 6, 3) the foot points (the ground at z = -FOOT_RADIUS)."""
    forces: Array
    """(T, 6, 3) the ground's force on each foot (N)."""
    torques: Array
    """(T, 6, 4) each servo's torque (N·m)."""
    saturated: npt.NDArray[np.bool_]
    """(T, 6, 4) servos at their torque limit."""
    gap: Array
    """(T,) the widest loop cut (m)."""
    belly: npt.NDArray[np.bool_]
    """(T,) the body or a servo stack touches the ground."""


class SimulationDiverged(RuntimeError):
    """The simulated state turned non-finite (a one-line message with the time)."""


_WARNINGS: list[str] = []
"""MuJoCo's latest warning texts: its default handler prints them on stderr, which would break
the one-line errors; `drive` turns an unstable step into `SimulationDiverged` instead."""


def body_pose_of(qpos: npt.ArrayLike) -> BodyPose:
    """The body's pose in a state's `qpos` (z above the plane of the standing foot points)."""
    x0, y0, z0, w, x, y, z = np.asarray(qpos[:7], dtype=float).tolist()  # type: ignore[index]
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return BodyPose(x0, y0, z0 - FOOT_RADIUS, roll, pitch, yaw)


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """The index of a named element of the model (the names are ours: they exist)."""
    return int(mujoco.mj_name2id(model, kind, name))


def _note_warning(text: str) -> None:
    _WARNINGS[:] = [" ".join(str(text).split())]


class Simulator:
    """One robot in MuJoCo, standing at rest after `__init__`.

    Args:
        robot: the robot.
        options: timestep, solver, torque scale.
        seed: where within its dead band each servo starts (a real servo rests anywhere in it).
        start: where on the ground the body starts (x, y and yaw; default the origin).
        stepping: "rollout" (MuJoCo steps each tick in C) or "loop" (one `mj_step` call from
            Python per physics step); the two give the same state to the bit.
    """

    def __init__(
        self,
        robot: Robot,
        options: ModelOptions | None = None,
        *,
        seed: int = 0,
        start: BodyPose | None = None,
        stepping: str = "rollout",
    ) -> None:
        if stepping not in STEPPINGS:
            raise ValueError(f"stepping must be one of {', '.join(STEPPINGS)}, got {stepping!r}")
        self.stepping = stepping
        self.robot = robot
        self.options = options or ModelOptions()
        mujoco.set_mju_user_warning(_note_warning)
        try:
            self.model = mujoco.MjModel.from_xml_string(mjcf_text(robot, self.options))
        except ValueError as exc:  # MuJoCo's compiler: say which part of this robot it cannot take
            text = " ".join(str(exc).split()).removeprefix("Error: ")
            raise ValueError(f"the physics cannot build {robot.name}: {text}") from None
        self.data = mujoco.MjData(self.model)
        m = self.model
        obj = mujoco.mjtObj
        self._qadr = {
            (k, j): int(m.jnt_qposadr[_id(m, obj.mjOBJ_JOINT, name_of(k, j))])
            for k in range(6)
            for j in JOINT_NAMES
        }
        self._input_adr = np.array([[self._qadr[(k, f"input_{c}")] for c in (1, 2, 3, 4)] for k in range(6)])
        self._site_a = np.array([m.eq_obj1id[i] for i in range(m.neq)])
        self._site_b = np.array([m.eq_obj2id[i] for i in range(m.neq)])
        self._feet = np.array([_id(m, obj.mjOBJ_SITE, name_of(k, "foot")) for k in range(6)])
        self._body = _id(m, obj.mjOBJ_BODY, ROOT_LINK)
        self.limit = np.abs(m.actuator_forcerange[:, 1]).reshape(6, 4).copy()
        self._saturation_force = SATURATED * self.limit.reshape(24)
        # The rollout's buffers: the full state, the warm start, the sensor data of a tick.
        self._roller = mujoco.rollout.Rollout(nthread=0)
        self._state = np.empty((1, mujoco.mj_stateSize(m, _FULL)))
        self._warmstart = np.empty((1, m.nv))
        self._sensors = np.empty((1, 0, m.nsensordata))
        self._rollout_steps = 0
        sensor = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)}
        xyz = np.arange(3)

        def at(names: list[str]) -> npt.NDArray[np.intp]:
            """The sensor data addresses (len(names), 3) of three-valued sensors."""
            return np.array([sensor[n] for n in names])[:, None] + xyz

        self._torque_sensors = np.array(
            [sensor[f"{name_of(k, f'input_{c}')}_torque"] for k in range(6) for c in (1, 2, 3, 4)]
        )
        self._foot_pos = at([f"{name_of(k, FOOT_LINK)}_pos" for k in range(6)])
        # Each foot's contact sensor: its contacts' count, then their net force.
        self._foot_found = np.array([sensor[f"{name_of(k, FOOT_LINK)}_force"] for k in range(6)])
        self._foot_force = self._foot_found[:, None] + 1 + xyz
        self._ground_found = sensor[GROUND_TOUCH]
        site = [m.site(i).name for i in range(m.nsite)]
        self._gap_a = at([f"{site[i]}_pos" for i in self._site_a])
        self._gap_b = at([f"{site[i]}_pos" for i in self._site_b])
        self._nq, self._nv = m.nq, m.nv
        # The chunk rollout's buffers (`step_ticks`), sized on first use.
        self._chunk_ctrl = np.empty((1, 0, m.nu))
        self._chunk_state = np.empty((1, 0, self._state.shape[1]))
        self._chunk_sensors = np.empty((1, 0, m.nsensordata))
        self.steps = 0
        """Physics steps since release."""
        self.saturated_steps = 0
        """Physics steps since release after which any servo gave its full torque."""
        rng = np.random.default_rng(seed)
        deadband = np.array([[leg.spec.servo.deadband_us] * 4 for leg in robot.legs])
        offset = rng.uniform(-1.0, 1.0, (6, 4)) * deadband if seed else None
        solution = solve_pose(robot, robot.standing_pose, robot.standing_feet_world)
        self.standing_inputs = solution.inputs.copy()
        self.servos = ServoBank(robot, self.standing_inputs, rest_offset_us=offset)
        self.max_gap = 0.0
        self._assemble(start or BodyPose())

    # ------------------------------------------------------------------ start
    def _assemble(self, start: BodyPose) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        joints = self.robot.joint_positions(self.servos.setpoint)
        for (k, j), adr in self._qadr.items():
            d.qpos[adr] = joints[j][k]
        d.qpos[:3] = (start.x, start.y, self.robot.height + FOOT_RADIUS)
        d.qpos[3:7] = (math.cos(start.yaw / 2), 0.0, 0.0, math.sin(start.yaw / 2))
        hold = d.qpos[:7].copy()
        d.ctrl[:] = self.servos.setpoint.reshape(24)
        gravity = m.opt.gravity.copy()
        m.opt.gravity[:] = 0.0
        try:
            for _ in range(max(1, round(ASSEMBLE_S / m.opt.timestep))):
                mujoco.mj_step(m, d)
                d.qpos[:7] = hold
                d.qvel[:6] = 0.0
        finally:
            m.opt.gravity[:] = gravity
        d.time = 0.0
        self.max_gap = self.loop_gap()
        self.assembly_gap = self.max_gap
        """The loop gap (m) when the robot is released."""

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        """Simulated seconds since release."""
        return float(self.data.time)

    def drive(self, inputs: npt.ArrayLike, dt: float) -> None:
        """Send one tick's inputs (6, 4) rad to the servos and step the physics for `dt` seconds.

        The servos' set points for the whole tick are computed first (`ServoBank.plan`: they do
        not depend on the simulated state), then MuJoCo steps them: in C through
        `mujoco.rollout` (`stepping="rollout"`, the default) or one `mj_step` call per physics
        step from Python (`stepping="loop"`, the reference the rollout is tested against).

        Raises:
            SimulationDiverged: the state turned non-finite.
        """
        self.servos.command(inputs)
        m = self.model
        steps = max(1, round(dt / m.opt.timestep))
        if self.stepping == "loop":
            self._step_loop(steps)
        else:
            self._step_rollout(self.servos.plan(steps, m.opt.timestep))
        self.steps += steps
        self._check_finite()
        self.max_gap = max(self.max_gap, self.loop_gap())

    def step_ticks(self, ctrl: npt.ArrayLike) -> Ticks:
        """Step several ticks' set points (ticks, steps, 24) in one `mujoco.rollout` call.

        The same physics steps as one `drive` per tick, to the bit; what each tick's readings
        need comes back from the rollout's own record (its states and sensor data at each
        tick's last step), nothing read from `MjData` between ticks. MuJoCo's rollout stops at
        the first warning: then, or when a state turned non-finite, the ticks are stepped
        again one by one from where they started, as `drive` steps them (raising where it
        raises).

        Raises:
            SimulationDiverged: the state turned non-finite.
        """
        m, d = self.model, self.data
        rows = np.asarray(ctrl, dtype=float)
        ticks, per = rows.shape[:2]
        total = ticks * per
        if self._chunk_ctrl.shape[1] < total:  # grown to the longest chunk; shorter ones use its start
            self._chunk_ctrl = np.empty((1, total, m.nu))
            self._chunk_state = np.empty((1, total, self._state.shape[1]))
            self._chunk_sensors = np.empty((1, total, m.nsensordata))
        # The first `total` steps of C-contiguous buffers: contiguous views the rollout fills.
        ctrl_rows = self._chunk_ctrl[:, :total]
        states, sensors = self._chunk_state[:, :total], self._chunk_sensors[:, :total]
        ctrl_rows[0] = rows.reshape(total, m.nu)
        mujoco.mj_getState(m, d, self._state[0], _FULL)
        self._warmstart[0] = d.qacc_warmstart
        warned = d.warning.number.copy(), d.warning.lastinfo.copy()
        t0 = d.time
        self._roller.rollout(
            [m],
            [d],
            self._state,
            ctrl_rows,
            control_spec=_CTRL,
            skip_checks=True,
            nstep=total,
            initial_warmstart=self._warmstart,
            state=states,
            sensordata=sensors,
            chunk_size=1,
        )
        ends = np.arange(per - 1, total, per)
        state = states[0, ends]
        nq, nv = self._nq, self._nv
        taken = round((d.time - t0) / m.opt.timestep)
        if (
            taken < total
            or d.warning.number.any()  # the rollout clears the counts when it starts
            or not np.isfinite(state[:, 1 : 1 + nq + nv]).all()
        ):
            mujoco.mj_setState(m, d, self._state[0], _FULL)
            d.qacc_warmstart[:] = self._warmstart[0]
            d.warning.number[:], d.warning.lastinfo[:] = warned
            return self._ticks_one_by_one(rows)
        torque = sensors[0][:, self._torque_sensors]
        saturated = (np.abs(torque) >= self._saturation_force).any(axis=1).reshape(ticks, per).sum(axis=1)
        out = Ticks(state[:, 0].copy(), state[:, 1 : 1 + nq].copy(), sensors[0, ends].copy(), saturated)
        self.steps += total
        self.saturated_steps += int(saturated.sum())
        self.max_gap = max(self.max_gap, float(self.gaps(out.sensors).max()))
        return out

    def _ticks_one_by_one(self, rows: Array) -> Ticks:
        """`step_ticks` tick by tick, each as `drive` steps it."""
        parts = []
        for tick in rows:
            before = self.saturated_steps
            self._step_rollout(tick)
            self.steps += len(tick)
            self._check_finite()
            self.max_gap = max(self.max_gap, self.loop_gap())
            parts.append(self.now(self.saturated_steps - before))
        return Ticks(
            *(np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Ticks))
        )

    def now(self, saturated: int = 0) -> Ticks:
        """The state now as one row of `Ticks` (`saturated`: the tick's saturated steps)."""
        d = self.data
        return Ticks(
            np.array([d.time]),
            d.qpos[None].copy(),
            d.sensordata[None].copy(),
            np.array([saturated], dtype=np.int64),
        )

    def read(self, ticks: Ticks) -> Readings:
        """The readings of `ticks`, every tick at once."""
        sensors = ticks.sensors
        feet = sensors[:, self._foot_pos]
        feet[..., 2] -= FOOT_RADIUS
        torques = sensors[:, self._torque_sensors].reshape(-1, 6, 4)
        return Readings(
            inputs=ticks.qpos[:, self._input_adr],
            feet=feet,
            forces=sensors[:, self._foot_force],
            torques=torques,
            saturated=np.abs(torques) >= self._saturation_force.reshape(6, 4),
            gap=self.gaps(sensors),
            belly=sensors[:, self._ground_found] > sensors[:, self._foot_found].sum(axis=1),
        )

    def gaps(self, sensors: Array) -> Array:
        """(T,) the widest loop cut (m) in each row of sensor data (T, nsensordata)."""
        return np.max(np.linalg.norm(sensors[:, self._gap_a] - sensors[:, self._gap_b], axis=-1), axis=-1)

    def _step_loop(self, steps: int) -> None:
        """Step from Python: the servo model advanced and `mj_step` called once per physics step."""
        m, d = self.model, self.data
        h = m.opt.timestep
        servos = self.servos
        force = d.actuator_force
        limit = self._saturation_force
        left = steps
        while left > 0 and not servos.still:
            d.ctrl[:] = servos.advance(h).reshape(24)
            mujoco.mj_step(m, d)
            self.saturated_steps += bool((np.abs(force) >= limit).any())
            left -= 1
        # The set points have arrived: the rest of the tick with the controls held, each step
        # still counted (saturation is a share of physics steps, not of ticks).
        for _ in range(left):
            mujoco.mj_step(m, d)
            self.saturated_steps += bool((np.abs(force) >= limit).any())

    def _step_rollout(self, ctrl: Array) -> None:
        """Step the controls (steps, 24) in C with `mujoco.rollout`, on this `MjData`.

        The rollout starts from this data's full state and its warm start, so the steps are the
        ones `mj_step` would take; the data is left after the last one (the tick's readings are
        read from it as after the loop). The servos' torques of every step come back as sensor
        data. MuJoCo's rollout stops at the first warning; the steps it left are taken here
        one by one, as the loop takes them.
        """
        m, d = self.model, self.data
        steps = len(ctrl)
        if self._rollout_steps != steps:
            self._sensors = np.empty((1, steps, m.nsensordata))
            self._rollout_steps = steps
        mujoco.mj_getState(m, d, self._state[0], _FULL)
        self._warmstart[0] = d.qacc_warmstart
        t0 = d.time
        self._roller.rollout(
            [m],
            [d],
            self._state,
            np.ascontiguousarray(ctrl).reshape(1, steps, m.nu),
            control_spec=_CTRL,
            skip_checks=True,  # the shapes are ours: no inference, no copies
            nstep=steps,
            initial_warmstart=self._warmstart,
            state=None,
            sensordata=self._sensors,
            chunk_size=1,
        )
        taken = min(steps, round((d.time - t0) / m.opt.timestep))
        torque = self._sensors[0, :taken][:, self._torque_sensors]
        self.saturated_steps += int((np.abs(torque) >= self._saturation_force).any(axis=1).sum())
        force = d.actuator_force
        for row in ctrl[taken:]:  # after a warning (the loop goes on through it)
            d.ctrl[:] = row
            mujoco.mj_step(m, d)
            self.saturated_steps += bool((np.abs(force) >= self._saturation_force).any())

    def _check_finite(self) -> None:
        m, d = self.model, self.data
        # MuJoCo resets a state whose accelerations blow up and counts a warning.
        unstable = bool(d.warning.number[_BAD_WARNINGS].any())
        if unstable or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationDiverged(
                f"the simulated state turned non-finite at t = {d.time:.4f} s "
                f"(dt = {m.opt.timestep:g} s; a smaller --dt or a softer servo may help)"
            )

    # ------------------------------------------------------------------ reading
    def loop_gap(self) -> float:
        """The largest distance (m) between the two sides of any loop cut now."""
        x = self.data.site_xpos
        return float(np.max(np.linalg.norm(x[self._site_a] - x[self._site_b], axis=-1)))

    def body_pose(self) -> BodyPose:
        """The simulated body's pose (z above the plane of the standing foot points)."""
        return body_pose_of(self.data.qpos)

    def inputs(self) -> Array:
        """(6, 4) the simulated input-shaft angles (rad)."""
        return self.data.qpos[self._input_adr]

    def joint_values(self) -> dict[str, Array]:
        """Every joint of the leg's tree, (6,) values per name: what the scene draws."""
        q = self.data.qpos
        return {j: np.array([q[self._qadr[(k, j)]] for k in range(6)]) for j in JOINT_NAMES}

    def centre_of_mass(self) -> Array:
        """(3,) the whole simulated robot's centre of mass in the world (m)."""
        return self.data.subtree_com[self._body].copy()

    def feet(self) -> Array:
        """(6, 3) the simulated foot points in the world (m; the ground at z = -FOOT_RADIUS)."""
        out = self.data.site_xpos[self._feet].copy()
        out[:, 2] -= FOOT_RADIUS
        return out

    def servo_torques(self) -> Array:
        """(6, 4) each servo's torque now (N·m)."""
        return self.data.actuator_force.reshape(6, 4).copy()

    def saturated(self) -> npt.NDArray[np.bool_]:
        """(6, 4) True where a servo gives its full torque."""
        return np.abs(self.data.actuator_force.reshape(6, 4)) >= self._saturation_force.reshape(6, 4)

    def foot_forces(self) -> Array:
        """(6, 3) the ground's force on each foot (N, world frame): its `contact` sensor, the
        net force of the foot's contacts with the ground."""
        return self.data.sensordata[self._foot_force].copy()

    def belly_down(self) -> bool:
        """True while the body or a servo stack touches the ground."""
        sensors = self.data.sensordata
        return bool(sensors[self._ground_found] > sensors[self._foot_found].sum())
