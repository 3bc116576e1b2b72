"""Body-pose IK: move the body (x, y, z, roll, pitch, yaw) with the six feet planted.

Each world foot is taken into the body frame, then into its leg's own frame (mount, mirroring),
and all six legs are solved together by the leg's closed-form IK (one vectorised call per leg
file), each with its θ3 from a policy (`app.hexapod.theta3`). A pose that any leg cannot reach
is refused, naming the leg and why. `pose_ranges` finds, per axis, how far the body can move
from the standing pose (a scan, then bisection at the first failure).

Example:
    >>> from app.hexapod.robot import Robot
    >>> robot = Robot.default()
    >>> sol = solve_pose(robot, robot.standing_pose.replace(z=0.036, roll=0.05))
    >>> bool(sol.reachable.all()), sol.refusal() is None
    (True, True)
    >>> solve_pose(robot, robot.standing_pose.replace(z=0.09)).refusal()
    'leg 1 (front right): out of reach: too far from the hip or too close to it'
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt

from app.hexapod.frames import AXES, BodyPose
from app.hexapod.polygon import margins, support_polygon
from app.hexapod.robot import Robot
from app.hexapod.theta3 import choose_theta3
from app.kinematics import Reason

__all__ = [
    "PoseRange",
    "PoseRefused",
    "PoseSolution",
    "check_pose",
    "finite_inputs",
    "leg_coms_body",
    "pose_ranges",
    "robot_com_body",
    "solve_pose",
]

Array = npt.NDArray[np.float64]
_OK = int(Reason.OK)
"""`Reason.OK` as a plain int: comparing arrays with an IntEnum costs an enum lookup each time."""


class PoseRefused(ValueError):
    """A body pose some leg cannot reach; the message names the leg and the reason."""


@dataclasses.dataclass(frozen=True)
class PoseSolution:
    """The six legs solved for one body pose (SI)."""

    pose: BodyPose
    feet_world: Array
    """(6, 3) the feet in the world."""
    feet_leg: Array
    """(6, 3) the same feet in each leg's own frame."""
    theta3: Array
    """(6,) each leg's θ3."""
    inputs: Array
    """(6, 4) every input angle; NaN where a leg has no solution."""
    reason: npt.NDArray[np.uint8]
    """(6,) a `Reason` code per leg."""
    names: tuple[str, ...]
    jacobian: Array | None = dataclasses.field(default=None, init=False, repr=False, compare=False)
    """(6, 3, 4) each leg's foot Jacobian at `inputs` when the θ3 search had it, else None:
    the load analysis then need not evaluate it again. Not an argument: only `solve_pose`
    sets it, and a copy made by `dataclasses.replace` (other inputs, perhaps) drops it."""

    @property
    def reachable(self) -> npt.NDArray[np.bool_]:
        """(6,) True where the leg reaches its foot."""
        return self.reason == _OK

    @property
    def ok(self) -> bool:
        """Every leg reaches its foot."""
        return not np.count_nonzero(self.reason)  # `Reason.OK` is 0

    def messages(self) -> list[str]:
        """Each leg's reason as text."""
        return [Reason(int(r)).message for r in self.reason]

    def refusal(self) -> str | None:
        """None when every leg reaches; else the first failing leg and why, in one line."""
        for k, r in enumerate(self.reason):
            if r != _OK:
                return f"leg {k + 1} ({self.names[k]}): {Reason(int(r)).message}"
        return None

    @property
    def inputs_flat(self) -> Array:
        """(24,) the inputs in leg order: leg k channel c at 4k + c."""
        return self.inputs.reshape(24)


def solve_pose(
    robot: Robot,
    pose: BodyPose,
    feet_world: npt.ArrayLike | None = None,
    *,
    policy: str = "hold",
    theta3: npt.ArrayLike | None = None,
    contact: npt.ArrayLike | None = None,
) -> PoseSolution:
    """Solve all six legs for the body at `pose` with the feet at `feet_world`.

    Args:
        robot: the robot.
        pose: the body's pose in the world.
        feet_world: (6, 3) the planted feet; default the standing feet.
        policy: the θ3 policy (`app.hexapod.theta3.POLICIES`).
        theta3: (6,) the θ3 to hold or to start the search from (default 0).
        contact: (6,) the feet on the ground, for the `stability` policy's support polygon
            (default: all six).
    """
    # A copy: the caller (a walker) moves its feet in place, a solution keeps its own.
    feet = robot.standing_feet_world if feet_world is None else np.array(feet_world, dtype=float)
    feet_leg = robot.feet_leg(pose, feet)
    start = np.zeros(6) if theta3 is None else np.asarray(theta3, dtype=float)
    stability = None
    if policy == "stability":
        stance = np.ones(6, dtype=bool) if contact is None else np.asarray(contact, dtype=bool)
        stability = _margin_function(robot, pose, feet, feet_leg, stance, start)
    choice = choose_theta3(robot.groups, feet_leg, policy, start=start, stability=stability)
    sol = PoseSolution(
        pose=pose,
        feet_world=feet,
        feet_leg=feet_leg,
        theta3=choice.theta3,
        inputs=choice.inputs,
        reason=choice.reason,
        names=robot.names,
    )
    object.__setattr__(sol, "jacobian", choice.jacobian)  # frozen: set once, here
    return sol


def finite_inputs(inputs: npt.ArrayLike) -> Array:
    """The inputs (6, 4) with 0 where a leg has no solution (NaN): what the mass model and the
    Jacobian are evaluated at."""
    return np.where(np.isfinite(inputs), inputs, 0.0)


def leg_coms_body(robot: Robot, inputs: npt.ArrayLike) -> Array:
    """Each leg's centre of mass (6, 3) in the body frame for its inputs (6, 4)."""
    q = np.asarray(inputs, dtype=float)
    if np.count_nonzero(np.isfinite(q)) != q.size:
        q = finite_inputs(q)
    if len(robot.groups) == 1:
        # One leg file for all six (the usual robot): one call on the inputs as they are.
        return robot.to_body(robot.mass_models[0].com(q))
    legs = np.empty((6, 3))
    for _leg, idx in robot.groups:
        # The distribution is the leg file's; each leg's own mass only scales it.
        legs[idx] = robot.mass_models[int(idx[0])].com(q[idx])
    return robot.to_body(legs)


def robot_com_body(robot: Robot, leg_coms: npt.ArrayLike) -> Array:
    """The whole robot's centre of mass (3,) in the body frame from each leg's (6, 3)."""
    return (
        robot.body_mass_kg * robot.body_com + robot.leg_mass_kg @ np.asarray(leg_coms)
    ) / robot.total_mass_kg


def _margin_function(robot: Robot, pose: BodyPose, feet: Array, feet_leg: Array, stance: Array, start: Array):
    """f(legs, inputs) → the static margin with legs `legs` at candidate inputs (n, K, 4) and
    the other legs at θ3 = `start`: the `stability` policy's objective."""
    polygon = support_polygon(feet[stance, :2])
    base = np.empty((6, 4))
    for leg, idx in robot.groups:
        base[idx] = leg.ik(feet_leg[idx], start[idx]).inputs
    coms = leg_coms_body(robot, base)
    total = robot_com_body(robot, coms)
    share = robot.leg_mass_kg / robot.total_mass_kg

    def value(idx: npt.NDArray[np.intp], q: Array) -> Array:
        c = robot.mass_models[int(idx[0])].com(q)  # (n, K, 3) in each leg's frame
        cb = np.einsum("nij,nkj->nki", robot.mount_rotation[idx], c) + robot.mount_position[idx][:, None]
        moved = total + share[idx][:, None, None] * (cb - coms[idx][:, None])
        return margins(polygon, pose.to_world(moved)[..., :2])

    return value


def check_pose(robot: Robot, pose: BodyPose, feet_world: npt.ArrayLike | None = None, **kw) -> PoseSolution:
    """`solve_pose`, refusing a pose that any leg cannot reach.

    Raises:
        PoseRefused: names the first leg that fails and why.
    """
    sol = solve_pose(robot, pose, feet_world, **kw)
    why = sol.refusal()
    if why is not None:
        raise PoseRefused(why)
    return sol


@dataclasses.dataclass(frozen=True)
class PoseRange:
    """How far one body-pose coordinate moves from the standing pose (SI: m or rad).

    `low` ≤ 0 ≤ `high` are offsets from the standing pose, the other coordinates held.
    """

    axis: str
    low: float
    high: float
    low_reason: str
    """What stops the body at `low` (a leg and its reason)."""
    high_reason: str

    def in_units(self) -> tuple[float, float]:
        """(low, high) in mm or degrees."""
        k = 1e3 if self.axis in ("x", "y", "z") else math.degrees(1.0)
        return self.low * k, self.high * k


def pose_ranges(
    robot: Robot,
    *,
    policy: str = "hold",
    max_mm: float = 40.0,
    max_deg: float = 45.0,
    scan: int = 24,
    tolerance: float = 1e-3,
) -> dict[str, PoseRange]:
    """The reachable range of each body-pose axis from the standing pose, the others held.

    Each half-axis is scanned outward in `scan` steps (so that an unreachable island inside
    the range is not stepped over), then the first failure is bisected down to `tolerance`
    of the axis's span.

    Example:
        >>> r = pose_ranges(Robot.default())
        >>> lo, hi = r["z"].in_units()
        >>> -20 < lo < 0 < hi < 20
        True
    """
    base = robot.standing_pose
    feet = robot.standing_feet_world
    out = {}
    for axis in AXES:
        limit = max_mm * 1e-3 if axis in ("x", "y", "z") else math.radians(max_deg)
        ends = []
        for sign in (-1.0, 1.0):

            def reach(amount: float, axis=axis, sign=sign) -> PoseSolution:
                value = getattr(base, axis) + sign * amount
                return solve_pose(robot, base.replace(**{axis: value}), feet, policy=policy)

            good, bad, why = 0.0, None, f"no leg stops it within {limit:g}"
            for step in range(1, scan + 1):
                amount = limit * step / scan
                sol = reach(amount)
                if not sol.ok:
                    bad, why = amount, sol.refusal() or ""
                    break
                good = amount
            if bad is not None:
                while bad - good > tolerance * limit:
                    mid = 0.5 * (good + bad)
                    sol = reach(mid)
                    if sol.ok:
                        good = mid
                    else:
                        bad, why = mid, sol.refusal() or ""
            ends.append((sign * good, why))
        (low, low_why), (high, high_why) = ends
        out[axis] = PoseRange(axis, low, high, low_why, high_why)
    return out
