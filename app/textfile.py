"""Reading a small text file a person names (a leg file, a trajectory CSV) without surprises.

`stat` comes first, so a FIFO, a device (`/dev/zero`, a serial port), a socket or a folder is
refused before anything opens it (opening a FIFO blocks, opening a serial port can reset the
board); a regular file is then opened non-blocking, checked again on its descriptor, and read
up to a byte cap. Every failure is a `TextFileError` whose message is one line.

Example:
    >>> read_text("/dev/zero", limit_bytes=1024)
    Traceback (most recent call last):
    ...
    app.textfile.TextFileError: is a character device, not a regular file
"""

from __future__ import annotations

import errno
import os
import stat
from typing import BinaryIO

__all__ = [
    "SpecialFileError",
    "TextFileError",
    "file_kind",
    "open_for_writing",
    "read_bytes",
    "read_text",
    "shown",
    "write_file",
]


class TextFileError(ValueError):
    """The file cannot be read as asked; the message is one line and does not name the file."""


class SpecialFileError(OSError):
    """A FIFO, a device, a socket or a folder where a file to write was meant (an OSError, so the
    handlers of other write failures report it the same way: `strerror` says what it is)."""


def shown(path: str | os.PathLike[str]) -> str:
    """The path as one printable line: control characters (a newline in a name) are escaped.

    Example:
        >>> shown("a\\nb.toml")
        'a\\\\nb.toml'
    """
    text = os.fspath(path)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def file_kind(mode: int) -> str | None:
    """What a non-regular file is, in words; None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return f"is {name}, not a regular file"
    return "is not a regular file"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def read_text(path: str | os.PathLike[str], *, limit_bytes: int) -> str:
    """The UTF-8 text of a regular file of at most `limit_bytes` bytes.

    Raises:
        TextFileError: missing, unreadable, not a regular file, too large, or not UTF-8 text.
    """
    try:
        return read_bytes(path, limit_bytes=limit_bytes).decode("utf-8")
    except UnicodeDecodeError:
        raise TextFileError("not UTF-8 text") from None


def read_bytes(path: str | os.PathLike[str], *, limit_bytes: int) -> bytes:
    """The bytes of a regular file of at most `limit_bytes` bytes.

    Raises:
        TextFileError: missing, unreadable, not a regular file or too large.
    """
    try:
        kind = file_kind(os.stat(path).st_mode)
    except OSError as exc:
        raise TextFileError(_reason(exc)) from None
    except ValueError:  # an embedded NUL byte
        raise TextFileError("not a valid path") from None
    if kind is not None:
        raise TextFileError(kind)
    try:
        # Non-blocking, so that a file swapped for a FIFO after the stat cannot hang the open.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise TextFileError(_reason(exc)) from None
    try:
        info = os.fstat(fd)
        kind = file_kind(info.st_mode)
        if kind is not None:
            raise TextFileError(kind)
        if info.st_size > limit_bytes:
            raise TextFileError(f"{info.st_size} bytes, more than the {limit_bytes} allowed")
        chunks, size = [], 0
        while size <= limit_bytes:
            chunk = os.read(fd, min(1 << 20, limit_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit_bytes:
            raise TextFileError(f"more than the {limit_bytes} bytes allowed")
    except OSError as exc:
        raise TextFileError(_reason(exc)) from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def write_file(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write `data` (str as UTF-8) to a regular file a person named, created or truncated.

    A FIFO, a device, a socket or a folder is refused at once, before anything opens it: opening
    a FIFO for writing blocks until someone reads it, and writing a device does what the device
    does.

    Example:
        >>> write_file("/dev/null", "x")
        Traceback (most recent call last):
        ...
        app.textfile.SpecialFileError: [Errno 22] is a character device, not a regular file: '/dev/null'

    Raises:
        SpecialFileError: `path` is not a regular file.
        OSError: it cannot be written (missing folder, permissions, disk full...).
    """
    with open_for_writing(path) as out:
        out.write(data.encode("utf-8") if isinstance(data, str) else data)


def open_for_writing(path: str | os.PathLike[str]) -> BinaryIO:
    """A regular file a person named, created or truncated, open for writing (binary, blocking).

    The checks of `write_file`, for a caller that writes as it goes (a flight log).

    Raises:
        SpecialFileError: `path` is not a regular file.
        OSError: it cannot be opened.
    """
    try:
        kind = file_kind(os.stat(path).st_mode)
    except FileNotFoundError:
        kind = None
    if kind is not None:
        raise SpecialFileError(errno.EINVAL, kind, os.fspath(path))
    # Non-blocking, so that a FIFO put there after the stat fails (ENXIO) instead of hanging.
    fd = os.open(
        path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0), 0o666
    )
    try:
        kind = file_kind(os.fstat(fd).st_mode)
        if kind is not None:
            raise SpecialFileError(errno.EINVAL, kind, os.fspath(path))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "wb")
    except BaseException:
        os.close(fd)
        raise
