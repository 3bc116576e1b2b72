"""`antleg study show`: a study's results in the browser.

- a scatter of any two numeric columns (x and y chosen in dropdowns), the Pareto front for a
  direction chosen per axis (`app.study.pareto`) marked and joined;
- a chosen point (slider, or "next on the front"): its row in a table, and its leg, rebuilt
  from the study's base and the point's values by the study's own code
  (`app.study.points.point_of`), drawn beside the paper's leg, both at their neutral pose;
- when the study varies the robot (a robot-file key or `scale`) or names a base robot, the
  point's hexapod too, standing beside the paper's (the built-in robot) behind the legs.

Every tab shows the same choice (the GUI is the server's). A value a client sends that is not
one the page offered (a column, a direction, a row) is ignored.
"""

from __future__ import annotations

import html
import math
import threading
from functools import partial
from typing import Any

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.legfile import LegFileError, load_leg
from app.model import ModelFiles, resolve_urdf
from app.study.keys import ROBOT_KEYS
from app.study.pareto import pareto_front
from app.study.points import point_of
from app.viewer.app import OPENING_FOV
from app.viewer.camera import covered, fit_view
from app.viewer.scene import MM
from app.viewer.study.data import COST, StudyData
from app.viewer.study.plot import scatter_svg
from app.viewer.study.robot import DrawnRobot

__all__ = [
    "DIRECTIONS",
    "PAPER",
    "PAPER_ROBOT",
    "POINT",
    "POINT_ROBOT",
    "DrawnLeg",
    "StudyView",
    "default_direction",
    "shows_robots",
]

DIRECTIONS = ("maximised", "minimised")
PAPER = "/paper"
POINT = "/point"
"""Scene roots: the paper's leg and the chosen point's (each leg under `<root>/leg`)."""
PAPER_ROBOT = "/paper_robot"
POINT_ROBOT = "/point_robot"
"""Scene roots of the two hexapods (each under `<root>/robot`), when the study varies the robot."""
PAPER_COLOUR = (0.62, 0.64, 0.68)
POINT_COLOUR = (0.11, 0.49, 0.84)
_SMALLER_IS_BETTER = (
    "saturated_fraction",
    "stance_slip_mm",
    "loop_gap_mm",
    "lateral_mm",
    "worst_torque_ratio",
    "max_leg_load_n",
    "wall_s",
    "cpu_s",
)


def default_direction(column: str) -> str:
    """The direction a column is usually wanted in (a slip, a load, a cost: smaller).

    >>> default_direction("sim.stance_slip_mm"), default_direction("workspace.v_free_mm3")
    ('minimised', 'maximised')
    """
    return "minimised" if column.rpartition(".")[2] in _SMALLER_IS_BETTER else "maximised"


def shows_robots(data: StudyData) -> bool:
    """Whether the view draws the points' robots: a study that varies a robot-file key or the
    size, or that names a base robot of its own."""
    spec = data.spec
    if spec is None:
        return False
    return spec.robot is not None or any(k in ROBOT_KEYS or k == "scale" for k in spec.vary)


class DrawnLeg:
    """One leg's URDF at its neutral pose under `root` (as the leg app draws its model)."""

    def __init__(
        self, server: viser.ViserServer, leg: Leg, model: ModelFiles, *, root: str, colour: tuple[float, ...]
    ) -> None:
        urdf = yourdfpy.URDF.load(
            model.urdf, filename_handler=partial(yourdfpy.filename_handler_magic, dir=model.urdf.parent)
        )
        self.root = root
        self.reach_mm = (leg.femur + leg.tibia) * MM
        # Our own frame round the URDF: removing it takes every node of the leg at once
        # (ViserUrdf.remove removes parents before children and warns for each child).
        self.frame = server.scene.add_frame(f"{root}/leg", show_axes=False)
        self.urdf = ViserUrdf(
            server,
            urdf,
            scale=MM,
            root_node_name=f"{root}/leg",
            mesh_color_override=colour if model.generated else None,
        )
        names = self.urdf.get_actuated_joint_names()
        ours = {theirs: mine for mine, theirs in model.joints.items()}
        values = leg.joint_positions(np.zeros(4))  # the neutral pose
        self.urdf.update_cfg(np.array([values.get(ours.get(n, n), 0.0) for n in names]))

    def remove(self) -> None:
        """Take the leg out of the scene."""
        self.frame.remove()


def _cell(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.5g}"
    return str(value)


class StudyView:
    """The Study page on one viser server."""

    def __init__(self, server: viser.ViserServer, data: StudyData) -> None:
        if not data.rows:
            raise ValueError("a study view needs at least one point")
        self.server = server
        self.data = data
        # Re-entrant: assigning the slider from code fires its callback at once, in this thread.
        self._lock = threading.RLock()
        self._columns = {c: data.values(c) for c in data.numeric}
        self._point_leg: DrawnLeg | None = None
        self._point_robot: DrawnRobot | None = None
        self.chosen = 0
        self.point_error: str | None = None
        """Why the chosen point's leg is not drawn (None: it is)."""
        name = data.spec.name if data.spec is not None else data.folder.name
        gui = server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False, show_share_button=False)
        gui.set_panel_label(f"antleg · study {name}")
        refused = sum(r.get("status") != "ok" for r in data.rows)
        gui.add_markdown(
            f"**{html.escape(name)}**: {len(data.rows)} points"
            + (f" ({refused} refused by their computation)" if refused else "")
        )

        metrics = [c for c in data.numeric if c not in data.varied and c not in COST]
        choices = tuple(data.numeric) or ("(no numbers)",)
        x0 = metrics[0] if metrics else choices[0]
        y0 = metrics[1] if len(metrics) > 1 else (choices[1] if len(choices) > 1 else choices[0])
        with gui.add_folder("Scatter"):
            self.x = gui.add_dropdown("x", choices, initial_value=x0)
            self.x_dir = gui.add_dropdown("x is", DIRECTIONS, initial_value=default_direction(x0))
            self.y = gui.add_dropdown("y", choices, initial_value=y0)
            self.y_dir = gui.add_dropdown("y is", DIRECTIONS, initial_value=default_direction(y0))
            self.plot = gui.add_html("")
        n = len(data.rows)
        with gui.add_folder("Point"):
            self.slider = gui.add_slider(
                "point", min=0, max=max(1, n - 1), step=1, initial_value=0, disabled=n < 2
            )
            self.next_front = gui.add_button("next on the front")
            self.row = gui.add_html("")
        self.front = np.zeros(n, dtype=bool)

        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        paper_spec = load_leg()
        self.paper = DrawnLeg(
            server, Leg(paper_spec), resolve_urdf(paper_spec), root=PAPER, colour=PAPER_COLOUR
        )
        reach = self.paper.reach_mm
        server.scene.add_frame(PAPER, show_axes=False)
        server.scene.add_label(f"{PAPER}/label", "the paper's leg", position=(0.0, 0.0, 0.35 * reach))
        self._point_frame = server.scene.add_frame(POINT, show_axes=False, position=(2.2 * reach, 0.0, 0.0))
        self._point_label = server.scene.add_label(f"{POINT}/label", "", position=(0.0, 0.0, 0.35 * reach))
        grid = server.scene.add_grid(
            "/ground",
            width=8 * reach,
            height=4 * reach,
            cell_size=5.0,
            section_size=25.0,
            position=(1.1 * reach, 0.0, -1.05 * reach),
        )
        centre, radius = (1.1 * reach, 0.0, -0.45 * reach), 1.9 * reach
        view_from = (0.0, -1.0, 0.35)
        self.paper_robot: DrawnRobot | None = None
        if shows_robots(data):
            # The hexapods stand behind the legs, on the same ground, the paper's on the left.
            paper_robot = Robot.default()
            ground = -1.05 * reach
            self.paper_robot = DrawnRobot(
                server,
                paper_robot,
                resolve_urdf(paper_robot.legs[0].spec),
                root=PAPER_ROBOT,
                colour=PAPER_COLOUR,
            )
            size = self.paper_robot.size_mm
            self._robot_y = 1.6 * reach + 0.5 * float(size[1])
            server.scene.add_frame(PAPER_ROBOT, show_axes=False, position=(0.0, self._robot_y, ground))
            server.scene.add_label(
                f"{PAPER_ROBOT}/label", "the paper's hexapod", position=(0.0, 0.0, 1.3 * float(size[2]))
            )
            self._point_robot_frame = server.scene.add_frame(
                POINT_ROBOT, show_axes=False, position=(float(size[0]), self._robot_y, ground)
            )
            # Both rows in view: the legs in front, the robots (a paper robot's width each) behind.
            centre = (0.5 * float(size[0]), 0.5 * self._robot_y, ground + 0.5 * float(size[2]))
            radius = 0.35 * float(np.hypot(2.0 * size[0], self._robot_y + 0.5 * size[1] + reach))
            view_from = (0.0, -1.0, 0.8)  # higher: the legs' row in front does not hide the robots'
            grid.height = 2.0 * (self._robot_y + size[1])
            grid.width = 6.0 * size[0]
        # From the front and a little above, everything in the part of a 1280×800 window the
        # panel leaves free (the leg app's framing).
        camera = server.initial_camera
        camera.fov = OPENING_FOV
        opening = fit_view(
            view_from,
            centre=centre,
            radius=radius,
            fov=OPENING_FOV,
            aspect=1.6,
            covered=covered(1280.0),
        )
        camera.look_at = opening.look_at
        camera.position = opening.position
        camera.near = 1.0
        camera.far = 100.0 * max(reach, radius)

        self._axis_handles = (self.x, self.x_dir, self.y, self.y_dir)
        self._axes_shown: tuple[Any, ...] | None = None
        """The last values drawn (put back when a client sends one the page did not offer)."""
        for handle in self._axis_handles:
            handle.on_update(self._axes_changed)
        self.slider.on_update(self._slider_moved)
        self.next_front.on_click(self._next_on_front)
        with self._lock:
            self._redraw_plot()
            front = np.flatnonzero(self.front)
            self._choose(int(front[0]) if len(front) else 0)

    # --- callbacks (a client's values are checked: only what the page offered is taken) ---

    def _axes_changed(self, _: Any) -> None:
        with self._lock:
            self._redraw_plot()

    def _slider_moved(self, _: Any) -> None:
        value = self.slider.value
        index = round(value) if isinstance(value, (int, float)) and math.isfinite(value) else -1
        with self._lock:
            if not 0 <= index < len(self.data.rows):
                self.slider.value = self.chosen  # put the chosen row back
                return
            if index != self.chosen:
                self._choose(index)

    def _next_on_front(self, _: Any) -> None:
        with self._lock:
            front = np.flatnonzero(self.front)
            if not len(front):
                return
            later = front[front > self.chosen]
            self._choose(int(later[0] if len(later) else front[0]))

    # --- drawing (under the lock) ---

    def _axis(self, column: Any, direction: Any) -> tuple[str, bool] | None:
        if column not in self._columns or direction not in DIRECTIONS:
            return None
        return column, direction == "maximised"

    def _redraw_plot(self) -> None:
        x = self._axis(self.x.value, self.x_dir.value)
        y = self._axis(self.y.value, self.y_dir.value)
        if x is None or y is None:  # not a column or direction the page offered: put the last back
            if not self._columns:
                self.plot.content = "<p>no numeric columns to draw</p>"
            for handle, value in zip(self._axis_handles, self._axes_shown or (), strict=False):
                if handle.value != value:
                    handle.value = value  # fires _axes_changed again, with a valid value
            return
        self._axes_shown = tuple(h.value for h in self._axis_handles)
        xs, ys = self._columns[x[0]], self._columns[y[0]]
        self.front = pareto_front(np.column_stack([xs, ys]), maximise=(x[1], y[1]))
        self.plot.content = scatter_svg(
            xs, ys, front=self.front, chosen=self.chosen, x_label=x[0], y_label=y[0]
        )
        self._show_row()

    def _choose(self, index: int) -> None:
        self.chosen = index
        if self.slider.value != index:
            self.slider.value = index  # fires _slider_moved, which finds nothing to do
        self._redraw_plot()
        self._draw_point_leg()

    def _show_row(self) -> None:
        row = self.data.rows[self.chosen]
        varied = [c for c in self.data.varied]
        rest = [c for c in self.data.columns if c not in varied and c not in ("key", "antleg_version")]
        lines = [f"<b>row {self.chosen}</b>{' · on the front' if self.front[self.chosen] else ''}"]
        lines.append('<table class="study-row" style="font-size: 0.85em; border-collapse: collapse">')
        for c in (*varied, *rest, "key"):
            if c not in row:
                continue
            style = ' style="font-weight: bold"' if c in varied else ""
            lines.append(
                f"<tr{style}><td style='padding-right: 1em'>{html.escape(c)}</td>"
                f"<td>{html.escape(_cell(row[c]))}</td></tr>"
            )
        lines.append("</table>")
        if self.point_error:
            lines.append(f"<p style='color: #c92a2a'>{html.escape(self.point_error)}</p>")
        self.row.content = "".join(lines)

    def _draw_point_leg(self) -> None:
        if self._point_leg is not None:
            self._point_leg.remove()
            self._point_leg = None
        if self._point_robot is not None:
            self._point_robot.remove()
            self._point_robot = None
        data = self.data
        if data.spec is None or data.base is None:
            self.point_error = "no study file (pass --study FILE.toml): the point's leg is not drawn"
            self._point_label.text = "(no study file)"
            self._show_row()
            return
        try:
            point = point_of(data.spec, data.base, data.rows[self.chosen])
            leg = Leg(point.leg)
            model = resolve_urdf(point.leg)
            self._point_leg = DrawnLeg(self.server, leg, model, root=POINT, colour=POINT_COLOUR)
            if self.paper_robot is not None:
                self._point_robot = DrawnRobot(
                    self.server, point.robot, model, root=POINT_ROBOT, colour=POINT_COLOUR
                )
        except (ValueError, LegFileError) as exc:
            self.point_error = f"this point's leg cannot be built: {' '.join(str(exc).split())}"
            self._point_label.text = f"row {self.chosen}: not drawn"
            self._show_row()
            return
        self.point_error = None
        # Side by side whatever the point's size: the hips a reach apart and a margin.
        gap = self.paper.reach_mm + self._point_leg.reach_mm + 0.2 * self.paper.reach_mm
        self._point_frame.position = (gap, 0.0, 0.0)
        self._point_label.position = (0.0, 0.0, 0.35 * self._point_leg.reach_mm)
        self._point_label.text = f"row {self.chosen}"
        if self.paper_robot is not None and self._point_robot is not None:
            # Beside the paper's robot whatever its size, with a gap of a fifth of the paper's.
            paper, own = float(self.paper_robot.size_mm[0]), float(self._point_robot.size_mm[0])
            x = 0.5 * (paper + own) + 0.2 * paper
            self._point_robot_frame.position = (x, self._robot_y, self._point_robot_frame.position[2])
        self._show_row()

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()
