"""Write a channel's trim and direction back to the leg file, keeping the user's comments.

The file is edited with tomlkit (comments, order and layout survive), the new text is checked
with `app.legfile.parse_leg` before anything is written, and the write is atomic: a rejected
value or a crash never leaves a broken or half-written leg file.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from pathlib import Path

import tomlkit
import tomlkit.items

from app.legfile import LegFile, LegFileError, parse_leg

__all__ = ["save_calibration"]


def save_calibration(
    path: str | Path,
    channel_index_1based: int,
    *,
    trim_us: float | None = None,
    direction: int | None = None,
) -> LegFile:
    """Set `[channel.N]` `trim_us` and/or `direction` in the leg file at `path`.

    Returns the validated leg as now written.

    Raises:
        ValueError: a channel outside 1..4, a non-finite trim or a direction other than ±1.
        LegFileError: the file cannot be read, or the result would not be a valid leg file (for
            example a trim that moves the centre outside [min_pulse_us, max_pulse_us]); the
            file is left untouched.

    Example:
        >>> import pathlib, tempfile
        >>> from app.legfile import default_leg_path
        >>> leg = pathlib.Path(tempfile.mkdtemp()) / "leg.toml"
        >>> _ = leg.write_text(default_leg_path().read_text())
        >>> save_calibration(leg, 2, trim_us=12.5, direction=-1).channel.c2.trim_us
        12.5
        >>> "# servo degrees per input-shaft degree" in leg.read_text()
        True
    """
    if channel_index_1based not in (1, 2, 3, 4):
        raise ValueError(f"channel must be 1..4, got {channel_index_1based}")
    if trim_us is not None and not math.isfinite(trim_us):
        raise ValueError(f"trim_us must be a finite number, got {trim_us}")
    if direction is not None and direction not in (-1, 1):
        raise ValueError(f"direction must be 1 or -1, got {direction}")
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise LegFileError(f"{file}: cannot read leg file: {exc.strerror or exc}") from None
    try:
        doc = tomlkit.parse(text)
    except tomlkit.exceptions.TOMLKitError as exc:
        raise LegFileError(f"{file}: not valid TOML: {exc}") from None

    channels = doc.get("channel")
    if channels is None:
        channels = tomlkit.table(is_super_table=True)
        doc["channel"] = channels
    key = str(channel_index_1based)
    table = channels.get(key)
    if table is None:
        table = tomlkit.table()
        # A new table must still say which controller channel it drives (the default).
        table["controller_channel"] = channel_index_1based - 1
        channels[key] = table
    if trim_us is not None:
        table["trim_us"] = float(trim_us)
    if direction is not None:
        table["direction"] = int(direction)

    new_text = tomlkit.dumps(doc)
    spec = parse_leg(new_text, source=str(file))  # raises before anything is written
    _write_atomic(file, new_text)
    return spec


def _write_atomic(file: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{file.name}.", suffix=".tmp", dir=file.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        with contextlib.suppress(OSError):
            os.chmod(tmp, file.stat().st_mode & 0o7777)
        os.replace(tmp, file)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
