"""The gate in front of viser (app/viewer/gate.py), tried by a raw websocket client on both apps.

A page that holds the token sends what viser's own client never would: every property of
every widget, values no widget can produce, messages of other kinds with NaN, infinite and huge
numbers, unknown types, and E-STOP's callback swap. Nothing of it may change a handle or reach
a callback, a second page's E-STOP click must still stop the armed board(s), every value a
widget can produce must be taken without a traceback, and the server's log (stderr, captured
at the file descriptor) must stay free of tracebacks throughout.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import random
import time
import typing
from collections.abc import Callable, Iterator
from typing import Any

import msgspec
import numpy as np
import pytest
import viser
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pageclient import CAMERA, INF, NAN, Page, click, page, update, wait_for
from viser import _messages as vm
from viser.infra._messages import get_type_hints_cached

from app.boards.simboard import SimBoard
from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot
from app.kinematics import Leg
from app.viewer import gate as gate_module
from app.viewer.gate import TEXT_MAX_CHARS, UNBOUNDED_LIMIT, MessageGate
from app.viewer.hexapod import start as start_hexapod
from app.viewer.serve import start

TRACEBACK = "Traceback (most recent call last)"
HEAVY = {"Compute"}  # a full workspace computation: not what these tests are about
SLOW = {"Download recording (.viser)", "Download CSV of the last motion", "Physics", "boards", "link"}
"""Seconds each (a recording, MuJoCo, a connect that waits for a board to answer): taken by the
test of valid values, not fuzzed."""


@dataclasses.dataclass
class Rig:
    """One app on a real server with simulated boards on real ptys."""

    name: str
    app: Any
    boards: list[SimBoard]
    connect: Callable[[], None]
    arm: Callable[[], None]

    @property
    def server(self) -> Any:
        return self.app.server

    @property
    def gate(self) -> MessageGate:
        return self.app.server.message_gate

    def handles(self, client: viser.ClientHandle | None = None) -> dict[str, Any]:
        out = dict(self.server.gui._gui_input_handle_from_uuid)
        if client is not None:
            out.update(client.gui._gui_input_handle_from_uuid)
        return out

    @property
    def bar(self) -> Any:
        """E-STOP and Disarm (`SafetyBar`)."""
        return self.app.hardware.safety

    def estop_uuids(self) -> list[str]:
        return [self.bar.estop._impl.uuid, self.bar.disarm._impl.uuid]

    def settle(self, *pages: Page) -> None:
        """Until every message `pages` sent has been handled and its callbacks have run."""
        for p in pages:
            p.barrier()
        time.sleep(0.3)
        pool = self.server._thread_executor
        wait_for(lambda: pool._work_queue.qsize() == 0, "the callbacks to run", timeout=120)
        time.sleep(0.5)
        gc.collect()  # a failed task left in a reference cycle logs its traceback only when collected


def _leg_rig() -> Iterator[Rig]:
    board = SimBoard("native")
    path = board.start()
    app = start(Leg(), host="127.0.0.1", port=0, compute_workspace=False)
    bridge = app.hardware.bridge

    def connect() -> None:
        if not bridge.status().connected:
            bridge.connect(path, protocol="native")

    def arm() -> None:
        connect()
        bridge.arm()
        bridge.command(app.controller.pose.inputs)
        board.wait_for(lambda s: s.state == "ACTIVE", timeout=15)

    try:
        yield Rig("leg", app, [board], connect, arm)
    finally:
        app.close()
        board.stop()


def _hexapod_rig(tmp: Any) -> Iterator[Rig]:
    boards = [SimBoard("native", link=tmp / f"tty{k}") for k in range(6)]
    for b in boards:
        b.start()
    app = start_hexapod(Robot(load_robot(None)), port=0)
    group = app.hardware.group

    def connect() -> None:
        if not all(s.connected for s in group.status().boards):
            group.connect([b.path for b in boards])
        wait_for(lambda: all(s.rtt_ms is not None for s in group.status().boards), "every board's reply")

    def arm() -> None:
        connect()
        group.arm(app.controller.frame.tick.solution.inputs)
        for b in boards:
            b.wait_for(lambda s: s.state == "ACTIVE", timeout=15)

    try:
        yield Rig("hexapod", app, boards, connect, arm)
    finally:
        app.close()
        for b in boards:
            b.stop()


@pytest.fixture(scope="module")
def leg_rig() -> Iterator[Rig]:
    yield from _leg_rig()


@pytest.fixture(scope="module")
def hexapod_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    yield from _hexapod_rig(tmp_path_factory.mktemp("hexapod-boards"))


@pytest.fixture(params=["leg", "hexapod"])
def rig(request: pytest.FixtureRequest) -> Rig:
    return request.getfixturevalue(f"{request.param}_rig")


def _no_traceback(capfd: pytest.CaptureFixture[str]) -> str:
    err = capfd.readouterr().err
    assert TRACEBACK not in err, err[err.index(TRACEBACK) - 200 :][:3000]
    return err


# ------------------------------------------------------------------ what no page may send
HOSTILE_VALUES: list[Any] = [
    None,
    [],
    {},
    NAN,
    INF,
    -INF,
    1e308,
    -1e308,
    1e9,
    "\x00\x1b[2J",
    "A" * (TEXT_MAX_CHARS + 1),
    [NAN] * 3,
    [1e308] * 3,
    {"value": 1},
]
"""No widget of any kind takes these as its value."""
OTHER_PROPS = ["update_cb", "sync_cb", "removed", "props", "disabled", "visible", "label", "min", "options"]
OTHER_VALUES: list[Any] = [[], None, "x", True, 0, {"a": 1}, [NAN]]


def _hostile_messages(rig: Rig, client: viser.ClientHandle) -> list[dict[str, Any]]:
    """Well-formed messages (viser decodes every one) that the gate must refuse, all of them."""
    out: list[dict[str, Any]] = []
    for uuid in rig.handles(client):
        out += [update(uuid, value=v) for v in HOSTILE_VALUES]
        out += [update(uuid, **{prop: v}) for prop in OTHER_PROPS for v in OTHER_VALUES]
        out.append(update(uuid, value=True, update_cb=[]))
        out.append({"type": "GuiButtonHoldMessage", "uuid": uuid, "frequency": 10.0})
    out.append(update("no-such-widget", value=1.0))
    gizmo = rig.app.scene.gizmo.name
    bad_positions = [[NAN, 0.0, 0.0], [INF, 0.0, 0.0], [1e308, 0.0, 0.0], [2e3, 0.0, 0.0], [0.0, 0.0]]
    for position in bad_positions:
        out.append(
            {
                "type": "TransformControlsUpdateMessage",
                "name": gizmo,
                "wxyz": [1.0, 0, 0, 0],
                "position": position,
            }
        )
    for wxyz in ([0.0, 0, 0, 0], [NAN, 0, 0, 0], [2.0, 0, 0, 0], [1.0, 0, 0]):
        out.append(
            {"type": "TransformControlsUpdateMessage", "name": gizmo, "wxyz": wxyz, "position": [0.0, 0, 0]}
        )
    out.append(
        {
            "type": "TransformControlsUpdateMessage",
            "name": "/nothing",
            "wxyz": [1.0, 0, 0, 0],
            "position": [0.0] * 3,
        }
    )
    out.append({"type": "TransformControlsDragStartMessage", "name": "/nothing"})
    out.append({"type": "TransformControlsDragEndMessage", "name": gizmo, "owner": "someone else"})
    for change in (
        {"position": [NAN, 0.0, 0.0]},
        {"wxyz": [0.0, 0.0, 0.0, 0.0]},
        {"fov": 0.0},
        {"fov": 4.0},
        {"near": 1.0, "far": 0.5},
        {"far": INF},
        {"look_at": [1e308, 0.0, 0.0]},
        {"image_width": -1},
    ):
        out.append({**CAMERA, **change})
    ray = {"ray_origin": [NAN, 0.0, 0.0], "ray_direction": [0.0, 0.0, 1.0]}
    out.append(
        {
            "type": "SceneNodeClickMessage",
            "name": gizmo,
            "instance_index": None,
            **ray,
            "screen_pos": [0.5, 0.5],
            "modifier": None,
        }
    )
    out.append(
        {
            "type": "SceneNodeDragMessage",
            "phase": "start",
            "name": gizmo,
            "instance_index": None,
            "start_position": [NAN, 0, 0],
            "start_screen_pos": [0.0, 0.0],
            "end_position": [0.0, 0, 0],
            "end_screen_pos": [0.0, 0.0],
            "button": "left",
            "modifier": None,
        }
    )
    out.append(
        {
            "type": "ScenePointerMessage",
            "event_type": "click",
            "ray_origin": None,
            "ray_direction": None,
            "screen_pos": [],
            "modifier": None,
        }
    )
    out.append({"type": "CommandTriggerMessage", "uuid": "no-such-command"})
    out.append({"type": "GuiFormSubmitMessage", "uuid": "no-such-form"})
    out.append({"type": "GuiFormDirtyMessage", "uuid": rig.estop_uuids()[0]})
    upload = dict(transfer_uuid="t1", filename="a.csv", mime_type="text/csv")
    estop = rig.estop_uuids()[0]
    out.append(
        {
            "type": "FileTransferStartUpload",
            "source_component_uuid": estop,
            **upload,
            "part_count": 1,
            "size_bytes": 3,
        }
    )
    out.append(
        {
            "type": "FileTransferPart",
            "source_component_uuid": estop,
            "transfer_uuid": "t1",
            "part_index": 0,
            "content": b"abc",
        }
    )
    out.append({"type": "ShareUrlRequest"})
    out.append({"type": "ShareUrlDisconnect"})
    out.append({"type": "RunJavascriptMessage", "source": "alert(1)"})
    out.append({"type": "GuiRemoveMessage", "uuid": estop})
    out.append({"type": "ResetGuiMessage"})
    out.append({"type": "NoSuchMessage", "x": 1})
    return out


def _state(rig: Rig, client: viser.ClientHandle) -> dict[str, tuple[Any, ...]]:
    """What a page must never change: each widget's callbacks, props, value and flags."""
    return {
        uuid: (
            tuple(h._impl.update_cb),
            h._impl.props,
            dataclasses.astuple(h._impl.props) if dataclasses.is_dataclass(h._impl.props) else (),
            repr(h._impl.value),
            h._impl.removed,
            h._impl.is_button,
            h._impl.sync_cb,
        )
        for uuid, h in rig.handles(client).items()
    }


def test_nothing_a_page_must_not_send_reaches_a_handle_or_a_callback(rig: Rig, capfd) -> None:
    began = time.monotonic()
    with page(rig.server) as hostile:
        rig.settle(hostile)  # the page's own tab is built
        messages = _hostile_messages(rig, hostile.client)
        before, dropped = _state(rig, hostile.client), rig.gate.dropped
        gizmo = rig.app.scene.gizmo
        pose = (tuple(gizmo.position), tuple(gizmo.wxyz))
        for message in messages:
            hostile.send(message)
        rig.settle(hostile)
        assert rig.gate.dropped - dropped == len(messages)  # every one refused, none passed on
        assert _state(rig, hostile.client) == before
        assert (tuple(gizmo.position), tuple(gizmo.wxyz)) == pose
        assert not hostile.closed.is_set()  # refused messages, not a dropped page
        camera = hostile.client.camera  # none of the broken camera messages was taken
        for name in ("position", "wxyz", "look_at"):
            assert tuple(getattr(camera, name)) == tuple(CAMERA[name]), name
        assert 0.0 < camera.near < camera.far < INF
    err = _no_traceback(capfd)
    # One line a second at most, each saying what was dropped and why.
    lines = [line for line in err.splitlines() if line.startswith("antleg: dropped a page's ")]
    assert 1 <= len(lines) <= time.monotonic() - began + 2
    assert all("\x1b" not in line and len(line) < 300 for line in lines)


def test_no_page_can_switch_estop_off_and_a_second_page_still_stops_the_boards(rig: Rig, capfd) -> None:
    rig.arm()
    estop, disarm = rig.estop_uuids()
    command = rig.bar.command._impl.uuid
    with page(rig.server) as hostile:
        dropped = rig.gate.dropped
        attempts = [
            update(uuid, **changes)
            for uuid in (estop, disarm)
            for changes in (
                {"update_cb": []},
                {"update_cb": "not callable"},
                {"value": True, "update_cb": []},
                {"update_cb": [], "value": True},
                {"disabled": True},
                {"visible": False},
                {"removed": True},
                {"is_button": False},
                {"props": None},
                {"value": False},
                {"value": 1},
            )
        ]
        attempts += [
            {"type": "GuiButtonHoldMessage", "uuid": estop, "frequency": 1.0},
            {"type": "GuiRemoveMessage", "uuid": estop},
            {"type": "RemoveCommandMessage", "uuid": command},
            {"type": "CommandUpdateMessage", "uuid": command, "updates": {"disabled": True}},
        ]
        for message in attempts:
            hostile.send(message)
        rig.settle(hostile)
        assert rig.gate.dropped - dropped == len(attempts)
        for board in rig.boards:  # nothing of that stopped a board either (HOLD: armed, no new frames)
            assert board.snapshot().state in ("ACTIVE", "HOLD")
        with page(rig.server) as second:
            second.send(click(estop))
            for board in rig.boards:
                board.wait_for(lambda s: s.state == "ESTOP", timeout=15)
    _no_traceback(capfd)


# ------------------------------------------------------------------ what a page can send
def _valid_values(handle: Any) -> list[Any]:
    """Values each kind of widget can send, at its edges."""
    if isinstance(handle, viser.GuiSliderHandle):
        return [handle.min, handle.max, round((handle.min + handle.max) / 2, handle.precision)]
    if isinstance(handle, viser.GuiNumberHandle):
        low = handle.min if handle.min is not None else -UNBOUNDED_LIMIT
        high = handle.max if handle.max is not None else UNBOUNDED_LIMIT
        return [low, high, 0.0 if low <= 0.0 <= high else low, 1.0 if low <= 1.0 <= high else high]
    if isinstance(handle, (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)):
        return list(handle.options)
    if isinstance(handle, viser.GuiCheckboxHandle):
        return [True, False]
    if isinstance(handle, viser.GuiTextHandle):
        return [
            "",
            "x" * TEXT_MAX_CHARS,
            "/dev/null",
            "\u202e\u2603 socket://[::1]:99999",
            "rfc2217://999.1.1.1:1",
        ]
    if isinstance(handle, viser.GuiButtonHandle):
        return [True]
    return []


def test_every_value_a_widget_can_send_is_taken_without_a_traceback(rig: Rig, capfd) -> None:
    with page(rig.server) as tab:
        rig.settle(tab)  # the page's own tab is built
        handles = [h for h in rig.handles(tab.client).values() if getattr(h, "label", "") not in HEAVY]
        sent = 0
        for _ in range(2):
            for handle in handles:
                for value in _valid_values(handle):
                    tab.send(update(handle._impl.uuid, value=value))
                    sent += 1
                    time.sleep(0.002)  # quick hands, not a flood
        rig.settle(tab)
        assert sent > 100
    with page(rig.server):  # still serving
        pass
    _no_traceback(capfd)


# ------------------------------------------------------------------ fuzzing message shapes
_FLOATS = [0.0, 1.0, -1.0, 0.5, 1e-300, 1e6, -1e6, 1e9, 1e308, -1e308, NAN, INF, -INF, 2.0**53]
_INTS = [0, 1, -1, 2, 255, 256, 1 << 31, -(1 << 31), 1 << 62]
_KEYS = [
    "value",
    "value",
    "value",
    "update_cb",
    "removed",
    "disabled",
    "visible",
    "props",
    "min",
    "options",
    "x",
]


def _fuzz_value(rng: random.Random, strings: list[str]) -> Any:
    kind = rng.randrange(8)
    if kind == 0:
        return rng.choice(_FLOATS)
    if kind == 1:
        return rng.choice(_INTS)
    if kind == 2:
        return rng.choice(strings)
    if kind == 3:
        return rng.choice([True, False, None])
    if kind == 4:
        return [rng.choice(_FLOATS) for _ in range(rng.randrange(5))]
    if kind == 5:
        return [rng.choice(_INTS) for _ in range(rng.randrange(5))]
    if kind == 6:
        return {rng.choice(_KEYS): rng.choice(_FLOATS)}
    return rng.uniform(-100.0, 100.0)


def _fuzz_field(rng: random.Random, annotation: Any, strings: list[str]) -> Any:
    """A value of the field's wire type (so viser decodes the message), hostile within it."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is float:
        return rng.choice(_FLOATS)
    if annotation is int:
        return rng.choice(_INTS)
    if annotation is str:
        return rng.choice(strings)
    if annotation is bool:
        return rng.choice([True, False])
    if annotation is bytes:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(16)))
    if origin is typing.Literal:
        return rng.choice([*args, "bogus"])
    if origin is typing.Union:
        options = [a for a in args if a is not type(None)]
        return None if rng.random() < 0.3 or not options else _fuzz_field(rng, rng.choice(options), strings)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return [_fuzz_field(rng, args[0], strings) for _ in range(rng.randrange(4))]
        n = len(args) + rng.choice([0, 0, 0, 0, -1, 1])
        return [_fuzz_field(rng, args[min(i, len(args) - 1)], strings) for i in range(max(n, 0))]
    if origin is dict:
        return {rng.choice(_KEYS): _fuzz_value(rng, strings) for _ in range(rng.randrange(1, 3))}
    return _fuzz_value(rng, strings)


CLIENT_TYPES = [
    *[vm.GuiUpdateMessage] * 14,
    vm.GuiButtonHoldMessage,
    vm.CommandTriggerMessage,
    vm.ViewerCameraMessage,
    vm.TransformControlsUpdateMessage,
    vm.TransformControlsUpdateMessage,
    vm.TransformControlsDragStartMessage,
    vm.TransformControlsDragEndMessage,
    vm.SceneNodeClickMessage,
    vm.SceneNodeDragMessage,
    vm.ScenePointerMessage,
    vm.FileTransferStartUpload,
    vm.FileTransferPart,
    vm.GuiFormDirtyMessage,
    vm.LocalStorageGetItemResponseMessage,
]


def _fuzz_messages(rig: Rig, client: viser.ClientHandle, n: int, seed: int) -> list[dict[str, Any]]:
    rng = random.Random(seed)
    handles = {u: h for u, h in rig.handles(client).items() if getattr(h, "label", "") not in HEAVY | SLOW}
    names = [rig.app.scene.gizmo.name, "/nothing", ""]
    strings = [*handles, *names, "", "x", "\x00\x1b]0;title\x07", "A" * 5000, "no such option", "+1", "-1"]
    for h in handles.values():
        strings += [str(o) for o in getattr(h, "options", ())]
    uuids = list(handles)
    out: list[dict[str, Any]] = []
    for _ in range(n):
        if rng.random() < 0.05:
            out.append(
                {"type": rng.choice(["Bogus", "GuiSliderMessage", "ShareUrlRequest", "SetCameraFovMessage"])}
            )
            continue
        cls = rng.choice(CLIENT_TYPES)
        hints = get_type_hints_cached(cls)
        message: dict[str, Any] = {"type": cls.__name__}
        for f in dataclasses.fields(cls):
            if f.name in hints and f.name not in ("excluded_self_client",):
                message[f.name] = _fuzz_field(rng, hints[f.name], strings)
        if "uuid" in message:
            message["uuid"] = rng.choice(uuids)
        if "name" in message:
            message["name"] = rng.choice(names)
        if "owner" in message:
            message["owner"] = rng.choice(["", "", str(client.client_id), "7"])
        if cls is vm.GuiUpdateMessage and rng.random() < 0.8:  # mostly a value, valid or near it
            handle = handles[message["uuid"]]
            choices = _valid_values(handle) or [None]
            value = rng.choice([*choices, *(_fuzz_value(rng, strings) for _ in range(len(choices)))])
            message["updates"] = {"value": value}
        out.append(message)
    return out


@pytest.mark.parametrize(("which", "count"), [("leg", 2500), ("hexapod", 700)])
def test_fuzzed_message_shapes_leave_no_traceback(which: str, count: int, request, capfd) -> None:
    rig = request.getfixturevalue(f"{which}_rig")
    with page(rig.server) as fuzzer:
        rig.settle(fuzzer)  # the page's own tab is built
        messages = _fuzz_messages(rig, fuzzer.client, count, seed=25)
        for message in messages:
            fuzzer.send(message)
        rig.settle(fuzzer)
        assert not fuzzer.closed.is_set()  # every message decoded: refused or taken, never a dropped page
        estop = rig.estop_uuids()[0]
        assert rig.server.gui._gui_input_handle_from_uuid[estop]._impl.update_cb  # E-STOP still wired
    with page(rig.server):
        pass
    _no_traceback(capfd)


# ------------------------------------------------------------------ the gate's rules, in process
class _Key:
    """Stands for a connection (the gate keeps its per-page state by it)."""


def _admit(gate: MessageGate, message: dict[str, Any]) -> bool:
    return gate.admit(_Key(), msgspec.msgpack.encode(message))


@given(
    pick=st.integers(min_value=0),
    updates=st.dictionaries(
        st.sampled_from(["value", "value", "update_cb", "disabled", "props", "label"]),
        st.one_of(
            st.none(),
            st.booleans(),
            st.integers(-(1 << 63), (1 << 63) - 1),
            st.floats(allow_nan=True, allow_infinity=True),
            st.text(max_size=50),
            st.lists(st.floats(allow_nan=True), max_size=4),
        ),
        min_size=1,
    ),
)
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_the_gate_admits_only_values_a_widget_could_send(leg_rig: Rig, pick: int, updates: dict) -> None:
    handles = list(leg_rig.handles().values())
    handle = handles[pick % len(handles)]
    admitted = _admit(leg_rig.gate, update(handle._impl.uuid, **updates))
    if not admitted:
        return
    assert set(updates) == {"value"}
    value = updates["value"]
    if handle._impl.uuid in leg_rig.estop_uuids() or isinstance(handle, viser.GuiButtonHandle):
        assert value is True
    elif isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)):
        assert not isinstance(value, bool) and math.isfinite(value) and abs(value) <= UNBOUNDED_LIMIT
        assert (handle.min is None or value >= handle.min) and (handle.max is None or value <= handle.max)
    elif isinstance(handle, (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)):
        assert value in handle.options
    elif isinstance(handle, viser.GuiCheckboxHandle):
        assert isinstance(value, bool)
    elif isinstance(handle, viser.GuiTextHandle):
        assert isinstance(value, str) and len(value) <= TEXT_MAX_CHARS
    else:
        pytest.fail(f"admitted a value for {type(handle).__name__}")


def test_estop_takes_a_click_even_when_disabled_and_other_buttons_do_not(leg_rig: Rig) -> None:
    bar = leg_rig.bar
    gate = leg_rig.gate
    arm = leg_rig.app.hardware.arm
    with contextlib.ExitStack() as stack:
        for button in (bar.estop, arm):
            button.disabled = True
            stack.callback(setattr, button, "disabled", False)
        assert _admit(gate, click(bar.estop._impl.uuid))  # E-STOP always works
        assert not _admit(gate, click(arm._impl.uuid))
    assert _admit(gate, click(arm._impl.uuid)) is True or not arm.visible
    assert _admit(gate, {"type": "CommandTriggerMessage", "uuid": bar.command._impl.uuid})


def test_slider_values_off_the_grid_or_outside_the_range_are_refused(leg_rig: Rig) -> None:
    slider = next(h for h in leg_rig.handles().values() if isinstance(h, viser.GuiSliderHandle))
    uuid, low, high = slider._impl.uuid, slider.min, slider.max
    step = 10.0**-slider.precision
    for value in (low, high, round(low + 3 * step, slider.precision)):
        assert gate_module._slider(slider, value) is None, value
    for value in (low - step, high + step, low + step / 3, NAN, INF, True, "1"):
        assert gate_module._slider(slider, value) is not None, value
    assert not _admit(leg_rig.gate, update(uuid, value=high + 1.0))


def test_uploads_only_to_an_upload_button_in_the_parts_the_client_cuts(leg_rig: Rig) -> None:
    upload = leg_rig.app.demos.upload._impl.uuid
    gate, key = leg_rig.gate, _Key()

    def admit(message: dict[str, Any]) -> bool:
        return gate.admit(key, msgspec.msgpack.encode(message))

    start_ = dict(
        type="FileTransferStartUpload", source_component_uuid=upload, filename="a.csv", mime_type="text/csv"
    )
    assert not admit({**start_, "transfer_uuid": "big", "part_count": 200, "size_bytes": 100 << 20})
    assert not admit({**start_, "transfer_uuid": "odd", "part_count": 5, "size_bytes": 10})
    assert admit({**start_, "transfer_uuid": "t", "part_count": 1, "size_bytes": 3})
    part = dict(type="FileTransferPart", source_component_uuid=upload, transfer_uuid="t")
    assert not admit({**part, "part_index": 1, "content": b"abc"})
    assert not admit({**part, "part_index": 0, "content": b"abcdef"})  # longer than it said
    assert admit({**part, "part_index": 0, "content": b"abc"})
    assert not admit({**part, "part_index": 0, "content": b"abc"})  # done: no more parts


def test_the_drop_log_is_one_line_a_second_with_a_count_of_the_rest(monkeypatch) -> None:
    now = [100.0]
    monkeypatch.setattr(gate_module.time, "monotonic", lambda: now[0])
    told: list[str] = []
    log = gate_module._DropLog(told.append)
    for _ in range(50):
        log.drop("GuiUpdateMessage", "'x': nan is not a finite number\x1b[2J")
    assert len(told) == 1 and "\x1b" not in told[0]
    now[0] += 1.5
    log.drop("CameraMessage", "camera field of view 0.0")
    assert len(told) == 2 and told[1].endswith("(and 49 more since the last line)")
    assert log.count == 51


def test_the_foot_typed_onto_the_hip_is_unreachable_not_a_traceback() -> None:
    leg = Leg()
    assert leg.femur == leg.tibia  # the paper's leg folds its foot onto the hip
    pt = leg.ik_one((0.0, 0.0, 0.0), 0.0, near=(0.0, 0.0, 0.0, 0.0))
    assert not pt.reachable and pt.reason == leg.ik(np.zeros(3), 0.0).reason
