"""In the real browser: another site's page cannot open the app's websocket; the app's own can.

The hostile page is served by a tiny `http.server` on another local port, which is exactly
what "any web page the user visits" looks like to the app: a different Origin.
"""

from __future__ import annotations

import contextlib
import http.server
import threading
from collections.abc import Iterator

import pytest
import viser
from pages import leg_app, open_app

from app.kinematics import Leg
from app.viewer.serve import start
from app.viewer.tokens import NO_TOKEN

pytestmark = pytest.mark.browser

# Opens a websocket the way viser's client does and reports what happened to it.
PROBE_JS = """
([url, protocol]) => new Promise((resolve) => {
  const events = [];
  const ws = new WebSocket(url, [protocol]);
  ws.onopen = () => events.push("open");
  ws.onmessage = () => { events.push("message"); ws.close(); };
  ws.onerror = () => events.push("error");
  ws.onclose = (e) => { events.push("close " + e.code); resolve(events); };
  setTimeout(() => resolve(events.concat("timeout")), 15000);
})
"""
SUBPROTOCOL = f"viser-v{viser.__version__}"

HOSTILE_PAGE = b"<!doctype html><title>some other site</title><p>nothing to see</p>"


@contextlib.contextmanager
def _other_site() -> Iterator[str]:
    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(HOSTILE_PAGE)

        def log_message(self, *args: object) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Page)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.fixture(scope="module")
def app() -> Iterator[object]:
    # Without a token, so that the Origin check and the frame rule are what these tests meet.
    with leg_app(token=NO_TOKEN) as served:
        yield served


def test_on_loopback_a_page_without_the_token_is_refused(browser):
    app = start(Leg(), host="127.0.0.1", port=0, compute_workspace=False)
    port = app.server.get_port()
    page = browser.new_page()
    try:
        reply = page.goto(f"http://127.0.0.1:{port}/")
        assert reply is not None and reply.status == 403 and "token" in page.inner_text("body")
        # Not a bare 403: the page says where the URL with the token is, and how to choose one.
        text = page.inner_text("body")
        assert "the terminal that started antleg" in text and "ANTLEG_TOKEN=" in text, text
        assert app.server.url().startswith(f"http://127.0.0.1:{port}/?token=")
        open_app(page, app.server.url())
        assert len(app.server.get_clients()) == 1
    finally:
        page.close()
        app.close()


def test_a_page_from_another_port_cannot_open_the_apps_websocket(browser, app):
    ws_url = f"ws://127.0.0.1:{app.server.get_port()}/"
    clients_before = len(app.server.get_clients())
    with _other_site() as hostile_url:
        page = browser.new_page()
        try:
            page.goto(hostile_url)
            assert page.evaluate("() => location.origin") != f"http://127.0.0.1:{app.server.get_port()}"
            events = page.evaluate(PROBE_JS, [ws_url, SUBPROTOCOL])
        finally:
            page.close()
    assert "open" not in events and "message" not in events, events
    assert "error" in events, events
    assert len(app.server.get_clients()) == clients_before


def test_another_site_cannot_frame_the_app(browser, app):
    # Framed, the app's page would be its own origin and pass the check: it must refuse to load.
    app_url = f"http://127.0.0.1:{app.server.get_port()}/"
    clients_before = len(app.server.get_clients())
    with _other_site() as hostile_url:
        page = browser.new_page()
        try:
            page.goto(hostile_url)
            page.evaluate(
                """(src) => new Promise((resolve) => {
                    const frame = document.createElement("iframe");
                    frame.onload = () => resolve();
                    frame.src = src;
                    document.body.appendChild(frame);
                })""",
                app_url,
            )
            (framed,) = (f for f in page.frames if f is not page.main_frame)
            assert not framed.url.startswith(app_url), framed.url
            assert "Connecting" not in framed.content()
        finally:
            page.close()
    assert len(app.server.get_clients()) == clients_before


def test_the_apps_own_page_connects_and_the_same_probe_opens_there(browser, app):
    page = browser.new_page()
    try:
        open_app(page, f"http://127.0.0.1:{app.server.get_port()}/")
        # The control for the test above: the very same script, from the app's own origin, opens.
        events = page.evaluate(PROBE_JS, [f"ws://127.0.0.1:{app.server.get_port()}/", SUBPROTOCOL])
        assert events[:2] == ["open", "message"], events
    finally:
        page.close()


def test_with_a_token_the_page_needs_it_once_then_keeps_it_in_a_cookie(browser):
    token = "a-token-for-this-test-only"
    app = start(Leg(), host="127.0.0.1", port=0, token=token, compute_workspace=False)
    port = app.server.get_port()
    page = browser.new_page()
    try:
        reply = page.goto(f"http://127.0.0.1:{port}/")
        assert reply is not None and reply.status == 403
        assert "token" in page.inner_text("body")
        assert app.server.url() == f"http://127.0.0.1:{port}/?token={token}"
        open_app(page, app.server.url())
        # A reload without the query still connects: the page's websocket carries the cookie.
        open_app(page, f"http://127.0.0.1:{port}/")
        # Another site's page never gets in, though the browser holds the cookie.
        with _other_site() as hostile_url:
            other = browser.new_page()
            try:
                other.goto(hostile_url)
                events = other.evaluate(PROBE_JS, [f"ws://127.0.0.1:{port}/?token=guess", SUBPROTOCOL])
            finally:
                other.close()
        assert "open" not in events and "error" in events, events
    finally:
        page.close()
        page.context.clear_cookies()
        app.close()
