"""The compiled batch helper's cache: private, verified before loading, rebuilt when bad, loud when missing."""

from __future__ import annotations

import os
import stat
import warnings

import pytest

from pyco import fmi


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PYCO_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("CC", raising=False)
    fmi._batch_helper.cache_clear()
    yield tmp_path / "cache"
    fmi._batch_helper.cache_clear()


def _lib(cache):
    (lib,) = cache.glob("step_batch-*.so")
    return lib


def test_the_cache_is_private(cache):
    assert fmi._batch_helper() is not None
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700


@pytest.mark.parametrize("damage", ["truncate", "garbage", "tamper"])
def test_a_bad_cached_library_is_rebuilt_not_loaded(cache, damage):
    assert fmi._batch_helper() is not None
    lib = _lib(cache)
    good = lib.read_bytes()
    bad = {"truncate": good[: len(good) // 3],  # loading this one crashed with SIGBUS
           "garbage": b"not a library at all",
           "tamper": good[:-1] + bytes([good[-1] ^ 1])}[damage]  # loads, but is not the one we built
    # a new file in its place (as another process would leave it): this process has the old one mapped
    (cache / "damaged").write_bytes(bad)
    os.replace(cache / "damaged", lib)
    fmi._batch_helper.cache_clear()
    helper = fmi._batch_helper()
    assert helper is not None and helper.pyco_step_batch
    assert lib.read_bytes() == good  # rebuilt (the same compiler gives the same bytes)


def test_cc_with_flags_works(cache, monkeypatch):
    monkeypatch.setenv("CC", "gcc -O1 -g0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fmi._batch_helper() is not None


def test_a_failing_build_is_reported_once_with_its_cost(cache, monkeypatch):
    monkeypatch.setenv("CC", "gcc -no-such-flag-for-pyco")
    with pytest.warns(RuntimeWarning, match="4.5x slower") as record:
        assert fmi._batch_helper() is None
        assert fmi._batch_helper() is None
    assert len(record) == 1 and "gcc -no-such-flag-for-pyco failed" in str(record[0].message)


_COST = "batches step in a Python loop instead, about 4.5x slower per batch step"


def _fake_compiler(tmp_path, body: str):
    cc = tmp_path / "fake-cc"
    cc.write_text(body)
    cc.chmod(0o755)
    return str(cc)


@pytest.mark.parametrize("body, last", [
    ("#!/bin/sh\necho 'first line' >&2\necho 'fatal: the last line' >&2\nexit 1\n", "fatal: the last line"),
    ("#!/bin/sh\necho 'said on stdout only'\nexit 1\n", "said on stdout only"),
    ("#!/bin/sh\nexit 1\n", "no output"),
])
def test_a_failing_compiler_is_quoted_by_its_last_line(cache, monkeypatch, tmp_path, body, last):
    cc = _fake_compiler(tmp_path, body)
    monkeypatch.setenv("CC", cc)
    with pytest.warns(RuntimeWarning) as record:
        assert fmi._batch_helper() is None
    assert str(record[0].message) == (f"pyco: the compiled batch helper is not available ({cc} failed: {last}); "
                                      + _COST)
    # attributed to whoever asked for the helper, not to pyco's own line (not compared with this file:
    # under mutmut's instrumentation one more frame sits between)
    assert not record[0].filename.endswith(("pyco/fmi.py", "pyco/fmi3.py"))


def test_a_compiler_that_cannot_be_executed_is_named(cache, monkeypatch, tmp_path):
    cc = _fake_compiler(tmp_path, "not a program\n")  # executable, but neither ELF nor script: exec fails
    monkeypatch.setenv("CC", cc)
    with pytest.warns(RuntimeWarning) as record:
        assert fmi._batch_helper() is None
    assert str(record[0].message).startswith(f"pyco: the compiled batch helper is not available ({cc} could not be "
                                             "run: [Errno 8] Exec format error")


def test_a_foreign_cache_directory_is_refused(cache, monkeypatch):
    if os.getuid() != 0:
        pytest.skip("needs root to make a directory owned by someone else")
    cache.mkdir(parents=True)
    os.chown(cache, 12345, 12345)
    with pytest.raises(PermissionError, match="another user"):
        fmi.private_cache_dir()
