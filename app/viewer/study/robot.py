"""A hexapod standing still in the Study view: its six legs and body plate as one mesh.

The Study view shows one pose of one robot, never a walk, so the robot is baked into a single
mesh (every link of every leg through its mount at the standing pose) rather than the hexapod
scene's batched, posable links. A left leg's mount is a reflection: its triangles are turned
round so that they still face outward.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import trimesh
import viser

from app.hexapod.bodyik import solve_pose
from app.hexapod.robot import Robot
from app.model import ModelFiles
from app.viewer.hexapod.links import LinkChain
from app.viewer.scene import MM

__all__ = ["DrawnRobot", "robot_mesh"]

Array = npt.NDArray[np.float64]


def robot_mesh(robot: Robot, model: ModelFiles) -> trimesh.Trimesh:
    """The robot at its standing pose (m, body frame; the ground at z = −height).

    Every leg is the leg file's URDF (`model`); a leg whose standing foot cannot be reached is
    drawn at its neutral inputs.
    """
    chain = LinkChain.load(model.urdf, joint_names=model.joints)
    solution = solve_pose(robot, robot.standing_pose, robot.standing_feet_world)
    inputs = np.where(np.isfinite(solution.inputs), solution.inputs, 0.0)
    frames = chain.link_transforms(robot.joint_positions(inputs))  # (6, L, 4, 4)
    parts = []
    for k in range(6):
        mount = np.eye(4)
        mount[:3, :3] = robot.mount_rotation[k]
        mount[:3, 3] = robot.mount_position[k]
        flip = np.linalg.det(robot.mount_rotation[k]) < 0
        for mesh in chain.meshes:
            T = mount @ frames[k, chain.links.index(mesh.link)]
            vertices = mesh.vertices @ T[:3, :3].T + T[:3, 3]
            faces = mesh.faces[:, ::-1] if flip else mesh.faces
            parts.append(trimesh.Trimesh(vertices, faces, process=False))
    hips = robot.mount_position
    thickness = 0.5 * robot.legs[0].crank
    half = np.array([0.0, 0.0, 0.5 * thickness])
    plate = np.vstack([hips - half, hips + half])
    parts.append(trimesh.convex.convex_hull(plate))
    return trimesh.util.concatenate(parts)


class DrawnRobot:
    """One robot standing under `root`, its feet on `root`'s z = 0."""

    def __init__(
        self,
        server: viser.ViserServer,
        robot: Robot,
        model: ModelFiles,
        *,
        root: str,
        colour: tuple[float, ...],
    ) -> None:
        mesh = robot_mesh(robot, model)
        lo, hi = mesh.bounds
        self.size_mm = (hi - lo) * MM
        """(3,) the robot's extent (mm)."""
        self.root = root
        self.handle = server.scene.add_mesh_simple(
            f"{root}/robot",
            mesh.vertices * MM,
            mesh.faces,
            color=colour,
            flat_shading=False,
            position=(0.0, 0.0, robot.height * MM),
        )

    def remove(self) -> None:
        """Take the robot out of the scene."""
        self.handle.remove()
