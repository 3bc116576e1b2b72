"""Hexapod view benchmark: the scene update for six legs, and a 50 Hz gait watched by a browser.

1. The full scene update of one gait tick (`HexapodScene.show`: every link of six legs, the
   body, the support polygon, the CoM and the feet), timed over a recorded walk with no client.
   Baselines in the same run, drawing the same frames: six `ViserUrdf` instances under mount
   frames posed by viser's stock `update_cfg`, and the same six posed by the single-leg app's
   closed-form revolute path (one quaternion per joint).
2. The app's own 50 Hz gait clock walks the default robot for 30 s with one headless chromium
   connected. The page timestamps every body position it receives and shows
   (`app.bench.viewer.page_hook`); each position is distinct while walking, so it names the
   tick that sent it. Lag is the page's time minus the tick's, first third against last third.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import viser
import viser.transforms as tf
from viser.extras import ViserUrdf

from app.bench import Figure
from app.bench.viewer import growth, match_samples, open_pages, position_key, with_chromium
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.model import resolve_urdf
from app.viewer.hexapod import start
from app.viewer.hexapod.app import DISPLAY_HZ, HexapodApp, mount_matrices
from app.viewer.hexapod.controller import HexFrame
from app.viewer.hexapod.scene import ScenePose
from app.viewer.scene import MM, qmul, revolute_frames, set_wxyz

if TYPE_CHECKING:  # playwright is optional: its page type only, for the hints
    from playwright.sync_api import Page

__all__ = ["run"]

Show = Callable[[ScenePose], None]

RATE_HZ = 50.0
BODY_NODE = "/world/hexapod/body"


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """Scene update against six ViserUrdf legs, then a live walk with one browser."""
    del leg  # the default robot's legs come from its own robot file
    robot = Robot.default()
    app = start(robot, host="127.0.0.1", port=0, rate_hz=RATE_HZ)
    try:
        figures = _scene_cost(app, frames=150 if quick else 1000)
        figures += _live(app, seconds=5.0 if quick else 30.0)
    finally:
        app.close()
    return figures


# ---------------------------------------------------------------------------------- scene cost
def _recorded_walk(app: HexapodApp, n: int) -> list[ScenePose]:
    """`n` scene poses of a tripod walk, from the app's own controller (clock paused)."""
    frames: list[ScenePose] = []
    unsubscribe = app.controller.subscribe(lambda f: frames.append(app.scene_pose(f)), replay=False)
    app.controller.clock.stop()
    app.controller.start()
    period = 1.0 / RATE_HZ
    while len(frames) < n:
        app.controller._on_tick(period)
    unsubscribe()
    app.controller.reset_pose()
    app.controller.clock.start()
    return frames[:n]


def _time(show: Show, poses: list[ScenePose]) -> np.ndarray:
    times = np.empty(len(poses))
    for k, pose in enumerate(poses):
        s = time.perf_counter()
        show(pose)
        times[k] = time.perf_counter() - s
    return times


def _scene_cost(app: HexapodApp, *, frames: int) -> list[Figure]:
    poses = _recorded_walk(app, frames)
    _time(app.scene.show, poses[:50])  # warm up
    ours = _time(app.scene.show, poses)
    stock_show, fast_show, close = _six_urdfs(app)
    try:
        _time(stock_show, poses[:20])
        stock = _time(stock_show, poses)
        _time(fast_show, poses[:20])
        fast = _time(fast_show, poses)
    finally:
        close()
    med, p90 = (float(v) for v in np.percentile(ours, [50, 90]) * 1e3)
    stock_med, fast_med = float(np.median(stock)) * 1e3, float(np.median(fast)) * 1e3
    return [
        Figure(
            "scene_update_ms",
            f"scene update, six legs batched ({frames} walk frames, no client)",
            med,
            "ms",
            "<= 5",
            med <= 5.0,
        ),
        Figure("scene_update_p90_ms", "scene update p90", p90, "ms"),
        Figure("scene_stock_urdf_ms", "baseline: six ViserUrdf, stock update_cfg", stock_med, "ms"),
        Figure("scene_fast_urdf_ms", "baseline: six ViserUrdf, closed-form revolute frames", fast_med, "ms"),
        Figure("scene_speedup_stock", "stock six ViserUrdf / batched (medians)", stock_med / med, "x"),
        Figure("scene_speedup_fast", "closed-form six ViserUrdf / batched (medians)", fast_med / med, "x"),
    ]


def _six_urdfs(app: HexapodApp) -> tuple[Show, Show, Callable[[], None]]:
    """Six ViserUrdf legs on a second server, posed the stock way and the single-leg app's way."""
    robot = app.robot
    files = resolve_urdf(robot.legs[0].spec)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    body = server.scene.add_frame("/body", show_axes=False)
    urdfs = []
    for k, T in enumerate(mount_matrices(robot)):
        # A frame's pose is a rotation: a left leg's reflection has no place in it, so this
        # baseline draws every leg unmirrored (the cost is the same).
        R = T[:3, :3] if np.linalg.det(T[:3, :3]) > 0 else T[:3, :3] @ np.diag([1.0, -1.0, 1.0])
        server.scene.add_frame(
            f"/body/leg{k}", show_axes=False, wxyz=tf.SO3.from_matrix(R).wxyz, position=T[:3, 3] * MM
        )
        urdfs.append(ViserUrdf(server, files.urdf, scale=MM, root_node_name=f"/body/leg{k}"))
    names = urdfs[0].get_actuated_joint_names()
    inverse = {theirs: ours for ours, theirs in files.joints.items()}
    movers = [revolute_frames(u) for u in urdfs]

    def place(pose: ScenePose) -> None:
        body.wxyz = tf.SO3.from_matrix(pose.body[:3, :3]).wxyz
        body.position = pose.body[:3, 3] * MM

    def stock(pose: ScenePose) -> None:
        with server.atomic():
            place(pose)
            for k, u in enumerate(urdfs):
                u.update_cfg(np.array([float(pose.joints[inverse.get(n, n)][k]) for n in names]))

    def fast(pose: ScenePose) -> None:
        with server.atomic():
            place(pose)
            for k, frames in enumerate(movers):
                for name, frame, q0, axis in frames or ():
                    half = 0.5 * float(pose.joints[inverse.get(name, name)][k])
                    set_wxyz(frame, qmul(q0, (math.cos(half), *(math.sin(half) * axis))))

    return stock, fast, server.stop


# ---------------------------------------------------------------------------------- live walk
def _live(app: HexapodApp, *, seconds: float) -> list[Figure]:
    url = app.server.url()

    def drive(browser) -> list[Figure]:
        (page,) = open_pages(browser, url, 1, node=BODY_NODE)
        return _walk(app, page, seconds)

    return with_chromium(drive)


def _walk(app: HexapodApp, page: Page, seconds: float) -> list[Figure]:
    sent: list[float] = []
    index: dict[tuple[int, int, int], int] = {}

    def record(frame: HexFrame) -> None:  # after the scene's own listener: its messages are queued
        index[position_key([float(c) * MM for c in frame.tick.pose.position])] = len(sent)
        sent.append(time.time())  # the page stamps with performance.timeOrigin + now(): the same clock

    app.controller.reset_pose()
    page.evaluate(
        "() => { const B = window.__bench; B.delivered = []; B.shown = []; B.frames = 0; B.run = true; }"
    )
    begun = time.monotonic()
    unsubscribe = app.controller.subscribe(record, replay=False)
    ticks0 = app.controller.clock.ticks
    app.controller.start()
    time.sleep(seconds)
    app.controller.stop()
    unsubscribe()
    walked = app.controller.frame.tick.t
    ticks = app.controller.clock.ticks - ticks0
    time.sleep(0.5)  # the last updates arrive
    result = page.evaluate("() => { window.__bench.run = false; return window.__bench; }")
    watched = time.monotonic() - begun
    times = np.array(sent)
    span = times[-1] - times[0] + 1.0 / RATE_HZ
    d = match_samples(result["delivered"], index, times)
    s = match_samples(result["shown"], index, times)
    early, late, slope = growth([d], times, span)
    s_early, s_late, s_slope = growth([s], times, span)
    delivered = len(d) / span
    # The app draws a walk at DISPLAY_HZ at most (newest tick only): a page keeping up with it
    # receives about that many, less the ticks a 50 ms wait folds into the next one.
    wanted = 0.75 * DISPLAY_HZ
    return [
        Figure(
            "live_ticks_per_s",
            f"gait ticks published per s ({seconds:.0f} s walk at {RATE_HZ:.0f} Hz, 1 browser)",
            len(times) / span,
            "1/s",
        ),
        Figure("live_clock_ticks_per_s", "clock ticks per s (late ones catch up)", ticks / seconds, "1/s"),
        Figure("live_gait_time_ratio", "gait time / wall time", walked / seconds, ""),
        Figure(
            "live_delivered_per_s",
            "body updates delivered to the page per s",
            delivered,
            "1/s",
            f">= {wanted:.0f} (drawn at {DISPLAY_HZ:.0f} Hz at most)",
            delivered >= wanted,
        ),
        Figure("live_shown_per_s", "body updates shown per s", len(s) / span, "1/s"),
        Figure(
            "live_client_fps",
            "client animation frames per s (software WebGL)",
            result["frames"] / watched,
            "1/s",
        ),
        Figure("live_lag_start_ms", "delivery lag, median over the first third", early, "ms"),
        Figure("live_lag_end_ms", "delivery lag, median over the last third", late, "ms"),
        Figure(
            "live_lag_growth_ms_per_s",
            "delivery lag growth (last third vs first)",
            slope,
            "ms/s",
            "<= 1",
            bool(slope <= 1.0),
        ),
        Figure("live_shown_lag_start_ms", "shown lag, median over the first third", s_early, "ms"),
        Figure("live_shown_lag_end_ms", "shown lag, median over the last third", s_late, "ms"),
        Figure("live_shown_lag_growth_ms_per_s", "shown lag growth (last third vs first)", s_slope, "ms/s"),
    ]
