"""Foot target, servo sliders and θ3: the folders that move the leg."""

from __future__ import annotations

import html
import math
import time

import numpy as np
import viser

from app.kinematics import Leg
from app.kinematics.channels import channel_roles, describe_motion, foot_motion
from app.kinematics.window import theta3_window
from app.viewer.controller import POLICIES, LegController, Policy, Pose

__all__ = ["FootPanel", "ServoPanel", "Theta3Panel", "channel_hint"]


def _from_user(event: viser.GuiEvent) -> bool:
    # Assigning .value from Python fires on_update too, with no client: those are our own pushes.
    return event.client is not None


class FootPanel:
    """Numeric foot target (mm), Home, and the reachability status line."""

    def __init__(self, server: viser.ViserServer, controller: LegController) -> None:
        gui = server.gui
        with gui.add_folder("Foot target"):
            self.status = gui.add_html("")
            foot_mm = np.asarray(controller.pose.foot) * 1e3
            self.xyz = [
                gui.add_number(
                    f"{axis} (mm)", float(round(v, 3)), step=0.1, hint=f"foot {axis} in the body frame"
                )
                for axis, v in zip("xyz", foot_mm, strict=True)
            ]
            self.home = gui.add_button("Home", hint="all inputs to neutral")
            self.margin = gui.add_number(
                "stop short of straight (°)",
                round(math.degrees(controller.straight_margin), 2),
                min=0.0,
                max=20.0,
                step=0.5,
                hint="drags and typed targets stop this far from the straight leg, where θ3 is undefined",
            )

        @self.margin.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                controller.straight_margin = math.radians(float(self.margin.value))

        for box in self.xyz:

            @box.on_update
            def _(event: viser.GuiEvent) -> None:
                if _from_user(event):
                    target = np.array([b.value for b in self.xyz], dtype=float) * 1e-3
                    controller.move_foot(target)

        @self.home.on_click
        def _(_: viser.GuiEvent) -> None:
            controller.home()

    def show(self, pose: Pose) -> None:
        """Push a pose to the widgets: the fields show where the foot is (the request, if it
        was not reached, stays in the status line)."""
        for box, v in zip(self.xyz, pose.foot, strict=True):
            box.value = round(v * 1e3, 3)
        status = status_html(pose)
        if status != self.status.content:  # cheaper than a round trip through viser's setter
            self.status.content = status


def status_html(pose: Pose) -> str:
    """A coloured status line: green when the target is reached, red with the request, where
    the foot stopped and why if not.

    Example:
        >>> from app.kinematics import Leg
        >>> from app.viewer.controller import LegController
        >>> pose = LegController(Leg()).move_foot((0.1, 0.0, -0.0427))
        >>> text = status_html(pose)
        >>> "asked 100.0, 0.0, −42.7; stopped at" in text, text.count("too far from the hip: at most 50.0 mm")
        (True, 1)
    """
    if pose.target_reachable:
        return '<div style="color:#1f8a4c;font-weight:600">● target reachable</div>'
    reason = html.escape(pose.reason)
    if np.allclose(pose.target, pose.foot, atol=5e-8):
        return f'<div style="color:#c62828;font-weight:600">● {reason}</div>'
    return (
        f'<div style="color:#c62828;font-weight:600">● asked {_mm(pose.target)}; '
        f"stopped at {_mm(pose.foot)}: {reason}</div>"
    )


def _mm(v: tuple[float, float, float]) -> str:
    return ", ".join(f"{c * 1e3:.1f}".replace("-", "−") for c in v)


class ServoPanel:
    """One slider per channel, input angle in degrees within its stroke; the pulse in the label."""

    def __init__(self, server: viser.ViserServer, controller: LegController, leg: Leg) -> None:
        gui = server.gui
        with gui.add_folder("Servos"):
            self.sliders = []
            for i in range(4):
                # The usable range: the stroke intersected with the calibrated pulse range.
                slider = gui.add_slider(
                    self._label(i, float(controller.pose.pulses_us[i])),
                    min=round(math.degrees(float(leg.input_min[i])), 1),
                    max=round(math.degrees(float(leg.input_max[i])), 1),
                    step=0.1,
                    initial_value=0.0,
                    hint=channel_hint(leg, i + 1),
                )
                self.sliders.append(slider)

                @slider.on_update
                def _(event: viser.GuiEvent, channel: int = i + 1) -> None:
                    if _from_user(event):
                        controller.jog(channel, math.radians(float(self.sliders[channel - 1].value)))

    @staticmethod
    def _label(i: int, pulse_us: float) -> str:
        return f"ch{i + 1} (°) {pulse_us:.0f} µs"

    def show(self, pose: Pose) -> None:
        """Push a pose to the widgets."""
        for i, slider in enumerate(self.sliders):
            value = round(math.degrees(pose.inputs[i]), 2)
            if abs(slider.value - value) > 1e-6:
                slider.value = value
            label = self._label(i, pose.pulses_us[i])
            if label != slider.label:
                slider.label = label


def channel_hint(leg: Leg, channel: int) -> str:
    """What a channel's slider turns and what that alone does to the foot (at neutral).

    Example:
        >>> text = channel_hint(Leg(), 3)
        >>> text[:64]
        "ch3 turns the input shaft of SFB-C's branch b, the five-bar that"
        >>> text[text.index("Alone"):text.index(" The label")]
        'Alone, at neutral, it moves the foot back 0.22, left 0.38 mm per +1°.'
    """
    role = channel_roles(leg)[channel - 1]
    steers = "the femur" if role.link == "femur" else "the crank (and the tibia through the parallelogram)"
    motion = describe_motion(foot_motion(leg, np.zeros(4), channel))
    return (
        f"ch{channel} turns the input shaft of {role.sfb}'s branch {role.branch}, the five-bar that "
        f"steers {steers}. Alone, at neutral, it moves the foot {motion}. The label shows its pulse."
    )


class Theta3Panel:
    """θ3 slider bounded to the window of θ3 that reaches the current foot, and the policy."""

    SPAN_DEG = 90.0
    REFRESH_S = 0.1
    """While dragging, the window is recomputed at most this often (it is context, not feedback)."""

    def __init__(self, server: viser.ViserServer, controller: LegController) -> None:
        self._controller = controller
        self._window_at: tuple[tuple[float, ...], float] | None = None
        gui = server.gui
        with gui.add_folder("θ3 · redundancy"):
            self.policy = gui.add_dropdown(
                "policy",
                tuple(POLICIES.values()),
                initial_value=POLICIES[controller.policy],
                hint="how θ3 (the leg-plane roll about the femur) is chosen while the foot moves",
            )
            self.theta3 = gui.add_slider(
                "θ3 (°)",
                min=-self.SPAN_DEG,
                max=self.SPAN_DEG,
                step=0.5,
                initial_value=0.0,
                hint="roll of the leg plane about the femur: the posture changes, the foot stays. "
                "The slider spans the θ3 that reach the current foot.",
            )
            # HTML, not markdown: while the foot is dragged it changes ten times a second, and
            # the page sets HTML as it is instead of parsing it into components.
            self.window = gui.add_html("")
        by_label = {label: key for key, label in POLICIES.items()}

        @self.policy.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                policy: Policy = by_label[self.policy.value]
                self.theta3.disabled = policy != "manual"
                controller.set_policy(policy)

        @self.theta3.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                controller.set_theta3(math.radians(float(self.theta3.value)))

    def show(self, pose: Pose, *, force: bool = False) -> None:
        """Push a pose to the widgets (`force`: recompute the θ3 window now)."""
        now = time.monotonic()
        last = self._window_at
        moved = last is None or last[0] != pose.foot
        if moved and (force or pose.source not in ("drag", "demo") or now - last[1] >= self.REFRESH_S):
            self._window_at = (pose.foot, now)
            self._show_window(pose)
        value = round(math.degrees(pose.theta3), 2)
        if abs(self.theta3.value - value) > 1e-6:
            self.theta3.value = value

    def _show_window(self, pose: Pose) -> None:
        span = math.radians(self.SPAN_DEG)
        window = theta3_window(self._controller.leg, pose.foot, pose.theta3, span=span)
        lo, hi = (-span, span) if window is None else window
        # Inward to the slider's 0.5° steps, so that every value the slider offers reaches.
        lo_deg = math.ceil(math.degrees(lo) * 2.0 - 1e-6) / 2.0
        hi_deg = math.floor(math.degrees(hi) * 2.0 + 1e-6) / 2.0
        now_deg = math.degrees(pose.theta3)
        lo_deg, hi_deg = min(lo_deg, now_deg), max(hi_deg, now_deg)
        if hi_deg - lo_deg < 0.5:
            hi_deg = lo_deg + 0.5
        self.theta3.min, self.theta3.max = lo_deg, hi_deg
        text = f"reaches this foot for θ3 in <b>{_deg(lo_deg)} … {_deg(hi_deg)}°</b>"
        if window is None:
            text = "this foot has no θ3 window (singular pose)"
        text = f'<div style="font-size:14px">{text}</div>'
        if text != self.window.content:
            self.window.content = text


def _deg(v: float) -> str:
    return f"{v:.1f}".replace("-", "−")
