"""Who may reach the app: the Origin and token rules (pure), then the real server on real sockets.

The rules are judged by `AccessPolicy.decide` without sockets; the same server the app runs
(`GuardedViserServer`) is then reached by a raw `websockets` client forging each header.
"""

from __future__ import annotations

import contextlib
import socket
import urllib.error
import urllib.request
from collections.abc import Iterator

import pytest
import viser
import websockets.asyncio.server
import websockets.exceptions
import websockets.sync.client
from hypothesis import given
from hypothesis import strategies as st

from app.cli import main
from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot
from app.kinematics import Leg
from app.viewer import security
from app.viewer.hexapod import start as start_hexapod
from app.viewer.security import AccessError, AccessPolicy, GuardedViserServer, parse_origin
from app.viewer.serve import PortBusyError, start
from app.viewer.tokens import NO_TOKEN

PORT = 8123
SUBPROTOCOL = f"viser-v{viser.__version__}"


def _ws(origin: str | None, *, path: str = "/", cookie: str | None = None) -> dict[str, str]:
    headers = {"Upgrade": "websocket", "Host": f"127.0.0.1:{PORT}"}
    if origin is not None:
        headers["Origin"] = origin
    if cookie is not None:
        headers["Cookie"] = cookie
    return headers


def _decide(policy: AccessPolicy, headers: dict[str, str], path: str = "/") -> security.Verdict:
    return policy.decide(path=path, headers=headers, local_port=PORT)


# ------------------------------------------------------------------ origins, pure
def test_origins_are_normalised_as_browsers_send_them():
    assert parse_origin("HTTP://LocalHost:8080") == ("http", "localhost", 8080)
    assert parse_origin("http://example.org") == ("http", "example.org", 80)
    assert parse_origin("https://example.org/") == ("https", "example.org", 443)
    assert parse_origin("http://[::1]:9000") == ("http", "[::1]", 9000)
    for bad in (
        "null",
        "file://",
        "ws://localhost:1",
        "http://a/b",
        "http://u@a",
        "http://a?x",
        "http://a:99999",
    ):
        with pytest.raises(AccessError):
            parse_origin(bad)


def test_loopback_app_accepts_only_its_own_page_on_its_own_port():
    policy = AccessPolicy.for_host("127.0.0.1", token=NO_TOKEN)  # the Origin rule alone
    assert policy.token is None
    for own in (f"http://127.0.0.1:{PORT}", f"http://localhost:{PORT}", f"http://[::1]:{PORT}"):
        assert _decide(policy, _ws(own)).allowed, own
    refused = (
        None,  # not a browser
        "null",  # a file:// page or a sandboxed frame
        f"http://127.0.0.1:{PORT + 1}",  # another local server's page
        f"https://127.0.0.1:{PORT}",
        f"http://localhost.evil.example:{PORT}",
        f"http://127.0.0.1.nip.io:{PORT}",
        "http://evil.example",
    )
    for origin in refused:
        verdict = _decide(policy, _ws(origin))
        assert not verdict.allowed, origin
        assert verdict.reason and "\n" not in verdict.reason
    # Plain HTTP (the static page) needs nothing on loopback without a token.
    assert _decide(policy, {"Host": f"127.0.0.1:{PORT}"}).allowed


@given(st.from_regex(r"[a-z0-9][a-z0-9.-]{0,30}", fullmatch=True), st.integers(1, 65535))
def test_no_other_host_or_port_gets_in(host, port):
    policy = AccessPolicy.for_host("127.0.0.1", token=NO_TOKEN)
    own = {"127.0.0.1", "localhost"}
    verdict = _decide(policy, _ws(f"http://{host}:{port}"))
    assert verdict.allowed == (host in own and port == PORT)


def test_allow_origin_adds_exactly_that_origin():
    policy = AccessPolicy.for_host("127.0.0.1", allow_origins=("https://Proxy.example:8443",), token=NO_TOKEN)
    assert _decide(policy, _ws("https://proxy.example:8443")).allowed
    assert not _decide(policy, _ws("http://proxy.example:8443")).allowed
    assert not _decide(policy, _ws("https://proxy.example")).allowed
    with pytest.raises(AccessError):
        AccessPolicy.for_host("127.0.0.1", allow_origins=("proxy.example",))


# ------------------------------------------------------------------ tokens, pure
def test_on_loopback_too_a_token_is_made_and_required_unless_asked_for_none():
    policy = AccessPolicy.for_host("127.0.0.1")
    assert policy.token is not None and len(policy.token) >= 40
    own = _ws(f"http://127.0.0.1:{PORT}")
    assert not _decide(policy, own).allowed
    assert not _decide(policy, {"Host": f"127.0.0.1:{PORT}"}).allowed  # not even the page
    assert _decide(policy, own, path=f"/?token={policy.token}").allowed
    assert policy.url(PORT) == f"http://127.0.0.1:{PORT}/?token={policy.token}"
    assert AccessPolicy.for_host("::1", token=NO_TOKEN).token is None
    for host in ("0.0.0.0", "192.168.1.5", "::"):
        with pytest.raises(AccessError, match="loopback only"):
            AccessPolicy.for_host(host, token=NO_TOKEN)


def test_beyond_loopback_a_token_is_made_and_required():
    policy = AccessPolicy.for_host("0.0.0.0")
    token = policy.token
    assert token is not None and len(token) >= 40
    assert AccessPolicy.for_host("0.0.0.0").token != token  # fresh each start
    assert f"/?token={token}" in policy.url(PORT)
    page = {"Host": f"192.168.1.5:{PORT}"}
    assert not _decide(policy, page).allowed
    assert not _decide(policy, page, path="/?token=wrong").allowed
    first = _decide(policy, page, path=f"/?token={token}")
    assert first.allowed and first.set_cookie
    # The page's websocket carries no query, only the cookie the page got.
    cookie = f"{policy.cookie_name(PORT)}={token}"
    same_site = {**_ws(f"http://192.168.1.5:{PORT}", cookie=cookie), "Host": f"192.168.1.5:{PORT}"}
    assert _decide(policy, same_site).allowed
    assert not _decide(policy, {**same_site, "Cookie": f"{policy.cookie_name(PORT)}=nope"}).allowed
    assert not _decide(policy, {**same_site, "Cookie": f"{policy.cookie_name(PORT + 1)}={token}"}).allowed
    # A page of another site never matches, token or not.
    assert not _decide(policy, {**same_site, "Origin": "http://evil.example"}).allowed


def test_a_chosen_token_applies_on_loopback_too_and_must_be_strong():
    policy = AccessPolicy.for_host("127.0.0.1", token="correct-horse-battery")
    assert not _decide(policy, _ws(f"http://127.0.0.1:{PORT}")).allowed
    assert _decide(policy, _ws(f"http://127.0.0.1:{PORT}"), path="/?token=correct-horse-battery").allowed
    for bad in ("short", "has space in it!!", "semi;colon;cookie;x"):
        with pytest.raises(AccessError) as info:
            AccessPolicy.for_host("0.0.0.0", token=bad)
        assert "\n" not in str(info.value)


# ------------------------------------------------------------------ the real server
@contextlib.contextmanager
def _server(policy: AccessPolicy) -> Iterator[tuple[GuardedViserServer, list[str]]]:
    told: list[str] = []
    server = GuardedViserServer(policy, port=0, report=told.append)
    try:
        yield server, told
    finally:
        server.stop()


def _connect(port: int, origin: str | None, path: str = "/") -> str:
    """Open a websocket as a browser would; return the first message's type, or raise."""
    headers = {} if origin is None else {"Origin": origin}
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{port}{path}",
        additional_headers=headers,
        subprotocols=[SUBPROTOCOL],
        origin=None,
        open_timeout=10,
    ) as ws:
        return type(ws.recv(timeout=10)).__name__


def _status(exc: websockets.exceptions.InvalidStatus) -> int:
    return exc.response.status_code


def test_raw_client_with_a_foreign_origin_is_refused_before_viser_sees_it():
    with _server(AccessPolicy.for_host("127.0.0.1", token=NO_TOKEN)) as (server, told):
        port = server.get_port()
        assert _connect(port, f"http://127.0.0.1:{port}") == "bytes"  # viser's first message
        for origin in ("http://evil.example", f"http://127.0.0.1:{port + 1}", None):
            with pytest.raises(websockets.exceptions.InvalidStatus) as info:
                _connect(port, origin)
            assert _status(info.value) == 403
        assert not server.get_clients()
        assert any("evil.example" in line for line in told)
        assert all(line.startswith("antleg: refused") and "\n" not in line for line in told)


def test_the_hexapod_app_refuses_a_foreign_origin_too():
    app = start_hexapod(Robot(load_robot(None)), port=0)
    try:
        port = app.server.get_port()
        token = app.server.policy.token
        assert token is not None  # on loopback too
        with pytest.raises(websockets.exceptions.InvalidStatus):
            _connect(port, f"http://127.0.0.1:{port}")
        assert _connect(port, f"http://127.0.0.1:{port}", path=f"/?token={token}") == "bytes"
        with pytest.raises(websockets.exceptions.InvalidStatus) as info:
            _connect(port, "http://evil.example")
        assert _status(info.value) == 403
    finally:
        app.close()


def test_raw_client_needs_the_token_beyond_loopback():
    policy = AccessPolicy.for_host("0.0.0.0")
    with _server(policy) as (server, _):
        port = server.get_port()
        own = f"http://127.0.0.1:{port}"
        with pytest.raises(websockets.exceptions.InvalidStatus) as info:
            _connect(port, own)
        assert _status(info.value) == 403
        assert _connect(port, own, path=f"/?token={policy.token}") == "bytes"
        # The page itself: refused without the token, served with it (and the cookie set).
        with pytest.raises(urllib.error.HTTPError) as http_info:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10)
        assert http_info.value.code == 403
        assert b"token" in http_info.value.read()
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/?token={policy.token}", timeout=10) as reply:
            assert reply.status == 200
            cookie = reply.headers["Set-Cookie"]
            assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
            assert reply.headers["X-Frame-Options"] == "DENY"
            assert reply.headers["Content-Security-Policy"] == "frame-ancestors 'none'"


def test_the_guard_is_put_only_on_the_apps_own_server():
    before = websockets.asyncio.server.serve
    with _server(AccessPolicy.for_host("127.0.0.1")):
        assert websockets.asyncio.server.serve is before  # nothing left patched behind it
    # A plain viser server started afterwards is viser's own (it accepts any Origin).
    plain = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        assert _connect(plain.get_port(), "http://evil.example") == "bytes"
    finally:
        plain.stop()


def test_no_share_tunnel():
    with _server(AccessPolicy.for_host("127.0.0.1")) as (server, _):
        assert server.request_share_url() is None


def test_a_viser_that_binds_without_the_guard_is_refused(monkeypatch):
    monkeypatch.setattr(security, "_gated_serve", lambda gate: contextlib.nullcontext())
    with pytest.raises(RuntimeError, match="origin check"):
        GuardedViserServer(AccessPolicy.for_host("127.0.0.1"), port=0)


# ------------------------------------------------------------------ a busy port
@pytest.fixture
def taken_port() -> Iterator[int]:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


def test_a_busy_port_is_an_error_unless_any_port_will_do(taken_port):
    with pytest.raises(PortBusyError) as info:
        start(Leg(), port=taken_port, compute_workspace=False)
    assert str(taken_port) in str(info.value) and "\n" not in str(info.value)
    app = start(Leg(), port=taken_port, any_port=True, compute_workspace=False)
    try:
        assert app.server.get_port() != taken_port
        assert app.server.url().startswith(f"http://127.0.0.1:{app.server.get_port()}/?token=")
    finally:
        app.close()


@pytest.mark.parametrize("command", ["serve", "hexapod"])
def test_cli_busy_port_and_bad_flags_are_one_line_and_status_2(command, taken_port, capsys):
    # Both apps open their server the same way (app.viewer.listen), with the same options.
    for argv, needle in (
        ([command, "--port", str(taken_port)], f"port {taken_port}"),
        ([command, "--port", "0", "--allow-origin", "evil.example"], "not an origin"),
        ([command, "--port", "0", "--host", "0.0.0.0", "--token", "short"], "--token"),
        ([command, "--port", "0", "--host", "203.0.113.9"], "cannot serve on 203.0.113.9"),
        ([command, "--port", "70000"], "--port: must be 0..65535"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith(f"antleg {command}: error:") and needle in err[-1], err
        assert "Traceback" not in "".join(err)


def test_the_token_may_come_from_the_environment(monkeypatch, capsys):
    monkeypatch.setenv("ANTLEG_TOKEN", "short")
    assert main(["serve", "--port", "0"]) == 2
    assert "--token must be at least 16" in capsys.readouterr().err


def test_refusals_are_told_once_each_printable_and_at_most_a_few():
    told: list[str] = []
    gate = security._Gate(AccessPolicy.for_host("127.0.0.1"), told.append)
    for i in range(100):
        gate._tell(f"Origin http://evil{i}.example\x1b[2J is not this app's page")
        gate._tell(f"Origin http://evil{i}.example\x1b[2J is not this app's page")
    assert len(told) == security._MAX_REPORTS + 2  # the last one says the rest are not shown
    assert all("\x1b" not in line and line.startswith("antleg: ") for line in told)


def test_a_malformed_message_drops_that_client_in_one_line_and_the_server_carries_on(capfd):
    policy = AccessPolicy.for_host("127.0.0.1")
    with _server(policy) as (server, told):
        port = server.get_port()
        own, path = f"http://127.0.0.1:{port}", f"/?token={policy.token}"
        for junk in (b"\x00\x01garbage", b"\x81\xa4type\xa5Bogus", "a text frame", b"\xc1" * 64):
            with websockets.sync.client.connect(
                f"ws://127.0.0.1:{port}{path}",
                additional_headers={"Origin": own},
                subprotocols=[SUBPROTOCOL],
                origin=None,
                open_timeout=10,
            ) as ws:
                ws.recv(timeout=10)
                ws.send(junk)
                with contextlib.suppress(websockets.exceptions.ConnectionClosed, TimeoutError):
                    while True:
                        ws.recv(timeout=5)
        assert _connect(port, own, path=path) == "bytes"  # still serving
        malformed = "antleg: dropped a client that sent a malformed message: "
        dropped_clients = [line for line in told if line.startswith(malformed)]
        assert len(dropped_clients) == 3  # the bytes that are no message at all
        # A well-formed message of a type no page sends is dropped alone (app.viewer.gate).
        assert [line for line in told if line not in dropped_clients] == [
            "antleg: dropped a page's message: 'Bogus' is not a message a page sends"
        ]
        assert all("\n" not in line for line in told)
    assert "Traceback" not in capfd.readouterr().err


# ------------------------------------------------------------------ repeated headers, the token page
def _raw_request(port: int, path: str, headers: list[tuple[str, str]]) -> tuple[int, bytes]:
    """Send exactly these header lines (repeats included); return the status and the reply's start."""
    lines = [f"GET {path} HTTP/1.1", *(f"{k}: {v}" for k, v in headers), "", ""]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall("\r\n".join(lines).encode())
        reply = b""
        while b"\r\n\r\n" not in reply:
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
    return int(reply.split(b" ", 2)[1]), reply


def test_a_repeated_security_header_is_refused_with_400_and_one_line_never_a_silent_500():
    policy = AccessPolicy.for_host("127.0.0.1")
    with _server(policy) as (server, told):
        port = server.get_port()
        path = f"/?token={policy.token}"
        upgrade = [
            ("Host", f"127.0.0.1:{port}"),
            ("Origin", f"http://127.0.0.1:{port}"),
            ("Upgrade", "websocket"),
            ("Connection", "Upgrade"),
            ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="),
            ("Sec-WebSocket-Version", "13"),
            ("Sec-WebSocket-Protocol", SUBPROTOCOL),
            ("Cookie", f"{policy.cookie_name(port)}={policy.token}"),
            ("Accept-Encoding", "gzip"),
        ]
        assert _raw_request(port, path, upgrade)[0] == 101  # the request itself is a good one
        second = {
            "Host": "evil.example",
            "Origin": "http://evil.example",
            "Upgrade": "h2c",
            "Connection": "keep-alive",
            "Sec-WebSocket-Key": "AAAAAAAAAAAAAAAAAAAAAA==",
            "Sec-WebSocket-Version": "8",
            "Cookie": f"{policy.cookie_name(port)}=forged",
            "Accept-Encoding": "br",
        }
        for name, value in second.items():
            for headers in (upgrade, [h for h in upgrade if h[0] in ("Host", "Cookie", "Accept-Encoding")]):
                if not any(k == name for k, _ in headers):
                    continue
                status, reply = _raw_request(port, path, [*headers, (name, value)])
                assert status == 400, (name, reply)
                assert f"more than one {name} header".encode() in reply
        assert sorted(told) == sorted(f"antleg: refused a connection: two {name} headers" for name in second)
        assert _raw_request(port, path, upgrade)[0] == 101  # still serving


def test_a_page_without_the_token_says_where_the_url_is_and_how_to_set_one():
    policy = AccessPolicy.for_host("127.0.0.1")
    with _server(policy) as (server, told):
        port = server.get_port()
        cases = (("/", "has no token"), ("/?token=from-an-earlier-start", "a new one is made each time"))
        for path, says in cases:
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10)
            reply = info.value
            assert reply.code == 403
            assert reply.headers["Content-Type"].startswith("text/html")
            assert reply.headers["X-Frame-Options"] == "DENY"
            page = reply.read().decode()
            assert says in page
            assert "the terminal that started antleg" in page
            assert f"http://127.0.0.1:{port}/?token=" in page  # what the printed URL looks like
            assert "ANTLEG_TOKEN=" in page and "--token" in page
            assert policy.token not in page  # never the token itself
        # A websocket without the token gets a plain 403, no page.
        with pytest.raises(websockets.exceptions.InvalidStatus) as ws_info:
            _connect(port, f"http://127.0.0.1:{port}")
        assert _status(ws_info.value) == 403
        assert b"<html" not in ws_info.value.response.body
        assert told and all("\n" not in line for line in told)
