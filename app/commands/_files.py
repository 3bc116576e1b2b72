"""The files a command writes: checked together before anything runs, written whole or not at all.

Every output option (`--export`, `--record`, `--log`) of every command goes through `plan_outputs`,
which applies one rule before anything is computed or written:

- no two outputs of one command are the same file (a symlink or a hard link to the same file
  counts: existing files are compared by device and inode, others by their resolved path);
- no output is a file the command reads (the log being replayed, the CSV, the leg or robot file),
  not even with `--force`;
- an existing file is refused unless `--force`; a folder, a FIFO, a device or a socket always
  (write to `-` instead of `/dev/stdout`);
- `-` is standard output (never a file named `-`): a text format (CSV) always; a binary format
  (MCAP, PLY, .viser) only when standard output is not a terminal. While an output goes to
  standard output, what the command says for people goes to standard error.

A file written at once (a CSV, a PLY, a recording) is written under a temporary name in its
folder and renamed into place once it is complete, so a failure midway (a full disk, Ctrl-C)
leaves the old file, or none, never half of one. Without `--force` the rename cannot replace a
file that appeared meanwhile (a hard link is made, which fails if the name is taken). A flight
log, written as the run goes so that a killed run leaves it readable at its name, is created
new instead (`Outputs.create`): with `--force` the old file is removed first, never truncated
(a hard link to it elsewhere keeps its contents).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import io
import os
import secrets
import stat
import sys
from collections.abc import Iterable, Iterator, Mapping
from typing import BinaryIO, TextIO

from app.commands.errors import UsageError
from app.textfile import file_kind, shown

__all__ = ["STDOUT", "Output", "Outputs", "Pending", "add_force_argument", "plan_outputs"]

_APPEARED = "appeared while it was being written; not replaced"

STDOUT = "-"
"""The name that means standard output."""


def add_force_argument(parser: argparse.ArgumentParser, *, default: object = False) -> None:
    """`--force`: replace existing output files (never an input of the command)."""
    parser.add_argument(
        "--force",
        action="store_true",
        default=default,
        help="replace output files that exist (without it an existing file is refused)",
    )


@dataclasses.dataclass(frozen=True)
class Output:
    """One output option as given."""

    option: str
    """`--export`, `--record`, `--log`."""
    path: str | None
    """As given (None: not asked for)."""
    binary: bool
    """Not text: refused on a terminal."""
    what: str = "file"
    """The format in words, for the refusal on a terminal ("an MCAP log")."""


@dataclasses.dataclass(frozen=True)
class _Target:
    output: Output
    final: str | None
    """The regular file's resolved path (None: standard output)."""


def _kind(mode: int) -> str | None:
    """`file_kind`, with the way out for the special files a user may have meant as a pipe."""
    why = file_kind(mode)
    special = stat.S_ISFIFO(mode) or stat.S_ISCHR(mode) or stat.S_ISBLK(mode) or stat.S_ISSOCK(mode)
    return f"{why} (use - for standard output)" if special else why


def _key(path: str) -> tuple[object, ...]:
    """What identifies the file `path` names: its inode if it exists, else its resolved path."""
    try:
        info = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", info.st_dev, info.st_ino)


def plan_outputs(
    outputs: Iterable[Output],
    *,
    inputs: Iterable[str | None] = (),
    force: bool = False,
    stdout_for: str | None = None,
) -> Outputs:
    """The outputs checked against the rule of the module docstring; UsageError (one line) if not.

    `inputs`: the files the command reads (None ignored); `stdout_for`: the option that already
    prints data on standard output (`--json`), if given.
    """
    asked = [o for o in outputs if o.path is not None]
    read = {}
    for name in inputs:
        if name and name != STDOUT:
            with contextlib.suppress(OSError, ValueError):
                info = os.stat(name)
                read[("inode", info.st_dev, info.st_ino)] = name
    seen: dict[tuple[object, ...], Output] = {}
    targets: dict[str, _Target] = {}
    for out in asked:
        assert out.path is not None
        label = f"{out.option} {shown(out.path)}"
        if out.path == STDOUT:
            key: tuple[object, ...] = ("stdout",)
            if stdout_for:
                raise UsageError(f"{out.option} -: standard output is already {stdout_for}'s; name a file")
            if out.binary and _isatty():
                raise UsageError(
                    f"{out.option} -: {out.what} is binary and standard output is a terminal "
                    "(pipe it, or name a file)"
                )
            final = None
        else:
            with contextlib.suppress(OSError, ValueError):  # (_check_file says what is wrong)
                if (inode := _key(out.path)) in read:
                    raise UsageError(
                        f"{label}: is {shown(read[inode])}, which this command reads; name another file"
                    )
            final, key = _check_file(out, label, force=force)
        if key in seen:
            other = seen[key]
            same = "standard output" if final is None else "the same file"
            raise UsageError(
                f"{label}: {same} as {other.option} {shown(other.path or '')}; give each output its own file"
            )
        seen[key] = out
        targets[out.option] = _Target(out, final)
    return Outputs(targets, force=force)


def _check_file(out: Output, label: str, *, force: bool) -> tuple[str, tuple[object, ...]]:
    path = out.path
    assert path is not None
    try:
        key = _key(path)
        try:
            kind = _kind(os.stat(path).st_mode)
            exists = True
        except FileNotFoundError:
            kind, exists = None, False
        final = os.path.realpath(path)
    except (OSError, ValueError) as exc:  # a name too long, an embedded NUL, a loop of links …
        raise UsageError(f"{label}: cannot write: {getattr(exc, 'strerror', None) or exc}") from None
    if kind is not None:
        raise UsageError(f"{label}: cannot write: it {kind}")
    if exists and not force:
        raise UsageError(f"{label}: exists (add --force to replace it)")
    folder = os.path.dirname(final) or "."
    if not os.path.isdir(folder):
        raise UsageError(f"{label}: cannot write: no folder {shown(folder)}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{label}: cannot write in {shown(folder)}: permission denied")
    return final, key


def _isatty() -> bool:
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError):
        return False


class Pending:
    """A file being written under a temporary name: `commit()` puts it in place, `discard()` drops it."""

    def __init__(self, final: str, *, force: bool) -> None:
        self.final = final
        self._force = force
        folder, base = os.path.split(final)
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
        for _ in range(8):
            temp = os.path.join(folder, f"{base}.{secrets.token_hex(4)}.partial")
            try:
                fd = os.open(temp, flags, 0o666)
                break
            except FileExistsError:
                continue
        else:
            raise OSError(errno.EEXIST, "no free temporary name", final)
        os.close(fd)
        self.temp = temp
        self.done = False

    def commit(self) -> None:
        """The temporary file renamed to its final name (without --force: only if still free)."""
        if self.done:
            return
        self.done = True
        if self._force:
            os.replace(self.temp, self.final)
            return
        try:
            os.link(self.temp, self.final)  # fails if the name was taken meanwhile: nothing replaced
        except FileExistsError:
            self._drop()
            raise OSError(errno.EEXIST, _APPEARED, self.final) from None
        except OSError:  # a file system without hard links: check, then rename
            if os.path.lexists(self.final):
                self._drop()
                raise OSError(errno.EEXIST, _APPEARED, self.final) from None
            os.replace(self.temp, self.final)
            return
        self._drop()

    def discard(self) -> None:
        """The temporary file removed; the final name untouched."""
        if not self.done:
            self.done = True
            self._drop()

    def _drop(self) -> None:
        with contextlib.suppress(OSError):
            os.unlink(self.temp)


class _Counted(io.RawIOBase):
    """Standard output as a binary stream that knows its position (MCAP's writer asks `tell()`,
    and a pipe cannot say)."""

    def __init__(self, stream: BinaryIO) -> None:
        super().__init__()
        self._stream = stream
        self.written = 0

    def writable(self) -> bool:
        return True

    def write(self, data: bytes) -> int:  # type: ignore[override]
        self._stream.write(data)
        self.written += len(data)
        return len(data)

    def tell(self) -> int:
        return self.written

    def flush(self) -> None:
        self._stream.flush()

    def close(self) -> None:  # standard output stays open for the rest of the command
        self.flush()


class Outputs:
    """The checked outputs of one command (see `plan_outputs`)."""

    def __init__(self, targets: Mapping[str, _Target], *, force: bool) -> None:
        self._targets = dict(targets)
        self._force = force
        self._stdout: BinaryIO | None = None
        self._text: TextIO | None = None

    def __contains__(self, option: str) -> bool:
        return option in self._targets

    def to_stdout(self, option: str) -> bool:
        """Whether `option` writes to standard output."""
        return option in self._targets and self._targets[option].final is None

    def name(self, option: str) -> str:
        """The output as people read it: its path as given, or "standard output"."""
        t = self._targets[option]
        return "standard output" if t.final is None else shown(t.output.path or "")

    @contextlib.contextmanager
    def people_on_stderr(self) -> Iterator[None]:
        """While an output goes to standard output, what is printed for people goes to stderr."""
        if not any(t.final is None for t in self._targets.values()):
            yield
            return
        self._stdout = getattr(sys.stdout, "buffer", None)
        self._text = sys.stdout
        sys.stdout.flush()
        with contextlib.redirect_stdout(sys.stderr):
            yield

    def stdout_stream(self) -> BinaryIO:
        """The binary standard output that data goes to (inside `people_on_stderr`); it counts
        the bytes written (`tell()`), a pipe or not."""
        stream = self._stdout if self._text is not None else getattr(sys.stdout, "buffer", None)
        if stream is None:  # standard output replaced by a text stream (an embedding, a test)
            raise UsageError("standard output takes text only here: name a file")
        return _Counted(stream)  # type: ignore[return-value]

    def write(self, option: str, data: bytes | str) -> None:
        """Write `data` (str as UTF-8) whole to `option`'s output.

        Raises:
            UsageError: it cannot be written (one line); the old file, if any, is untouched.
        """
        t = self._targets[option]
        raw = data.encode("utf-8") if isinstance(data, str) else data
        if t.final is None:
            text = self._text if self._text is not None else sys.stdout
            if isinstance(data, str) and getattr(text, "buffer", None) is None:
                text.write(data)
                text.flush()
                return
            stream = self.stdout_stream()
            stream.write(raw)
            stream.flush()
            return
        try:
            pending = self.pending(option)
            try:
                with open(pending.temp, "wb") as fh:
                    fh.write(raw)
                pending.commit()
            except BaseException:
                pending.discard()
                raise
        except OSError as exc:
            raise UsageError(f"{option} {self.name(option)}: cannot write: {exc.strerror or exc}") from None

    def pending(self, option: str) -> Pending:
        """A temporary file for `option`'s output."""
        t = self._targets[option]
        assert t.final is not None, "standard output has no temporary file"
        return Pending(t.final, force=self._force)

    def create(self, option: str) -> str:
        """`option`'s file created new and empty, for a writer that writes as it goes (a log);
        returns its path.

        Raises:
            UsageError: it cannot be created, or (without --force) a file appeared there meanwhile.
        """
        t = self._targets[option]
        assert t.final is not None, "standard output is not created"
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
        try:
            if self._force:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(t.final)  # (checked a regular file: not a folder, not a device)
            os.close(os.open(t.final, flags, 0o666))
        except FileExistsError:
            raise UsageError(f"{option} {self.name(option)}: {_APPEARED}") from None
        except OSError as exc:
            raise UsageError(f"{option} {self.name(option)}: cannot write: {exc.strerror or exc}") from None
        return t.final
