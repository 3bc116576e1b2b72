"""Who may drive the app: an Origin check on the websocket and a URL token on every request.

viser 1.1 serves its page and its websocket from one `websockets` server and checks no Origin,
so any web page the user visits could open a websocket to a local app and move the leg. Two
rules close that:

- **Origin.** A websocket handshake is accepted only from the app's own page: an `Origin` of
  `http://127.0.0.1:PORT`, `http://localhost:PORT`, `http://[::1]:PORT` or the bound host on the
  port the request came in on, plus each `--allow-origin`. No Origin (not a browser) or any other
  is refused with 403 before viser sees the connection.
- **Frames.** The page refuses to be framed (`X-Frame-Options`, CSP `frame-ancestors`): inside
  another site's frame its own origin would pass, and its buttons could be clicked for the user.
- **Token.** Every request needs the token, on loopback too (any local program can reach a
  loopback port), as Jupyter does: `?token=…` in the URL, which the page then keeps in a cookie
  (HttpOnly, SameSite=Strict) because viser's client opens its websocket without the page's
  query. `--no-token` (`NO_TOKEN`) opts out on loopback only.

- **Headers.** A request with two of a header these rules read (Host, Origin, Cookie, Upgrade,
  ...) is refused with 400 and one line: which of the two counts is not left to chance.
- **Messages.** Every message a page sends passes `app.viewer.gate.MessageGate` before viser
  decodes it: only what viser's own client could send reaches a callback.

A page refused for want of the token gets a short HTML page saying where the URL with the token
is printed and how to choose a token (`ANTLEG_TOKEN`); a websocket gets a plain 403.

viser offers no hook for this, and its `process_request` (the static file server) is a closure
inside `WebsockServer`. `GuardedViserServer` therefore wraps that `process_request` where viser
hands it to `websockets.asyncio.server.serve`, only while its own server starts (under a lock),
and refuses to start when the wrapper was not taken: a future viser that binds differently fails
closed instead of serving unguarded. Each connection is made as `_GatedConnection`, whose
`recv` (what viser's message loop reads) hands each message to the gate first. viser is pinned
to 1.1.x in pyproject.toml for this.
"""

from __future__ import annotations

import contextlib
import dataclasses
import html
import http
import http.cookies
import io
import socket
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server
import websockets.datastructures
import websockets.exceptions
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response
from websockets.typing import Data

from app.viewer.gate import MalformedMessage, MessageGate
from app.viewer.tokens import (
    NO_TOKEN,
    TOKEN_MIN_CHARS,
    AccessError,
    NoToken,
    is_loopback,
    new_token,
    query_token,
    required_token,
    same_token,
)

__all__ = [
    "NO_TOKEN",
    "AccessError",
    "AccessPolicy",
    "GuardedViserServer",
    "Verdict",
    "is_loopback",
    "new_token",
    "parse_origin",
    "token_page",
]

_MAX_REPORTS = 20
_LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
_WILDCARD_HOSTS = ("0.0.0.0", "::", "")
_SINGLE_HEADERS = (
    "Host",
    "Origin",
    "Cookie",
    "Upgrade",
    "Connection",
    "Sec-WebSocket-Key",
    "Sec-WebSocket-Version",
    "Accept-Encoding",  # viser's file server reads it with .get, which raises on two
)
"""Headers a request may carry once (a browser never sends two; RFC 6455 lets only the
subprotocol and extension headers repeat)."""

Origin = tuple[str, str, int]
"""(scheme, host, port) with the scheme and host lower-case and the default port filled in."""


def parse_origin(text: str) -> Origin:
    """`scheme://host[:port]` as the browser sends it in `Origin`, normalised.

    Raises:
        AccessError: not an http(s) origin, or it carries a path, query or user.

    Example:
        >>> parse_origin("HTTP://LocalHost:8080")
        ('http', 'localhost', 8080)
        >>> parse_origin("https://[::1]")
        ('https', '[::1]', 443)
    """
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError as exc:
        raise AccessError(f"not an origin: {text!r} ({exc})") from None
    scheme = parts.scheme.lower()
    if scheme not in ("http", "https") or not parts.hostname:
        raise AccessError(f"not an origin: {text!r} (want http://host[:port] or https://host[:port])")
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username is not None:
        raise AccessError(f"not an origin: {text!r} (no path, query or user name)")
    host = parts.hostname.lower()
    if ":" in host:  # urlsplit drops an IPv6 literal's brackets; the Origin header keeps them
        host = f"[{host}]"
    return scheme, host, port if port is not None else (443 if scheme == "https" else 80)


@dataclasses.dataclass(frozen=True)
class Verdict:
    """What to do with one request: refuse it (with a one-line reason) or pass it to viser."""

    allowed: bool
    reason: str = ""
    set_cookie: bool = False
    """The request carried a valid `?token=`: remember it in the page's cookie."""
    token_missing: bool = False
    """Refused for want of the right token (a page then says where to find it)."""


@dataclasses.dataclass(frozen=True)
class AccessPolicy:
    """The rules for one server: which origins, and whether a token is needed.

    Build it with `AccessPolicy.for_host`; `decide` is pure, so it is tested without sockets.
    """

    host: str
    """The address the server binds."""
    extra_origins: frozenset[Origin] = frozenset()
    token: str | None = None
    """Required on every request when set."""

    @classmethod
    def for_host(
        cls, host: str, *, allow_origins: tuple[str, ...] = (), token: str | NoToken | None = None
    ) -> AccessPolicy:
        """The policy for binding `host`: a token on every request, on loopback too.

        Any program on this machine can reach a loopback port, so loopback alone does not say
        who is driving the servos (Jupyter asks for a token on loopback for the same reason).

        Args:
            token: the token to require; None: a new one; `NO_TOKEN`: none at all (loopback only).

        Raises:
            AccessError: a bad `--allow-origin`, a token too short or with unsafe characters, or
                no token beyond loopback.
        """
        required = required_token(host, token)
        return cls(host=host, extra_origins=frozenset(map(parse_origin, allow_origins)), token=required)

    @staticmethod
    def cookie_name(port: int) -> str:
        """Per port: cookies do not tell ports apart, and two apps may run side by side."""
        return f"antleg-token-{port}"

    def own_origins(self, port: int) -> frozenset[Origin]:
        """The app's own page on `port`: the loopback names and the bound host."""
        names = set(_LOOPBACK_NAMES)
        if self.host not in _WILDCARD_HOSTS:
            names.add(f"[{self.host}]" if ":" in self.host else self.host.lower())
        return frozenset(("http", name, port) for name in names)

    def url(self, port: int) -> str:
        """The address to open, with the token when one is needed."""
        host = self.host
        if host in _WILDCARD_HOSTS:
            host = socket.gethostname()
        elif ":" in host:
            host = f"[{host}]"
        query = f"/?token={self.token}" if self.token else ""
        return f"http://{host}:{port}{query}"

    def decide(
        self,
        *,
        path: str,
        headers: Any,
        local_port: int,
    ) -> Verdict:
        """Judge one HTTP request (`headers` is a mapping with `.get`), websocket or not."""
        token_in_url = query_token(path)
        if self.token is not None:
            if token_in_url is not None and same_token(token_in_url, self.token):
                has_token, fresh = True, True
            else:
                cookie = _cookie(headers.get("Cookie"), self.cookie_name(local_port))
                has_token = same_token(cookie, self.token)
                fresh = False
            if not has_token:
                why = "a wrong token" if token_in_url is not None else "no token"
                reason = f"{why}: open the URL with ?token=… printed when antleg started"
                return Verdict(False, reason, token_missing=True)
        else:
            fresh = False
        if (headers.get("Upgrade") or "").lower() != "websocket":
            return Verdict(True, set_cookie=fresh)
        origin_text = headers.get("Origin")
        if origin_text is None:
            return Verdict(False, "no Origin header: only the app's own page may connect")
        try:
            origin = parse_origin(origin_text)
        except AccessError:
            return Verdict(False, f"Origin {origin_text!r} is not this app's page")
        allowed = self.own_origins(local_port) | self.extra_origins
        if origin in allowed:
            return Verdict(True, set_cookie=fresh)
        # Bound on every interface the page may be reached under any of the machine's names;
        # the token (required there) is what keeps other sites out, the Host header names it.
        wildcard = self.host in _WILDCARD_HOSTS and self.token is not None
        if wildcard and origin == _host_origin(headers.get("Host")):
            return Verdict(True, set_cookie=fresh)
        return Verdict(
            False,
            f"Origin {origin_text} is not this app's page (--allow-origin {origin_text} would admit it)",
        )


def token_page(policy: AccessPolicy, port: int, *, wrong: bool) -> str:
    """The HTML a browser gets without the right token: where the URL with it is, how to set one."""
    bare = html.escape(policy.url(port).split("?", 1)[0])
    why = (
        "The token in this address is not this antleg's: a new one is made each time antleg starts."
        if wrong
        else "This address has no token."
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>antleg: open the address with its token</title>
<style>body{{font:16px/1.5 system-ui,sans-serif;max-width:42em;margin:3em auto;padding:0 1em}}
code,pre{{background:#f0f0f0;padding:0 .25em}}pre{{padding:.5em;overflow-x:auto}}</style></head>
<body><h1>Open the address antleg printed</h1>
<p>{why} antleg needs its token on every request, so that other programs and web pages on
this computer cannot drive the leg.</p>
<p>The address to open is printed in the terminal that started antleg, on the line</p>
<pre>antleg: serving … at {bare}?token=…</pre>
<p>(<code>antleg hexapod: serving …</code> for the hexapod). Copy that whole address, token
included, into this tab.</p>
<p>To choose the token yourself (at least {TOKEN_MIN_CHARS} letters, digits or <code>. _ ~ -</code>),
start antleg with it in the environment, then open the address with it:</p>
<pre>ANTLEG_TOKEN=my-own-long-token antleg
{bare}?token=my-own-long-token</pre>
<p>(<code>--token</code> does the same on the command line; <code>--no-token</code> turns the
token off, on loopback only.)</p>
</body></html>
"""


class _GatedConnection(ServerConnection):
    """viser's connections, with each message handed to `inbox` before viser reads it.

    `inbox(connection, data)` answers True (pass it on) or False (drop it) and raises to drop
    the page; until it is set, any message closes the connection (the page reconnects)."""

    inbox: Callable[[ServerConnection, Data], bool] | None = None

    async def recv(self, decode: bool | None = None) -> Data:  # type: ignore[override]
        while True:
            data = await super().recv(decode)
            inbox = self.inbox
            if inbox is None:
                raise _NotReady
            if inbox(self, data):
                return data


class _NotReady(Exception):
    """A message arrived before the server's gate was in place."""


class _Gate:
    """`AccessPolicy` as a `process_request` in front of viser's own, and the message gate's
    place on every connection."""

    def __init__(self, policy: AccessPolicy, report: Callable[[str], None]) -> None:
        self.policy = policy
        self.installed = False
        self.messages: MessageGate | None = None
        """Set once the server exists; until then no message is passed on."""
        self._report = report
        self._reported: set[str] = set()
        self._lock = threading.Lock()

    def wrap(self, inner: Callable[[ServerConnection, Request], Response | None] | None) -> Callable:
        self.installed = True

        def process_request(connection: ServerConnection, request: Request) -> Response | None:
            try:
                return checked(connection, request)
            except websockets.datastructures.MultipleValuesError as exc:
                self._tell(f"a repeated header ({exc})")
                return connection.respond(http.HTTPStatus.BAD_REQUEST, "antleg: refused: a repeated header\n")
            except Exception as exc:  # never a silent 500: viser's filter hides websockets' own log line
                self._tell(f"{type(exc).__name__}: {exc}", what="failed to answer a request")
                return connection.respond(http.HTTPStatus.INTERNAL_SERVER_ERROR, "antleg: internal error\n")

        def checked(connection: ServerConnection, request: Request) -> Response | None:
            repeated = next((h for h in _SINGLE_HEADERS if len(request.headers.get_all(h)) > 1), None)
            if repeated is not None:
                self._tell(f"two {repeated} headers")
                return connection.respond(
                    http.HTTPStatus.BAD_REQUEST, f"antleg: refused: more than one {repeated} header\n"
                )
            port = connection.local_address[1]
            verdict = self.policy.decide(path=request.path, headers=request.headers, local_port=port)
            if not verdict.allowed:
                self._tell(verdict.reason)
                upgrade = (request.headers.get("Upgrade") or "").lower() == "websocket"
                if verdict.token_missing and not upgrade:
                    page = token_page(self.policy, port, wrong=query_token(request.path) is not None)
                    return _html(connection, http.HTTPStatus.FORBIDDEN, page)
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"antleg: refused: {verdict.reason}\n")
            response = None if inner is None else inner(connection, request)
            if response is None:  # a websocket upgrade viser accepts
                return None
            # Never inside another site's frame: there its buttons could be clicked for the user.
            response.headers["X-Frame-Options"] = "DENY"
            response.headers["Content-Security-Policy"] = "frame-ancestors 'none'"
            if verdict.set_cookie:
                response.headers["Set-Cookie"] = (
                    f"{self.policy.cookie_name(port)}={self.policy.token}; Path=/; HttpOnly; SameSite=Strict"
                )
            return response

        return process_request

    def guard(self, handler: Callable[[ServerConnection], Any]) -> Callable[[ServerConnection], Any]:
        """viser's websocket handler, with a client that sends what viser cannot read dropped in one
        logged line (not a traceback); the server and the other clients carry on."""

        async def guarded(connection: ServerConnection) -> None:
            if isinstance(connection, _GatedConnection):
                connection.inbox = self._inbox
            try:
                await handler(connection)
            except (websockets.exceptions.ConnectionClosed, _NotReady):
                return
            except Exception as exc:  # a malformed message: msgspec, a bad type, a bad field
                text = (str(exc).strip().splitlines() or [""])[0]
                self._tell(
                    f"{type(exc).__name__}: {text}", what="dropped a client that sent a malformed message"
                )

        return guarded

    def _inbox(self, connection: ServerConnection, data: Data) -> bool:
        messages = self.messages
        if messages is None:
            raise _NotReady
        try:
            return messages.admit(connection, data)
        except MalformedMessage:
            raise
        except Exception as exc:  # the gate itself failed: drop the message, never pass it on
            self._tell(f"{type(exc).__name__}: {exc}", what="could not check a message")
            return False

    def _tell(self, reason: str, *, what: str = "refused a connection") -> None:
        # Once per reason, and a few reasons at most: a client retrying in a loop, or forging a
        # new Origin each time, must not flood the terminal (nor write control characters to it).
        reason = "".join(c if c.isprintable() else "?" for c in reason)[:200]
        with self._lock:
            if reason in self._reported or len(self._reported) > _MAX_REPORTS:
                return
            self._reported.add(reason)
            last = len(self._reported) > _MAX_REPORTS
        self._report(f"antleg: {what}: {reason}")
        if last:
            self._report("antleg: more refusals follow; not shown")


_START_LOCK = threading.Lock()


@contextlib.contextmanager
def _gated_serve(gate: _Gate) -> Iterator[None]:
    """While viser starts, every `serve(...)` it makes gets `gate` in front of its handler (the
    request check) and around it (a malformed message drops that client in one line)."""
    module = websockets.asyncio.server
    original = module.serve

    def serve(handler: Any, *args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        if kwargs.get("create_connection") is not None:  # a viser that makes its own: not guarded
            return original(handler, *args, process_request=process_request, **kwargs)
        kwargs["create_connection"] = _GatedConnection
        return original(gate.guard(handler), *args, process_request=gate.wrap(process_request), **kwargs)

    with _START_LOCK:
        module.serve = serve  # type: ignore[misc,assignment]
        try:
            yield
        finally:
            module.serve = original  # type: ignore[misc]


class GuardedViserServer(viser.ViserServer):
    """A `viser.ViserServer` whose every request passes `policy` first; no share tunnel.

    Raises:
        RuntimeError: viser started its websocket without the guard (a viser this app does not
            know); the server is stopped again.
    """

    def __init__(
        self,
        policy: AccessPolicy,
        *,
        port: int,
        report: Callable[[str], None] | None = None,
    ) -> None:
        self.policy = policy
        report = report or _to_stderr
        gate = _Gate(policy, report)
        # viser prints a banner with the bare URL (no token); the caller prints the real one.
        with _gated_serve(gate), contextlib.redirect_stdout(io.StringIO()):
            super().__init__(host=policy.host, port=port, verbose=False)
        if not gate.installed:
            self.stop()
            raise RuntimeError(
                f"viser {viser.__version__} started without antleg's origin check; "
                "this antleg needs viser 1.1.x"
            )
        try:
            self.message_gate = MessageGate(self, report=report)
        except RuntimeError:
            self.stop()
            raise
        gate.messages = self.message_gate

    def request_share_url(self, verbose: bool = True) -> str | None:
        """Refused: a public tunnel would hand the robot to anyone with the link."""
        del verbose
        return None

    def url(self) -> str:
        """The address to open (with its token when one is needed)."""
        return self.policy.url(self.get_port())


def _html(connection: ServerConnection, status: http.HTTPStatus, page: str) -> Response:
    response = connection.respond(status, "")
    body = page.encode()
    del response.headers["Content-Type"]
    del response.headers["Content-Length"]
    response.headers["Content-Type"] = "text/html; charset=utf-8"
    response.headers["Content-Length"] = str(len(body))
    response.headers["X-Frame-Options"] = "DENY"
    response.headers["Content-Security-Policy"] = "frame-ancestors 'none'"
    return dataclasses.replace(response, body=body)


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _cookie(header: str | None, name: str) -> str | None:
    if not header:
        return None
    jar = http.cookies.SimpleCookie()
    try:
        jar.load(header)
    except http.cookies.CookieError:
        return None
    morsel = jar.get(name)
    return None if morsel is None else morsel.value


def _host_origin(host_header: str | None) -> Origin | None:
    if not host_header:
        return None
    try:
        return parse_origin(f"http://{host_header}")
    except AccessError:
        return None
