"""A View folder's camera buttons, in both apps: the presets and "Frame the <subject>".

Each button moves the clicking tab's camera only, through the app's `Framer`: the view is kept
as that tab's canvas changes shape, until the user moves the camera.
"""

from __future__ import annotations

import numpy.typing as npt
import viser

from app.viewer.camera import PRESETS
from app.viewer.framing import Framer

__all__ = ["BUTTONS", "CameraButtons"]

BUTTONS: dict[str, npt.ArrayLike] = {
    "¾ view": PRESETS["three-quarter"],
    "front": PRESETS["front"],
    "side": PRESETS["side"],
    "top": PRESETS["top"],
}
"""Button label → direction from the subject to the camera."""


class CameraButtons:
    """The preset buttons and the Frame button on `gui`, in the caller's folder.

    Args:
        gui: where they go (the server's: every tab has them).
        framer: the app's framing of its subject.
        subject: what the Frame button names ("leg", "robot").
        directions: label → direction, `BUTTONS` by default.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        framer: Framer,
        *,
        subject: str,
        directions: dict[str, npt.ArrayLike] | None = None,
    ) -> None:
        self.directions = dict(directions or BUTTONS)
        self.presets = gui.add_button_group("camera", tuple(self.directions))
        self.frame = gui.add_button(
            f"Frame the {subject}", hint=f"fit the {subject} in view, keeping the direction"
        )

        @self.presets.on_click
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None and self.presets.value in self.directions:
                framer.look_from(event.client, self.directions[self.presets.value])

        @self.frame.on_click
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                framer.refit(event.client)
