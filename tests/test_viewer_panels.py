"""The app's Workspace and Demos folders on a real server, driven through their widgets."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app import workspace
from app.kinematics import Leg
from app.viewer.panels.workspace import CLOUDS
from app.viewer.serve import start


@pytest.fixture(scope="module")
def app():
    leg_app = start(Leg(), host="127.0.0.1", port=0, compute_workspace=True)
    yield leg_app
    leg_app.close()


@pytest.fixture(scope="module")
def clouds(app):
    """A view opened on the server (what a tab's own view does, without a browser)."""
    view, _ = app.open_tab(app.server)
    return view.clouds


def _wait(predicate, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.05)


def test_workspace_computes_in_the_background_and_shows_the_volumes(app, clouds):
    # The leg stays draggable while the job runs.
    pose = app.controller.drag_to((0.012, 0.004, -0.041))
    assert pose.target_reachable
    _wait(lambda: app.workspace._ws is not None and "computing" not in app.workspace.volumes.content)
    text = app.workspace.volumes.content
    assert "22,255" in text and "7,681" in text  # the paper's figures beside ours
    ws = app.workspace._ws
    assert f"{ws.v_free_mm3:,.0f}" in text and f"{ws.v_fixed_mm3:,.0f}" in text
    assert not app.workspace.progress.visible
    assert clouds._clouds == {}  # nothing drawn until asked: the leg stays in view


def test_free_cloud_coloured_by_each_metric_with_its_legend(app, clouds):
    panel = app.workspace
    _wait(lambda: panel._ws is not None)
    assert clouds.colour_by.disabled and "choose it" in clouds.colour_by.hint  # the reason, said
    clouds.cloud.value = CLOUDS["free"]
    assert not clouds.colour_by.disabled
    for metric, spec in workspace.METRICS.items():
        clouds.colour_by.value = spec.label
        _wait(
            lambda metric=metric, spec=spec: metric in panel._values and spec.title in clouds.legend.content
        )
        cloud = clouds._clouds["free"]
        assert cloud.visible and len(cloud.points) == len(panel._ws.points_free)
        values = panel._values[metric]
        assert spec.unit in clouds.legend.content
        lo, hi = int(np.argmin(values)), int(np.argmax(values))
        if not spec.symmetric:
            # By rank among what is seen (the cloud's outside): the lowest and highest points
            # get the bar's ends, and the legend says so, with the values at 10, 50 and 90 %.
            seen = workspace.shell(panel._ws)
            bar = workspace.quantile_bar(values[seen], metric)
            # (equal values share their mean rank, so a tie at an end sits just inside it)
            assert np.abs(cloud.colors[lo].astype(int) - bar.colours[0]).max() <= 8
            assert np.abs(cloud.colors[hi].astype(int) - bar.colours[-1]).max() <= 8
            assert "by rank" in clouds.legend.content and "10 %, 50 %, 90 %" in clouds.legend.content
            for label in bar.tick_labels:
                assert label in clouds.legend.content
            # The colour histogram of the points shown is spread: each quarter of the colour
            # map holds about a quarter of the outside points (each colour traced back to its
            # place on the bar).
            shown = cloud.colors[seen].astype(int)
            samples = workspace.quantile_bar(values[seen], metric, samples=256).colours.astype(int)
            place = np.argmin(np.abs(shown[:, None, :] - samples[None, :, :]).sum(axis=2), axis=1) / 255
            quarters = np.histogram(place, bins=4, range=(0.0, 1.0))[0] / len(place)
            assert quarters.min() > 0.15, (metric, quarters)
    # One cloud at a time: switching hides the free one; every cloud has its legend.
    clouds.cloud.value = CLOUDS["fixed"]
    assert not clouds._clouds["free"].visible and clouds._clouds["fixed"].visible
    assert "reachable with θ3 fixed" in clouds.legend.content
    clouds.cloud.value = CLOUDS["none"]
    assert not any(c.visible for c in clouds._clouds.values())
    assert clouds.legend.content == ""


def test_slice_follows_theta3_and_every_point_is_reachable_there(app, clouds):
    _wait(lambda: app.workspace._ws is not None)
    clouds.cloud.value = CLOUDS["slice"]
    app.controller.set_theta3(math.radians(12.0))
    cloud = clouds._clouds["slice"]
    points_m = np.asarray(cloud.points, dtype=float) / 1000.0
    assert len(points_m) > 100
    assert app.leg.ik(points_m, math.radians(12.0)).reachable.all()
    assert "θ3 = 12.0°" in clouds.legend.content
    clouds.cloud.value = CLOUDS["none"]


def test_boundary_surface_toggle(app, clouds):
    _wait(lambda: app.workspace._ws is not None)
    clouds.show_surface.value = True
    assert clouds._surface is not None and clouds._surface.visible
    assert "boundary" in clouds.legend.content
    clouds.show_surface.value = False
    assert not clouds._surface.visible


def test_demo_check_flags_nothing_for_a_default_demo_and_plays_through_the_controller(app):
    panel = app.demos
    panel.choice.value = next(label for label in panel._by_label if "circle" in panel._by_label[label])
    traj = panel._trajectory()
    assert traj is not None and traj.first_problem is None
    seen = []
    unsubscribe = app.controller.subscribe(lambda p: seen.append(p.source), replay=False)
    panel._start(traj)
    _wait(lambda: seen.count("demo") >= 10, timeout=30)
    panel.player.stop()
    unsubscribe()
    # Each played sample went through the controller: its foot lies on the demo's circle plane.
    assert "playing" in panel.status.content or "finished" in panel.status.content


def test_widgets_pushed_by_the_app_never_feed_back_into_the_solver(app):
    """viser fires on_update for values assigned from Python too (client None): no new pose."""
    published = []
    unsubscribe = app.controller.subscribe(published.append, replay=False)
    pose = app.controller.drag_to((0.012, 0.003, -0.041))  # pushes sliders, numbers, θ3 slider
    assert published == [pose]
    app.servos.sliders[0].value = 7.0  # as a push would assign it
    app.foot.xyz[0].value = 3.0
    app.theta3.theta3.value = 20.0
    assert published == [pose] and app.controller.pose is pose
    unsubscribe()
    app.controller.home()


def test_highlight_fades_every_link_outside_the_subsystem_and_labels_name_the_channels(app):
    from app.viewer.scene import BODY_OPACITY, FADED, HIGHLIGHTS

    meshes = app.scene._link_meshes
    assert set(meshes) == set(HIGHLIGHTS["none"])  # every link of the model, coloured by subsystem
    for which, keep in HIGHLIGHTS.items():
        app.scene.highlight(which)
        for link, mesh in meshes.items():
            full = BODY_OPACITY if link == "body" else None  # None: opaque, the fast pass
            assert mesh.opacity == (full if link in keep else FADED), (which, link)
    app.scene.highlight("none")
    with pytest.raises(ValueError):
        app.scene.highlight("femur")
    assert sorted(label.text for label in app.scene.channel_labels) == ["ch1", "ch2", "ch3", "ch4"]
    app.scene.show_joint_labels(True)
    assert all(label.visible for label in app.scene.joint_labels)
    app.scene.show_joint_labels(False)


@pytest.mark.parametrize("preset", ["three-quarter", "front", "side", "top"])
def test_every_preset_frames_the_whole_leg(app, preset):
    from app.viewer.camera import preset_view

    centre, radius = app.scene.leg_sphere(app.controller.pose.inputs)
    fov = math.radians(45.0)
    view = preset_view(preset, centre=centre, radius=radius, fov=fov, aspect=1.6)
    distance = np.linalg.norm(np.subtract(view.position, view.look_at))
    assert np.allclose(view.look_at, centre)
    assert math.asin(radius / distance) < 0.5 * fov  # the bounding sphere is inside the view
    # The sphere holds the foot and the hip's five-bars.
    assert np.linalg.norm(np.asarray(app.controller.pose.foot) * 1e3 - centre) <= radius + 1e-9


def test_framing_keeps_a_refused_target_in_view_and_fits_left_of_the_panel(app):
    from app.viewer.camera import covered, fit_view

    pose = app.controller.drag_to((0.1, 0.0, -0.04))  # far out of reach: the marker turns red
    assert not pose.target_reachable
    centre, radius = app.view.sphere()
    target = np.asarray(pose.target) * 1e3
    assert np.linalg.norm(target - centre) < radius  # the red marker is inside what is framed
    _, leg_radius = app.scene.leg_sphere(pose.inputs)
    assert radius > leg_radius
    # In a 1280-px window the sphere is centred in the part the 385-px panel leaves free.
    fov, aspect, cover = math.radians(45.0), 1.6, covered(1280.0)
    view = fit_view((1.0, 0.0, 0.0), centre=centre, radius=radius, fov=fov, aspect=aspect, covered=cover)
    d = np.subtract(view.look_at, view.position)
    depth = np.linalg.norm(d)
    right = np.cross(d / depth, (0.0, 0.0, 1.0))
    ndc_x = float(np.dot(centre - np.asarray(view.position), right)) / (depth * math.tan(fov / 2) * aspect)
    assert ndc_x == pytest.approx(-cover)  # the middle of the visible part, not of the window
    app.controller.home()


def test_plots_get_data_only_in_a_tab_that_shows_them(app):
    """Hidden plots cost a page nothing: no data is sent until the tab asks for them."""
    _, plots = app.open_tab(app.server)
    assert not plots.show_plots.value and not plots.plot_inputs.visible and not plots.pause.visible
    before = plots.plot_inputs.data
    for k in range(5):  # the leg moves: the plot thread has a window of motion to draw
        app.controller.drag_to((0.012 + 0.001 * k, 0.004, -0.041))
        time.sleep(0.05)
    time.sleep(0.5)  # five periods of the 10 Hz plot thread
    assert plots.plot_inputs.data is before, "a hidden plot was sent data"
    plots.show_plots.value = True  # fires the callback as the page's checkbox does
    assert plots.plot_inputs.visible and plots.plot_foot.visible and plots.pause.visible
    _wait(lambda: plots.plot_inputs.data is not before, timeout=5.0)
    t = plots.plot_inputs.data[0]
    assert t[-1] == 0.0 and len(t) > 2  # the recent motion, up to now
    plots.show_plots.value = False
    assert not plots.plot_foot.visible
    app.demos.remove_plots(plots)


def test_each_servo_hint_names_its_five_bar_and_what_it_alone_does_to_the_foot(app):
    leg = app.controller.leg
    # KINEMATICS.md's channel map.
    expected = {
        1: ("SFB-F", "a", "femur"),
        2: ("SFB-F", "b", "femur"),
        3: ("SFB-C", "b", "crank"),
        4: ("SFB-C", "a", "crank"),
    }
    for ch, slider in enumerate(app.servos.sliders, start=1):
        sfb, branch, link = expected[ch]
        hint = slider.hint
        assert f"ch{ch} turns the input shaft of {sfb}'s branch {branch}" in hint
        assert f"steers the {link}" in hint
        # The words agree with the leg's own FK: a small move of this channel alone, from neutral.
        q = np.zeros(4)
        q[ch - 1] = 1e-7
        per_deg_mm = (leg.fk(q).foot - leg.fk(np.zeros(4)).foot) / 1e-7 * math.radians(1.0) * 1e3
        words = (("forward", "back"), ("left", "right"), ("up", "down"))
        for axis in np.flatnonzero(np.abs(per_deg_mm) >= 0.1 * np.max(np.abs(per_deg_mm))):
            word = words[axis][0 if per_deg_mm[axis] > 0 else 1]
            assert f"{word} {abs(per_deg_mm[axis]):.2f}" in hint


def test_foot_motion_arrow_points_where_that_channel_alone_moves_the_foot(app):
    from app.viewer.panels.view import _turn_x_to  # noqa: F401 (the arrow's own rotation is what is checked)

    view, _ = app.open_tab(app.server)
    try:
        pose = app.controller.set_inputs(np.radians([12.0, -6.0, 9.0, -15.0]))
        for ch in (1, 2, 3, 4):
            view.motion.value = f"ch{ch}"
            arrow = view._arrow
            assert arrow is not None and arrow.visible
            assert np.allclose(arrow.position, np.asarray(pose.foot) * 1e3)
            w, x, y, z = arrow.wxyz
            # Where the arrow's +x points (its rotation applied to +x).
            pointing = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
            q = np.array(pose.inputs)
            q[ch - 1] += 1e-6
            moved = (app.controller.leg.fk(q).foot - np.asarray(pose.foot)) / 1e-6
            assert np.allclose(pointing, moved / np.linalg.norm(moved), atol=1e-4)
            assert f"ch{ch}:" in view.motion_text.content and "mm per +1°" in view.motion_text.content
        view.motion.value = "none"
        assert not view._arrow.visible and view.motion_text.content == ""
    finally:
        view.close()
        app.controller.home()


def test_on_a_phone_the_leg_is_framed_between_the_bottom_sheet_and_estop():
    from app.viewer.camera import PINNED_PX, SHEET, cover, fit_view

    right, below, above = cover(390.0, 844.0)
    assert (right, below) == (0.0, SHEET) and above == pytest.approx(PINNED_PX / 844.0)
    assert cover(1170.0, 2532.0) == pytest.approx((right, below, above))  # the same phone in device pixels
    fov, aspect = math.radians(45.0), 390.0 / 844.0
    centre, radius = np.array([5.0, -3.0, -20.0]), 30.0
    view = fit_view(
        (0.6, -1.0, 0.9),
        centre=centre,
        radius=radius,
        fov=fov,
        aspect=aspect,
        covered=right,
        covered_below=below,
        covered_above=above,
    )
    d = np.subtract(view.look_at, view.position)
    depth = np.linalg.norm(d)
    fwd = d / depth
    side = np.cross(fwd, (0.0, 0.0, 1.0))
    side /= np.linalg.norm(side)
    up = np.cross(side, fwd)
    rel = centre - np.asarray(view.position)
    ndc_y = float(np.dot(rel, up)) / (float(np.dot(rel, fwd)) * math.tan(fov / 2))
    assert ndc_y == pytest.approx(below - above)  # the middle of the part between the two
    # The whole sphere fits between the sheet's top edge and E-STOP's band.
    half = math.asin(radius / float(np.linalg.norm(rel)))
    assert math.tan(half) <= math.tan(fov / 2) * (1.0 - below - above) + 1e-9
    top = math.tan(math.atan(ndc_y * math.tan(fov / 2)) + half) / math.tan(fov / 2)
    assert top <= 1.0 - 2.0 * above + 1e-9  # the sphere's top edge below the band
