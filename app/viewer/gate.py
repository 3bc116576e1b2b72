"""One gate for every message a page sends, judged before viser applies it (both apps).

viser 1.1 trusts its pages: it applies a `GuiUpdateMessage` to whatever attribute of the
server-side handle it names (`{"update_cb": []}` on E-STOP switched E-STOP off for every page),
casts a value with `type(value)(...)` and hands it on (a NaN, 1e308, an option no dropdown
offers), and passes on the numbers of gizmo, camera, click and drag messages as they come. The
gate sees each message as it comes off the websocket (`security.py` puts it there) and lets
through only what viser's own client sends, with values that widget could produce:

- **Widgets.** Only `{"value": v}`, only for a widget this page has (the shared panel or its
  own tab), shown and enabled, with v of the widget's kind: a slider's number finite, inside
  min..max and on its precision's grid; a number field's inside its min..max, or within
  ±`UNBOUNDED_LIMIT` when it has none; a dropdown's or button group's one of its options; a
  checkbox's a bool; a text's at most `TEXT_MAX_CHARS` characters without control characters;
  vectors and colours of the right length and range; a button's `True` (a click).
- **E-STOP and Disarm** (`protect`): a plain click and nothing else, always (even were the
  button disabled); the E-STOP command of the palette the same.
- **The scene.** A gizmo's pose finite, a unit quaternion, within ±`POSITION_LIMIT_M`, for a
  gizmo that exists and can move; clicks and drags only on nodes that asked for them, with
  finite rays; the camera finite and well formed (a unit quaternion, 0 < fov < π,
  0 < near < far).
- **Files.** An upload only to an upload button, at most `UPLOAD_MAX_BYTES`, its parts as
  viser's client cuts them, at most `UPLOADS_PER_PAGE` at a time.
- **Anything else** (viser's share tunnel, server-to-page messages, unknown types) is refused.

A refused message never reaches viser, so no callback sees it; the terminal gets one line
(at most one a second, counting the rest). Callbacks may therefore trust their inputs.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import threading
import time
import warnings
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import msgspec
import viser
from viser import _messages as vm

__all__ = [
    "POSITION_LIMIT_M",
    "TEXT_MAX_CHARS",
    "UNBOUNDED_LIMIT",
    "UPLOADS_PER_PAGE",
    "UPLOAD_MAX_BYTES",
    "MalformedMessage",
    "MessageGate",
    "protect",
]

UNBOUNDED_LIMIT = 1e6
"""The largest magnitude a number field without min or max accepts (no field of antleg's
holds anything near it: a foot coordinate or a body offset in mm, an angle in degrees)."""
TEXT_MAX_CHARS = 4096
"""The longest text a text field accepts (a port path or URL is far shorter)."""
POSITION_LIMIT_M = 1000.0
"""The largest coordinate of a gizmo pose (viser's default translation limit)."""
CAMERA_LIMIT_M = 1e6
"""The largest coordinate of a camera position or look-at point."""
UPLOAD_MAX_BYTES = 64 << 20
"""The largest file a page may upload (viser buffers it in memory)."""
UPLOAD_CHUNK_BYTES = 512 * 1024
"""viser 1.1's client cuts an upload into parts of this size."""
UPLOADS_PER_PAGE = 2
"""Uploads one page may have in flight at once."""
_ID_MAX_CHARS = 128
_NAME_MAX_CHARS = 255
_RESPONSE_MAX_BYTES = 50 << 20  # viser's websocket message cap
_UNIT_TOLERANCE = 1e-2
_MODIFIERS = frozenset(
    ("cmd/ctrl", "alt", "shift", "cmd/ctrl+alt", "cmd/ctrl+shift", "alt+shift", "cmd/ctrl+alt+shift")
)
_CONTROL = frozenset(chr(c) for c in (*range(0x20), *range(0x7F, 0xA0)))
_MULTILINE_OK = frozenset("\t\n\r")

Reason = str | None
"""Why a message is refused, or None when it passes."""


class MalformedMessage(ValueError):
    """Bytes that are not a viser message at all: the page that sent them is dropped."""


# ------------------------------------------------------------------ per page
@dataclasses.dataclass
class _Upload:
    source_uuid: str
    part_count: int
    size_bytes: int
    parts: set[int] = dataclasses.field(default_factory=set)
    received_bytes: int = 0


@dataclasses.dataclass
class _Page:
    """What the gate remembers of one connection (it goes with the connection)."""

    client_id: int | None = None
    uploads: dict[str, _Upload] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class _Scope:
    """Where a message from one page may land: the shared panel and scene, and its own tab's."""

    server: viser.ViserServer
    client_id: int
    client: viser.ClientHandle | None
    page: _Page

    def guis(self) -> tuple[Any, ...]:
        return (self.server.gui,) if self.client is None else (self.server.gui, self.client.gui)

    def scene(self, owner: object) -> Any:
        """The scene the message's `owner` names (viser dispatches to exactly that one)."""
        if owner == self.server.scene._owner_id:
            return self.server.scene
        if self.client is not None and owner == self.client.scene._owner_id:
            return self.client.scene
        return None


# ------------------------------------------------------------------ values
def _real(value: object) -> float | None:
    """`value` as a finite float, or None (bools, NaN, infinities, other types)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _within(value: object, low: float | None, high: float | None, *, integer: bool = False) -> Reason:
    number = _real(value)
    if number is None:
        return f"{_show(value)} is not a finite number"
    if integer and not number.is_integer():
        return f"{_show(value)} is not a whole number"
    if low is None and high is None and abs(number) > UNBOUNDED_LIMIT:
        return f"{_show(value)} is beyond ±{UNBOUNDED_LIMIT:g}"
    if low is not None and number < low:
        return f"{_show(value)} is below {low:g}"
    if high is not None and number > high:
        return f"{_show(value)} is above {high:g}"
    return None


def _on_grid(value: float, precision: int) -> Reason:
    # viser's slider rounds to `precision` decimals, and its number box takes no more.
    if abs(value - round(value, precision)) > 1e-9 * max(1.0, abs(value)):
        return f"{_show(value)} has more than {precision} decimals"
    return None


def _is_int_valued(handle: Any) -> bool:
    value = handle.value
    return isinstance(value, int) and not isinstance(value, bool)


def _sequence(value: object, length: int) -> Reason:
    if not isinstance(value, (list, tuple)):
        return f"{_show(value)} is not a list"
    if len(value) != length:
        return f"{_show(value)} does not have {length} entries"
    return None


def _slider(handle: Any, value: object) -> Reason:
    why = _within(value, handle.min, handle.max, integer=_is_int_valued(handle))
    if why or value in (handle.min, handle.max):  # an end is always reachable (End, Home)
        return why
    return _on_grid(float(value), int(handle.precision))  # type: ignore[arg-type]


def _number(handle: Any, value: object) -> Reason:
    return _within(value, handle.min, handle.max, integer=_is_int_valued(handle))


def _multi_slider(handle: Any, value: object) -> Reason:
    current = tuple(handle.value)
    why = _sequence(value, len(current))
    if why:
        return why
    assert isinstance(value, (list, tuple))
    for entry in value:
        why = _within(entry, handle.min, handle.max) or _on_grid(float(entry), int(handle.precision))
        if why:
            return why
    numbers = [float(v) for v in value]
    gap = handle.min_range or 0.0
    if any(b - a < gap - 1e-9 for a, b in itertools.pairwise(numbers)):
        return f"{_show(value)} is not in order {gap:g} apart"
    if handle.fixed_endpoints and numbers and (numbers[0] != current[0] or numbers[-1] != current[-1]):
        return f"{_show(value)} moves a fixed end"
    return None


def _vector(handle: Any, value: object) -> Reason:
    n = len(handle.value)
    why = _sequence(value, n)
    if why:
        return why
    assert isinstance(value, (list, tuple))
    lows = handle.min if handle.min is not None else (None,) * n
    highs = handle.max if handle.max is not None else (None,) * n
    for entry, low, high in zip(value, lows, highs, strict=True):
        why = _within(entry, low, high)
        if why:
            return why
    return None


def _colour(length: int) -> Callable[[Any, object], Reason]:
    def check(handle: Any, value: object) -> Reason:
        del handle
        why = _sequence(value, length)
        if why:
            return why
        assert isinstance(value, (list, tuple))
        for entry in value:
            why = _within(entry, 0, 255, integer=True)
            if why:
                return why
        return None

    return check


def _checkbox(handle: Any, value: object) -> Reason:
    del handle
    return None if isinstance(value, bool) else f"{_show(value)} is not true or false"


def _text(handle: Any, value: object) -> Reason:
    if not isinstance(value, str):
        return f"{_show(value)} is not text"
    if len(value) > TEXT_MAX_CHARS:
        return f"a text of {len(value)} characters (at most {TEXT_MAX_CHARS})"
    allowed = _MULTILINE_OK if handle.multiline else frozenset("\t")
    if any(c in _CONTROL and c not in allowed for c in value):
        return "a text with control characters"
    return None


def _option(handle: Any, value: object) -> Reason:
    if not isinstance(value, str) or value not in tuple(handle.options):
        return f"{_show(value)} is not one of its options"
    return None


def _button(handle: Any, value: object) -> Reason:
    del handle
    return None if value is True else f"{_show(value)} is not a click"


def _upload_button(handle: Any, value: object) -> Reason:
    del handle, value
    return "an upload button takes a file, not a value"


_VALUE_RULES: dict[type, Callable[[Any, object], Reason]] = {
    viser.GuiSliderHandle: _slider,
    viser.GuiNumberHandle: _number,
    viser.GuiMultiSliderHandle: _multi_slider,
    viser.GuiVector2Handle: _vector,
    viser.GuiVector3Handle: _vector,
    viser.GuiRgbHandle: _colour(3),
    viser.GuiRgbaHandle: _colour(4),
    viser.GuiCheckboxHandle: _checkbox,
    viser.GuiTextHandle: _text,
    viser.GuiDropdownHandle: _option,
    viser.GuiButtonGroupHandle: _option,
    viser.GuiButtonHandle: _button,
    viser.GuiUploadButtonHandle: _upload_button,
}
"""What each kind of widget can send (keyed by its handle's class; a kind not here sends nothing)."""


def _value_rule(handle: object) -> Callable[[Any, object], Reason] | None:
    for cls in type(handle).__mro__:
        rule = _VALUE_RULES.get(cls)
        if rule is not None:
            return rule
    return None


def _vec(value: object, n: int, *, limit: float, what: str) -> Reason:
    why = _sequence(value, n)
    if why:
        return f"{what}: {why}"
    assert isinstance(value, (list, tuple))
    for entry in value:
        number = _real(entry)
        if number is None or abs(number) > limit:
            return f"{what}: {_show(value)} is not finite or beyond ±{limit:g}"
    return None


def _unit_quaternion(value: object, what: str) -> Reason:
    why = _vec(value, 4, limit=2.0, what=what)
    if why:
        return why
    assert isinstance(value, (list, tuple))
    norm = math.sqrt(sum(float(v) ** 2 for v in value))
    return None if abs(norm - 1.0) <= _UNIT_TOLERANCE else f"{what}: {_show(value)} is not a unit quaternion"


def _ray(origin: object, direction: object) -> Reason:
    why = _vec(origin, 3, limit=CAMERA_LIMIT_M, what="ray origin") or _vec(
        direction, 3, limit=CAMERA_LIMIT_M, what="ray direction"
    )
    if why:
        return why
    assert isinstance(direction, (list, tuple))
    return None if any(float(v) != 0.0 for v in direction) else "a ray with no direction"


def _screen(value: object) -> Reason:
    return _vec(value, 2, limit=CAMERA_LIMIT_M, what="screen position")


def _modifier(value: object) -> Reason:
    return None if value is None or value in _MODIFIERS else f"modifier {_show(value)}"


def _short(value: object, what: str, limit: int = _ID_MAX_CHARS) -> Reason:
    if not isinstance(value, str) or len(value) > limit:
        return f"{what} {_show(value)} is not a short text"
    return None


def _index(value: object) -> Reason:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << 31:
        return f"instance index {_show(value)}"
    return None


def _shown(handle: Any) -> bool:
    return bool(getattr(handle, "visible", True)) and not bool(getattr(handle, "disabled", False))


def _label(handle: Any) -> str:
    label = getattr(handle, "label", None) or getattr(handle, "name", None) or type(handle).__name__
    return repr(str(label)[:40])


# ------------------------------------------------------------------ the log
class _DropLog:
    """One line per refused message, at most one a second; the next line counts the rest."""

    def __init__(self, report: Callable[[str], None], *, interval_s: float = 1.0) -> None:
        self._report = report
        self._interval_s = interval_s
        self._lock = threading.Lock()
        self._last = -math.inf
        self._held = 0
        self.count = 0
        """Every message refused so far (shown or not)."""

    def drop(self, what: str, reason: str) -> None:
        now = time.monotonic()
        with self._lock:
            self.count += 1
            if now - self._last < self._interval_s:
                self._held += 1
                return
            held, self._held, self._last = self._held, 0, now
        line = f"antleg: dropped a page's {what}: {reason}"
        line = "".join(c if c.isprintable() else "?" for c in line)[:240]
        if held:
            line += f" (and {held} more since the last line)"
        self._report(line)


# ------------------------------------------------------------------ the gate
class MessageGate:
    """Judges every message a page of `server` sends; see the module docstring.

    Args:
        server: the app's server (its GUI and scene say what each page may touch).
        report: where the one-line notes go (the terminal).
    """

    def __init__(self, server: viser.ViserServer, *, report: Callable[[str], None]) -> None:
        self._server = server
        self._log = _DropLog(report)
        self._protected: set[str] = set()
        self._pages: weakref.WeakKeyDictionary[object, _Page] = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()
        self._rules: dict[str, Callable[[_Scope, Any], Reason]] = {
            "GuiUpdateMessage": self._gui_update,
            "GuiButtonHoldMessage": self._button_hold,
            "GuiFormSubmitMessage": self._form,
            "GuiFormDirtyMessage": self._form,
            "CommandTriggerMessage": self._command,
            "FileTransferStartUpload": self._upload_start,
            "FileTransferPart": self._upload_part,
            "ViewerCameraMessage": self._camera,
            "TransformControlsUpdateMessage": self._gizmo_update,
            "TransformControlsDragStartMessage": self._gizmo_phase,
            "TransformControlsDragEndMessage": self._gizmo_phase,
            "SceneNodeClickMessage": self._node_click,
            "SceneNodeDragMessage": self._node_drag,
            "ScenePointerMessage": self._pointer,
            "GetRenderResponseMessage": self._render_response,
            "LocalStorageGetItemResponseMessage": self._storage_response,
        }
        # Fail closed on a viser whose internals moved: every lookup below needs these.
        for owner, name in (
            (server, "_websock_server"),
            (server.gui, "_gui_input_handle_from_uuid"),
            (server.gui, "_command_handle_from_uuid"),
            (server.gui, "_container_handle_from_uuid"),
            (server.scene, "_handle_from_transform_controls_name"),
            (server.scene, "_handle_from_node_name"),
            (server.scene, "_owner_id"),
        ):
            if not hasattr(owner, name):
                raise RuntimeError(f"viser {viser.__version__} lacks {name}; this antleg needs viser 1.1.x")

    @property
    def dropped(self) -> int:
        """How many messages were refused so far."""
        return self._log.count

    def protect(self, *controls: Any) -> None:
        """E-STOP, Disarm (buttons) and the E-STOP command: a plain click, nothing else, always."""
        for control in controls:
            self._protected.add(control._impl.uuid)

    def admit(self, connection: object, data: object) -> bool:
        """True: pass `data` (one websocket message from `connection`) on to viser.

        Raises:
            MalformedMessage: not a viser message at all (the caller drops the page).
        """
        if not isinstance(data, bytes):
            raise MalformedMessage("a text frame (viser's client sends binary frames)")
        try:
            mapping = msgspec.msgpack.decode(data)
        except msgspec.DecodeError as exc:
            raise MalformedMessage(f"not msgpack ({exc})") from None
        if not isinstance(mapping, dict) or not isinstance(mapping.get("type"), str):
            raise MalformedMessage("not a message (no type)")
        kind = mapping["type"]
        rule = self._rules.get(kind)
        if rule is None:
            self._log.drop("message", f"{_show(kind)} is not a message a page sends")
            return False
        try:
            with warnings.catch_warnings():  # viser warns of a tuple of the wrong length; the rule says it
                warnings.simplefilter("ignore")
                message = vm.Message.deserialize(data)
        except Exception as exc:  # missing or mistyped fields: what viser would choke on
            text = (str(exc).strip().splitlines() or [""])[0]
            raise MalformedMessage(f"{kind}: {type(exc).__name__}: {text}") from None
        scope = self._scope(connection)
        try:
            reason = rule(scope, message)
        except Exception as exc:  # a shape no rule foresaw: refused, never passed on
            reason = f"{type(exc).__name__} while checking it"
        if reason is not None:
            self._log.drop(kind, reason)
            return False
        return True

    # ------------------------------------------------------------------ scope
    def _scope(self, connection: object) -> _Scope:
        with self._lock:
            page = self._pages.get(connection)
            if page is None:
                page = self._pages[connection] = _Page()
        if page.client_id is None:
            live = dict(self._server._websock_server._live_connections)
            page.client_id = next((cid for cid, conn in live.items() if conn is connection), None)
        client_id = -1 if page.client_id is None else page.client_id
        client = self._server._connected_clients.get(client_id)
        return _Scope(self._server, client_id, client, page)

    def _gui_handle(self, scope: _Scope, uuid: object, table: str) -> Any:
        if not isinstance(uuid, str):
            return None
        for gui in scope.guis():
            handle = getattr(gui, table).get(uuid)
            if handle is not None:
                return handle
        return None

    # ------------------------------------------------------------------ GUI
    def _gui_update(self, scope: _Scope, m: vm.GuiUpdateMessage) -> Reason:
        handle = self._gui_handle(scope, m.uuid, "_gui_input_handle_from_uuid")
        if handle is None or handle._impl.removed:
            return f"an update to {_show(m.uuid)}, no widget of this page"
        updates = m.updates
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            names = sorted(map(str, updates)) if isinstance(updates, dict) else updates
            return f"{_label(handle)}: sets {_show(names)} (a page may set only its value)"
        value = updates["value"]
        if handle._impl.uuid in self._protected:
            return None if value is True else f"{_label(handle)}: {_show(value)} is not a click"
        if not _shown(handle):
            return f"{_label(handle)} is hidden or disabled"
        rule = _value_rule(handle)
        if rule is None:
            return f"{_label(handle)}: a {type(handle).__name__} takes no value from a page"
        why = rule(handle, value)
        return None if why is None else f"{_label(handle)}: {why}"

    def _button_hold(self, scope: _Scope, m: vm.GuiButtonHoldMessage) -> Reason:
        handle = self._gui_handle(scope, m.uuid, "_gui_input_handle_from_uuid")
        if not isinstance(handle, viser.GuiButtonHandle) or handle._impl.uuid in self._protected:
            return "a hold of no button that takes one"
        if not _shown(handle) or m.frequency not in handle._button_impl.hold_cbs_from_freq:
            return f"{_label(handle)}: a hold it does not take"
        return None

    def _form(self, scope: _Scope, m: vm.GuiFormSubmitMessage | vm.GuiFormDirtyMessage) -> Reason:
        handle = self._gui_handle(scope, m.uuid, "_container_handle_from_uuid")
        if not isinstance(handle, viser.GuiFormHandle):
            return f"a form message for {_show(m.uuid)}, no form of this page"
        return None

    def _command(self, scope: _Scope, m: vm.CommandTriggerMessage) -> Reason:
        handle = self._gui_handle(scope, m.uuid, "_command_handle_from_uuid")
        if handle is None or handle._impl.removed:
            return f"a command {_show(m.uuid)} this page does not have"
        if m.uuid not in self._protected and handle._impl.props.disabled:
            return f"command {_label(handle)} is disabled"
        return None

    # ------------------------------------------------------------------ files
    def _upload_start(self, scope: _Scope, m: vm.FileTransferStartUpload) -> Reason:
        handle = self._gui_handle(scope, m.source_component_uuid, "_gui_input_handle_from_uuid")
        if not isinstance(handle, viser.GuiUploadButtonHandle) or not _shown(handle):
            return "an upload to no upload button of this page"
        uploads = scope.page.uploads
        why = (
            _short(m.transfer_uuid, "transfer id")
            or _short(m.filename, "file name", _NAME_MAX_CHARS)
            or _short(m.mime_type, "file type", _NAME_MAX_CHARS)
        )
        if why:
            return why
        size, parts = m.size_bytes, m.part_count
        if not isinstance(size, int) or isinstance(size, bool) or not 0 <= size <= UPLOAD_MAX_BYTES:
            return f"an upload of {_show(size)} bytes (at most {UPLOAD_MAX_BYTES})"
        if parts != -(-size // UPLOAD_CHUNK_BYTES):
            return f"an upload of {size} bytes in {_show(parts)} parts"
        if m.transfer_uuid in uploads or len(uploads) >= UPLOADS_PER_PAGE:
            return "one upload too many at once"
        if parts:  # viser finishes an empty file at once
            uploads[m.transfer_uuid] = _Upload(m.source_component_uuid, parts, size)
        return None

    def _upload_part(self, scope: _Scope, m: vm.FileTransferPart) -> Reason:
        upload = scope.page.uploads.get(m.transfer_uuid) if isinstance(m.transfer_uuid, str) else None
        if upload is None or m.source_component_uuid != upload.source_uuid:
            return "a part of no upload this page started"
        index, content = m.part_index, m.content
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < upload.part_count:
            return f"upload part {_show(index)} of {upload.part_count}"
        if index in upload.parts or not isinstance(content, bytes) or len(content) > UPLOAD_CHUNK_BYTES:
            return f"upload part {index} repeated or malformed"
        if upload.received_bytes + len(content) > upload.size_bytes:
            return "an upload longer than it said"
        upload.parts.add(index)
        upload.received_bytes += len(content)
        if len(upload.parts) == upload.part_count:
            del scope.page.uploads[m.transfer_uuid]
        return None

    # ------------------------------------------------------------------ scene
    def _camera(self, scope: _Scope, m: vm.ViewerCameraMessage) -> Reason:
        del scope
        why = (
            _unit_quaternion(m.wxyz, "camera orientation")
            or _vec(m.position, 3, limit=CAMERA_LIMIT_M, what="camera position")
            or _vec(m.look_at, 3, limit=CAMERA_LIMIT_M, what="camera look-at")
            or _vec(m.up_direction, 3, limit=CAMERA_LIMIT_M, what="camera up")
        )
        if why:
            return why
        fov, near, far = _real(m.fov), _real(m.near), _real(m.far)
        if fov is None or not 0.0 < fov < math.pi:
            return f"camera field of view {_show(m.fov)}"
        if near is None or far is None or not 0.0 < near < far:
            return f"camera near {_show(m.near)} and far {_show(m.far)}"
        for size in (m.image_width, m.image_height):
            if isinstance(size, bool) or not isinstance(size, int) or not 0 <= size <= 1 << 16:
                return f"camera image size {_show(size)}"
        return None

    def _gizmo(self, scope: _Scope, name: object, owner: object) -> Any:
        scene = scope.scene(owner)
        if scene is None or not isinstance(name, str):
            return None
        live = scene._handle_from_transform_controls_name.get(name)
        return live or scene._active_transform_drag_handles.get((scope.client_id, name))

    def _gizmo_update(self, scope: _Scope, m: vm.TransformControlsUpdateMessage) -> Reason:
        handle = self._gizmo(scope, m.name, m.owner)
        if handle is None:
            return f"a pose for {_show(m.name)}, no gizmo of this page"
        if handle.fixed or not handle.visible:
            return f"gizmo {_show(m.name)} cannot be moved"
        return _vec(m.position, 3, limit=POSITION_LIMIT_M, what=f"gizmo {m.name}") or _unit_quaternion(
            m.wxyz, f"gizmo {m.name}"
        )

    def _gizmo_phase(
        self, scope: _Scope, m: vm.TransformControlsDragStartMessage | vm.TransformControlsDragEndMessage
    ) -> Reason:
        if self._gizmo(scope, m.name, m.owner) is None:
            return f"a drag of {_show(m.name)}, no gizmo of this page"
        return None

    def _node(self, scope: _Scope, name: object, owner: object) -> Any:
        scene = scope.scene(owner)
        if scene is None or not isinstance(name, str):
            return None
        return scene._handle_from_node_name.get(name)

    def _node_click(self, scope: _Scope, m: vm.SceneNodeClickMessage) -> Reason:
        handle = self._node(scope, m.name, m.owner)
        if handle is None or not handle._impl.click_cb:
            return f"a click on {_show(m.name)}, which takes none"
        return (
            _ray(m.ray_origin, m.ray_direction)
            or _screen(m.screen_pos)
            or _index(m.instance_index)
            or _modifier(m.modifier)
        )

    def _node_drag(self, scope: _Scope, m: vm.SceneNodeDragMessage) -> Reason:
        handle = self._node(scope, m.name, m.owner)
        scene = scope.scene(m.owner)
        active = scene is not None and (scope.client_id, m.name) in scene._active_drag_handles
        if m.phase not in ("start", "update", "end") or m.button not in ("left", "middle", "right"):
            return f"a drag of {_show(m.name)} in phase {_show(m.phase)} with {_show(m.button)}"
        if not active and (handle is None or not handle._impl.drag_cb):
            return f"a drag of {_show(m.name)}, which takes none"
        return (
            _vec(m.start_position, 3, limit=POSITION_LIMIT_M, what="drag start")
            or _vec(m.end_position, 3, limit=POSITION_LIMIT_M, what="drag end")
            or _screen(m.start_screen_pos)
            or _screen(m.end_screen_pos)
            or _index(m.instance_index)
            or _modifier(m.modifier)
        )

    def _pointer(self, scope: _Scope, m: vm.ScenePointerMessage) -> Reason:
        scenes = [scope.server.scene] + ([scope.client.scene] if scope.client is not None else [])
        if not any(scene._scene_pointer_cb for scene in scenes):
            return "a scene pointer event nothing asked for"
        screen: Sequence[object] = m.screen_pos if isinstance(m.screen_pos, (list, tuple)) else ()
        if m.event_type == "click":
            why = _ray(m.ray_origin, m.ray_direction) or (None if len(screen) == 1 else "a click's screen")
        elif m.event_type == "rect-select":
            why = None if len(screen) == 2 else "a rectangle's corners"
        else:
            return f"pointer event {_show(m.event_type)}"
        return why or next((w for w in map(_screen, screen) if w), None) or _modifier(m.modifier)

    # ------------------------------------------------------------------ replies the server asked for
    def _render_response(self, scope: _Scope, m: vm.GetRenderResponseMessage) -> Reason:
        del scope
        if not isinstance(m.payload, bytes) or len(m.payload) > _RESPONSE_MAX_BYTES:
            return "a render that is not an image"
        return _short(m.render_uuid, "render id")

    def _storage_response(self, scope: _Scope, m: vm.LocalStorageGetItemResponseMessage) -> Reason:
        del scope
        for text in (m.value, m.error):
            if text is not None and (not isinstance(text, str) or len(text) > TEXT_MAX_CHARS * 16):
                return "a local-storage reply that is not a short text"
        return _short(m.request_uuid, "request id")


def protect(server: viser.ViserServer, *controls: Any) -> None:
    """Mark E-STOP and Disarm (and the E-STOP command) on `server`'s gate: a plain click only.

    A server without a gate (a plain viser server in a benchmark) has nothing to mark.
    """
    gate = getattr(server, "message_gate", None)
    if isinstance(gate, MessageGate):
        gate.protect(*controls)
