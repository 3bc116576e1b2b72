"""Static stability and load: support polygon, centre of mass, margin, weight shares, torques.

- **Support polygon**: the convex hull of the stance feet on the ground (world xy).
- **Centre of mass**: the body's (at its `com_mm`) and each leg's from its mass model in the
  leg's current pose, weighted by mass, projected vertically onto the ground.
- **Static stability margin**: the signed distance from that projection to the polygon's
  nearest edge: positive inside, negative outside. Fewer than three stance feet never stand
  statically; the margin is then minus the distance to the segment or point they form.
- **Weight shares**: the vertical ground forces `f` on the stance feet that hold the robot up
  with no net moment: `Σ f_i = W`, `Σ f_i (x_i − c_x) = 0`, `Σ f_i (y_i − c_y) = 0`. With three
  feet that is one solution (the barycentric coordinates of the centre of mass in the
  triangle); with more it is the least-norm one (the pseudo-inverse), the most even sharing.
  A foot whose share comes out negative would have to pull the ground: the robot tips.
- **Servo torques**: each stance foot pushes the ground with `−f_i` (downward); in its leg's
  frame that force is `u`, and its servos must give `τ = Jᵀ u` (`Leg.jacobian`), compared with
  the leg file's `torque_nm` (`Leg.torque`).

Example:
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> round(stability_margin(support_polygon(square), np.array([0.5, 0.25])), 6)
    0.25
    >>> weight_shares(square[:3], np.array([0.5, 0.25]), 1.0).round(6).tolist()
    [0.5, 0.25, 0.25]
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt

from app.hexapod.bodyik import PoseSolution, finite_inputs, leg_coms_body, robot_com_body
from app.hexapod.polygon import nearest_edge, support_and_margin, support_polygon
from app.hexapod.robot import Robot

__all__ = [
    "Stability",
    "analyse",
    "centre_of_mass",
    "nearest_edge",
    "servo_torques",
    "stability_margin",
    "support_polygon",
    "weight_shares",
]

Array = npt.NDArray[np.float64]


def stability_margin(polygon: npt.ArrayLike, point: npt.ArrayLike) -> float:
    """The static stability margin (m) of a ground point in a support polygon."""
    return nearest_edge(polygon, point)[0]


def weight_shares(feet_xy: npt.ArrayLike, com_xy: npt.ArrayLike, weight: float) -> Array:
    """Vertical ground forces (n,) on stance feet (n, 2) that hold `weight` with no net moment.

    Least-norm for more than three feet, exact for three; for fewer the vertical balance is
    kept and the moments cannot be: the shares then go to the feet evenly.
    """
    feet = np.asarray(feet_xy, dtype=float).reshape(-1, 2)
    n = len(feet)
    if n == 0:
        return np.zeros(0)
    if n < 3:
        return np.full(n, weight / n)
    cx, cy = (float(v) for v in np.asarray(com_xy, dtype=float).reshape(2))
    d = [(x - cx, y - cy) for x, y in feet.tolist()]
    # Least norm: f = Aᵀ x with (A Aᵀ) x = (W, 0, 0), A's rows 1, x_i − c_x, y_i − c_y. A Aᵀ is
    # a symmetric 3×3: x is W times its inverse's first column, by cofactors, in plain floats
    # (for a handful of feet numpy's solve costs many times the arithmetic).
    sx, sy = sum(u for u, _ in d), sum(v for _, v in d)
    sxx, syy, sxy = sum(u * u for u, _ in d), sum(v * v for _, v in d), sum(u * v for u, v in d)
    c0, c1, c2 = sxx * syy - sxy * sxy, sxy * sy - sx * syy, sx * sxy - sxx * sy
    det = n * c0 + sx * c1 + sy * c2
    if det == 0.0:  # collinear feet: A has not full rank
        return np.linalg.pinv(np.vstack([np.ones(n), np.array(d).T])) @ np.array([weight, 0.0, 0.0])
    k = weight / det
    x0, x1, x2 = k * c0, k * c1, k * c2
    return np.array([x0 + x1 * u + x2 * v for u, v in d])


def centre_of_mass(robot: Robot, solution: PoseSolution) -> Array:
    """The whole robot's centre of mass (3,) in the world for a solved pose."""
    return solution.pose.to_world(robot_com_body(robot, leg_coms_body(robot, solution.inputs)))


def servo_torques(robot: Robot, solution: PoseSolution, ground_forces_world: npt.ArrayLike) -> Array:
    """Servo torques τ = Jᵀu (6, 4) N·m for the ground's force on each foot (6, 3) world.

    The foot pushes the ground with the opposite force `−F`; `u` is that force in the leg's
    frame, as `Leg.force_capability` counts it.
    """
    push_body = -np.asarray(ground_forces_world, dtype=float) @ solution.pose.rotation
    return _torques(robot, solution, robot.vectors_to_leg(push_body))


def _torques(robot: Robot, solution: PoseSolution, u: Array) -> Array:
    """τ = Jᵀu (6, 4) for each foot's push u (6, 3) in its leg frame."""
    jac = solution.jacobian
    if jac is None:
        q = finite_inputs(solution.inputs)
        jac = np.empty((6, 3, 4))
        for leg, idx in robot.groups:
            jac[idx] = leg.jacobian(q[idx])
    return np.einsum("kij,ki->kj", jac, u)


@dataclasses.dataclass(frozen=True)
class Stability:
    """Stability and load for one solved pose (SI)."""

    polygon: Array
    """(m, 2) support polygon on the ground, counter-clockwise."""
    com: Array
    """(3,) the robot's centre of mass in the world."""
    margin: float
    """Signed distance (m) from the centre of mass's projection to the polygon's nearest edge."""
    inward: Array
    """(2,) the inward normal of that edge."""
    forces: Array
    """(6,) the vertical ground force on each foot (N; 0 in swing)."""
    torques: Array
    """(6, 4) servo torques (N·m)."""
    torque_ratio: Array
    """(6, 4) |τ| / torque_nm per servo: above 1 the servo cannot hold the pose."""

    @property
    def stable(self) -> bool:
        """The centre of mass projects strictly inside the support polygon."""
        return self.margin > 0.0


def analyse(robot: Robot, solution: PoseSolution, contact: npt.ArrayLike) -> Stability:
    """Stability and load of a solved pose with the feet `contact` (6,) bool on the ground."""
    stance = np.asarray(contact, dtype=bool)
    feet_xy = solution.feet_world[stance, :2]
    pose = solution.pose
    rotation = pose.rotation
    # `centre_of_mass` and `servo_torques`, sharing the pose's rotation (`leg_coms_body`
    # evaluates the mass model at the finite inputs itself).
    com = rotation @ robot_com_body(robot, leg_coms_body(robot, solution.inputs)) + pose.position
    polygon, margin, inward = support_and_margin(feet_xy, com[:2].tolist())
    forces = np.zeros(6)
    forces[stance] = weight_shares(feet_xy, com[:2], robot.weight_n)
    # The ground pushes each foot up by f: the foot pushes it by −f·e_z, −f times the world z
    # axis in body coordinates (the last row of the rotation).
    torques = _torques(robot, solution, robot.vectors_to_leg(-forces[:, None] * rotation[2]))
    return Stability(
        polygon=polygon,
        com=com,
        margin=margin,
        inward=inward,
        forces=forces,
        torques=torques,
        torque_ratio=np.abs(torques) / robot.torque_limits,
    )
