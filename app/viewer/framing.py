"""A tab's camera, framed by the app, kept framed as its canvas changes shape until the user
moves it.

The page reports its camera again whenever its canvas is resized (a window dragged narrower, a
phone turned, the page's first layout settling after its first report). A view framed for the
old canvas then leaves the leg under the panel, or small in a corner. So while a tab's camera
is still where the app last put it, a new canvas size frames it again by the same rule (a
preset, a fit from the same direction, the robot's opening view); an orbit, pan or zoom of the
user's own ends that until the app frames the tab again (a preset, Frame the leg, a fold).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import viser

from app.viewer.camera import View, cover, fit_view

__all__ = ["Framer", "Framing", "Refit", "Sphere", "initial_view", "lens", "set_camera"]

Refit = Callable[[viser.CameraHandle], View]
"""The rule a tab was framed by: its camera's view for the canvas the camera reports now."""

_AT = 1e-3
"""A camera within this fraction of its distance to the target of the app's view is at it."""


def set_camera(camera: viser.CameraHandle, view: View) -> None:
    """Move a client's camera to `view` (position first: setting it drags look_at along)."""
    camera.position = view.position
    camera.look_at = view.look_at


def lens(camera: viser.CameraHandle, *, folded: bool = False) -> dict[str, float]:
    """A client's lens and what its panel and the pinned E-STOP hide of the canvas (`fit_view`'s
    keywords; `folded`: a phone's sheet folded to a bar)."""
    width, height = float(camera.image_width), float(camera.image_height)
    aspect = width / height if height else 1.0
    right, below, above = cover(width, height, folded=folded)
    return {
        "fov": float(camera.fov),
        "aspect": aspect,
        "covered": right,
        "covered_below": below,
        "covered_above": above,
    }


def initial_view(server: viser.ViserServer) -> View:
    """The server's initial camera (what a new page starts from) as a `View`."""
    camera = server.initial_camera
    position = tuple(float(c) for c in camera.position)
    look_at = tuple(float(c) for c in camera.look_at)
    return View(position=position, look_at=look_at)  # type: ignore[arg-type]


def _size(camera: viser.CameraHandle) -> tuple[int, int]:
    return int(camera.image_width), int(camera.image_height)


def _same_shape(a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Two canvas sizes of one shape (within 1 %): the same layout at another pixel ratio."""
    return b[1] > 0 and abs((a[0] / a[1]) / (b[0] / b[1]) - 1.0) < 0.01


def _at(camera: viser.CameraHandle, view: View) -> bool:
    reach = float(np.linalg.norm(np.subtract(view.position, view.look_at)))
    tol = _AT * max(reach, 1e-9)
    return bool(
        np.linalg.norm(np.subtract(camera.position, view.position)) <= tol
        and np.linalg.norm(np.subtract(camera.look_at, view.look_at)) <= tol
    )


class Framing:
    """One tab's camera as the app frames it.

    Args:
        camera: the tab's camera (`client.camera`).
        home: the server's initial camera. The page puts its camera back there by itself (viser
            does when the scene's up direction reaches it, which under load can come after the
            app's framing, and on its own reset-view control); the camera is then framed again,
            since no user's orbit ends exactly there.
    """

    def __init__(self, camera: viser.CameraHandle, *, home: View | None = None) -> None:
        self._camera = camera
        self._home = home
        self._lock = threading.Lock()
        self._refit: Refit | None = None
        self._view: View | None = None
        self._size = (0, 0)
        self._arrived = False
        self.refits = 0
        """How many times the camera was framed again by itself: a new canvas shape, or the
        page's own return to the initial camera (for the tests)."""
        camera.on_update(self._reported)

    @property
    def kept(self) -> bool:
        """The camera is still the app's: a new canvas size frames it again."""
        with self._lock:
            return self._refit is not None

    @property
    def view(self) -> View | None:
        """Where the app last put the camera (None before it framed the tab)."""
        with self._lock:
            return self._view

    def frame(self, refit: Refit) -> View:
        """Move the camera to `refit`'s view for its canvas now, and keep it so as the canvas changes."""
        with self._lock:
            self._refit = refit
            return self._move()

    def _move(self) -> View:
        assert self._refit is not None
        view = self._refit(self._camera)
        self._view, self._size = view, _size(self._camera)
        self._arrived = False
        set_camera(self._camera, view)
        return view

    def _reported(self, camera: viser.CameraHandle) -> None:
        # On viser's thread pool, for every camera report of the tab (the app's own moves echoed).
        with self._lock:
            if self._refit is None or self._view is None:
                return
            if not _at(camera, self._view):
                if self._home is not None and _at(camera, self._home):
                    self.refits += 1
                    self._move()
                    return
                # Before the page has reported arriving, a report elsewhere is one it sent
                # before the move reached it (a busy page can take seconds), or its animation
                # there; after, it is the user's. (Refits need the camera at the view anyway.)
                if self._arrived:
                    self._refit = None  # the user's camera now
                return
            self._arrived = True
            size = _size(camera)
            if size == self._size or size[0] <= 0 or size[1] <= 0:
                return
            if _same_shape(size, self._size):
                # The page changed its resolution, not its layout (viser lowers a slow page's
                # pixel ratio by itself): the view still fits what the panel leaves free.
                self._size = size
                return
            self.refits += 1
            self._move()


Sphere = Callable[[], tuple[np.ndarray, float]]
"""A subject to frame: the centre (3,) and radius of a sphere round it now, in scene units."""


class Framer:
    """Every tab's framing of one subject (the leg, the robot): the opening view, the View
    folder's buttons and a phone sheet's fold all frame a tab through it, each kept as the tab's
    canvas changes shape.

    Args:
        subject: the sphere round what is framed, read again at every refit (the leg's pose and
            the walking robot move).
        home: the server's initial camera (`Framing`'s `home`).
    """

    def __init__(self, subject: Sphere, *, home: View | None = None) -> None:
        self._subject = subject
        self.home = home
        self._lock = threading.Lock()
        self._framings: dict[int, Framing] = {}
        self._folded: set[int] = set()

    def framing(self, client: viser.ClientHandle) -> Framing:
        """The tab's framing (made on first use)."""
        with self._lock:
            framing = self._framings.get(client.client_id)
            if framing is None:
                framing = self._framings[client.client_id] = Framing(client.camera, home=self.home)
            return framing

    def folded(self, client_id: int) -> bool:
        """The tab's phone sheet is folded to a bar (the subject framed in the space freed)."""
        with self._lock:
            return client_id in self._folded

    def view(
        self,
        direction: npt.ArrayLike,
        camera: viser.CameraHandle,
        *,
        folded: bool = False,
        subject: Sphere | None = None,
    ) -> View:
        """The subject (or `subject`) seen from `direction`, fitted to this camera's canvas."""
        centre, radius = (subject or self._subject)()
        return fit_view(direction, centre=centre, radius=radius, **lens(camera, folded=folded))

    def look_from(
        self, client: viser.ClientHandle, direction: npt.ArrayLike, *, subject: Sphere | None = None
    ) -> None:
        """Frame the tab on the subject (or `subject`) from `direction`, and keep it so."""
        tab = client.client_id
        d = np.asarray(direction, dtype=float).copy()
        self.framing(client).frame(
            lambda camera: self.view(d, camera, folded=self.folded(tab), subject=subject)
        )

    def refit(self, client: viser.ClientHandle, *, subject: Sphere | None = None) -> None:
        """Frame the tab on the subject from the direction it looks now."""
        camera = client.camera
        self.look_from(client, camera.position - camera.look_at, subject=subject)

    def fold(self, client: viser.ClientHandle, folded: bool) -> None:
        """The tab's phone sheet folded to a bar or open again: framed, from where the tab looks,
        in the canvas the sheet now leaves free."""
        with self._lock:
            (self._folded.add if folded else self._folded.discard)(client.client_id)
        self.refit(client)

    def close(self, client_id: int) -> None:
        """The tab has gone."""
        with self._lock:
            self._framings.pop(client_id, None)
            self._folded.discard(client_id)
