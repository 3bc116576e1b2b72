"""The hexapod's Hardware folder: the robot's boards as one body (`app.hardware.group`).

A port per leg (native boards) or the one Maestro / SSC-32 port, as the robot file says;
Connect and Disconnect (all or none); Arm (every board armed together: CONFIG taken by all,
ARM in one pass, no target until all report armed); mirror; one status row per leg. E-STOP and
Disarm sit above every folder (`SafetyBar`), Escape is E-STOP, and whatever stops one board
stops them all. Arm switches every output on at the pose shown at that moment and holds it;
only with "mirror to boards" on do the servos follow the walk. Mirroring starts off.

E-STOP, or any board that stops (a FAULT of the body, a board's own E-STOP), also stops the
walk where it is (the drawn robot stands still) and turns mirroring off on every page; arming
again holds the pose, and mirroring is its own tick, which first says how far the servos will
move to the pose shown and at which slew.
"""

from __future__ import annotations

import html
import threading
from collections.abc import Sequence

import viser

from app.hardware import HardwareError, maestro
from app.hardware.bridge import BridgeStatus
from app.hardware.group import BoardGroup, GroupStatus
from app.hardware.observer import BoardObserver
from app.hardware.ports import check_port
from app.hardware.sharedport import offset_leg
from app.hexapod.robot import Robot
from app.viewer.hexapod.controller import HexapodController, HexFrame
from app.viewer.panels.hardware import channel_moves, move_words, notify, outputs_text
from app.viewer.panels.safety import SafetyBar

__all__ = ["ARM_HINT", "HexHardwarePanel"]

ARM_HINT = "every board armed together, outputs on at the pose shown now and held; mirror to follow the walk"
_COLOURS = {"ARMED": "#1f8a4c", "ESTOP": "#c62828", "FAULT": "#c62828"}
_STOPPED = ("ESTOP", "FAULT")


class HexHardwarePanel:
    """The robot's boards behind one `BoardGroup`; see the module docstring."""

    def __init__(
        self,
        server: viser.ViserServer,
        robot: Robot,
        controller: HexapodController,
        *,
        rate_hz: float = 50.0,
        status_hz: float = 5.0,
        board_observers: Sequence[BoardObserver | None] | None = None,
        panel_label: str = "antleg",
    ) -> None:
        self._controller = controller
        self._names = robot.names
        self._seen_state = ""
        spec = robot.spec
        self.protocol = spec.boards.protocol
        if self.protocol == "native":
            legs = list(robot.legs)
        else:
            legs = [offset_leg(leg, m.channel_offset) for leg, m in zip(robot.legs, spec.leg, strict=True)]
        self._multiple_targets = all(
            leg.spec.hardware.maestro_model in maestro.MULTIPLE_TARGETS_MODELS for leg in legs
        )
        self.group = BoardGroup(legs, names=robot.names, rate_hz=rate_hz, observers=board_observers)
        gui = server.gui
        self.safety = SafetyBar(
            server, on_estop=self._estop, on_disarm=self._disarm, what="every board", panel_label=panel_label
        )
        with gui.add_folder("Hardware", expand_by_default=False):
            self.status = gui.add_html(self._status_html(self.group.status()))
            if self.protocol == "native":
                self.ports = [
                    gui.add_text(f"{name} port", port, hint="this leg's native board (/dev/ttyUSB0, ...)")
                    for name, port in zip(robot.names, spec.ports(), strict=True)
                ]
            else:
                self.ports = [
                    gui.add_text(
                        f"{self.protocol} port", spec.boards.port, hint="the one board of all six legs"
                    )
                ]
            self.note = gui.add_markdown("", visible=False)
            self.link = gui.add_button_group("boards", ("Connect", "Disconnect"))
            self.arm = gui.add_button("Arm", color="green", hint=ARM_HINT)
            self.mirror = gui.add_checkbox(
                "mirror to boards", False, hint="send every tick of the walk (after Arm)"
            )
            self.mirror_note = gui.add_markdown("", visible=False)

        @self.link.on_click
        def _(event: viser.GuiEvent) -> None:
            if self.link.value == "Connect":
                self._connect(event.client)
            else:
                self.group.disconnect()
                self.safety.show_stopped(None)  # no board: nothing left to arm
            self._refresh()

        @self.arm.on_click
        def _(event: viser.GuiEvent) -> None:
            try:
                self.group.arm(self._controller.frame.tick.solution.inputs)
            except HardwareError as exc:
                notify(event.client, "Cannot arm", str(exc))
            else:
                self._seen_state = ""  # whatever stops the boards next is news
                self.safety.show_stopped(None)
            self._refresh()

        @self.mirror.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self.mirror.value:
                self.mirror_note.visible = False
                return
            inputs = self._controller.frame.tick.solution.inputs
            st = self.group.status()
            if st.state == "ARMED":
                # Say it first: the servos leave the pose they hold for the one shown.
                moves: dict[str, float] = {}
                for name, board, bridge, row in zip(
                    self._names, st.boards, self.group.bridges, inputs, strict=True
                ):
                    moves.update(
                        channel_moves(board.applied_pulses_us, bridge.pulses_of(row), prefix=f"{name} ")
                    )
                words = move_words(moves, min(b.slew_us_per_s for b in self.group.bridges))
                self.mirror_note.content = f"**Mirror on:** {html.escape(words)}"
                self.mirror_note.visible = True
                notify(event.client, "Mirror on", words, color="orange")
            self.group.command(inputs)

        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._status_loop, args=(1.0 / status_hz,), daemon=True, name="antleg-hex-hw-status"
        )
        self._thread.start()

    def show(self, frame: HexFrame) -> None:
        """Mirror the frame's 24 inputs to the boards (returns at once; nothing before Arm)."""
        if self.mirror.value:
            self.group.command(frame.tick.solution.inputs)

    def close(self) -> None:
        """Stop the status thread; every board's outputs off and every port closed."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.group.close()

    # ------------------------------------------------------------------ internals
    def _connect(self, client: viser.ClientHandle | None) -> None:
        try:
            ports = [check_port(p.value.strip()) for p in self.ports]
            if self.protocol == "native":
                self.group.connect(ports)
            else:
                self.group.connect_shared(
                    ports[0], protocol=self.protocol, multiple_targets=self._multiple_targets
                )
        except HardwareError as exc:
            self.note.content = f"**Not connected:** {html.escape(str(exc))}"
            self.note.visible = True
            notify(client, "Cannot connect", str(exc))
            return
        self.note.visible = False

    def _estop(self) -> None:
        self.group.estop()
        self._seen_state = "ESTOP"  # stopped here: the status refresh need not say it again
        self._stop_all("E-STOP: the walk stopped where it was")
        self._refresh()

    def _stop_all(self, why: str) -> None:
        # Whatever stops the boards stops the walk and the drawn robot, and ends mirroring:
        # arming again must not resume following by itself.
        self.mirror.value = False
        self.mirror_note.visible = False
        self._controller.emergency_stop(why)

    def _disarm(self) -> None:
        self.group.disarm()
        self._refresh()

    @staticmethod
    def _status_html(st: GroupStatus) -> str:
        head = st.line.split(" · ", 1)[0]
        colour = _COLOURS.get(st.state, "#555")
        rows = [
            f'<div style="font-size:0.85em;padding:0.2em 0.75em;color:{colour};font-weight:600">'
            f"{html.escape(head)}</div>"
        ]
        if st.state != "DISCONNECTED":
            rows += [
                f'<div style="font-size:0.8em;padding:0 0.75em">{html.escape(_row(name, board))}</div>'
                for name, board in zip(st.names, st.boards, strict=True)
            ]
        return "".join(rows)

    def _refresh(self) -> None:
        st = self.group.status()
        if st.state in _STOPPED and self._seen_state not in _STOPPED:
            # A board stopped (the group E-STOPs them all): the walk, mirroring and every page too.
            why = f"FAULT: {st.fault}" if st.state == "FAULT" else "a board is E-STOPPED"
            self._stop_all(f"stopped: {why}")
            self.safety.show_stopped(why + ("; Disconnect and Connect first" if st.state == "FAULT" else ""))
        self._seen_state = st.state
        # Only a change goes to the page: an unchanged status must not re-render the folder
        # under a port being typed.
        html_now = self._status_html(st)
        if html_now != self.status.content:
            self.status.content = html_now

    def _status_loop(self, period: float) -> None:
        while not self._stop.wait(period):
            try:
                self._refresh()
            except Exception:  # a closing server must not kill the thread with a traceback
                if self._stop.is_set():
                    return


def _row(name: str, s: BridgeStatus) -> str:
    """One leg's row: its state, what it drives, and whatever needs attention (short)."""
    if s.state in ("DISCONNECTED", "FAULT", "RECONNECTING", "HANDSHAKE"):
        why = s.fault or s.error or ""
        return f"{name}: {s.state}" + (f" ({why})" if why else "")
    rtt = f"rtt {s.rtt_ms:.1f} ms" if s.rtt_ms is not None else "no reply yet"
    dropped = f" · dropped {s.frames_dropped}" if s.frames_dropped else ""
    return f"{name}: {s.state} · {rtt}{dropped} · {outputs_text(s)}"
