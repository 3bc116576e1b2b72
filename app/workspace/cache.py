"""Results kept in memory per leg-file content, step, θ3 step and reading, and (opt-in) on disk."""

from __future__ import annotations

import hashlib
import math
import os
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.kinematics import Leg
from app.workspace.result import Workspace

_FORMAT = 1  # bump when the algorithm or the cached arrays change
_memory: dict[tuple, object] = {}
_memory_lock = threading.Lock()


def _digest(leg: Leg) -> str:
    return leg.spec.digest or hashlib.sha256(repr(leg.spec).encode()).hexdigest()[:16]


def _key(leg: Leg, step: float, theta3_step: float, what: str) -> tuple:
    return (_FORMAT, _digest(leg), float(f"{step:.9g}"), float(f"{theta3_step:.9g}"), what)


def _cached(key: tuple, make: Callable[[], object]) -> object:
    with _memory_lock:
        hit = _memory.get(key)
    if hit is None:
        hit = make()
        with _memory_lock:
            _memory[key] = hit
    return hit


def cache_dir() -> Path:
    """Where `disk_cache=True` keeps results: `$XDG_CACHE_HOME/antleg` (default `~/.cache/antleg`)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "antleg"


def clear_cache() -> None:
    """Forget every result held in memory (files on disk stay)."""
    with _memory_lock:
        _memory.clear()


def _cache_file(key: tuple) -> Path:
    fmt, digest, step, theta3_step, reading = key
    name = f"workspace-v{fmt}-{digest}-{step:.6g}m-{math.degrees(theta3_step):.6g}deg-{reading}.npz"
    return cache_dir() / name


def _store(key: tuple, ws: Workspace) -> None:
    path = _cache_file(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.{threading.get_ident()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, index_free=ws.index_free, theta3_free=ws.theta3_free, fixed=ws.fixed)
        os.replace(tmp, path)
    except OSError:
        pass  # a cache that cannot be written is only a slower next start


def _load(key: tuple) -> Workspace | None:
    path = _cache_file(key)
    try:
        with np.load(path) as data:
            idx, theta, fixed = data["index_free"], data["theta3_free"], data["fixed"]
    except (OSError, KeyError, ValueError):
        return None
    _, digest, step, theta3_step, reading = key
    ws = Workspace(
        reading=reading,
        step=step,
        theta3_step=theta3_step,
        index_free=idx.astype(np.int32),
        points_free=idx * step,
        theta3_free=theta,
        fixed=fixed.astype(bool),
        digest=digest,
    )
    with _memory_lock:
        _memory[key] = ws
    return ws
