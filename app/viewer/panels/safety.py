"""E-STOP and Disarm above every folder, in both apps: always in view, never a folder away.

E-STOP switches every output off and latches until the user arms again; Disarm switches the
outputs off without the latch. E-STOP is also a command-palette entry with Escape as its hotkey
(viser keeps keys typed into a text field for the field). The bar only calls what it is given:
the hardware panel of each app says what stopping means there (one bridge, or a body of boards).
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from app.viewer.gate import protect

__all__ = ["ESTOP_HOTKEY", "SafetyBar"]

ESTOP_HOTKEY = "escape"
"""viser's command-palette hotkey for E-STOP (its only keyboard hook in 1.1)."""
_ORDER = -1000.0
"""Before every folder (viser orders GUI elements by this number, then by creation)."""


class SafetyBar:
    """The two buttons at the top of the panel, and the Escape command.

    Args:
        server: the app's server.
        on_estop: what E-STOP does (must never raise).
        on_disarm: what Disarm does.
        what: what is stopped, for the hints (`the board`, `every board`).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        on_estop: Callable[[], None],
        on_disarm: Callable[[], None],
        what: str = "the board",
    ) -> None:
        gui = server.gui
        self.estop = gui.add_button(
            "E-STOP",
            color="red",
            icon=viser.Icon.HAND_STOP,
            hint=f"all outputs of {what} off at once, latched until armed again (key: Esc)",
            order=_ORDER,
        )
        self.disarm = gui.add_button(
            "Disarm", hint=f"outputs of {what} off; Arm again to resume", order=_ORDER + 1
        )
        self.command = gui.add_command(
            "E-STOP", description=f"all outputs of {what} off until armed again", hotkey=ESTOP_HOTKEY
        )
        protect(server, self.estop, self.disarm, self.command)  # a page may only click them

        @self.estop.on_click
        def _(_: viser.GuiEvent) -> None:
            on_estop()

        @self.command.on_trigger
        def _(_: object) -> None:
            on_estop()

        @self.disarm.on_click
        def _(_: viser.GuiEvent) -> None:
            on_disarm()
