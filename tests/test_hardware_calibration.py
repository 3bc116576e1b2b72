"""Saving trim and direction back to the leg file: comments survive, bad values never land."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.hardware.calibration import save_calibration
from app.kinematics import Leg
from app.legfile import LegFileError, default_leg_path, load_leg


@pytest.fixture
def leg_file(tmp_path: Path) -> Path:
    path = tmp_path / "leg.toml"
    path.write_text(default_leg_path().read_text())
    return path


def test_trim_and_direction_saved_with_comments(leg_file: Path) -> None:
    original = leg_file.read_text()
    spec = save_calibration(leg_file, 3, trim_us=-12.5, direction=-1)
    assert spec.channel.c3.trim_us == -12.5 and spec.channel.c3.direction == -1
    again = load_leg(leg_file)
    assert again.channel.c3.trim_us == -12.5 and again.channel.c3.direction == -1
    assert again.channel.c1 == load_leg(default_leg_path()).channel.c1
    text = leg_file.read_text()
    comments = [line.strip() for line in original.splitlines() if line.strip().startswith("#")]
    assert comments and all(c in text for c in comments)
    assert "# servo degrees per input-shaft degree" in text
    # Only the two values changed: the line count and the other lines are the same.
    changed = [(a, b) for a, b in zip(original.splitlines(), text.splitlines(), strict=True) if a != b]
    assert sorted(b for _, b in changed) == ["direction = -1", "trim_us = -12.5"]
    # And the leg uses it: channel 3 now runs the other way about its trimmed centre.
    assert Leg(again).pulses_us([0, 0, 0.1, 0])[2] < 1500.0 - 12.5


def test_one_value_at_a_time(leg_file: Path) -> None:
    save_calibration(leg_file, 1, trim_us=7)
    save_calibration(leg_file, 1, direction=-1)
    c1 = load_leg(leg_file).channel.c1
    assert (c1.trim_us, c1.direction) == (7.0, -1)


def test_invalid_result_is_refused_and_file_untouched(leg_file: Path) -> None:
    before = leg_file.read_bytes()
    # 1500 + 450 lies beyond max_pulse_us = 1900: parse_leg refuses it.
    with pytest.raises(LegFileError, match="trim_us"):
        save_calibration(leg_file, 2, trim_us=450.0)
    assert leg_file.read_bytes() == before
    with pytest.raises(ValueError, match="direction"):
        save_calibration(leg_file, 2, direction=0)
    with pytest.raises(ValueError, match="channel"):
        save_calibration(leg_file, 5, trim_us=1.0)
    with pytest.raises(ValueError, match="finite"):
        save_calibration(leg_file, 1, trim_us=float("nan"))
    assert leg_file.read_bytes() == before
    assert [p.name for p in leg_file.parent.iterdir()] == ["leg.toml"]  # no temporary left behind


def test_missing_channel_table_is_created(tmp_path: Path) -> None:
    path = tmp_path / "short.toml"
    path.write_text('# my leg\nname = "short"\n\n[geometry]\nfemur_mm = 30.0  # longer femur\n')
    spec = save_calibration(path, 4, trim_us=3.0)
    assert spec.channel.c4.trim_us == 3.0 and spec.channel.c4.controller_channel == 3
    text = path.read_text()
    assert "# my leg" in text and "# longer femur" in text
    assert load_leg(path).geometry.femur_mm == 30.0


def test_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(LegFileError, match="cannot read"):
        save_calibration(tmp_path / "nope.toml", 1, trim_us=1.0)
    broken = tmp_path / "broken.toml"
    broken.write_text("[channel.1\n")
    with pytest.raises(LegFileError, match="not valid TOML"):
        save_calibration(broken, 1, trim_us=1.0)
