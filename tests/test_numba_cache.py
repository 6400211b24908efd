"""The numba cache folder is keyed by the kernels' source (stale cross-module caches cannot run)."""

import os
import time

import numba

from morphquad import _numba_cache


def test_key_is_stable_and_folder_follows_numba_cache_dir(tmp_path, monkeypatch):
    key = _numba_cache.source_key()
    assert len(key) == 16 and key == _numba_cache.source_key()
    old = tmp_path / "morphquad-0000000000000000"
    old.mkdir()
    (old / ".writable").touch()
    week_ago = time.time() - 8 * 24 * 3600
    os.utime(old / ".writable", (week_ago, week_ago))
    recent = tmp_path / "morphquad-1111111111111111"
    recent.mkdir()
    (recent / ".writable").touch()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    saved = numba.config.CACHE_DIR
    try:
        target = _numba_cache.configure()
        assert target == tmp_path / f"morphquad-{key}" and target.is_dir()
        assert numba.config.CACHE_DIR == str(target)
    finally:
        numba.config.CACHE_DIR = saved
    assert not old.exists() and recent.exists()  # only folders unused for a week are removed


def test_unwritable_cache_dir_keeps_numba_default(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker))
    saved = numba.config.CACHE_DIR
    try:
        assert _numba_cache.configure() is None
        assert numba.config.CACHE_DIR == saved
    finally:
        numba.config.CACHE_DIR = saved
