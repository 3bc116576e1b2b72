"""What a URL token is and where one is needed: no viser here, so the CLI can use it lightly.

Example:
    >>> is_loopback("127.0.0.1"), is_loopback("::1"), is_loopback("0.0.0.0")
    (True, True, False)
    >>> len(new_token()) >= TOKEN_MIN_CHARS
    True
"""

from __future__ import annotations

import enum
import hmac
import ipaddress
import re
import secrets
from urllib.parse import parse_qs, urlsplit

__all__ = [
    "NO_TOKEN",
    "TOKEN_MIN_CHARS",
    "AccessError",
    "NoToken",
    "is_loopback",
    "new_token",
    "query_token",
    "required_token",
    "same_token",
]

TOKEN_MIN_CHARS = 16
_TOKEN_CHARS = re.compile(r"[A-Za-z0-9._~-]+")


class AccessError(ValueError):
    """A bad `--allow-origin` or `--token`, told in one line."""


class NoToken(enum.Enum):
    """Asks for no token at all (`--no-token`, loopback only): a value no text can be, so an
    empty or mistyped `--token` is refused as a weak token, never taken for "none"."""

    NO_TOKEN = "no token"


NO_TOKEN = NoToken.NO_TOKEN


def is_loopback(host: str) -> bool:
    """True when `host` (an address or `localhost`) only reaches this machine."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh URL-safe token (256 bits), as Jupyter makes one."""
    return secrets.token_urlsafe(32)


def required_token(host: str, token: str | NoToken | None) -> str | None:
    """The token a server bound to `host` requires: `token` checked, a new one for None, and
    None for `NO_TOKEN` (loopback only). Both the app's server and the Foxglove stream use it.

    Raises:
        AccessError: a token too short or with unsafe characters, or no token beyond loopback.
    """
    if token is NO_TOKEN:
        if not is_loopback(host):
            raise AccessError(f"--no-token is for loopback only: binding {host} needs a token")
        return None
    if token is None:
        return new_token()
    if not _TOKEN_CHARS.fullmatch(token):
        raise AccessError("--token may only hold letters, digits and . _ ~ -")
    if len(token) < TOKEN_MIN_CHARS:
        raise AccessError(f"--token must be at least {TOKEN_MIN_CHARS} characters")
    return token


def query_token(path: str) -> str | None:
    """The `?token=` of a request's path (the last one given), or None.

    Example:
        >>> query_token("/?a=1&token=abc"), query_token("/")
        ('abc', None)
    """
    values = parse_qs(urlsplit(path).query).get("token")
    return values[-1] if values else None


def same_token(given: str | None, expected: str) -> bool:
    """`given` is the token (compared in constant time)."""
    return given is not None and hmac.compare_digest(given.encode(), expected.encode())
