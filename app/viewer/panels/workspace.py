"""The Workspace folder (shared) and each tab's clouds (its own).

The computation is the leg's, so it is shared: V_fixed and V_free beside the paper's figures,
the reading of "θ3 fixed", the grid step, the progress. What a tab draws of it is that tab's:
one cloud at a time (θ3 free coloured by θ3, force, stroke or singularity margin; θ3 fixed;
or the slice reachable at the current θ3), the boundary surface over it, and a legend for
whatever is drawn, right under the cloud's dropdown.

The computation runs on a background thread (`app.workspace.start`) while the leg stays
draggable; results are cached per leg-file content, so a second start is instant.
"""

from __future__ import annotations

import html
import math
import threading
from collections.abc import Callable

import numpy as np
import trimesh
import viser

from app import workspace
from app.viewer.controller import LegController, Pose
from app.viewer.scene import MM

__all__ = ["CLOUDS", "CloudView", "WorkspacePanel"]


CLOUDS = {
    "none": "none",
    "free": "θ3 free (coloured)",
    "fixed": "θ3 fixed",
    "slice": "reachable at the current θ3",
}
"""One cloud at a time (points of different clouds would hide each other), plus the surface."""

FIXED_RGB = (90, 90, 90)
SLICE_RGB = (40, 160, 90)
SURFACE_RGB = (120, 150, 200)
COLOUR_BY_HINT = "what θ3 buys at each point: the roll itself, force, or distance to the limits"
COLOUR_BY_OFF = "only the θ3-free cloud is coloured: choose it under “cloud” first"


class WorkspacePanel:
    """The shared computation: settings, progress, volumes; values per metric on demand."""

    def __init__(
        self, server: viser.ViserServer, controller: LegController, *, compute_now: bool = True
    ) -> None:
        self._controller = controller
        self._lock = threading.Lock()
        self._ws: workspace.Workspace | None = None
        self._job: workspace.Job | None = None
        self._values: dict[str, np.ndarray] = {}
        """Metric → one value per free point, for the current workspace."""
        self._pending: set[str] = set()
        self._surface: tuple[workspace.Workspace, trimesh.Trimesh] | None = None
        self._listeners: list[Callable[[], None]] = []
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
            gui.add_markdown("The clouds are drawn from the View folder, in your tab only.")

        @self.compute.on_click
        def _(_: viser.GuiEvent) -> None:
            self.start()

        if compute_now:
            self.start()

    @property
    def result(self) -> workspace.Workspace | None:
        """The workspace computed last (None until the first computation ends)."""
        return self._ws

    def subscribe(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Call `listener()` when a workspace or a metric's values become ready; returns an
        unsubscribe function."""
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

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

    def values(self, metric: workspace.Metric) -> np.ndarray | None:
        """The metric's values over the free cloud, or None while a background thread computes
        them (listeners hear when they are ready)."""
        ws = self._ws
        if ws is None:
            return None
        with self._lock:
            if metric in self._values:
                return self._values[metric]
            if metric in self._pending:
                return None
            self._pending.add(metric)

        def work() -> None:
            values = workspace.point_values(ws, self._controller.leg, metric)
            with self._lock:
                self._pending.discard(metric)
                if ws is self._ws:
                    self._values[metric] = values
            self._notify()

        threading.Thread(target=work, daemon=True, name=f"antleg-colour-{metric}").start()
        return None

    def surface(self, ws: workspace.Workspace) -> trimesh.Trimesh:
        """The free workspace's boundary (scene units), computed once per workspace."""
        with self._lock:
            if self._surface is not None and self._surface[0] is ws:
                return self._surface[1]
        mesh = workspace.boundary_mesh(ws, which="free")
        mesh.apply_scale(MM)
        with self._lock:
            self._surface = (ws, mesh)
        return mesh

    def close(self) -> None:
        """Cancel a running computation."""
        with self._lock:
            if self._job is not None and not self._job.done():
                self._job.cancel()

    # ------------------------------------------------------------------ internals
    def _notify(self) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:
            listener()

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
            self._values = {}
        self.progress.visible = False
        self.volumes.content = _volumes_markdown(ws)
        self._notify()


class CloudView:
    """One tab's cloud, surface and legend (or every tab's, with the server as `target`).

    Its widgets are added to `target.gui` in the caller's folder; the legend sits right under
    the cloud's dropdown, so it is in view whenever a cloud is.
    """

    def __init__(
        self,
        target: viser.ViserServer | viser.ClientHandle,
        shared: WorkspacePanel,
        controller: LegController,
    ) -> None:
        self._target = target
        self._shared = shared
        self._controller = controller
        self._lock = threading.Lock()
        self._slice_theta3: float | None = None
        self._clouds: dict[str, viser.PointCloudHandle] = {}
        self._surface: viser.MeshHandle | None = None
        self._surface_of: workspace.Workspace | None = None
        self._outside_of: tuple[workspace.Workspace, np.ndarray] | None = None
        gui = target.gui
        self.cloud = gui.add_dropdown(
            "cloud", tuple(CLOUDS.values()), initial_value=CLOUDS["none"], hint="one point cloud at a time"
        )
        self.legend = gui.add_html("")
        self.colour_by = gui.add_dropdown(
            "colour by",
            tuple(m.label for m in workspace.METRICS.values()),
            initial_value=workspace.METRICS["theta3"].label,
            disabled=True,
            hint=COLOUR_BY_OFF,
        )
        self.show_surface = gui.add_checkbox("boundary surface (θ3 free)", False)
        self.point_size = gui.add_slider("point size (mm)", min=0.1, max=2.0, step=0.05, initial_value=0.45)
        for control in (self.cloud, self.colour_by, self.show_surface):
            control.on_update(lambda _: self.draw())

        @self.point_size.on_update
        def _(_: viser.GuiEvent) -> None:
            for cloud in self._clouds.values():
                cloud.point_size = float(self.point_size.value)

        self._unsubscribe = shared.subscribe(self.draw)

    @property
    def which_cloud(self) -> str:
        """The key of `CLOUDS` chosen now."""
        return {v: k for k, v in CLOUDS.items()}[self.cloud.value]

    @property
    def metric(self) -> workspace.Metric:
        """The metric the free cloud is coloured by."""
        return next(k for k, m in workspace.METRICS.items() if m.label == self.colour_by.value)

    def show(self, pose: Pose) -> None:
        """Keep the current-θ3 slice in step with the pose."""
        if (
            self.which_cloud == "slice"
            and self._shared.result is not None
            and (self._slice_theta3 is None or abs(pose.theta3 - self._slice_theta3) > math.radians(0.5))
        ):
            self.draw()

    def close(self) -> None:
        """Stop listening to the shared computation (the tab has gone)."""
        self._unsubscribe()

    def draw(self) -> None:
        """Draw the chosen cloud, the surface and the legend from the shared workspace."""
        with self._lock:
            self._draw()

    def _draw(self) -> None:
        free = self.which_cloud == "free"
        self.colour_by.disabled = not free
        self.colour_by.hint = COLOUR_BY_HINT if free else COLOUR_BY_OFF
        ws = self._shared.result
        if ws is None:
            self.legend.content = "" if self.which_cloud == "none" else _note("computing the workspace…")
            return
        which = self.which_cloud
        legend = ""
        cloud: tuple[np.ndarray, np.ndarray] | None = None
        if which == "free":
            metric = self.metric
            values = self._shared.values(metric)
            if values is None:
                legend = _note("computing colours…")
            elif workspace.METRICS[metric].symmetric:
                low, high = workspace.colour_range(values, metric)
                cloud = (ws.points_free, workspace.colours(values, metric, low=low, high=high))
                legend = _legend_html(workspace.colour_bar(metric, low, high))
            else:
                # By rank among the points on the cloud's outside: those are what a tab sees
                # (the inside is hidden behind them), so its colours spread across the bar.
                seen = values[self._outside(ws)]
                cloud = (ws.points_free, workspace.quantile_colours(values, metric, reference=seen))
                legend = _legend_html(workspace.quantile_bar(seen, metric))
        elif which == "fixed":
            cloud = (ws.points_fixed, np.array(FIXED_RGB, dtype=np.uint8))
            legend = _swatch(FIXED_RGB, f"reachable with θ3 fixed: {ws.v_fixed_mm3:,.0f} mm³")
        elif which == "slice":
            points = self._slice(ws)
            cloud = (points, np.array(SLICE_RGB, dtype=np.uint8))
            legend = _swatch(
                SLICE_RGB, f"reachable at θ3 = {math.degrees(self._slice_theta3 or 0.0):.1f}° now"
            )
        if self.show_surface.value:
            legend += _swatch(SURFACE_RGB, "boundary of the θ3-free workspace")
        scene = self._target.scene
        with self._target.atomic():
            # Fixed order: the one cloud first, the translucent surface over it.
            for name, handle in self._clouds.items():
                handle.visible = name == which and cloud is not None
            if cloud is not None:
                points, rgb = cloud
                self._clouds[which] = scene.add_point_cloud(
                    f"/workspace/{which}",
                    points=np.asarray(points, dtype=np.float32) * MM,
                    colors=rgb,
                    point_size=float(self.point_size.value),
                    point_shape="circle",
                    precision="float32",
                )
            self.legend.content = legend
            self._draw_surface(ws)

    def _draw_surface(self, ws: workspace.Workspace) -> None:
        if not self.show_surface.value:
            if self._surface is not None:
                self._surface.visible = False
            return
        # Light enough to see a cloud and the leg through it.
        opacity = 0.25 if self.which_cloud != "none" else 0.4
        if self._surface is None or self._surface_of is not ws:
            self._surface_of = ws
            mesh = self._shared.surface(ws)
            self._surface = self._target.scene.add_mesh_simple(
                "/workspace/surface",
                vertices=mesh.vertices,
                faces=mesh.faces,
                color=SURFACE_RGB,
                opacity=opacity,
                flat_shading=False,
            )
        self._surface.opacity = opacity
        self._surface.visible = True

    def _outside(self, ws: workspace.Workspace) -> np.ndarray:
        if self._outside_of is None or self._outside_of[0] is not ws:
            self._outside_of = (ws, workspace.shell(ws))
        return self._outside_of[1]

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


def _note(text: str) -> str:
    return f"<div style='font-size:0.8em'>{html.escape(text)}</div>"


def _swatch(rgb: tuple[int, int, int], text: str) -> str:
    r, g, b = rgb
    return (
        "<div style='display:flex;align-items:center;gap:6px;font-size:0.8em'>"
        f"<span style='width:12px;height:12px;border-radius:6px;background:rgb({r},{g},{b})'></span>"
        f"<span>{html.escape(text)}</span></div>"
    )


def _legend_html(lg: workspace.ColourBar) -> str:
    stops = ", ".join(f"rgb({r},{g},{b})" for r, g, b in lg.colours)
    if lg.tick_at:
        # Each tick under its place on the bar (the bar is linear in rank).
        marks = "".join(
            f"<span style='position:absolute;left:{100 * at:.0f}%;transform:translateX(-50%)'>"
            f"{html.escape(t)}</span>"
            for t, at in zip(lg.tick_labels, lg.tick_at, strict=True)
        )
        ticks = f'<div style="position:relative;height:1.3em;font-size:0.8em">{marks}</div>'
    else:
        spans = "".join(f"<span>{html.escape(t)}</span>" for t in lg.tick_labels)
        ticks = f'<div style="display:flex;justify-content:space-between;font-size:0.8em">{spans}</div>'
    how = (
        "<div style='font-size:0.75em;color:#555'>by rank among the points on the cloud's outside "
        "(what is seen): "
        + ", ".join(f"{100 * at:.0f} %" for at in lg.tick_at)
        + " of them lie below the ticks</div>"
        if lg.by_rank
        else ""
    )
    return (
        f'<div style="font-size:0.8em">{html.escape(lg.title)}</div>'
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
        f"{ticks}{how}"
    )
