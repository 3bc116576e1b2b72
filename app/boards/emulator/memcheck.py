"""The Cortex-M0+'s alignment rule on the emulated core: memcheck.c, built once with the host's
C compiler and installed as a unicorn memory hook.

Unicorn does not fault an unaligned halfword or word access on the M0 (QEMU 5 checks alignment
only for exclusive accesses); ARMv6-M HardFaults on every one. A hook in Python would run on
every load and store and halve the emulator's speed (measured: 4.4 -> 2.0 emulated s per CPU s
at 50 Hz SET_TARGETS), so the check is a few lines of C, compiled into the user's own cache folder
(`$XDG_CACHE_HOME/antleg`, never a shared one: a library loaded from it runs as the user), keyed by
the source's hash. Without a C compiler the same check runs in Python, at that cost.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import shutil
import stat
import subprocess
from pathlib import Path

from unicorn import UC_HOOK_MEM_READ, UC_HOOK_MEM_WRITE, UC_MEM_WRITE, Uc, UcError
from unicorn.unicorn_py3.unicorn import uc_hook_h
from unicorn.unicorn_py3.unicorn import uclib as _uclib

__all__ = ["Unaligned"]

SOURCE = Path(__file__).with_name("memcheck.c")


class _State(ctypes.Structure):
    _fields_ = [
        ("address", ctypes.c_uint64),
        ("size", ctypes.c_int32),
        ("type", ctypes.c_int32),
        ("hits", ctypes.c_int32),
        ("reserved", ctypes.c_int32),
        ("stop", ctypes.c_void_p),
    ]


def _ours(path: Path) -> bool:
    """True if `path` exists, is ours and no one else may write it (a library we load runs as us)."""
    try:
        st = path.lstat()
    except OSError:
        return False
    kind_ok = stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)
    return kind_ok and st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def _cache_dir() -> Path | None:
    """The user's own cache folder for the built check (never a shared one such as /tmp), or None."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    cache = Path(base) / "antleg"
    try:
        cache.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    return cache if _ours(cache) else None


@functools.cache
def _library() -> ctypes.CDLL | None:
    """memcheck.c as a shared library (built on first use), or None without a C compiler."""
    source = SOURCE.read_bytes()
    digest = hashlib.sha256(source).hexdigest()[:16]
    cache = _cache_dir()
    if cache is None:
        return None
    lib = cache / f"memcheck-{digest}.so"
    if not _ours(lib):
        cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
        if cc is None:
            return None
        tmp = lib.with_name(f"{lib.name}.{os.getpid()}.tmp")
        flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC"]
        result = subprocess.run([cc, *flags, str(SOURCE), "-o", str(tmp)], capture_output=True, text=True)
        if result.returncode != 0:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            return None
        os.replace(tmp, lib)  # atomic: a second process building at once loses nothing
    return ctypes.CDLL(str(lib))


class Unaligned:
    """The alignment check on a range of one engine; `take()` after each slice."""

    def __init__(self, uc: Uc, begin: int, end: int) -> None:
        lib = _library()
        self._state = _State(stop=ctypes.cast(_uclib.uc_emu_stop, ctypes.c_void_p).value)
        self.native = lib is not None
        """The check runs in C (False: in Python, slower)."""
        kinds = UC_HOOK_MEM_READ | UC_HOOK_MEM_WRITE
        if lib is not None:
            handle = uc_hook_h()
            fn = ctypes.cast(lib.memcheck_hook, ctypes.c_void_p)
            status = _uclib.uc_hook_add(
                uc._uch,
                ctypes.byref(handle),
                kinds,
                fn,
                ctypes.cast(ctypes.pointer(self._state), ctypes.c_void_p),
                ctypes.c_uint64(begin),
                ctypes.c_uint64(end),
            )
            if status:
                raise UcError(status)
        else:
            uc.hook_add(kinds, self._python_hook, begin=begin, end=end)

    def _python_hook(self, uc: Uc, access: int, address: int, size: int, value: int, data: object) -> None:
        if size > 1 and address & (size - 1):
            state = self._state
            state.hits += 1
            if state.hits == 1:
                state.address, state.size, state.type = address, size, access
                uc.emu_stop()

    def hits(self) -> int:
        """Unaligned accesses since the last `take` (0: nothing to say, cheap to ask)."""
        return self._state.hits

    def take(self) -> str | None:
        """The first unaligned access since the last call, in words, or None."""
        state = self._state
        if not state.hits:
            return None
        what = "store" if state.type == UC_MEM_WRITE else "load"
        state.hits = 0
        return f"unaligned {state.size}-byte {what} at {state.address:#010x}"
