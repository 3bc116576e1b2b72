"""E-STOP and Disarm above every folder, in both apps: E-STOP on screen at every scroll and size.

E-STOP switches every output off and latches until the user arms again; Disarm switches the
outputs off without the latch. E-STOP is also a command-palette entry with Escape as its hotkey
(viser keeps keys typed into a text field for the field). The bar only calls what it is given:
the hardware panel of each app says what stopping means there (one bridge, or a body of boards).

All of E-STOP's page styling is here, in one `<style>` the bar adds to the panel (viser renders
an HTML element's content as it is): the button is fixed to the top left corner of the window,
out of the panel's scroll, so opening a folder, typing in a field or scrolling the panel never
moves it, on a 1280×800 window as on a 390×844 phone; viser's notifications open below it. What
would fold E-STOP away with the panel is not offered: viser's "minimize panel" control (it
removes the panel's content) and the bottom sheet's tap-to-collapse (it makes the content
inert: drawn, but deaf to clicks); a panel made shorter by CSS keeps E-STOP. While stopped, every page
shows it at once: a red banner beside E-STOP ("E-STOPPED — press Arm to start again"), the
panel's header red with the same words, the panel outlined red.
"""

from __future__ import annotations

import collections
import html
import threading
import time
from collections.abc import Callable

import viser

from app.viewer.gate import protect

__all__ = ["ESTOPPED", "ESTOP_HOTKEY", "SafetyBar", "page_style"]

ESTOP_HOTKEY = "escape"
"""viser's command-palette hotkey for E-STOP (its only keyboard hook in 1.1)."""
ESTOPPED = "E-STOPPED — press Arm to start again"
"""What every page says while stopped (the banner and the panel's header)."""
_ORDER = -1000.0
"""Before every folder (viser orders GUI elements by this number, then by creation)."""
_RED = "#c62828"


def page_style(estop_id: str, *, stopped: bool) -> str:
    """The CSS that pins E-STOP (the button whose DOM id is `estop_id`) and, when `stopped`, paints
    the stopped state."""
    button = f'[id="{estop_id}"]'
    # The panel's own box: the viser Paper that holds E-STOP (a floating panel, or the bottom
    # sheet of a narrow window).
    panel = f".mantine-Paper-root:has({button})"
    css = f"""
{button} {{
  position: fixed !important; top: 10px; left: 10px; z-index: 10001;
  width: 168px !important; height: 44px !important; font-size: 1.15em; font-weight: 700;
  visibility: visible !important; box-shadow: 0 2px 8px rgba(0,0,0,0.35);
}}
.antleg-stopped {{
  position: fixed; top: 10px; left: 188px; z-index: 10000; max-width: calc(100vw - 640px);
  min-height: 44px; box-sizing: border-box; padding: 4px 14px; border-radius: 6px;
  display: flex; flex-direction: column; justify-content: center; visibility: visible;
  background: {_RED}; color: #fff; font-weight: 700; font-size: 1.05em; line-height: 1.25;
  box-shadow: 0 2px 8px rgba(0,0,0,0.35); pointer-events: none;
}}
.antleg-stopped small {{ font-weight: 400; font-size: 0.8em; }}
/* viser's notifications open in the same corner: below E-STOP, never over it. */
.mantine-Notifications-root[data-position^="top"] {{ top: 64px !important; }}
/* Folding the panel away would take E-STOP with it: viser's minimize control removes the panel's
   content, and a narrow window's bottom sheet, tapped on its title bar, makes its content inert
   (drawn, but deaf to clicks). Neither is offered; a panel made shorter by CSS keeps E-STOP. */
[aria-label="Minimize panel"] {{ display: none !important; }}
div:has(> div {button}) > div[style*="cursor: pointer"] {{
  pointer-events: none; cursor: default !important;
}}
div:has(> div {button}) > div[style*="cursor: pointer"] button {{ pointer-events: auto; }}
/* Should a collapse happen all the same, E-STOP stays drawn. */
div[style*="display: none"]:has({button}) {{
  display: block !important; height: 0 !important; overflow: visible !important;
  visibility: hidden; opacity: 1 !important;
}}
div[style*="opacity: 0"]:has({button}) {{ opacity: 1 !important; }}
@media (max-width: 800px) {{
  {button} {{ top: 8px; left: 8px; width: 132px !important; }}
  /* Below E-STOP and the fold button (app/viewer/panels/sheet.py) of a phone's top row. */
  .antleg-stopped {{ top: 60px; left: 8px; right: 8px; max-width: none; }}
}}
"""
    if stopped:
        css += f"""
{panel} {{ background: {_RED} !important; box-shadow: 0 0 0 3px {_RED} !important; color: #fff; }}
{panel} .mantine-ScrollArea-root {{ background: #fff; color: #000; }}
{button} {{ background: #7f0000 !important; }}
"""
    return f"<style>{css}</style>"


class SafetyBar:
    """E-STOP (pinned on screen), Disarm, the Escape command, and the stopped state of every page.

    Args:
        server: the app's server.
        on_estop: what E-STOP does (must never raise).
        on_disarm: what Disarm does.
        what: what is stopped, for the hints (`the board`, `every board`).
        panel_label: the panel's title while running (it says `ESTOPPED` while stopped).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        on_estop: Callable[[], None],
        on_disarm: Callable[[], None],
        what: str = "the board",
        panel_label: str = "antleg",
    ) -> None:
        gui = server.gui
        self._gui = gui
        self._label = panel_label
        self._lock = threading.Lock()
        self._on_estop = on_estop
        self.stopped: str | None = None
        """Why the page shows the stopped state, or None while running."""
        self.taken: collections.deque[float] = collections.deque(maxlen=64)
        """The server's clock (`time.time()`) at each E-STOP taken from a page, newest last."""
        self.estop = gui.add_button(
            "E-STOP",
            color="red",
            icon=viser.Icon.HAND_STOP,
            hint=f"all outputs of {what} off at once, latched until armed again (key: Esc)",
            order=_ORDER,
        )
        self._dom_id = self.estop._impl.uuid  # viser gives a control's element its handle's uuid as id
        self.look = gui.add_html(page_style(self._dom_id, stopped=False), order=_ORDER - 1)
        self.disarm = gui.add_button(
            "Disarm", hint=f"outputs of {what} off; Arm again to resume", order=_ORDER + 1
        )
        self.command = gui.add_command(
            "E-STOP", description=f"all outputs of {what} off until armed again", hotkey=ESTOP_HOTKEY
        )
        protect(server, self.estop, self.disarm, self.command)  # a page may only click them

        @self.estop.on_click
        def _(_: viser.GuiEvent) -> None:
            self.take()

        @self.command.on_trigger
        def _(_: object) -> None:
            self.take()

        @self.disarm.on_click
        def _(_: viser.GuiEvent) -> None:
            on_disarm()

    def take(self) -> None:
        """E-STOP from a page: the outputs off first, then every page told."""
        self.taken.append(time.time())
        self._on_estop()
        self.show_stopped("by the E-STOP button")

    def show_stopped(self, why: str | None) -> None:
        """Every page shows the stopped state (`why` under the headline), or None: running again."""
        with self._lock:
            if why == self.stopped:
                return
            self.stopped = why
            if why is None:
                content = page_style(self._dom_id, stopped=False)
            else:
                content = page_style(self._dom_id, stopped=True) + (
                    f'<div class="antleg-stopped" role="alert">{html.escape(ESTOPPED)}'
                    f"<small>{html.escape(why)}</small></div>"
                )
            self.look.content = content
            self._gui.set_panel_label(self._label if why is None else ESTOPPED)
