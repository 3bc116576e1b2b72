"""The 3-D scene: the URDF leg, ground grid, body frame, foot gizmo, target marker and trail.

The scene is drawn in millimetres (ViserUrdf's `scale=1000`), an edge of the app like the GUI:
at metre scale a 50 mm leg sits inside the camera's near plane and the grid's cells.

On antleg's own model the scene also labels each input shaft with its channel (the label
turns with the shaft), can label the joints A1, B1, B2, C2, C1, and can highlight one
subsystem (SFB-F, SFB-C, the parallelogram) while the rest fades.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import Literal

import numpy as np
import viser
import viser.transforms as tf
import yourdfpy
from viser import _messages
from viser.extras import ViserUrdf

from app.kinematics import Leg
from app.model.meshes import COLOURS, LINK_COLOURS, Drawing, link_origins
from app.viewer.camera import bounding_sphere
from app.viewer.controller import Pose
from app.viewer.labels import (
    CHANNELS,
    NARROW_PX,
    anchors,
    box_size,
    channel_point,
    place,
    project,
    texts,
    unproject,
)

__all__ = ["HIGHLIGHTS", "MM", "Highlight", "LegScene", "Mover", "qmul", "revolute_frames", "set_wxyz"]

MM = 1000.0
"""Scene units per metre."""
GREEN = (40, 180, 90)
RED = (220, 50, 50)
TRAIL = (255, 170, 40)
FADED = 0.12
"""Opacity of the links outside a highlighted subsystem."""
BODY_OPACITY = 0.45
"""The housing and servos are context: see-through, so they never hide a five-bar."""

LEADER = (120, 120, 120)
LABEL_PERIOD_S = 0.1
"""A tab's labels are placed again at most this often after its camera or the pose moved."""
LABEL_REST_S = 0.25
"""A pose change places the labels once the leg has been still this long, and a drag of the
gizmo once it ends: labels sent while the leg moves cost a software-rendered page frames, and
so the user's input its answer (`antleg bench --only feel`); they are context, read at rest."""
CSS_HEIGHT_PX = 800.0
"""The tallest canvas (CSS px) assumed when the page reports more device pixels: a label's
size is known in CSS px only, so on a high-density screen it is taken as larger, never smaller."""
JOINT_ANCHORS = {
    # Which corner of each joint label sits on its joint: chosen so that no two labels meet in
    # any preset (the hip's label goes down and right of A1, the knee's down and left of B1, …).
    "A1 hip": "top-left",
    "B1 knee": "top-right",
    "B2": "bottom-right",
    "C2": "bottom-left",
    "C1 foot": "bottom-left",
}

Highlight = Literal["none", "SFB-F", "SFB-C", "parallelogram"]
HIGHLIGHTS: dict[Highlight, frozenset[str]] = {
    "none": frozenset(LINK_COLOURS),
    "SFB-F": frozenset({"shaft_1", "shaft_2", "distal_1", "distal_2"}),
    "SFB-C": frozenset({"shaft_3", "shaft_4", "distal_3", "distal_4"}),
    "parallelogram": frozenset({"femur", "crank", "coupler", "tibia"}),
}
"""Subsystem → the links drawn opaque when it is highlighted."""


class LegScene:
    """Draws poses; reports drags of the foot gizmo through `on_drag(phase, target_m)`."""

    def __init__(
        self,
        server: viser.ViserServer,
        leg: Leg,
        urdf_path: Path,
        *,
        joint_names: Mapping[str, str] | None = None,
        on_drag: Callable[[str, np.ndarray], None],
        generated: bool = False,
    ) -> None:
        self._server = server
        self._leg = leg
        self._lock = threading.Lock()
        # One tab's shadow nodes are replaced by one call at a time: two at once (a quick second
        # choice) would each remove what the other is adding under the same names.
        self._shadow_lock = threading.Lock()
        self._dragging = False
        self.stock_posing = False
        """Pose joints through `ViserUrdf.update_cfg` instead (the baseline of `antleg bench`)."""
        self._trail_sent = 0.0
        self._shadows: dict[int, dict[str, viser.MeshHandle]] = {}
        """Tab → its own variants of the links while it highlights a subsystem."""
        self._tab_labels: dict[int, _TabLabels] = {}
        """Tab → its own placed labels (placed for its camera)."""
        self._label_inputs: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._label_cv = threading.Condition()
        self._label_dirty: set[int] = set()
        self._label_due = 0.0
        """When (monotonic s) the labels marked dirty may be placed: a moving pose pushes it on."""
        self._label_closed = False
        self.trail_period_s = 0.1
        """The trail is context, not feedback: redrawn at most this often (0: every pose)."""
        scene = server.scene
        scene.set_up_direction("+z")
        # Measured in the page (`antleg bench --only feel`): the default lights' shadow maps
        # doubled the time from a slider key to the redrawn leg in software WebGL (the scene
        # is drawn again per light), and the leg's own shadows were barely visible.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        reach_mm = (leg.femur + leg.tibia) * MM
        # The ground spans the leg's reach round the hip. Measured in the page during a 60 Hz
        # drag (software WebGL, GPU process ms a frame): viser's grid shader costs in proportion
        # to the window it covers, 247-292 ms at twice this width against 181 with no grid and
        # 210-220 at this width; the same grid as line segments, thin boxes or a texture cost
        # more, not less (344, 605-684, 328-372).
        scene.add_grid(
            "/ground",
            width=2 * reach_mm,
            height=2 * reach_mm,
            cell_size=5.0,
            section_size=25.0,
            position=(0.0, 0.0, -reach_mm - 2.0),
        )
        # Thin axes: a reference, not a part of the mechanism.
        scene.add_frame(
            "/body", axes_length=0.25 * reach_mm, axes_radius=0.003 * reach_mm, origin_radius=0.008 * reach_mm
        )
        urdf = yourdfpy.URDF.load(
            urdf_path, filename_handler=partial(yourdfpy.filename_handler_magic, dir=urdf_path.parent)
        )
        # antleg's own model is drawn with plain meshes (one colour per subsystem) so that
        # highlighting can fade links; a user's URDF keeps its own materials.
        override = (0.5, 0.5, 0.5) if generated else None
        self._urdf = ViserUrdf(
            server, urdf, scale=MM, root_node_name="/body/leg", mesh_color_override=override
        )
        names = self._urdf.get_actuated_joint_names()
        self._urdf.update_cfg(np.zeros(len(names)))  # joint frames start at identity
        self._movers = revolute_frames(self._urdf)
        mapping = dict(joint_names or {})
        # Our joint name for each joint of the displayed URDF, in its actuated order.
        inverse = {theirs: ours for ours, theirs in mapping.items()}
        self._our_names = [inverse.get(n, n) for n in names]
        self._mover_names = [inverse.get(name, name) for name, *_ in self._movers or ()]
        self._link_meshes = _link_meshes(self._urdf) if generated else {}
        for link, mesh in self._link_meshes.items():
            mesh.color = tuple(round(255 * c) for c in COLOURS[LINK_COLOURS[link]][:3])
        self.highlight("none")
        self._drawing = Drawing.of(leg)
        frames = _link_frames(self._urdf) if generated else {}
        self.channel_labels = self._add_channel_labels(frames)
        self.joint_labels = self._add_joint_labels(frames)
        self._marker = scene.add_icosphere("/target", radius=0.035 * reach_mm, color=GREEN, subdivisions=3)
        self._trail = scene.add_spline_catmull_rom(
            "/trail",
            points=np.zeros((2, 3)),
            thickness=2.0,
            thickness_units="screen",
            color=TRAIL,
            visible=False,
        )
        self._gizmo = scene.add_transform_controls(
            "/foot_gizmo", scale=0.3 * reach_mm, disable_rotations=True, line_width=3.0, depth_test=False
        )

        @self._gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.client is None:
                return
            with self._lock:
                self._dragging = event.phase != "end"
            on_drag(event.phase, np.asarray(event.target.position, dtype=float) / MM)

        self._label_thread = threading.Thread(target=self._place_loop, daemon=True, name="antleg-labels")
        self._label_thread.start()

    @property
    def gizmo(self) -> viser.TransformControlsHandle:
        """The foot gizmo (browser tests and benchmarks drive it)."""
        return self._gizmo

    def highlight(self, which: Highlight, *, client: viser.ClientHandle | None = None) -> None:
        """Draw `which` subsystem opaque and fade the others ("none": everything opaque).

        With a `client`, in that tab only: its own variants of the links shadow the shared ones
        (viser draws a client's node of the same name instead), under the shared joint frames,
        so they move with every pose at no cost per pose. "none" removes them.
        """
        if which not in HIGHLIGHTS:
            raise ValueError(f"unknown subsystem {which!r}; choose from {', '.join(HIGHLIGHTS)}")
        keep = HIGHLIGHTS[which]
        if client is None:
            with self._server.atomic():
                for link, mesh in self._link_meshes.items():
                    mesh.opacity = _opacity(link, keep)
            return
        with self._shadow_lock:
            with self._lock:
                old = self._shadows.pop(client.client_id, {})
            with client.atomic():
                for handle in old.values():
                    handle.remove()
                shadows = {}
                if which != "none":
                    for link, mesh in self._link_meshes.items():
                        shadows[link] = client.scene.add_mesh_simple(
                            mesh.name,
                            vertices=mesh.vertices,
                            faces=mesh.faces,
                            color=mesh.color,
                            opacity=_opacity(link, keep),
                        )
            with self._lock:
                self._shadows[client.client_id] = shadows

    def show_joint_labels(self, visible: bool, *, client: viser.ClientHandle | None = None) -> None:
        """Show or hide the joint labels (A1, B1, B2, C2, C1); with a `client`, in that tab only."""
        if client is None:
            for label in self.joint_labels:
                label.visible = visible
            return
        with self._lock:
            tab = self._tab_labels.get(client.client_id)
            if tab is None:
                return
            tab.joints = visible
        self._mark(client.client_id)

    def attach_labels(self, client: viser.ClientHandle) -> None:
        """Give a tab its own labels, placed for its camera; placed again as the camera moves."""
        with self._lock:
            self._tab_labels[client.client_id] = _TabLabels(client=client)

        @client.camera.on_update
        def _(_: viser.CameraHandle) -> None:
            self._mark(client.client_id)

        self._mark(client.client_id)

    def labels_placed(self, client_id: int) -> tuple[tuple[float, ...], np.ndarray] | None:
        """A tab's labels as last placed: the leg inputs (rad) they were placed for and where they
        were put (scene units, in label order); None before the first placement."""
        with self._lock:
            tab = self._tab_labels.get(client_id)
        if tab is None or tab.placed_for is None or tab.placed is None:
            return None
        return tab.placed_for, tab.placed.copy()

    def relabel(self, pose: Pose) -> None:
        """Place every tab's labels again for `pose` once the leg rests (`LABEL_REST_S`; called with
        the paced panels, not per drag event)."""
        with self._label_cv:
            if pose.inputs != self._label_inputs:
                self._label_due = time.monotonic() + LABEL_REST_S
            self._label_inputs = pose.inputs
            with self._lock:
                self._label_dirty.update(self._tab_labels)
            self._label_cv.notify()

    def close_labels(self) -> None:
        """Stop the thread that places the labels."""
        with self._label_cv:
            self._label_closed = True
            self._label_cv.notify()
        self._label_thread.join(timeout=1.0)

    def _mark(self, client_id: int) -> None:
        with self._label_cv:
            self._label_dirty.add(client_id)
            self._label_cv.notify()

    def _place_loop(self) -> None:
        # At most one placement a period for all tabs: orbiting the camera or dragging sends
        # 60 updates a second, and a label read a tenth of a second late still reads.
        while True:
            with self._label_cv:
                while not self._label_closed:
                    wait = self._label_due - time.monotonic()
                    with self._lock:
                        dragging = self._dragging
                    if self._label_dirty and wait <= 0.0 and not dragging:
                        break
                    # (A drag's end wakes the loop, `drag_ended`; while one lasts, it looks again
                    # each period all the same.)
                    timeout = LABEL_PERIOD_S if dragging else (wait if self._label_dirty else None)
                    self._label_cv.wait(timeout=timeout)
                if self._label_closed:
                    return
                dirty, self._label_dirty = self._label_dirty, set()
                inputs = self._label_inputs
            for client_id in dirty:
                with self._lock:
                    tab = self._tab_labels.get(client_id)
                if tab is not None:
                    self._place(tab, inputs)
            time.sleep(LABEL_PERIOD_S)

    def _place(self, tab: _TabLabels, inputs: tuple[float, float, float, float]) -> None:
        camera = tab.client.camera
        if not camera.image_height:
            return  # no camera reported yet: its first report places the labels
        height = min(float(camera.image_height), CSS_HEIGHT_PX)
        width = height * float(camera.image_width) / float(camera.image_height)
        shown = texts(self._leg, joints=tab.joints, narrow=width < NARROW_PX)
        lens = {
            "position": np.asarray(camera.position, dtype=float),
            "look_at": np.asarray(camera.look_at, dtype=float),
            "up": np.asarray(camera.up_direction, dtype=float),
            "fov": float(camera.fov),
            "width_px": width,
            "height_px": height,
        }
        where = anchors(self._leg, self._drawing, np.asarray(inputs))
        points = np.array([where[key] for key in shown]) * MM
        px, depth = project(points, **lens)
        depth = np.maximum(depth, 1e-3)
        at = unproject(place(px, [box_size(t) for t in shown.values()]), depth, **lens)
        words = tuple(shown.values())
        tab.placed_for = tuple(inputs)
        if (
            tab.placed is not None
            and tab.texts == words
            and tab.placed.shape == at.shape
            and np.allclose(tab.placed, at, atol=1e-3)
        ):
            return  # nothing moved on this tab's screen: nothing to send
        tab.placed = at
        scene = tab.client.scene
        with tab.client.atomic():
            if tab.texts != words:
                for handle in tab.labels:
                    handle.remove()
                if tab.leaders is not None:
                    tab.leaders.remove()
                tab.labels = [
                    scene.add_label(
                        f"/labels/{i}/{'channel' if key in CHANNELS else 'joint'}_label",
                        text,
                        anchor="center-center",
                    )
                    for i, (key, text) in enumerate(shown.items())
                ]
                tab.texts = words
                tab.leaders = scene.add_line_segments(
                    "/labels/leaders",
                    points=np.zeros((len(words), 2, 3), dtype=np.float32),
                    colors=LEADER,
                    thickness=1.0,
                    thickness_units="screen",
                )
            for handle, p in zip(tab.labels, at, strict=True):
                handle.position = (float(p[0]), float(p[1]), float(p[2]))
            if tab.leaders is not None:  # (added with the labels)
                tab.leaders.points = np.stack([points, at], axis=1).astype(np.float32)

    def forget(self, client_id: int) -> None:
        """Drop a closed tab's variants (viser removed them with its connection)."""
        with self._lock:
            self._shadows.pop(client_id, None)
            self._tab_labels.pop(client_id, None)

    def leg_sphere(self, inputs: tuple[float, float, float, float]) -> tuple[np.ndarray, float]:
        """Centre (mm) and radius (mm) of a sphere round the leg in this pose: the hip's
        five-bars, the parallelogram and the foot (not the servos behind)."""
        leg = self._leg
        st = leg.fk(np.asarray(inputs))
        b1, b2 = leg.femur * st.d1, leg.crank * st.d2
        hip = max(r for pair in self._drawing.radii.values() for r in pair)
        points = np.vstack([hip * np.vstack([np.eye(3), -np.eye(3)]), b1, b2, b1 + b2, st.foot])
        centre, radius = bounding_sphere(points * MM)
        return centre, radius

    def _add_channel_labels(self, frames: Mapping[str, str]) -> list[viser.LabelHandle]:
        # On each input shaft, where its proximal arc meets the revolute axis w. These shared
        # labels stay hidden: each tab draws its own, placed for its camera (`_place`), since
        # only a layout made for the camera keeps the labels apart in every pose.
        labels = []
        for ch in (1, 2, 3, 4):
            frame = frames.get(f"shaft_{ch}")
            if frame is None:
                continue
            at = channel_point(self._drawing, ch) * MM
            labels.append(
                self._server.scene.add_label(
                    f"{frame}/channel_label",
                    f"ch{ch}",
                    position=tuple(at),
                    anchor="center-center",
                    visible=False,
                )
            )
        return labels

    def _add_joint_labels(self, frames: Mapping[str, str]) -> list[viser.LabelHandle]:
        dr = self._drawing
        leg = dr.leg
        origins = link_origins(dr)
        b1, b2 = leg.femur * dr.d1, leg.crank * dr.d2
        where = {
            "A1 hip": ("body", np.zeros(3)),
            "B1 knee": ("femur", b1),
            "B2": ("crank", b2),
            "C2": ("coupler", b1 + b2 - origins["coupler"]),
            "C1 foot": ("foot", np.zeros(3)),
        }
        labels = []
        for text, (link, at) in where.items():
            frame = "/body/leg/visual" if link == "body" else frames.get(link)
            if frame is None:
                continue
            labels.append(
                self._server.scene.add_label(
                    f"{frame}/joint_label",
                    text,
                    position=tuple(at * MM),
                    anchor=JOINT_ANCHORS[text],
                    visible=False,
                )
            )
        return labels

    def joint_vector(self, inputs: tuple[float, float, float, float]) -> np.ndarray:
        """The displayed URDF's actuated joint values for these inputs (closed form)."""
        values = self._leg.joint_positions(np.asarray(inputs))
        return np.array([values.get(name, 0.0) for name in self._our_names])

    def _pose_joints(self, inputs: tuple[float, float, float, float]) -> None:
        if self._movers is None or self.stock_posing:
            self._urdf.update_cfg(self.joint_vector(inputs))
            return
        # A revolute joint only turns its frame about a fixed axis: one quaternion product
        # per joint instead of yourdfpy's whole forward kinematics and a matrix → quaternion.
        values = self._leg.joint_positions(np.asarray(inputs))
        for (_, frame, q0, axis), ours in zip(self._movers, self._mover_names, strict=True):
            half = 0.5 * values.get(ours, 0.0)
            set_wxyz(frame, qmul(q0, (math.cos(half), *(math.sin(half) * axis))))

    def show(self, pose: Pose) -> None:
        """Draw `pose` (called by the controller under its lock)."""
        with self._server.atomic():
            self._pose_joints(pose.inputs)
            self._marker.position = tuple(c * MM for c in pose.target)
            self._marker.color = GREEN if pose.target_reachable else RED
            with self._lock:
                dragging = self._dragging
            # While the user holds the gizmo it is theirs; otherwise it sits on the foot.
            if not dragging:
                self._gizmo.position = tuple(c * MM for c in pose.foot)
            now = time.monotonic()
            if now - self._trail_sent >= self.trail_period_s or len(pose.trail) < 2:
                self._trail_sent = now
                if len(pose.trail) >= 2:
                    self._trail.points = np.asarray(pose.trail) * MM
                self._trail.visible = len(pose.trail) >= 2

    def drag_ended(self, pose: Pose) -> None:
        """Put the gizmo back on the foot (the red marker keeps showing the refused target), and
        place the labels held back while the drag lasted."""
        self._gizmo.position = tuple(c * MM for c in pose.foot)
        with self._label_cv:
            self._label_due = 0.0
            self._label_cv.notify()


@dataclasses.dataclass
class _TabLabels:
    """One tab's own labels (mutable: replaced as its joint labels are shown or hidden)."""

    client: viser.ClientHandle
    joints: bool = False
    labels: list[viser.LabelHandle] = dataclasses.field(default_factory=list)
    leaders: viser.LineSegmentsHandle | None = None
    texts: tuple[str, ...] = ()
    """The texts of `labels` (a canvas made narrow or wide changes them)."""
    placed: np.ndarray | None = None
    """Where the labels were last put (scene units), so that an unchanged layout is not sent again."""
    placed_for: tuple[float, ...] | None = None
    """The leg's inputs (rad) the labels were last placed for."""


def _opacity(link: str, keep: frozenset[str]) -> float | None:
    # None (opaque) rather than 1.0: three.js draws any mesh given an opacity in its slower
    # transparent pass, sorted back to front.
    full = BODY_OPACITY if link == "body" else None
    return full if link in keep else FADED


def _link_frames(urdf: ViserUrdf) -> dict[str, str]:
    """Link name → the scene node of its frame (viser 1.1 names a frame by its link path)."""
    return {h.name.rsplit("/", 1)[-1]: h.name for h in getattr(urdf, "_joint_frames", ())}


def _link_meshes(urdf: ViserUrdf) -> dict[str, viser.MeshHandle]:
    """Link name → its mesh, for the links of antleg's model (nodes named `…/<link>_visual`)."""
    meshes = {}
    for handle in getattr(urdf, "_meshes", ()):
        link = handle.name.rsplit("/", 1)[-1].removesuffix("_visual")
        if link in LINK_COLOURS and isinstance(handle, viser.MeshHandle):
            meshes[link] = handle
    return meshes


Mover = tuple[str, viser.SceneNodeHandle, tuple[float, float, float, float], np.ndarray]


def revolute_frames(urdf: ViserUrdf) -> list[Mover] | None:
    """(joint name, frame, origin quaternion, unit axis) per revolute joint, or None when the
    model has joints of other kinds (a user's URDF): then ViserUrdf.update_cfg does the work."""
    # ViserUrdf keeps one frame per joint in joint-map order; viser 1.1 names them as below.
    joints = getattr(urdf, "_joint_map_values", None)
    frames = getattr(urdf, "_joint_frames", None)
    if joints is None or frames is None or len(joints) != len(frames):
        return None
    movers: list[Mover] = []
    for joint, frame in zip(joints, frames, strict=True):
        assert isinstance(joint, yourdfpy.Joint)
        if joint.type == "fixed":
            continue
        if joint.type not in ("revolute", "continuous"):
            return None
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin)
        q0 = tuple(float(c) for c in tf.SO3.from_matrix(origin[:3, :3]).wxyz)
        axis = np.asarray(joint.axis, dtype=float)
        movers.append((joint.name, frame, q0, axis / np.linalg.norm(axis)))  # type: ignore[arg-type]
    return movers


def set_wxyz(frame: viser.SceneNodeHandle, wxyz: tuple[float, float, float, float]) -> None:
    """`frame.wxyz = wxyz` without the setter's `np.allclose` no-change test.

    On a drag every joint turns, so that test only costs time (it was a third of a drag event).
    This is the setter's own write path in viser 1.1 (pinned in pyproject.toml); should the
    internals differ, the public setter is used.
    """
    impl = getattr(frame, "_impl", None)
    try:
        impl.wxyz[:] = wxyz  # type: ignore[union-attr]
        impl.api._queue_scene_message(_messages.SetOrientationMessage(impl.name, wxyz))  # type: ignore[union-attr]
    except AttributeError:
        frame.wxyz = wxyz


def qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """The Hamilton product `a * b` of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )
