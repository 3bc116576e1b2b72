"""Camera views of the leg: presets and "frame the leg", as plain geometry (scene units).

Pure numpy: the View folder turns a `View` into a client's camera. The body frame has x
forward, y left (the input axis) and z up; the leg hangs forward and down from the hip.

Example:
    >>> v = preset_view("front", centre=np.zeros(3), radius=10.0, fov=math.radians(50))
    >>> [round(c, 3) for c in v.direction]
    [1.0, 0.0, 0.0]
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

__all__ = [
    "PANEL_PX",
    "PHONE_CSS_PX",
    "PINNED_PX",
    "PRESETS",
    "SHEET",
    "SHEET_BAR",
    "Preset",
    "View",
    "bounding_sphere",
    "cover",
    "covered",
    "fit_view",
    "preset_view",
]

PANEL_PX = 385.0
"""Width of viser's control panel (`control_width="large"`), which floats over the canvas's
right edge (measured in chromium at 1280×800)."""
PINNED_PX = 60.0
"""The band along the canvas's top that E-STOP is pinned in (10 px down, 44 px tall; on a phone
Fold panel beside it, `app.viewer.panels.safety` and `sheet`): framing keeps the leg below it."""
PHONE_CSS_PX = 390.0
"""The CSS width a canvas taller than wide is taken to be (a phone's; 360–430 for nearly all):
the page reports its canvas in device pixels, and a phone's pixel ratio (2–3) is not reported."""
SHEET = 0.6
"""How much of a phone's height viser's bottom sheet takes when open (its `maxHeight: 60%`;
below viser's `xs` breakpoint, 576 CSS px, the panel is that sheet)."""
SHEET_BAR = 0.08
"""How much of a phone's height the sheet takes folded to its title bar (`app.viewer.panels.sheet`):
viser's 3.5em bar is 56 CSS px, 6.6 % of an 844 px tall phone, a little more on smaller ones."""

Preset = Literal["three-quarter", "front", "side", "top"]

PRESETS: dict[Preset, tuple[float, float, float]] = {
    # From the front left and above: abduction (y), the leg plane (xz) and the hip's
    # five-bars in front of the housing, all at once.
    "three-quarter": (0.6, -1.0, 0.9),
    "front": (1.0, 0.0, 0.0),  # along −x: abduction in the picture plane
    "side": (0.0, -1.0, 0.0),  # along +y: the leg plane at neutral
    # Down −z, a degree off the pole so that "up" (+z) still fixes the picture: forward is up.
    "top": (-0.02, 0.0, 1.0),
}
"""Preset → direction from the look-at point to the camera (z is always up)."""


@dataclasses.dataclass(frozen=True)
class View:
    """A camera: where it is and what it looks at (scene units, z up)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]

    @property
    def direction(self) -> tuple[float, float, float]:
        """Unit vector from the look-at point to the camera."""
        d = np.subtract(self.position, self.look_at)
        return _vec3(d / np.linalg.norm(d))


def bounding_sphere(points: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], float]:
    """Centre (3,) and radius of a sphere around points (N, 3): the box centre, its farthest point.

    Example:
        >>> c, r = bounding_sphere([[0, 0, 0], [2, 0, 0]])
        >>> c.tolist(), r
        ([1.0, 0.0, 0.0], 1.0)
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    return centre, float(np.max(np.linalg.norm(p - centre, axis=1)))


def covered(width_px: float, *, panel_px: float = PANEL_PX) -> float:
    """The fraction of a canvas `width_px` wide that the panel covers (0 when it does not fit:
    viser then docks the panel below the canvas).

    Example:
        >>> round(covered(1280), 3), covered(500)
        (0.301, 0.0)
    """
    return panel_px / width_px if width_px > 2.0 * panel_px else 0.0


def cover(
    width_px: float,
    height_px: float,
    *,
    panel_px: float = PANEL_PX,
    folded: bool = False,
    pinned_px: float = PINNED_PX,
) -> tuple[float, float, float]:
    """What the panel and the pinned E-STOP hide of a canvas: (fraction of its width at the
    right, of its height at the bottom, of its height at the top).

    E-STOP's band is `pinned_px` CSS px: of a phone's canvas taken as `PHONE_CSS_PX` wide,
    of any other as the pixels reported.

    A canvas taller than wide is a phone's: there viser's panel is a sheet over the bottom
    (`SHEET` of the height, open as the page loads; `SHEET_BAR` when `folded` to its title bar).
    Otherwise the panel floats at the right.
    The page reports its canvas in device pixels, so a phone's CSS width is not known here;
    its shape is.

    Example:
        >>> [round(c, 3) for c in cover(1280, 800)], [round(c, 3) for c in cover(390, 844)]
        ([0.301, 0.0, 0.075], [0.0, 0.6, 0.071])
        >>> cover(390, 844, folded=True)[1]
        0.08
    """
    if height_px <= 0.0:
        return covered(width_px, panel_px=panel_px), 0.0, 0.0
    if height_px > width_px > 0.0:
        return 0.0, SHEET_BAR if folded else SHEET, pinned_px * width_px / (PHONE_CSS_PX * height_px)
    return covered(width_px, panel_px=panel_px), 0.0, pinned_px / height_px


def fit_view(
    direction: npt.ArrayLike,
    *,
    centre: npt.ArrayLike,
    radius: float,
    fov: float,
    aspect: float = 1.0,
    fill: float = 0.8,
    covered: float = 0.0,
    covered_below: float = 0.0,
    covered_above: float = 0.0,
) -> View:
    """The camera on `direction` from `centre` at which the sphere fills `fill` of the view.

    `fov` is the vertical field of view (rad); with `aspect` < 1 (tall) the horizontal one is
    the tighter. `covered` is the fraction of the canvas's width a panel hides at its right:
    the sphere is then fitted into the part left of it, and centred there (the camera looks
    past the sphere's centre, to the right). `covered_below` is the fraction of its height a
    sheet hides at the bottom (a phone's): the sphere sits in the part above; `covered_above`
    the fraction a band at the top hides (E-STOP's): the sphere sits below it. Example:
        >>> v = fit_view((0, -1, 0), centre=(0, 0, 0), radius=1.0, fov=math.radians(60), fill=1.0)
        >>> round(-v.position[1], 6)
        2.0
        >>> w = fit_view((0, -1, 0), centre=(0, 0, 0), radius=1.0, fov=math.radians(60), aspect=1.6,
        ...              fill=1.0, covered=0.3)
        >>> w.look_at[0] > 0  # looks to the right of the sphere: the sphere sits left of the panel
        True
    """
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    tan_v = math.tan(0.5 * fov)
    tan_h = tan_v * aspect
    # Half the visible width, as the tangent of its half-angle; the tighter of the two fits.
    tan_visible = min(tan_v * (1.0 - covered_below - covered_above), tan_h * (1.0 - covered))
    distance = radius / (fill * math.sin(math.atan(tan_visible)))
    c = np.asarray(centre, dtype=float)
    right = np.cross(-d, (0.0, 0.0, 1.0))
    norm = float(np.linalg.norm(right))
    # The visible part's centre sits `covered` of the half-width left of the canvas's centre,
    # and `covered_below - covered_above` of the half-height above it.
    shift = np.zeros(3)
    if norm > 1e-9:
        right = right / norm
        up = np.cross(right, -d)
        shift = right * covered * distance * tan_h - up * (covered_below - covered_above) * distance * tan_v
    look = c + shift
    return View(position=_vec3(look + distance * d), look_at=_vec3(look))


def preset_view(
    preset: Preset,
    *,
    centre: npt.ArrayLike,
    radius: float,
    fov: float,
    aspect: float = 1.0,
    covered: float = 0.0,
    covered_below: float = 0.0,
    covered_above: float = 0.0,
) -> View:
    """A preset's camera, framing the sphere (centre, radius) left of a panel covering `covered`
    (above a sheet covering `covered_below`, below a band covering `covered_above`)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown view {preset!r}; choose from {', '.join(PRESETS)}")
    return fit_view(
        PRESETS[preset],
        centre=centre,
        radius=radius,
        fov=fov,
        aspect=aspect,
        covered=covered,
        covered_below=covered_below,
        covered_above=covered_above,
    )


def _vec3(v: npt.ArrayLike) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))
