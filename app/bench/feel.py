"""Responsiveness as a user feels it: input → label and input → scene change in a real page.

At 1280×800 in headless chromium (software WebGL, as on this machine), for antleg and for a
baseline in the same run: viser with `ViserUrdf` of the same URDF, one slider and one gizmo
(the slider poses ch1, the gizmo solves the foot with the same closed-form IK), each writing
one text. Measured in the page, on its own clock:

1. **slider**: a key (End / Home, alternately) on the ch1 slider's thumb → the first animation
   frame whose label text has changed, and the first in which the leg has moved (any frame of
   its moving links turned);
2. **gizmo**: one gizmo update, sent as the gizmo sends it (the page's own websocket) → the first
   frame whose foot text has changed, and the first in which the leg has moved;
3. **drag**: the gizmo's updates at 60 Hz for a few seconds → how many frames a second show the
   leg moved.

The page's render loop is the limit here, so the figures are medians over repeated probes.
The two apps take turns, each turn in a fresh page, both at the same fixed pixel ratio: the
machine's drift, one page's luck and viser's adaptive resolution then treat the two alike.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import viser
from viser.extras import ViserUrdf

from app.bench import Figure
from app.bench.viewer import with_chromium
from app.kinematics import Leg
from app.model import resolve_urdf
from app.viewer.scene import MM
from app.viewer.serve import start


@dataclasses.dataclass(frozen=True)
class Lens:
    """A page's opening camera (scene units, rad)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float
    near: float
    far: float


__all__ = ["BaselineApp", "probe_script", "run"]

VIEWPORT = {"width": 1280, "height": 800}
RATE_HZ = 60.0

# Runs in the page: a render-loop watcher that stamps the first frame after an input in which
# a text node has changed and the leg has moved, and counts the frames in which the leg moved.
_PROBE = """(() => {
  const P = (window.__feel = {t0: null, label: null, scene: null, moves: 0, counting: false});
  let text = null, pose = null;
  // The leg's pose: every joint frame of the URDF's moving links (the same names in both apps).
  const LINK = new RegExp("/(@LINKS@)$");
  let frames = [], seen = -1;
  const legPose = () => {
    const m = window.__viserMutable;
    if (!m) return null;
    const names = Object.keys(m.nodeRefFromName);
    if (names.length !== seen) { seen = names.length; frames = names.filter(n => LINK.test(n)); }
    if (frames.length === 0) return null;
    const turn = n => { const o = m.nodeRefFromName[n]; return o ? o.quaternion.toArray().join() : ""; };
    return frames.map(turn).join(";");
  };
  const read = () => {
    const el = document.querySelector(P.selector || "body");
    if (!el) return null;
    const s = el.tagName === "INPUT" ? el.value : el.textContent;
    if (!P.pattern) return s;
    const m = s.match(P.pattern);
    return m ? m[1] : null;
  };
  P.arm = (selector, pattern) => {
    P.selector = selector; P.pattern = pattern ? new RegExp(pattern) : null;
    text = read(); pose = legPose();
    P.label = null; P.scene = null; P.t0 = performance.now();
  };
  document.addEventListener("keydown", () => { if (P.t0 === -1) P.t0 = performance.now(); }, true);
  const frame = () => {
    requestAnimationFrame(frame);
    const now = performance.now();
    const q = legPose();
    if (P.counting && q !== null && q !== P.lastQ) { P.moves += 1; }
    P.lastQ = q;
    if (P.t0 === null || P.t0 < 0) return;
    if (P.label === null && read() !== text) P.label = now - P.t0;
    if (P.scene === null && q !== pose) P.scene = now - P.t0;
  };
  requestAnimationFrame(frame);
})();"""

MOVING_LINKS = (
    "shaft_1",
    "shaft_2",
    "shaft_3",
    "shaft_4",
    "distal_1",
    "distal_2",
    "distal_3",
    "distal_4",
    "femur",
    "crank",
    "tibia",
    "coupler",
)
"""The links whose frames a pose turns: the probe counts the leg as moved when any of them turned.
(One link is not enough: a foot moved along x at a θ3 of zero turns the shafts and the knee,
not the femur's roll, so a probe of the femur alone saw nothing in the baseline's page.)"""


def probe_script(links: tuple[str, ...] = MOVING_LINKS) -> str:
    """The page script that watches a text and the frames of `links` (the leg's pose)."""
    return _PROBE.replace("@LINKS@", "|".join(links))


class BaselineApp:
    """viser + ViserUrdf of the same URDF: one slider (ch1) and one gizmo (the foot), one text each."""

    def __init__(self, leg: Leg, *, camera: Lens) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        # The same opening view as antleg's, so both pages draw the leg at the same size.
        self.server.scene.set_up_direction("+z")
        initial = self.server.initial_camera
        initial.fov, initial.near, initial.far = camera.fov, camera.near, camera.far
        initial.look_at, initial.position = camera.look_at, camera.position
        self.leg = leg
        files = resolve_urdf(leg.spec)
        self.urdf = ViserUrdf(self.server, Path(files.urdf), scale=MM, root_node_name="/leg")
        self._names = self.urdf.get_actuated_joint_names()
        self._lock = threading.Lock()
        self._q = np.zeros(4)
        self.urdf.update_cfg(self._vector(self._q))
        foot = leg.fk(self._q).foot * MM
        self.slider = self.server.gui.add_slider("ch1 (°)", min=-34.0, max=34.0, step=0.1, initial_value=0.0)
        self.text = self.server.gui.add_markdown("ch1 0.0°")
        self.foot_text = self.server.gui.add_markdown(f"foot x {foot[0]:.3f}")
        self.gizmo = self.server.scene.add_transform_controls(
            "/foot_gizmo", scale=0.3 * (leg.femur + leg.tibia) * MM, disable_rotations=True, position=foot
        )

        @self.slider.on_update
        def _(_: viser.GuiEvent) -> None:
            with self._lock:
                self._q[0] = math.radians(float(self.slider.value))
                self.urdf.update_cfg(self._vector(self._q))
                self.text.content = f"ch1 {float(self.slider.value):.1f}°"

        @self.gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            target = np.asarray(event.target.position, dtype=float) / MM
            with self._lock:
                sol = self.leg.ik_one(target, 0.0)
                if not sol.reachable:
                    return
                self._q = np.asarray(sol.inputs, dtype=float)
                self.urdf.update_cfg(self._vector(self._q))
                self.foot_text.content = f"foot x {target[0] * MM:.3f}"

    def _vector(self, q: np.ndarray) -> np.ndarray:
        values = self.leg.joint_positions(q)
        return np.array([values.get(n, 0.0) for n in self._names])

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()


PROBE_TIMEOUT_S = 5.0
"""How long a probe waits for the page to show the input (a page here draws a frame in 0.1–0.5 s)."""

ROUNDS = 4
"""The two apps take turns this many times (ABBA…), each turn in a page of its own: a machine
whose speed drifts during the run slows both alike, and no one page's luck decides. Two
identical pages of one app, measured in turns, differed by up to 1.8× in their medians."""

FIXED_DPR = 1.0
"""Both pages draw at the window's full resolution. viser lowers a page's pixel ratio by up to
a quarter after 2.5 s of slow frames and raises it again later, so without this the two pages
would be compared at whatever resolution their own history had left them."""


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """Slider and gizmo latency and the shown drag rate, antleg against the stock baseline."""
    # A page shows an input within a few of its slow frames, so one probe is a coarse sample:
    # the full run takes 32 of each kind and 12 s of drag from each app, in four turns.
    probes = 8 if quick else 32
    seconds = 4.0 if quick else 12.0

    def drive(browser) -> list[Figure]:
        with _antleg(leg) as (url, foot_mm, lens):
            base = BaselineApp(leg, camera=lens)
            try:
                urls = {False: url, True: f"http://127.0.0.1:{base.server.get_port()}"}
                tallies = {False: _Tally(), True: _Tally()}
                for k in range(ROUNDS):
                    for baseline in (False, True) if k % 2 == 0 else (True, False):
                        page = _Page(browser, urls[baseline], foot_mm, baseline=baseline)
                        try:
                            tally = tallies[baseline]
                            tally.add(page, probes=-(-probes // ROUNDS), seconds=seconds / ROUNDS)
                            if k == ROUNDS - 1:
                                tally.fps = _fps(page.page)
                        finally:
                            page.close()
                return _figures(tallies[False].figures(), tallies[True].figures())
            finally:
                base.close()

    return with_chromium(drive)


@contextlib.contextmanager
def _antleg(leg: Leg) -> Iterator[tuple[str, np.ndarray, Lens]]:
    app = start(leg, host="127.0.0.1", port=0, compute_workspace=False)
    c = app.server.initial_camera
    lens = Lens(tuple(c.position), tuple(c.look_at), float(c.fov), float(c.near), float(c.far))
    try:
        yield app.server.url(), np.asarray(app.controller.pose.foot) * MM, lens
    finally:
        app.close()


class _Tally:
    """One app's samples over its turns."""

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = {
            k: [] for k in ("slider_label_ms", "slider_scene_ms", "gizmo_label_ms", "gizmo_scene_ms")
        }
        self.moves, self.seconds, self.fps = 0.0, 0.0, math.nan

    def add(self, page: _Page, *, probes: int, seconds: float) -> None:
        """A turn: slider keys, gizmo updates, and a stretch of 60 Hz drag."""
        # Keys alternate End / Home across turns (the slider is the server's), so every press moves it.
        got = _slider(page.page, page.slider_text, probes, start=len(self.samples["slider_label_ms"]))
        got |= _gizmo(page.page, page.foot_mm, page.foot_text, probes)
        for key, value in got.items():
            self.samples[key] += value
        self.moves += _drag(page.page, page.foot_mm, seconds) * seconds
        self.seconds += seconds

    def figures(self) -> dict[str, float]:
        """Medians of every probe, the moves shown per second of drag, and the idle frame rate.

        A probe the page never showed counts as its timeout: dropping it would let a page
        that misses changes look faster. How many were missed is a figure of its own.
        """
        out: dict[str, float] = {}
        missed = 0
        for key, values in self.samples.items():
            ms = np.asarray(values, dtype=float)
            missed += int(np.isnan(ms).sum())
            counted = np.where(np.isnan(ms), PROBE_TIMEOUT_S * 1e3, ms)
            out[key] = float(np.median(counted)) if ms.size else math.nan
        out["missed"] = float(missed)
        out["drag_shown_per_s"] = self.moves / self.seconds if self.seconds else math.nan
        out["fps"] = self.fps
        return out


class _Page:
    """One app's page for one turn; the other app's page is closed meanwhile."""

    def __init__(self, browser, url: str, foot_mm: np.ndarray, *, baseline: bool) -> None:
        self.context = browser.new_context(viewport=VIEWPORT)
        self.context.add_init_script(probe_script())
        self.page = page = self.context.new_page()
        self.foot_mm = foot_mm
        page.goto(url + ("&" if "?" in url else "?") + f"fixedDpr={FIXED_DPR}")
        page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=120_000)
        page.wait_for_function(
            "() => window.__viserMutable && Object.keys(window.__viserMutable.nodeRefFromName)"
            ".some(n => n.endsWith('/femur'))",
            timeout=120_000,
        )
        time.sleep(2.0)
        _close_notifications(page)
        # Where each app writes what the input changed: antleg's slider label and x (mm) field;
        # the baseline's two texts.
        if baseline:
            self.slider_text, self.foot_text = ("body", r"ch1 (-?[\d.]+)°"), ("body", r"foot x (-?[\d.]+)")
        else:
            uuid = page.locator("label", has_text="ch1 (°)").first.get_attribute("for")
            field = page.locator("label", has_text="x (mm)").first.get_attribute("for")
            self.slider_text, self.foot_text = (f'label[for="{uuid}"]', ""), (f'[id="{field}"]', "")

    def close(self) -> None:
        """Close the page."""
        self.context.close()


def _wait_probe(page, timeout_s: float = PROBE_TIMEOUT_S) -> tuple[float, float]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = page.evaluate("() => [window.__feel.label, window.__feel.scene]")
        if got[0] is not None and got[1] is not None:
            return float(got[0]), float(got[1])
        time.sleep(0.02)
    got = page.evaluate("() => [window.__feel.label, window.__feel.scene]")
    return (math.nan if got[0] is None else float(got[0])), (math.nan if got[1] is None else float(got[1]))


def _close_notifications(page) -> None:
    for _ in range(10):
        notes = page.locator(".mantine-Notification-root button")
        if notes.count() == 0:
            return
        with contextlib.suppress(Exception):
            notes.first.click(timeout=1000)


def _slider(page, text: tuple[str, str], probes: int, *, start: int = 0) -> dict[str, list[float]]:
    uuid = page.locator("label", has_text="ch1 (°)").first.get_attribute("for")
    thumb = page.locator(f'[id="{uuid}"] [role="slider"]')
    thumb.focus()
    labels, scenes = [], []
    for k in range(start, start + probes):
        # t0 = -1: the probe takes its start from the key's own event.
        page.evaluate("([s, p]) => { window.__feel.arm(s, p); window.__feel.t0 = -1; }", list(text))
        thumb.press("End" if k % 2 == 0 else "Home")
        a, b = _wait_probe(page)
        labels.append(a)
        scenes.append(b)
        time.sleep(0.3)
    return {"slider_label_ms": labels, "slider_scene_ms": scenes}


_SEND = """([name, position]) => {
  const send = window.__viserMutable.sendMessage;
  send({type: "TransformControlsUpdateMessage", name, wxyz: [1, 0, 0, 0], position, owner: ""});
}"""


def _gizmo(page, foot_mm: np.ndarray, text: tuple[str, str], probes: int) -> dict[str, list[float]]:
    page.evaluate(
        "() => window.__viserMutable.sendMessage({type: 'TransformControlsDragStartMessage', "
        "name: '/foot_gizmo', owner: ''})"
    )
    labels, scenes = [], []
    for k in range(probes):
        offset = (2.0 + 0.1 * k) * (1 if k % 2 == 0 else -1)
        target = [float(foot_mm[0] + offset), float(foot_mm[1]), float(foot_mm[2])]
        page.evaluate("([s, p]) => window.__feel.arm(s, p)", list(text))
        page.evaluate(_SEND, ["/foot_gizmo", target])
        a, b = _wait_probe(page)
        labels.append(a)
        scenes.append(b)
        time.sleep(0.3)
    page.evaluate(
        "() => window.__viserMutable.sendMessage({type: 'TransformControlsDragEndMessage', "
        "name: '/foot_gizmo', owner: ''})"
    )
    return {"gizmo_label_ms": labels, "gizmo_scene_ms": scenes}


def _drag(page, foot_mm: np.ndarray, seconds: float) -> float:
    """Scene changes shown per second while the page sends gizmo updates at 60 Hz."""
    return float(
        page.evaluate(
            """async ([foot, seconds, rate]) => {
              const P = window.__feel, send = window.__viserMutable.sendMessage, name = "/foot_gizmo";
              send({type: "TransformControlsDragStartMessage", name, owner: ""});
              P.moves = 0; P.counting = true;
              const t0 = performance.now();
              let k = 0;
              await new Promise(done => {
                const tick = () => {
                  const t = (performance.now() - t0) / 1000;
                  if (t >= seconds) return done();
                  while (k / rate <= t) {
                    const a = Math.PI * (k / rate);
                    const position = [foot[0] + 3 * Math.cos(a) - 3, foot[1] + 3 * Math.sin(a), foot[2]];
                    const wxyz = [1, 0, 0, 0];
                    send({type: "TransformControlsUpdateMessage", name, wxyz, position, owner: ""});
                    k += 1;
                  }
                  setTimeout(tick, 1000 / rate / 2);
                };
                tick();
              });
              await new Promise(r => setTimeout(r, 300));
              P.counting = false;
              send({type: "TransformControlsDragEndMessage", name, owner: ""});
              return P.moves / seconds;
            }""",
            [list(map(float, foot_mm)), seconds, RATE_HZ],
        )
    )


def _fps(page) -> float:
    return float(
        page.evaluate(
            """() => new Promise(done => { let n = 0; const t0 = performance.now();
              const f = () => { n += 1; if (performance.now() - t0 < 2000) requestAnimationFrame(f);
                                else done(n / ((performance.now() - t0) / 1000)); };
              requestAnimationFrame(f); })"""
        )
    )


def _figures(ours: dict[str, float], theirs: dict[str, float]) -> list[Figure]:
    out: list[Figure] = []
    for key, what in (
        ("slider_label_ms", "slider key → its label changes"),
        ("slider_scene_ms", "slider key → the leg turns"),
        ("gizmo_label_ms", "gizmo update → the foot text changes"),
        ("gizmo_scene_ms", "gizmo update → the leg moves"),
    ):
        ratio = ours[key] / theirs[key] if theirs[key] > 0 else math.nan
        out.append(Figure(f"feel_{key}", f"{what}, median, 1280×800", ours[key], "ms"))
        out.append(Figure(f"feel_{key}_baseline", f"baseline (viser + ViserUrdf): {what}", theirs[key], "ms"))
        out.append(
            Figure(f"feel_{key}_ratio", f"antleg / baseline, {what}", ratio, "x", "<= 1.3", ratio <= 1.3)
        )
    share = ours["drag_shown_per_s"] / theirs["drag_shown_per_s"] if theirs["drag_shown_per_s"] else math.nan
    missed = ours["missed"] + theirs["missed"]
    out += [
        Figure(
            "feel_drag_shown_per_s",
            "60 Hz gizmo drag: leg moves shown per s",
            ours["drag_shown_per_s"],
            "1/s",
        ),
        Figure(
            "feel_drag_shown_per_s_baseline",
            "baseline: leg moves shown per s",
            theirs["drag_shown_per_s"],
            "1/s",
        ),
        Figure(
            "feel_drag_shown_share",
            "antleg / baseline, moves shown per s",
            share,
            "x",
            ">= 0.7",
            share >= 0.7,
        ),
        Figure(
            "feel_missed",
            f"probes the pages never showed within {PROBE_TIMEOUT_S:.0f} s (antleg + baseline)",
            missed,
            "",
            "== 0",
            missed == 0,
        ),
        Figure("feel_fps", "page frames per s, idle (antleg)", ours["fps"], "1/s"),
        Figure("feel_fps_baseline", "page frames per s, idle (baseline)", theirs["fps"], "1/s"),
    ]
    return out
