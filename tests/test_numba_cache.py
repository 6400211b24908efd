"""morphquad's numba cache: its own locator, stamped with every kernel module's source, so a
cached kernel whose callee changed in another file is recompiled, never run stale."""

import json
import os
import subprocess
import sys
import textwrap

import numba

from morphquad import _numba_cache
from morphquad.planning.kernels import assembly


def test_locator_claims_only_morphquad_functions(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    py = assembly.problem_kernel.py_func
    loc = _numba_cache.MorphquadCacheLocator.from_function(py, py.__code__.co_filename)
    assert loc is not None
    assert loc.get_cache_path().startswith(str(tmp_path / "morphquad" / f"numba-{numba.__version__}"))
    assert loc.get_source_stamp() == _numba_cache.source_key()

    def outsider():  # defined in the tests folder, not in the package
        return 1

    assert _numba_cache.MorphquadCacheLocator.from_function(outsider, __file__) is None


def test_importing_kernels_leaves_numba_config_alone():
    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")


def test_source_key_covers_every_numba_module(tmp_path, monkeypatch):
    for name, body in (
        ("caller.py", "import numba\n"),
        ("callee.py", "import numba\nX = 1\n"),
        ("plain.py", "Y = 1\n"),
    ):
        (tmp_path / name).write_text(body)
    monkeypatch.setattr(_numba_cache, "_PACKAGE", tmp_path)
    _numba_cache.source_key.cache_clear()
    try:
        k0 = _numba_cache.source_key()
        (tmp_path / "plain.py").write_text("Y = 2\n")
        _numba_cache.source_key.cache_clear()
        assert _numba_cache.source_key() == k0  # no numba in it: not part of the key
        (tmp_path / "callee.py").write_text("import numba\nX = 2\n")
        _numba_cache.source_key.cache_clear()
        assert _numba_cache.source_key() != k0
    finally:
        _numba_cache.source_key.cache_clear()


def _run(script: str, cache: str, key: str | None = None) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    pre = "" if key is None else f"import morphquad._numba_cache as c\nc.source_key = lambda: {key!r}\n"
    out = subprocess.run(
        [sys.executable, "-c", pre + textwrap.dedent(script)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


KERNEL = """
import json
import numpy as np
from morphquad.planning.kernels.maps import time_from_tau
time_from_tau(np.zeros(3))
print(json.dumps({"hits": sum(time_from_tau.stats.cache_hits.values()),
                  "misses": sum(time_from_tau.stats.cache_misses.values())}))
"""


def test_a_changed_stamp_recompiles_and_an_unchanged_one_loads(tmp_path):
    cache = str(tmp_path)
    first = _run(KERNEL, cache)
    assert first["misses"] == 1 and first["hits"] == 0  # compiled and stored
    again = _run(KERNEL, cache)
    assert again["hits"] == 1 and again["misses"] == 0  # loaded from the cache
    stale = _run(KERNEL, cache, key="0123456789abcdef")  # as if a kernel module had changed
    assert stale["misses"] == 1 and stale["hits"] == 0


def test_unwritable_cache_dir_falls_back_to_a_private_temp_folder_not_the_package(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr("tempfile.tempdir", None)
    py = assembly.problem_kernel.py_func
    loc = _numba_cache.MorphquadCacheLocator.from_function(py, py.__code__.co_filename)
    assert loc is not None  # never numba's in-tree locator, which writes into the package
    assert loc.get_cache_path().startswith(str(tmp_path / f"morphquad-numba-{os.getuid()}"))
    assert _numba_cache.is_fallback()
