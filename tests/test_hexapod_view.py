"""The hexapod app without a browser: controller, gait clock, scene nodes on a real viser server.

The scene's batched instances must sit exactly where the leg's URDF puts every link (yourdfpy
is the reference), left legs must be mirror images, and unreachable poses must be refused with
the failing legs tinted. Widgets never feed each other: values pushed to them never reach the
controller.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
import viser.transforms as tf
import yourdfpy

from app.cli import main
from app.hexapod import GAITS
from app.hexapod.check import check_gait
from app.hexapod.robot import Robot
from app.hexapod.settings import apply_settings
from app.model import resolve_urdf
from app.viewer.hexapod import start
from app.viewer.hexapod.app import DISPLAY_HZ, HexapodApp, mount_matrices
from app.viewer.hexapod.controller import VELOCITY_LIMITS, HexapodController
from app.viewer.hexapod.scene import MM, UNREACHABLE

TIMEOUT = 20.0


def wait(predicate, what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.01)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.default()


@pytest.fixture
def controller(robot: Robot) -> Iterator[HexapodController]:
    c = HexapodController(robot, rate_hz=50.0)
    yield c
    c.close()


@pytest.fixture(scope="module")
def app(robot: Robot) -> Iterator[HexapodApp]:
    a = start(robot, host="127.0.0.1", port=0)
    yield a
    a.close()


def test_standing_frame(controller: HexapodController, robot: Robot) -> None:
    f = controller.frame
    assert not f.walking and f.refusal == "" and f.tick.contact.all() and f.reachable.all()
    assert np.allclose(f.tick.solution.feet_world, robot.standing_feet_world)
    assert f.margin_m > 0 and np.all(f.stroke_margin > 0)
    assert f.offset_mm_deg == pytest.approx((0.0,) * 6)
    assert set(f.joints) >= {"input_1", "knee", "coupler_pivot"} and all(
        v.shape == (6,) for v in f.joints.values()
    )


def test_walks_on_the_clock_and_stops_standing(controller: HexapodController) -> None:
    seen = []
    controller.subscribe(lambda f: seen.append(f), replay=False)
    controller.start()
    wait(lambda: controller.frame.tick.t > 1.0, "a second of walking")
    f = controller.frame
    assert f.walking and f.source == "tick" and f.tick.pose.x > 0.01
    assert f.min_margin_m is not None and f.min_margin_m <= f.margin_m
    assert not f.tick.contact.all()  # a tripod always has three feet in the air
    # Ticks come from the clock thread at its rate, each a new frame, in order.
    seqs = [s.seq for s in seen]
    assert seqs == sorted(seqs) and len(seen) > 25
    controller.stop()
    wait(lambda: not controller.frame.walking, "the walk to come to a stop")
    f = controller.frame
    assert f.source == "stop" and f.tick.contact.all() and f.margin_m > 0
    assert np.all(f.tick.solution.feet_world[:, 2] == 0.0)
    t = f.tick.t
    time.sleep(0.2)
    assert controller.frame.tick.t == t  # standing: the clock no longer steps the walker


def test_emergency_stop_halts_the_walk_where_it_is(controller: HexapodController) -> None:
    controller.start()
    wait(lambda: controller.frame.tick.t > 0.5, "half a second of walking")
    before = controller.frame
    f = controller.emergency_stop("E-STOP: the walk stopped where it was")
    # At once: no slowing down, no landing; the body stays where the last tick put it.
    assert not f.walking and f.source == "estop" and "E-STOP" in f.refusal
    assert f.tick.velocity.vx == 0.0 and f.speed_text.startswith("now: 0.0 mm/s")
    assert np.allclose(f.tick.pose.matrix(), before.tick.pose.matrix(), atol=0.02)
    seq = controller.frame.seq
    time.sleep(0.3)
    assert controller.frame.seq == seq  # the clock no longer steps the walker: the robot is drawn still
    assert controller.emergency_stop("again").seq == seq  # standing: nothing to stop
    controller.start()  # and it walks on from there
    wait(lambda: controller.frame.walking and controller.frame.refusal == "", "the walk to start again")


def test_stance_feet_do_not_slip_while_walking(controller: HexapodController) -> None:
    frames = []
    controller.subscribe(lambda f: frames.append(f), replay=False)
    controller.start()
    wait(lambda: len(frames) > 60, "sixty ticks")
    controller.stop()
    for a, b in itertools.pairwise(frames):
        both = a.tick.contact & b.tick.contact
        moved = np.abs(b.tick.solution.feet_world[both] - a.tick.solution.feet_world[both])
        assert np.all(moved < 1e-9), "a stance foot moved in the world"


def test_refused_pose_moves_nothing_and_marks_the_legs(controller: HexapodController) -> None:
    before = controller.frame
    f = controller.set_offset_mm_deg([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])  # far above reach
    assert f.refusal.startswith("body pose refused: leg ") and not f.reachable.all()
    assert np.allclose(f.tick.solution.inputs, before.tick.solution.inputs)
    assert f.tick.pose == before.tick.pose
    f = controller.set_offset_mm_deg([2.0, -1.0, 1.5, 1.0, -2.0, 3.0])
    assert f.refusal == "" and f.reachable.all()
    assert f.offset_mm_deg == pytest.approx((2.0, -1.0, 1.5, 1.0, -2.0, 3.0))
    # The feet stay planted; the body moved.
    assert np.allclose(f.tick.solution.feet_world, before.tick.solution.feet_world)
    assert f.tick.pose.z == pytest.approx(before.tick.pose.z + 1.5e-3)
    with pytest.raises(ValueError, match="finite"):
        controller.set_offset_mm_deg([math.nan, 0, 0, 0, 0, 0])
    assert controller.reset_pose().offset_mm_deg == pytest.approx((0.0,) * 6)


def test_gait_change_keeps_the_share_of_nominal_speed(controller: HexapodController) -> None:
    g = controller.frame.gait
    vx = controller.frame.command.vx
    f = controller.set_gait(stride_m=2 * g.stride_mm * 1e-3)
    assert f.gait.stride_mm == pytest.approx(2 * g.stride_mm) and f.command.vx == pytest.approx(2 * vx)
    with pytest.raises(ValueError, match="duty_factor"):
        controller.set_gait(duty=1.5)
    with pytest.raises(ValueError, match="unknown gait"):
        controller.set_gait(name="gallop")


@pytest.mark.parametrize("name", ["ripple", "wave"])
def test_a_chosen_gait_is_the_command_lines_gait(robot: Robot, capsys, name: str) -> None:
    """The dropdown loads the gait's whole table: the app walks what `hexapod check` walks."""
    c = HexapodController(robot)
    c.clock.stop()
    try:
        c.set_gait(stride_m=0.02, period_s=0.9)  # the tripod's parameters changed first
        f = c.set_gait(name=name)
        walk = apply_settings(robot, GAITS[name], {})
        assert f.gait == GAITS[name] == walk.gait  # period, duty, step height, stride: all its own
        assert f.command.vx == pytest.approx(walk.velocity.vx) and f.command.vy == 0.0
        ours = check_gait(robot, f.gait, velocity=f.command)
    finally:
        c.close()
    assert main(["hexapod", "check", "--gait", name, "--json"]) == 0
    theirs = json.loads(capsys.readouterr().out)["gaits"][name]
    assert round(ours.speed_mm_s, 4) == pytest.approx(theirs["speed_mm_s"], abs=1e-3)


def test_a_tick_never_undoes_a_gait_just_chosen(app: HexapodApp) -> None:
    """The dropdown holds the user's choice until the controller has it: ticks that change
    neither gait nor command push nothing (a chosen ripple once went back to tripod)."""
    frame = app.controller.frame
    app.gait.show(frame)
    app.gait.gait.value = "ripple" if frame.gait.name != "ripple" else "wave"
    chosen = app.gait.gait.value
    app.gait.show(frame)  # a tick's frame: same gait, same command
    assert app.gait.gait.value == chosen
    app.gait.gait.value = frame.gait.name


def test_keys_step_the_velocity_and_stop(robot: Robot) -> None:
    c = HexapodController(robot)
    c.clock.stop()
    try:
        c.halt()
        assert not c.frame.walking and c.frame.command.vx == 0.0
        f = c.nudge(dvx_m_s=0.005)
        assert f.walking and f.command.vx == pytest.approx(0.005)  # a key starts the walk
        for _ in range(100):
            c.nudge(dyaw_rad_s=math.radians(5.0))
        assert c.frame.command.yaw_rate == pytest.approx(VELOCITY_LIMITS[1])  # held to the panel's range
        f = c.halt()
        assert f.command.vx == 0.0 and f.command.yaw_rate == 0.0
        for _ in range(300):
            c._on_tick(0.02)
        assert not c.frame.walking
    finally:
        c.close()


def test_pose_from_the_gizmo_matrix(controller: HexapodController, robot: Robot) -> None:
    T = np.eye(4)
    T[:3, :3] = tf.SO3.from_rpy_radians(0.02, -0.03, 0.05).as_matrix()
    T[:3, 3] = (0.002, 0.001, robot.height + 0.001)
    f = controller.set_offset_matrix(T)
    assert f.refusal == ""
    assert np.allclose(f.tick.pose.matrix(), T, atol=1e-12)


# ----------------------------------------------------------------------------------- the scene
def _instances(app: HexapodApp) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return {
        h.name: (np.asarray(h.batched_positions), np.asarray(h.batched_wxyzs), np.asarray(h.batched_colors))
        for h in app.scene.batches
    }


def test_every_link_where_the_urdf_puts_it(app: HexapodApp, robot: Robot) -> None:
    app.controller.reset_pose()
    app.controller.set_offset_mm_deg([1.0, 2.0, -1.0, 2.0, 1.0, -3.0])
    f = app.controller.frame
    files = resolve_urdf(robot.legs[0].spec)
    urdf = yourdfpy.URDF.load(
        files.urdf, filename_handler=functools.partial(yourdfpy.filename_handler_magic, dir=files.urdf.parent)
    )
    mounts = mount_matrices(robot)
    left = robot.mirrored
    inst = _instances(app)
    flip = np.diag([1.0, -1.0, 1.0])
    checked = 0
    for k in range(6):
        urdf.update_cfg({n: float(f.joints[n][k]) for n in urdf.actuated_joint_names})
        side = "L" if left[k] else "R"
        row = int(np.flatnonzero(left == left[k]).tolist().index(k))
        for mesh in app.chain.meshes:
            T = mounts[k] @ urdf.get_transform(mesh.link, "body")  # link in the body frame (maybe improper)
            p, q, _ = inst[f"/world/hexapod/body/{mesh.link}_{side}"]
            R = tf.SO3(q[row]).as_matrix()
            # A left leg's instance carries the mirrored mesh: its rotation is R·F.
            assert np.allclose(R, T[:3, :3] @ flip if left[k] else T[:3, :3], atol=1e-6)
            assert np.allclose(p[row], T[:3, 3] * MM, atol=1e-3)
            checked += 1
    assert checked == 6 * len(app.chain.meshes) == 78
    body = app.scene.body
    assert np.allclose(body.position, f.tick.pose.position * MM)
    assert np.allclose(tf.SO3(np.asarray(body.wxyz)).as_matrix(), f.tick.pose.rotation, atol=1e-9)


def test_unreachable_legs_are_tinted(app: HexapodApp) -> None:
    app.controller.reset_pose()
    colours = {name: c for name, (_, _, c) in _instances(app).items()}
    assert not any(np.any(np.all(c == UNREACHABLE, axis=-1)) for c in colours.values())
    f = app.controller.set_offset_mm_deg([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])
    bad = np.flatnonzero(~f.reachable)
    assert len(bad)
    inst = _instances(app)
    for k in range(6):
        side = "L" if app.robot.mirrored[k] else "R"
        row = int(np.flatnonzero(app.robot.mirrored == app.robot.mirrored[k]).tolist().index(k))
        tinted = [
            bool(np.all(c[row] == UNREACHABLE)) for name, (_, _, c) in inst.items() if name.endswith(side)
        ]
        assert all(tinted) if k in bad else not any(tinted)
    app.controller.reset_pose()
    assert not any(np.any(np.all(c == UNREACHABLE, axis=-1)) for _, (_, _, c) in _instances(app).items())


def test_pushed_widget_values_never_reach_the_controller(app: HexapodApp) -> None:
    app.controller.reset_pose()
    calls = []
    real = app.controller.set_gait, app.controller.set_velocity, app.controller.set_offset_mm_deg
    app.controller.set_gait = lambda **kw: calls.append(kw)  # type: ignore[method-assign]
    app.controller.set_velocity = lambda *a: calls.append(a)  # type: ignore[method-assign]
    app.controller.set_offset_mm_deg = lambda v: calls.append(v)  # type: ignore[method-assign]
    try:
        app.gait.stride.value = 12.5
        app.gait.vx.value = -20.0
        app.pose.boxes[2].value = 3.0
    finally:
        app.controller.set_gait, app.controller.set_velocity, app.controller.set_offset_mm_deg = real
    assert calls == []


def test_support_polygon_and_com_on_the_ground(app: HexapodApp) -> None:
    f = app.controller.reset_pose()
    corners = np.asarray(f.tick.stability.polygon)
    origin = np.asarray(app.scene._under_body.position)
    assert np.allclose(origin, (*f.tick.pose.position[:2] * MM, 0.0))
    segments = np.asarray(app.scene._support.points) + origin
    assert len(segments) == len(corners) == 6
    assert np.allclose(segments[:, 0, :2], corners * MM) and np.allclose(segments[:, 0, 2], 0.3)
    com = np.asarray(app.scene._com.position) + origin
    assert np.allclose(com[:2], f.tick.stability.com[:2] * MM) and com[2] < 1.0


def test_gait_change_while_walking_stops_changes_and_walks_on(robot: Robot) -> None:
    c = HexapodController(robot)
    c.clock.stop()  # ticks by hand: the same code path, deterministic
    try:
        c.set_gait(name="wave")
        c.start()
        for _ in range(60):
            c._on_tick(0.02)
        frames = []
        c.subscribe(lambda f: frames.append(f), replay=False)
        f = c.set_gait(name="tripod")
        assert f.gait.name == "tripod" and f.walking  # shown at once, applied once standing
        for _ in range(800):  # wave's own 1.8 s period: slowing, a step in place, standing
            c._on_tick(0.02)
        assert c.frame.walking and c.frame.refusal == "" and c._walker.gait.name == "tripod"
        assert any(fr.source == "stop" for fr in frames)  # it stood in between
        for a, b in itertools.pairwise(frames):
            both = a.tick.contact & b.tick.contact
            assert np.all(np.abs(b.tick.solution.feet_world[both] - a.tick.solution.feet_world[both]) < 1e-9)
        c.stop()
        for _ in range(300):
            c._on_tick(0.02)
        assert not c.frame.walking and c.frame.tick.contact.all()
    finally:
        c.close()


def test_the_pages_see_the_walk_at_the_display_rate_the_boards_every_tick(app: HexapodApp) -> None:
    """A walk sent to the pages at the gait's rate (~35 messages a tick) kept a software-rendered
    page seconds behind, E-STOP clicks with it: the pages get `DISPLAY_HZ` frames a second at
    most, one batch each, while the boards still take every tick's frame."""
    app.controller.reset_pose()
    ws = app.server._websock_server
    sent: list[object] = []
    boards: list[str] = []
    real_queue, real_hardware = ws.queue_message, app.hardware.show
    ws.queue_message = lambda m: (sent.append(m), real_queue(m))[1]  # type: ignore[method-assign]
    app.hardware.show = lambda f: (boards.append(f.source), real_hardware(f))[1]  # type: ignore[method-assign]
    try:
        app.controller.start()
        wait(lambda: app.controller.clock.ticks > 5, "the walk")
        ticks, began = app.controller.clock.ticks, time.monotonic()
        sent.clear()
        boards.clear()
        time.sleep(2.0)
        span, ticks = time.monotonic() - began, app.controller.clock.ticks - ticks
        draws = sum(
            getattr(m, "name", "") == "/world/hexapod/body" and type(m).__name__ == "SetPositionMessage"
            for m in sent
        )
    finally:
        ws.queue_message, app.hardware.show = real_queue, real_hardware  # type: ignore[method-assign]
        app.controller.reset_pose()
    rate = len(sent) / span
    print(f"walking: {ticks / span:.0f} ticks/s, {draws / span:.1f} frames/s, {rate:.0f} messages/s")
    assert draws <= DISPLAY_HZ * span + 1, (draws, span)
    assert draws >= 2  # and the walk is drawn
    # The boards take every tick, at the clock's rate (one tick may fall either side of the window).
    assert abs(boards.count("tick") - ticks) <= 1, (boards.count("tick"), ticks)
    # The last frame is drawn: the scene ends where the controller stands.
    f = app.controller.frame
    assert np.allclose(app.scene.body.position, f.tick.pose.position * MM)


def test_a_taken_port_is_one_line(capsys) -> None:
    import socket

    from app.cli import main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["hexapod", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(port) in err and "Traceback" not in err


def test_the_physics_is_drawn_at_the_display_rate_while_it_steps_every_tick(app: HexapodApp) -> None:
    """The Physics view steps MuJoCo at the gait clock's rate; a page sent every step (50 a
    second, each a full robot) would fall behind as it did with the walk: it sees the simulated
    robot at `DISPLAY_HZ` at most, and the newest state is what it is sent."""
    app.controller.reset_pose()
    ws = app.server._websock_server
    sent: list[object] = []
    real_queue = ws.queue_message
    ws.queue_message = lambda m: (sent.append(m), real_queue(m))[1]  # type: ignore[method-assign]
    try:
        app.physics.set_active(True)
        wait(lambda: app.physics._ticks > 5, "the physics")
        ticks, began = app.physics._ticks, time.monotonic()
        sent.clear()
        time.sleep(2.0)
        span, ticks = time.monotonic() - began, app.physics._ticks - ticks
        # One link batch's instance update a frame (the body's own pose may not change).
        link = app.scene.batches[0].name
        draws = sum(
            getattr(m, "name", "") == link and type(m).__name__ == "SceneNodeUpdateMessage" for m in sent
        )
    finally:
        ws.queue_message = real_queue  # type: ignore[method-assign]
        app.physics.set_active(False)
        app.controller.reset_pose()
    print(f"physics: {ticks / span:.0f} steps/s, {draws / span:.1f} frames/s")
    assert ticks >= 2 and draws >= 2  # it steps, and it is drawn
    assert draws <= DISPLAY_HZ * span + 1, (draws, ticks, span)


def test_stability_plots_get_data_only_in_a_tab_that_shows_them(app: HexapodApp) -> None:
    """Hidden plots cost a page nothing: no data is sent until the tab asks for them, while the
    leg nearest its stroke limit is named for every tab."""
    app.controller.reset_pose()
    plots = app.plots.add_tab(app.server)
    assert not plots.show_plots.value and not plots.margin.visible and not plots.stroke.visible
    before = plots.margin.data
    try:
        app.controller.start()
        wait(lambda: app.controller.clock.ticks > 10, "the walk")
        time.sleep(0.5)  # five periods of the 10 Hz plot thread
        assert plots.margin.data is before, "a hidden plot was sent data"
        wait(lambda: "in the last" in app.plots.worst.content, "the worst leg named")
        plots.show_plots.value = True  # fires the callback as the page's checkbox does
        assert plots.margin.visible and plots.stroke.visible
        wait(lambda: plots.margin.data is not before, "the plots drawn")
        t, margin = plots.margin.data
        assert t[-1] <= 0.0 and len(t) > 2 and np.all(np.isfinite(margin))
        plots.show_plots.value = False
        assert not plots.margin.visible
    finally:
        app.plots.remove_tab(app.server)
        app.controller.reset_pose()
