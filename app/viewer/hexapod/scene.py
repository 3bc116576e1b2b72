"""The hexapod's 3-D scene: the body, every link of every leg, the ground, the support polygon.

Drawn in millimetres like the leg's scene (`app.viewer.scene.MM`). Each link of the leg's URDF
is one batched mesh with one instance per leg (`add_batched_meshes_simple`): a frame of six
walking legs is two array messages per link, and a leg whose pose cannot be reached is tinted
red through its instances' colours. Left (mirrored) legs use the mirrored mesh (`mirrored_mesh`),
since an instance's pose is a rotation and cannot hold the reflection.

The scene tree:

    /world                            the world frame; follows the body (see `follow`)
    /world/ground                     grid on z = 0
    /world/hexapod/body               the body frame (world pose of the body)
    /world/hexapod/body/plate         the body plate through the hips
    /world/hexapod/body/<link>_R|_L   one batch per link and handedness, instances in the body frame
    /world/hexapod/pose_gizmo         body-pose gizmo (translation and rotation), on the body
    /world/under_body                 the ground point under the body; below it, relative to it:
      support, support_fill, com,     the support polygon, the CoM projection and its plumb line,
      com_drop, feet                  the foot points (stance feet dark)

A walking robot leaves any fixed camera's view, so by default the world is shifted under the
camera to keep the body's ground point at the origin (`follow`); the grid moves with the
ground, so the walk stays visible. The grid is finite and re-centred under the body in whole
sections (`_SECTION_MM`), so its lines look fixed to the ground however far the robot walks.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
import trimesh
import viser
import viser.transforms as tf
from viser import _messages

from app.hexapod.stability import support_polygon
from app.viewer.hexapod.links import LinkChain, LinkMesh, mirrored_mesh
from app.viewer.scene import MM

__all__ = [
    "DISPLAY_HZ",
    "DISPLAY_PERIOD_S",
    "MARGIN_COLOURS",
    "HexapodScene",
    "ScenePose",
    "hex_colour",
    "margin_colour",
]

Array = npt.NDArray[np.float64]

DISPLAY_PERIOD_S = 0.05
"""The shortest time between two drawn frames of a moving robot (the walk, the physics)."""
DISPLAY_HZ = 1.0 / DISPLAY_PERIOD_S
"""The most frames a second the pages are sent while the robot moves (its clocks run faster)."""
UNREACHABLE = (225, 45, 45)
"""Tint of every link of a leg whose pose cannot be reached."""
PLATE = (120, 126, 138)
MARGIN_COLOURS = {"safe": (40, 170, 90), "low": (235, 165, 30), "unstable": (220, 50, 50)}
"""Support polygon and CoM colours by the static stability margin."""
_FLIP_Y = np.diag([1.0, -1.0, 1.0])

_SECTION_MM = 50.0
"""The grid's section: it moves under the walking body in whole sections."""


def margin_colour(margin_m: float, *, low_m: float) -> tuple[int, int, int]:
    """Colour for a stability margin: unstable below 0, low below `low_m`, else safe.

    >>> margin_colour(-0.001, low_m=0.01), margin_colour(0.005, low_m=0.01), margin_colour(0.02, low_m=0.01)
    ((220, 50, 50), (235, 165, 30), (40, 170, 90))
    """
    if not margin_m >= 0.0:  # NaN (no support at all) is unstable too
        return MARGIN_COLOURS["unstable"]
    return MARGIN_COLOURS["low" if margin_m < low_m else "safe"]


def hex_colour(rgb: tuple[int, int, int]) -> str:
    """`#rrggbb` for the GUI's HTML and plots.

    >>> hex_colour((40, 170, 90))
    '#28aa5a'
    """
    return "#{:02x}{:02x}{:02x}".format(*rgb)


class ScenePose:
    """What one frame of the scene shows (SI units, world frame unless said otherwise)."""

    __slots__ = ("body", "com", "contact", "feet", "joints", "margin", "reachable", "support")

    def __init__(
        self,
        *,
        body: Array,
        joints: dict[str, Array],
        reachable: Sequence[bool],
        feet: Array,
        contact: Sequence[bool],
        support: Array,
        com: Array,
        margin: float,
    ) -> None:
        self.body = body
        """(4, 4) the body frame in the world."""
        self.joints = joints
        """Every URDF joint's value per leg, (N,) arrays (`Leg.joint_positions` of an (N, 4) batch)."""
        self.reachable = reachable
        self.feet = feet
        """(N, 3) foot points."""
        self.contact = contact
        self.support = support
        """(K, 2) the support polygon's corners in order (K may be 0)."""
        self.com = com
        """(3,) the centre of mass."""
        self.margin = margin
        """Static stability margin (m); negative or NaN when the CoM is outside the polygon."""


class HexapodScene:
    """Draws `ScenePose`s; reports body-pose gizmo drags through `on_pose_drag(phase, T_world_body)`."""

    def __init__(
        self,
        server: viser.ViserServer,
        chain: LinkChain,
        mounts: Array,
        *,
        body_height_m: float,
        margin_low_m: float,
        on_pose_drag: Callable[[str, Array], None],
    ) -> None:
        """`mounts` (N, 4, 4): each leg's frame in the body frame; a reflection marks a left leg."""
        self._server = server
        self._chain = chain
        self._mounts = np.asarray(mounts, dtype=float)
        self._left = np.linalg.det(self._mounts[:, :3, :3]) < 0
        # A left leg's mount as a rotation, the reflection moved into the mesh: M = M' · F.
        self._proper = self._mounts.copy()
        self._proper[self._left, :3, :3] = self._mounts[self._left, :3, :3] @ _FLIP_Y
        self._margin_low = margin_low_m
        self._tint: tuple[bool, ...] | None = None
        self._lock = threading.Lock()
        self._dragging = False
        n = len(self._mounts)
        hips = self._mounts[:, :2, 3]
        radius_mm = float(np.max(np.linalg.norm(hips, axis=1))) * MM
        scene = server.scene
        scene.set_up_direction("+z")
        self.follow = True
        """Keep the body's ground point at the origin of the view (the world moves under it)."""
        self.shift_mm = np.zeros(3)
        """How far the world is drawn shifted (mm): a world point is drawn at point + shift."""
        # Measured in a software-rendered page while the robot walks (chromium CPU per frame,
        # and E-STOP's click → server beside two busy processes): the default lights' three
        # shadow-map cascades and an infinite grid, whose shader covers everything up to the
        # horizon, were most of each frame; a page busy with its frames takes a click late.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        self._world = scene.add_frame("/world", show_axes=False)
        self._grid_mm = 12 * radius_mm
        self._grid = scene.add_grid(
            "/world/ground",
            width=self._grid_mm,
            height=self._grid_mm,
            cell_size=_SECTION_MM / 5,
            section_size=_SECTION_MM,
            plane="xy",
            infinite_grid=False,
            shadow_opacity=0.0,
            fade_distance=0.5 * self._grid_mm,
        )
        self.body = scene.add_frame(
            "/world/hexapod/body", show_axes=False, position=(0.0, 0.0, body_height_m * MM)
        )
        plate = _plate(hips * MM, thickness_mm=0.08 * radius_mm)
        scene.add_mesh_simple(
            "/world/hexapod/body/plate", plate.vertices, plate.faces, color=PLATE, flat_shading=True
        )
        scene.add_frame(
            "/world/hexapod/body/axes", axes_length=0.35 * radius_mm, axes_radius=0.01 * radius_mm
        )
        self._batches: list[tuple[LinkMesh, int, npt.NDArray[np.bool_], viser.BatchedMeshHandle]] = []
        drawn_links = sorted({m.link for m in chain.meshes}, key=chain.links.index)
        self._drawn = [chain.links.index(name) for name in drawn_links]
        """Indices (into `chain.links`) of the links that carry a mesh, in tree order."""
        for mesh in chain.meshes:
            for side, legs in (("R", ~self._left), ("L", self._left)):
                if not legs.any():
                    continue
                drawn = mirrored_mesh(mesh) if side == "L" else mesh
                k = int(legs.sum())
                handle = scene.add_batched_meshes_simple(
                    f"/world/hexapod/body/{mesh.link}_{side}",
                    drawn.vertices * MM,
                    drawn.faces,
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (k, 1)),
                    batched_positions=np.zeros((k, 3)),
                    batched_colors=np.tile(mesh.colour, (k, 1)),
                    lod="off",
                    cast_shadow=False,
                    receive_shadow=False,
                )
                self._batches.append((mesh, drawn_links.index(mesh.link), legs, handle))
        # Ground marks are drawn relative to the point under the body: their vertices then change
        # little from tick to tick, and a browser that applies a node's pose before its new
        # vertices never shows them far from the robot.
        self._under_body = scene.add_frame("/world/under_body", show_axes=False)
        self._support = scene.add_line_segments(
            "/world/under_body/support",
            np.zeros((1, 2, 3)),
            colors=MARGIN_COLOURS["safe"],
            thickness=3.0,
            thickness_units="screen",
        )
        self._support_fill = scene.add_mesh_simple(
            "/world/under_body/support_fill",
            np.zeros((3, 3)),
            np.array([[0, 1, 2]]),
            color=MARGIN_COLOURS["safe"],
            opacity=0.25,
            side="double",
        )
        self._com = scene.add_icosphere(
            "/world/under_body/com", radius=0.07 * radius_mm, color=MARGIN_COLOURS["safe"], subdivisions=2
        )
        self._com_drop = scene.add_line_segments(
            "/world/under_body/com_drop",
            np.zeros((1, 2, 3)),
            colors=(90, 90, 90),
            thickness=1.5,
            thickness_units="screen",
        )
        self._feet = scene.add_point_cloud(
            "/world/under_body/feet",
            points=np.zeros((n, 3)),
            colors=np.zeros((n, 3), dtype=np.uint8),
            point_size=0.05 * radius_mm,
            point_shape="circle",
            precision="float32",
        )
        self.gizmo = scene.add_transform_controls(
            "/world/hexapod/pose_gizmo",
            scale=0.75 * radius_mm,
            line_width=3.0,
            depth_test=False,
            position=(0.0, 0.0, body_height_m * MM),
        )

        @self.gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.client is None:
                return
            with self._lock:
                self._dragging = event.phase != "end"
            target = event.target
            on_pose_drag(event.phase, _matrix(np.asarray(target.wxyz), np.asarray(target.position) / MM))

    @property
    def batches(self) -> tuple[viser.BatchedMeshHandle, ...]:
        """Every batched link mesh (tests read their instances)."""
        return tuple(b[3] for b in self._batches)

    def show(self, pose: ScenePose) -> None:
        """Draw `pose` (called by the controller under its lock)."""
        links = self._chain.link_transforms(pose.joints)[:, self._drawn]  # (N, M, 4, 4), leg frames
        in_body = self._proper[:, None] @ links
        if self._left.any():
            left = self._mounts[self._left, None] @ links[self._left]
            left[..., :3, :3] = left[..., :3, :3] @ _FLIP_Y
            in_body[self._left] = left
        positions = (in_body[..., :3, 3] * MM).astype(np.float32)
        wxyzs = tf.SO3.from_matrix(in_body[..., :3, :3]).wxyz.astype(np.float32)
        tint = tuple(not r for r in pose.reachable)
        recolour = tint != self._tint
        self._tint = tint
        colour = margin_colour(pose.margin, low_m=self._margin_low)
        with self._server.atomic():
            body_wxyz = tf.SO3.from_matrix(pose.body[:3, :3]).wxyz
            body_mm = pose.body[:3, 3] * MM
            self.body.wxyz = body_wxyz
            self.body.position = body_mm
            if self.follow:
                self.shift_mm = np.array([-body_mm[0], -body_mm[1], 0.0])
                self._world.position = tuple(self.shift_mm)
            with self._lock:
                dragging = self._dragging
            if not dragging:  # while the user holds the gizmo it is theirs
                self.gizmo.wxyz = body_wxyz
                self.gizmo.position = body_mm
            for mesh, link, legs, handle in self._batches:
                _set_instances(handle, positions[legs, link], wxyzs[legs, link])
                if recolour:
                    handle.batched_colors = np.array(
                        [
                            UNREACHABLE if bad else mesh.colour
                            for bad, on in zip(tint, legs, strict=True)
                            if on
                        ]
                    )
            origin = np.array([body_mm[0], body_mm[1], 0.0])
            self._under_body.position = origin
            centre = np.round(origin / _SECTION_MM) * _SECTION_MM
            if not np.array_equal(centre, self._grid.position):  # a whole section walked
                self._grid.position = centre
            self._show_support(pose, colour, origin)
            self._feet.points = pose.feet * MM - origin
            self._feet.colors = np.array(
                [(30, 30, 30) if c else (160, 160, 160) for c in pose.contact], dtype=np.uint8
            )

    def _show_support(self, pose: ScenePose, colour: tuple[int, int, int], origin: Array) -> None:
        corners = np.asarray(pose.support, dtype=float).reshape(-1, 2) * MM - origin[:2]
        k = len(corners)
        lift = 0.3  # mm above the grid, so that the lines are not hidden in it
        if k >= 2:
            ring = np.column_stack([corners, np.full(k, lift)])
            self._support.points = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
            self._support.colors = np.tile(np.array(colour, dtype=np.uint8), (k, 2, 1))
        self._support.visible = k >= 2
        if k >= 3:
            fan = np.array([[0, i, i + 1] for i in range(1, k - 1)])
            self._support_fill.vertices = np.column_stack([corners, np.full(k, lift * 0.5)]).astype(
                np.float32
            )
            self._support_fill.faces = fan.astype(np.uint32)
            self._support_fill.color = colour
        self._support_fill.visible = k >= 3
        com_mm = np.asarray(pose.com, dtype=float) * MM - origin
        self._com.position = (com_mm[0], com_mm[1], lift)
        self._com.color = colour
        self._com_drop.points = np.array([[com_mm, (com_mm[0], com_mm[1], lift)]])

    def drag_ended(self, body: Array) -> None:
        """Put the gizmo back on the body (a refused pose leaves the body where it was)."""
        self.gizmo.wxyz = tf.SO3.from_matrix(body[:3, :3]).wxyz
        self.gizmo.position = body[:3, 3] * MM


def _set_instances(handle: viser.BatchedMeshHandle, positions: np.ndarray, wxyzs: np.ndarray) -> None:
    """`handle.batched_positions = positions; handle.batched_wxyzs = wxyzs` in one message.

    Every link moves on every tick, so the setters' casts and no-change tests only cost time
    (they were half of a scene update); this is their own write path in viser 1.1 (pinned in
    pyproject.toml), both arrays in one update. Should the internals differ, the public
    setters are used.
    """
    impl = getattr(handle, "_impl", None)
    try:
        props = impl.props  # type: ignore[union-attr]
        if props.batched_positions.shape != positions.shape or props.batched_wxyzs.shape != wxyzs.shape:
            raise AttributeError("instance count changed")
        props.batched_positions[:] = positions
        props.batched_wxyzs[:] = wxyzs
        update = {"batched_positions": positions.copy(), "batched_wxyzs": wxyzs.copy()}
        impl.api._queue_scene_message(_messages.SceneNodeUpdateMessage(impl.name, update))  # type: ignore[union-attr]
    except AttributeError:
        handle.batched_positions = positions
        handle.batched_wxyzs = wxyzs


def _matrix(wxyz: Array, position: Array) -> Array:
    T = np.eye(4)
    T[:3, :3] = tf.SO3(wxyz).as_matrix()
    T[:3, 3] = position
    return T


def _plate(hips_mm: Array, *, thickness_mm: float) -> trimesh.Trimesh:
    """A flat plate through the hips: their convex hull, extruded about z = 0.

    >>> p = _plate(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.1, 0.1]]), thickness_mm=0.2)
    >>> round(float(p.volume), 6), p.is_watertight
    (0.4, True)
    """
    ring = support_polygon(hips_mm)  # the same convex hull as the support polygon's
    k = len(ring)
    half = 0.5 * thickness_mm
    vertices = np.vstack([np.column_stack([ring, np.full(k, z)]) for z in (-half, half)])
    bottom = [[0, i + 1, i] for i in range(1, k - 1)]
    top = [[k, k + i, k + i + 1] for i in range(1, k - 1)]
    sides = [f for i in range(k) for f in ([i, (i + 1) % k, k + i], [(i + 1) % k, k + (i + 1) % k, k + i])]
    return trimesh.Trimesh(vertices, np.array(bottom + top + sides), process=False)
