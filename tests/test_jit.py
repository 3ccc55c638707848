"""The jit switch and numba's cache invalidation (ahrskit._jit)."""

from __future__ import annotations

import re
from pathlib import Path

from ahrskit import _jit


def _fake_package(root: Path) -> Path:
    (root / "filters").mkdir(parents=True)
    for name in ("_jit.py", "_fastmath.py", "filters/k.py"):
        (root / name).write_text("x = 1\n")
    (root / "cli.py").write_text("y = 1\n")
    return root


def _fake_caches(root: Path) -> list[Path]:
    files = []
    for folder in (root / "__pycache__", root / "filters" / "__pycache__"):
        folder.mkdir(exist_ok=True)
        for suffix in ("nbi", "nbc"):
            f = folder / f"k.run-10.py311.{suffix}"
            f.write_bytes(b"cache")
            files.append(f)
    return files


def test_caches_dropped_when_a_kernel_source_changes(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _fake_package(tmp_path / "pkg")
    caches = _fake_caches(root)
    pyc = root / "__pycache__" / "k.cpython-311.pyc"
    pyc.write_bytes(b"pyc")
    assert _jit.refresh_cache(root)  # no stamp yet: dropped
    assert not any(f.exists() for f in caches) and pyc.exists()
    caches = _fake_caches(root)
    assert not _jit.refresh_cache(root)  # unchanged sources: kept
    assert all(f.exists() for f in caches)
    (root / "cli.py").write_text("y = 2\n")  # not a kernel source: kept
    assert not _jit.refresh_cache(root)
    (root / "filters" / "k.py").write_text("x = 2\n")  # a callee in another file changed
    assert _jit.refresh_cache(root)
    assert not any(f.exists() for f in caches)


def test_caches_under_numba_cache_dir_are_dropped(tmp_path, monkeypatch):
    root = _fake_package(tmp_path / "pkg")
    user = tmp_path / "user" / "some" / "path" / "pkg" / "filters"
    user.mkdir(parents=True)
    f = user / "k.run-10.py311.nbc"
    f.write_bytes(b"cache")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    assert _jit.refresh_cache(root)
    assert not f.exists()


def test_digest_depends_on_text_and_path(tmp_path):
    root = _fake_package(tmp_path / "pkg")
    d0 = _jit.sources_digest(root)
    (root / "filters" / "k.py").rename(root / "filters" / "k2.py")
    assert _jit.sources_digest(root) != d0


def test_every_compiled_module_is_a_kernel_source():
    """A module that compiles kernels outside KERNEL_SOURCES would escape invalidation."""
    covered = set(_jit.kernel_files())
    pattern = re.compile(r"from ahrskit\._(jit|fastmath|simd) import|import numba")
    users = [f for f in _jit.PACKAGE_DIR.rglob("*.py") if pattern.search(f.read_text())]
    assert users
    missing = sorted(str(f.relative_to(_jit.PACKAGE_DIR)) for f in users if f not in covered)
    assert not missing, missing


def test_first_compile_says_so_once_and_a_cache_load_not(tmp_path):
    """One line on stderr while a kernel compiles; nothing when it comes from the cache."""
    import os
    import subprocess
    import sys

    import pytest

    if _jit.JIT_DISABLED:
        pytest.skip("AHRSKIT_DISABLE_JIT is set")
    code = ("import numpy as np; from ahrskit.validation import _sum, _count_beyond; "
            "_sum(np.zeros(3)); _count_beyond(np.zeros(3), 1.0)")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stderr for _ in range(2)]
    assert runs[0].count("ahrskit: compiling kernels") == 1
    assert "compiling" not in runs[1]
