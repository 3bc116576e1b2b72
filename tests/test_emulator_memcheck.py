"""The emulator's compiled C libraries are loaded only from the user's own, private cache folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from app.boards.emulator import native


def test_the_cache_is_the_users_own_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    cache = native._cache_dir()
    assert cache == tmp_path / "antleg"
    assert cache.stat().st_mode & 0o077 == 0


def test_a_folder_others_may_write_is_never_used(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shared = tmp_path / "antleg"
    shared.mkdir()
    shared.chmod(0o777)  # as /tmp is: anyone could plant a library there
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert native._cache_dir() is None


def test_a_library_someone_else_planted_is_not_taken(tmp_path: Path) -> None:
    planted = tmp_path / "memcheck.so"
    planted.write_bytes(b"\x7fELF")
    assert native._ours(planted)
    planted.chmod(0o666)
    assert not native._ours(planted)
    planted.chmod(0o644)
    link = tmp_path / "link.so"
    link.symlink_to(planted)
    assert not native._ours(link)
    if os.getuid() == 0:  # root can hand the file to another user, as a planted one would be
        os.chown(planted, 12345, 12345)
        assert not native._ours(planted)
