"""The Workspace folder: V_fixed and V_free beside the paper's figures, and θ3-coloured clouds.

The computation runs on a background thread (`app.workspace.start`) while the leg stays
draggable; results are cached per leg-file content, so a second start is instant.
"""

from __future__ import annotations

import html
import math
import threading

import numpy as np
import viser

from app import workspace
from app.viewer.controller import LegController, Pose
from app.viewer.scene import MM

__all__ = ["WorkspacePanel"]


class WorkspacePanel:
    """Toggles for the free cloud (coloured by θ3), the θ3-fixed cloud and the current-θ3 slice."""

    def __init__(
        self, server: viser.ViserServer, controller: LegController, *, compute_now: bool = True
    ) -> None:
        self._server = server
        self._controller = controller
        self._lock = threading.Lock()
        self._ws: workspace.Workspace | None = None
        self._job: workspace.Job | None = None
        self._slice_theta3: float | None = None
        self._clouds: dict[str, viser.PointCloudHandle] = {}
        self._surface: viser.MeshHandle | None = None
        gui = server.gui
        with gui.add_folder("Workspace", expand_by_default=False):
            self.reading = gui.add_dropdown(
                "θ3 fixed means",
                tuple(workspace.READINGS.values()),
                initial_value=workspace.READINGS["theta3"],
            )
            self.step = gui.add_number("grid step (mm)", 1.0, min=0.25, max=5.0, step=0.25)
            self.compute = gui.add_button("Compute")
            self.progress = gui.add_progress_bar(0.0, animated=True, visible=False)
            self.volumes = gui.add_markdown("not computed yet")
            self.show_free = gui.add_checkbox("θ3 free, coloured by θ3", True)
            self.show_fixed = gui.add_checkbox("θ3 fixed", False)
            self.show_slice = gui.add_checkbox("reachable at current θ3", False)
            self.show_surface = gui.add_checkbox("boundary surface (θ3 free)", False)
            self.point_size = gui.add_slider(
                "point size (mm)", min=0.1, max=2.0, step=0.05, initial_value=0.45
            )
            self.legend = gui.add_html("")

        @self.compute.on_click
        def _(_: viser.GuiEvent) -> None:
            self.start()

        for box in (self.show_free, self.show_fixed, self.show_slice, self.show_surface):
            box.on_update(lambda _: self._draw())

        @self.point_size.on_update
        def _(_: viser.GuiEvent) -> None:
            for cloud in self._clouds.values():
                cloud.point_size = float(self.point_size.value)

        if compute_now:
            self.start()

    def start(self) -> None:
        """(Re)compute in the background with the current settings."""
        by_label = {v: k for k, v in workspace.READINGS.items()}
        with self._lock:
            if self._job is not None and not self._job.done():
                self._job.cancel()
            self.progress.value = 0.0
            self.progress.visible = True
            self.volumes.content = "computing…"
            self._job = workspace.start(
                self._controller.leg,
                step=float(self.step.value) * 1e-3,
                reading=by_label[self.reading.value],  # type: ignore[arg-type]
                progress=self._on_progress,
                on_done=self._on_done,
            )

    def show(self, pose: Pose) -> None:
        """Keep the current-θ3 slice in step with the pose."""
        if (
            self.show_slice.value
            and self._ws is not None
            and (self._slice_theta3 is None or abs(pose.theta3 - self._slice_theta3) > math.radians(0.5))
        ):
            self._draw()

    def close(self) -> None:
        """Cancel a running computation."""
        with self._lock:
            if self._job is not None and not self._job.done():
                self._job.cancel()

    # ------------------------------------------------------------------ internals
    def _on_progress(self, fraction: float) -> None:
        self.progress.value = round(100.0 * fraction, 1)

    def _on_done(self, job: workspace.Job) -> None:
        try:
            ws = job.result(timeout=0)
        except workspace.Cancelled:
            return
        except Exception as exc:  # shown in the panel; the app keeps running
            self.volumes.content = f"failed: {html.escape(str(exc))}"
            self.progress.visible = False
            return
        with self._lock:
            if job is not self._job:
                return
            self._ws = ws
        self.progress.visible = False
        self.volumes.content = _volumes_markdown(ws)
        self._draw()

    def _draw(self) -> None:
        ws = self._ws
        if ws is None:
            return
        size = float(self.point_size.value)
        lim = float(np.max(np.abs(ws.theta3_free))) if len(ws.theta3_free) else 0.0
        views = {
            "free": (
                self.show_free.value,
                lambda: (ws.points_free, workspace.theta3_colours(ws.theta3_free, limit=lim)),
            ),
            "fixed": (
                self.show_fixed.value,
                lambda: (ws.points_fixed, np.array([90, 90, 90], dtype=np.uint8)),
            ),
            "slice": (
                self.show_slice.value,
                lambda: (self._slice(ws), np.array([40, 160, 90], dtype=np.uint8)),
            ),
        }
        with self._server.atomic():
            for name, (visible, make) in views.items():
                if not visible:
                    if name in self._clouds:
                        self._clouds[name].visible = False
                    continue
                points, colours = make()
                self._clouds[name] = self._server.scene.add_point_cloud(
                    f"/workspace/{name}",
                    points=np.asarray(points, dtype=np.float32) * MM,
                    colors=colours,
                    point_size=size,
                    point_shape="circle",
                    precision="float32",
                )
            self.legend.content = _legend_html(workspace.legend(lim)) if self.show_free.value else ""
            self._draw_surface(ws)

    def _draw_surface(self, ws: workspace.Workspace) -> None:
        if not self.show_surface.value:
            if self._surface is not None:
                self._surface.visible = False
            return
        mesh = workspace.boundary_mesh(ws, which="free")
        mesh.apply_scale(MM)
        self._surface = self._server.scene.add_mesh_simple(
            "/workspace/surface",
            vertices=mesh.vertices,
            faces=mesh.faces,
            color=(120, 150, 200),
            opacity=0.35,
            flat_shading=False,
        )

    def _slice(self, ws: workspace.Workspace) -> np.ndarray:
        theta3 = self._controller.pose.theta3
        self._slice_theta3 = theta3
        return workspace.slice_at(ws, self._controller.leg, theta3)


def _volumes_markdown(ws: workspace.Workspace) -> str:
    return "\n".join(
        [
            "| | ours (mm³) | paper (mm³) |",
            "|---|---|---|",
            f"| θ3 fixed | {ws.v_fixed_mm3:,.0f} | {workspace.PAPER_V_FIXED_MM3:,.0f} |",
            f"| θ3 free | {ws.v_free_mm3:,.0f} | {workspace.PAPER_V_FREE_MM3:,.0f} |",
            f"| ratio | {ws.ratio:.2f} | {workspace.PAPER_V_FREE_MM3 / workspace.PAPER_V_FIXED_MM3:.2f} |",
            "",
            f"grid {ws.step * 1e3:g} mm; the paper gives no link lengths or stroke limits, and neither "
            "reading of “θ3 fixed” reproduces both of its figures.",
        ]
    )


def _legend_html(lg: workspace.Legend) -> str:
    stops = ", ".join(f"rgb({r},{g},{b})" for r, g, b in lg.colours[:: max(1, len(lg.colours) // 16)])
    ticks = "".join(f"<span>{html.escape(t)}</span>" for t in lg.tick_labels)
    return (
        f'<div style="font-size:0.8em">{html.escape(lg.title)}</div>'
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between;font-size:0.8em">{ticks}</div>'
    )
