"""The Hardware folder: port, protocol, connect, arm, mirror, status and calibration.

The bridge does the safety work (clamp, slew, arm, latching E-STOP, reconnect); this panel
only wires widgets to it and refreshes the status line on its own fixed-rate thread. E-STOP and
Disarm sit above every folder (`SafetyBar`), Escape is E-STOP. Arm switches the outputs on at
the pose shown at that moment and holds it; only with "mirror to board" on do the servos follow
what the app shows afterwards. Mirroring starts off, and E-STOP or a board that stops (its own
E-STOP, a FAULT) turns it off on every page: arming again holds the pose, and mirroring needs
its own tick. Ticking it while armed first says how far the servos will move to the pose shown
and at which slew (the bridge's), then moves them there at that slew.
"""

from __future__ import annotations

import html
import math
import os
import shutil
import tempfile
import threading
from collections.abc import Callable

import viser

from app.hardware import PROTOCOL_NAMES, HardwareError
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.calibration import save_calibration
from app.hardware.ports import SAFE_URL_SCHEMES, check_port, list_ports
from app.kinematics import Leg
from app.legfile import LegFile, LegFileError, default_leg_path
from app.viewer.controller import LegController, Pose
from app.viewer.panels.safety import ESTOP_HOTKEY, SafetyBar

__all__ = [
    "ESTOP_HOTKEY",
    "HardwarePanel",
    "calibrated_leg_text",
    "channel_moves",
    "move_words",
    "notify",
    "read_only_reason",
    "status_line",
    "stopped_words",
]

_TYPED = "(typed path or URL below)"
PROTOCOLS = PROTOCOL_NAMES
_URLS = ", ".join(f"{scheme}://" for scheme in SAFE_URL_SCHEMES)
ARM_HINT = "outputs on at the pose shown now, held there; with mirror on the servos follow the app"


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
        panel_label: str = "antleg",
    ) -> None:
        self._server = server
        self._controller = controller
        self._on_leg_changed = on_leg_changed
        self.bridge = Bridge(controller.leg) if bridge is None else bridge
        gui = server.gui
        self.safety = SafetyBar(server, on_estop=self._estop, on_disarm=self._disarm, panel_label=panel_label)
        self.estop = self.safety.estop
        self._seen_state = ""
        with gui.add_folder("Hardware", expand_by_default=False):
            self.status = gui.add_html(_status_html(self.bridge.status()))
            self.port = gui.add_dropdown("port", self._port_options(), initial_value=_TYPED)
            self.refresh = gui.add_button("Refresh ports", hint="serial ports (ptys are never listed)")
            status = self.bridge.status()
            self.path = gui.add_text(
                "path / URL",
                status.port or "",
                hint=f"a device (/dev/ttyUSB0, /dev/pts/5) or {_URLS}",
            )
            self.port_note = gui.add_markdown("", visible=False)
            self.protocol = gui.add_dropdown("protocol", PROTOCOLS, initial_value=status.protocol or "native")
            buttons = gui.add_button_group("link", ("Connect", "Disconnect"))
            self.arm = gui.add_button("Arm", color="green", hint=ARM_HINT)
            self.mirror = gui.add_checkbox(
                "mirror to board", False, hint="send every pose to the board (after Arm)"
            )
            self.mirror_note = gui.add_markdown("", visible=False)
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
                read_only = read_only_reason(controller.leg.spec.source)
                self.save = gui.add_button(
                    "Save to leg file",
                    hint=read_only or "writes trim and direction, keeping comments",
                    disabled=read_only is not None,
                )
                self.download = gui.add_button(
                    "Download leg file", hint="a copy with this calibration, to pass with --leg"
                )
                self.save_note = gui.add_markdown("" if read_only is None else f"Save is off: {read_only}.")
        self.estop_command = self.safety.command

        @self.mirror.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self.mirror.value:
                self.mirror_note.visible = False
                return
            inputs = self._controller.pose.inputs
            st = self.bridge.status()
            if st.armed and st.outputs_on:
                # Say it first: the servos leave the pose they hold for the one shown.
                moves = channel_moves(st.applied_pulses_us, self.bridge.pulses_of(inputs))
                words = move_words(moves, self.bridge.slew_us_per_s)
                self.mirror_note.content = f"**Mirror on:** {html.escape(words)}"
                self.mirror_note.visible = True
                notify(event.client, "Mirror on", words, color="orange")
            # From where the leg is now, not from the last pose before mirroring was off.
            self.bridge.command(inputs)

        @self.refresh.on_click
        def _(_: viser.GuiEvent) -> None:
            self.port.options = self._port_options()

        @buttons.on_click
        def _(event: viser.GuiEvent) -> None:
            if buttons.value == "Connect":
                self._connect(event.client)
            else:
                self.bridge.disconnect()
                self.safety.show_stopped(None)  # no board: nothing left to arm
            self._refresh_status()

        @self.arm.on_click
        def _(event: viser.GuiEvent) -> None:
            try:
                self.bridge.arm()
                # Start from where the leg is, not from wherever the board last was.
                self.bridge.command(self._controller.pose.inputs)
            except HardwareError as exc:
                notify(event.client, "Cannot arm", str(exc))
            else:
                self._seen_state = ""  # whatever stops the board next is news
                self.safety.show_stopped(None)
            self._refresh_status()

        @self.save.on_click
        def _(event: viser.GuiEvent) -> None:
            self._save(event.client)

        @self.download.on_click
        def _(event: viser.GuiEvent) -> None:
            self._download(event.client)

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
        try:
            # The hardware layer's one gate: a device, or a URL scheme that opens no file.
            self.bridge.connect(check_port(port), protocol=self.protocol.value)
        except HardwareError as exc:
            self.port_note.content = f"**Not connected:** {html.escape(str(exc))}"
            self.port_note.visible = True
            notify(client, "Cannot connect", str(exc))
            return
        self.port_note.visible = False
        self.port_note.content = ""

    def _estop(self) -> None:
        self.bridge.estop(by="the browser's E-STOP button")
        self._seen_state = "ESTOP"  # stopped here: the status refresh need not say it again
        self._mirror_off()
        self._refresh_status()

    def _mirror_off(self) -> None:
        # Arming again must not resume following by itself: mirroring is its own step.
        self.mirror.value = False
        self.mirror_note.visible = False

    def _disarm(self) -> None:
        self.bridge.disarm()
        self._refresh_status()

    def _calibration(self) -> list[tuple[float, int]]:
        return [
            (float(trim.value), 1 if direction.value == "+1" else -1)
            for trim, direction in zip(self.trims, self.directions, strict=True)
        ]

    def _save(self, client: viser.ClientHandle | None) -> None:
        source = self._controller.leg.spec.source
        read_only = read_only_reason(source)
        if read_only is not None:  # the button is disabled; a stale page may still send a click
            self.save_note.content = f"Save is off: {read_only}."
            return
        try:
            spec = _write_calibration(source, self._calibration())
        except (LegFileError, ValueError) as exc:
            self.save_note.content = f"Not saved: {html.escape(str(exc))}"
            return
        leg = Leg(spec)
        # The bridge takes the new calibration as it is (CONFIG is resent); the link stays up.
        self.bridge.set_leg(leg)
        self._on_leg_changed(leg)
        self.save_note.content = f"Saved to `{source}`; the bridge uses it now."
        notify(client, "Calibration saved", source)

    def _download(self, client: viser.ClientHandle | None) -> None:
        if client is None:
            return
        spec = self._controller.leg.spec
        try:
            text = calibrated_leg_text(spec.source, self._calibration())
        except (LegFileError, ValueError) as exc:
            self.save_note.content = f"Not downloaded: {html.escape(str(exc))}"
            return
        name = os.path.basename(spec.source) if spec.source else "leg.toml"
        client.send_file_download(name, text.encode("utf-8"), save_immediately=True)

    def _refresh_status(self) -> None:
        st = self.bridge.status()
        stopped = st.state in _STOPPED
        if stopped and self._seen_state not in _STOPPED:
            # The board stopped by itself, or a FAULT: every page shows it and mirroring ends.
            self._mirror_off()
            self.safety.show_stopped(stopped_words(st))
        self._seen_state = st.state
        # Only a change goes to the page (an unchanged status must not re-render the folder).
        html_now = _status_html(st)
        if html_now != self.status.content:
            self.status.content = html_now

    def _status_loop(self, period: float) -> None:
        while not self._stop.wait(period):
            try:
                self._refresh_status()
            except Exception:  # a closing server must not kill the thread with a traceback
                if self._stop.is_set():
                    return


def read_only_reason(source: str) -> str | None:
    """Why the leg file at `source` cannot take a calibration, or None when it can."""
    if not source or os.path.abspath(source) == os.path.abspath(default_leg_path()):
        return "the built-in leg is read-only; Download it, then start with `antleg --leg FILE`"
    if not os.access(source, os.W_OK):
        return f"{source} is not writable"
    return None


def _write_calibration(path: str, calibration: list[tuple[float, int]]) -> LegFile:
    spec = None
    for i, (trim_us, direction) in enumerate(calibration):
        spec = save_calibration(path, i + 1, trim_us=trim_us, direction=direction)
    assert spec is not None
    return spec


def calibrated_leg_text(source: str, calibration: list[tuple[float, int]]) -> str:
    """The leg file at `source` (the built-in one if empty) with `calibration` written in.

    The same edit as Save (comments kept, validated), made on a private copy.

    Raises:
        LegFileError: the file cannot be read, or the calibration makes it invalid.
        ValueError: a non-finite trim.
    """
    with tempfile.TemporaryDirectory(prefix="antleg-") as tmp:
        copy = os.path.join(tmp, "leg.toml")
        try:
            shutil.copyfile(source or default_leg_path(), copy)
        except OSError as exc:
            raise LegFileError(f"{source}: cannot read leg file: {exc.strerror or exc}") from None
        _write_calibration(copy, calibration)
        with open(copy, encoding="utf-8") as f:
            return f.read()


def status_line(st: BridgeStatus) -> str:
    """The bridge's own line (state, firmware, fault, Maestro error bits, counters) and the outputs.

    Each output reads "off" where it is off; "outputs off" when none is driven.
    """
    if st.state in ("DISCONNECTED", "FAULT"):  # the bridge's line already says what the outputs do
        return st.line
    return f"{st.line} · {outputs_text(st)}"


def outputs_text(st: BridgeStatus) -> str:
    """What the board drives: `outputs off`, or each output's µs (`off` where one is off)."""
    applied = st.applied_pulses_us
    if not st.outputs_on or applied is None or not any(applied):
        return "outputs off"
    # 0 µs is how every protocol here says "this output off": the word, not a pulse.
    return "µs " + " ".join("off" if p == 0 else f"{p:.0f}" for p in applied)


_STOPPED = ("ESTOP", "FAULT")


def stopped_words(st: BridgeStatus) -> str:
    """The stopped state's second line: what stopped the board."""
    if st.state == "FAULT":
        return f"FAULT: {st.fault}; Disconnect and Connect first"
    return "the board is E-STOPPED"


def channel_moves(
    from_us: tuple[float, ...] | None, to_us: tuple[float, ...] | None, *, prefix: str = ""
) -> dict[str, float]:
    """How far each driven channel moves from `from_us` to `to_us` (µs), named `ch1`... after `prefix`."""
    if from_us is None or to_us is None:
        return {}
    # 0 µs is an output off: it has no position to move from.
    return {
        f"{prefix}ch{i + 1}": abs(b - a)
        for i, (a, b) in enumerate(zip(from_us, to_us, strict=False))
        if a > 0
    }


def move_words(moves: dict[str, float], slew_us_per_s: float) -> str:
    """What mirroring on does to servos that hold a pose: which channels move how far, at which slew.

    Example:
        >>> move_words({"ch1": 235.0, "ch2": 0.0, "ch3": 235.0, "ch4": 0.2}, 4000.0)[-56:]
        'slew of 4000 µs/s: up to 235 µs (ch1, ch3), about 0.06 s'
    """
    far = max(moves.values(), default=0.0)
    if far < 1.0:
        return "the servos hold the pose shown (no move)"
    channels = ", ".join(name for name, m in moves.items() if m >= 1.0)
    if slew_us_per_s <= 0 or not math.isfinite(slew_us_per_s):
        return f"the servos move to the pose shown at once (no slew limit): up to {far:.0f} µs ({channels})"
    return (
        f"the servos move to the pose shown at the bridge's slew of {slew_us_per_s:.0f} µs/s: "
        f"up to {far:.0f} µs ({channels}), about {far / slew_us_per_s:.2f} s"
    )


_COLOURS = {"ACTIVE": "#1f8a4c", "ESTOP": "#c62828", "FAULT": "#c62828", "RECONNECTING": "#e65100"}


def _status_html(st: BridgeStatus) -> str:
    colour = _COLOURS.get(st.state, "#555")
    rows = [
        f'<div style="font-size:0.85em;padding:0.2em 0.75em;color:{colour};font-weight:600">'
        f"{html.escape(status_line(st))}</div>"
    ]
    rows += [
        f'<div style="color:#e65100;font-size:0.85em;padding:0 0.75em">⚠ {html.escape(w)}</div>'
        for w in st.warnings
    ]
    return "".join(rows)


def notify(client: viser.ClientHandle | None, title: str, body: str, *, color: str = "red") -> None:
    # Notifications are per client in viser: the one who clicked sees why.
    if client is not None:
        client.add_notification(title, body, color=color, auto_close_seconds=8.0)  # type: ignore[arg-type]
