"""The Hardware folder: port, protocol, connect, arm, E-STOP, mirror, status and calibration.

The bridge does the safety work (clamp, slew, arm, latching E-STOP, reconnect); this panel
only wires widgets to it and refreshes the status line on its own fixed-rate thread.
"""

from __future__ import annotations

import html
import threading
from collections.abc import Callable

import viser

from app.hardware import PROTOCOL_NAMES, HardwareError
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.ports import list_ports
from app.kinematics import Leg
from app.legfile import LegFileError, default_leg_path
from app.viewer.controller import LegController, Pose

__all__ = ["HardwarePanel"]

_TYPED = "(typed path or URL below)"
PROTOCOLS = PROTOCOL_NAMES


class HardwarePanel:
    """Mirrors every pose to a board when connected, armed and mirroring."""

    def __init__(
        self,
        server: viser.ViserServer,
        controller: LegController,
        *,
        on_leg_changed: Callable[[Leg], None],
        bridge: Bridge | None = None,
        status_hz: float = 5.0,
    ) -> None:
        self._server = server
        self._controller = controller
        self._on_leg_changed = on_leg_changed
        self.bridge = Bridge(controller.leg) if bridge is None else bridge
        gui = server.gui
        with gui.add_folder("Hardware", expand_by_default=False):
            self.estop = gui.add_button("E-STOP", color="red", hint="all outputs off until armed again")
            self.status = gui.add_html(_status_html(self.bridge.status()))
            self.port = gui.add_dropdown("port", self._port_options(), initial_value=_TYPED)
            self.refresh = gui.add_button("Refresh ports", hint="serial ports (ptys are never listed)")
            status = self.bridge.status()
            self.path = gui.add_text(
                "path / URL", status.port or "", hint="e.g. /dev/ttyUSB0, /dev/pts/5, loop://"
            )
            self.protocol = gui.add_dropdown("protocol", PROTOCOLS, initial_value=status.protocol or "native")
            buttons = gui.add_button_group("link", ("Connect", "Disconnect"))
            self.arm = gui.add_button("Arm", color="green", hint="start driving the servos")
            self.mirror = gui.add_checkbox("mirror to board", True, hint="send every pose to the board")
            with gui.add_folder("Calibration", expand_by_default=False):
                self.trims = []
                self.directions = []
                for i, ch in enumerate(controller.leg.spec.channel.all()):
                    self.trims.append(
                        gui.add_number(f"ch{i + 1} trim (µs)", ch.trim_us, step=1.0, min=-500.0, max=500.0)
                    )
                    self.directions.append(
                        gui.add_dropdown(
                            f"ch{i + 1} direction",
                            ("+1", "-1"),
                            initial_value="+1" if ch.direction > 0 else "-1",
                        )
                    )
                self.save = gui.add_button(
                    "Save to leg file", hint="writes trim and direction, keeping comments"
                )
                self.save_note = gui.add_markdown("")

        @self.estop.on_click
        def _(_: viser.GuiEvent) -> None:
            self.bridge.estop()
            self._refresh_status()

        @self.refresh.on_click
        def _(_: viser.GuiEvent) -> None:
            self.port.options = self._port_options()

        @buttons.on_click
        def _(event: viser.GuiEvent) -> None:
            if buttons.value == "Connect":
                self._connect(event.client)
            else:
                self.bridge.disconnect()
            self._refresh_status()

        @self.arm.on_click
        def _(event: viser.GuiEvent) -> None:
            try:
                self.bridge.arm()
                # Start from where the leg is, not from wherever the board last was.
                self.bridge.command(self._controller.pose.inputs)
            except HardwareError as exc:
                _notify(event.client, "Cannot arm", str(exc))
            self._refresh_status()

        @self.save.on_click
        def _(event: viser.GuiEvent) -> None:
            self._save(event.client)

        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._status_loop, args=(1.0 / status_hz,), daemon=True, name="antleg-hw-status"
        )
        self._thread.start()

    def show(self, pose: Pose) -> None:
        """Mirror the pose to the board (the bridge never blocks: latest wins).

        Unconnected or unarmed, the bridge only keeps the newest target in its mailbox; nothing
        is sent before ARM, which itself sends the pose of that moment.
        """
        if self.mirror.value:
            self.bridge.command(pose.inputs)

    def close(self) -> None:
        """Stop the status thread and the bridge."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.bridge.close()

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _port_options() -> tuple[str, ...]:
        return (_TYPED, *(f"{device} · {desc}" for device, desc in list_ports()))

    def _connect(self, client: viser.ClientHandle | None) -> None:
        choice = self.port.value
        port = self.path.value.strip() if choice == _TYPED else choice.split(" · ", 1)[0]
        if not port:
            _notify(client, "No port", "choose a port or type a path / URL")
            return
        try:
            self.bridge.connect(port, protocol=self.protocol.value)
        except HardwareError as exc:
            _notify(client, "Cannot connect", str(exc))

    def _save(self, client: viser.ClientHandle | None) -> None:
        from app.hardware.calibration import save_calibration

        source = self._controller.leg.spec.source
        if not source or source == str(default_leg_path()):
            self.save_note.content = "The built-in leg is read-only: start with `antleg --leg FILE` to save."
            return
        try:
            spec = None
            for i in range(4):
                spec = save_calibration(
                    source,
                    i + 1,
                    trim_us=float(self.trims[i].value),
                    direction=1 if self.directions[i].value == "+1" else -1,
                )
        except (LegFileError, ValueError) as exc:
            self.save_note.content = f"Not saved: {html.escape(str(exc))}"
            return
        assert spec is not None
        leg = Leg(spec)
        # The bridge takes the new calibration as it is (CONFIG is resent); the link stays up.
        self.bridge.set_leg(leg)
        self._on_leg_changed(leg)
        self.save_note.content = f"Saved to `{source}`; the bridge uses it now."
        _notify(client, "Calibration saved", source)

    def _refresh_status(self) -> None:
        self.status.content = _status_html(self.bridge.status())

    def _status_loop(self, period: float) -> None:
        while not self._stop.wait(period):
            try:
                self._refresh_status()
            except Exception:  # a closing server must not kill the thread with a traceback
                if self._stop.is_set():
                    return


def _status_html(st: BridgeStatus) -> str:
    colour = {"ACTIVE": "#1f8a4c", "ESTOP": "#c62828", "RECONNECTING": "#e65100"}.get(st.state, "#555")
    rows = [f'<div style="color:{colour};font-weight:600">{html.escape(st.line)}</div>']
    if st.connected:
        rtt = "–" if st.rtt_ms is None else f"{st.rtt_ms:.1f} ms"
        applied = "–" if st.applied_pulses_us is None else " ".join(f"{p:.0f}" for p in st.applied_pulses_us)
        rows.append(
            f'<div style="font-size:0.85em">applied µs: {applied} · rtt {rtt} · sent {st.frames_sent} · '
            f"dropped {st.frames_dropped} · crc errors {st.crc_errors} · clamps {st.clamp_hits}</div>"
        )
    rows += [f'<div style="color:#e65100;font-size:0.85em">⚠ {html.escape(w)}</div>' for w in st.warnings]
    return "".join(rows)


def _notify(client: viser.ClientHandle | None, title: str, body: str) -> None:
    # Notifications are per client in viser: the one who clicked sees why.
    if client is not None:
        client.add_notification(title, body, color="red", auto_close_seconds=8.0)
