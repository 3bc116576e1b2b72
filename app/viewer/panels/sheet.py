"""A phone's panel folded to a bar, per tab, with E-STOP pinned and live all the while.

On a window narrower than viser's `xs` breakpoint (576 CSS px) the panel is a bottom sheet that
takes up to 60 % of the height. viser's own fold (a tap on the sheet's title bar) makes the
sheet's content inert, E-STOP with it, so `SafetyBar` turns it off. This fold is the app's: a
button of the tab's own ("Fold panel", pinned to the window's top right corner beside E-STOP)
and a `<style>` of the tab's own that shrinks the sheet's content to nothing by CSS. The sheet
then shows only its title bar; E-STOP stays where it is pinned, drawn and taking clicks, since
nothing is removed from the page and a fixed element is not clipped by the sheet. "Unfold
panel" gives the sheet back. On a wider window the button is hidden (the panel floats at the
right and never covers the leg).
"""

from __future__ import annotations

from collections.abc import Callable

import viser

__all__ = ["FOLD", "UNFOLD", "SheetFold", "fold_style"]

FOLD = "Fold panel"
UNFOLD = "Unfold panel"
_ORDER = -998.0
"""Right after E-STOP and Disarm (`app.viewer.panels.safety`)."""
_NARROW = "(max-width: 575.98px)"
"""viser's bottom-sheet layout: below Mantine's `xs` breakpoint (36em)."""


def fold_style(fold_id: str, estop_id: str, *, folded: bool) -> str:
    """The CSS that pins the fold button (DOM id `fold_id`) on a phone and, when `folded`, shrinks
    the sheet that holds E-STOP (DOM id `estop_id`) to its title bar."""
    button = f'[id="{fold_id}"]'
    css = f"""
@media {_NARROW} {{
  {button} {{
    position: fixed !important; top: 8px; right: 8px; z-index: 10001;
    width: 116px !important; height: 44px !important; visibility: visible !important;
    box-shadow: 0 2px 8px rgba(0,0,0,0.35);
  }}
}}
@media not {_NARROW} {{
  div:has(> {button}) {{ display: none !important; }}
}}
"""
    if folded:
        # The sheet's box of 20em holds its title bar (viser's handle, `cursor: pointer`, its
        # only child of that style) and its content: the content goes to nothing, out of sight
        # and out of reach of clicks; E-STOP and this button, fixed to the window, stay drawn
        # and hit.
        sheet = f'div:has(> div[style*="cursor: pointer"]):has([id="{estop_id}"])'
        css += f"""
@media {_NARROW} {{
  {sheet} > div:not([style*="cursor: pointer"]) {{
    max-height: 0 !important; overflow: hidden !important; visibility: hidden;
  }}
}}
"""
    return f"<style>{css}</style>"


class SheetFold:
    """One tab's fold of its panel (a phone's bottom sheet) to a bar.

    Args:
        client: the tab.
        estop_id: E-STOP's DOM id (the sheet that holds it is the one folded).
        on_change: called with the tab and the new state after each fold or unfold (the app
            frames the leg in the canvas the sheet now leaves free).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        *,
        estop_id: str,
        on_change: Callable[[viser.ClientHandle, bool], None],
    ) -> None:
        self._client = client
        self._estop_id = estop_id
        self.folded = False
        """The sheet is folded to its title bar."""
        gui = client.gui
        self.button = gui.add_button(
            FOLD,
            icon=viser.Icon.LAYOUT_BOTTOMBAR_COLLAPSE,
            hint="fold the panel to a bar, the leg in the freed space; E-STOP stays live",
            order=_ORDER,
        )
        self._fold_id = self.button._impl.uuid  # viser gives a control's element its handle's uuid as id
        self.look = gui.add_html(fold_style(self._fold_id, estop_id, folded=False), order=_ORDER - 0.5)

        @self.button.on_click
        def _(_: viser.GuiEvent) -> None:
            self.set(not self.folded)
            on_change(client, self.folded)

    def set(self, folded: bool) -> None:
        """Fold (True) or unfold the tab's sheet."""
        self.folded = folded
        self.look.content = fold_style(self._fold_id, self._estop_id, folded=folded)
        self.button.label = UNFOLD if folded else FOLD
        self.button.icon = (
            viser.Icon.LAYOUT_BOTTOMBAR_EXPAND if folded else viser.Icon.LAYOUT_BOTTOMBAR_COLLAPSE
        )
