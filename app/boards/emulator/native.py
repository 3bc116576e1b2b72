"""The emulator's C parts (memcheck.c, registers.c, exception.c) as shared libraries.

Each C file is built on first use with the host's C compiler into the user's own cache folder
(`$XDG_CACHE_HOME/antleg`, never a shared one such as /tmp: a library loaded from it runs as the
user), keyed by the source's hash, and written atomically; a folder or library that anyone else
could have written is not used. Without a C compiler `native_library` gives None and the
emulator runs those parts in Python.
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

__all__ = ["native_library"]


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
def native_library(source: Path) -> ctypes.CDLL | None:
    """A C file beside this one as a shared library (built on first use, into the user's own
    cache folder, keyed by the source's hash), or None without a C compiler."""
    text = source.read_bytes()
    digest = hashlib.sha256(text).hexdigest()[:16]
    cache = _cache_dir()
    if cache is None:
        return None
    lib = cache / f"{source.stem}-{digest}.so"
    if not _ours(lib):
        cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
        if cc is None:
            return None
        tmp = lib.with_name(f"{lib.name}.{os.getpid()}.tmp")
        flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC"]
        result = subprocess.run([cc, *flags, str(source), "-o", str(tmp)], capture_output=True, text=True)
        if result.returncode != 0:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            return None
        os.replace(tmp, lib)  # atomic: a second process building at once loses nothing
    return ctypes.CDLL(str(lib))
