"""numba's cache degrades: an unusable directory or a damaged file costs a compile and one line, never a command.

The choke point is ``mjtrack.support._jit._degrade``. A Hypothesis property damages a cached function's index or
entry in each way (truncated anywhere, a bit flipped, emptied, overwritten with noise, another numba's
version header) and holds a fresh process to the right answer, one line naming the file, and exit 0;
the cache then heals, so the next process loads it silently.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import ROOT

# A compiled function of mjtrack's kind (njit from _jit), in a module of its own so that its cache is small.
MODULE = '''
from mjtrack.support._jit import njit


@njit
def triple(x):
    return 3.0 * x
'''
CALL = "import sys; sys.path.insert(0, sys.argv[1]); import cached_triple as m; print(m.triple(2.0))"


def _call(where: Path, cache: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    env.pop("MJTRACK_NO_JIT", None)
    return subprocess.run([sys.executable, "-c", CALL, str(where)], env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def cached(tmp_path_factory):
    where = tmp_path_factory.mktemp("module")
    (where / "cached_triple.py").write_text(MODULE)
    cache = tmp_path_factory.mktemp("cache")
    first = _call(where, cache)
    assert first.returncode == 0 and first.stdout.split() == ["6.0"], first.stderr
    files = {f.suffix: f for f in cache.rglob("*") if f.suffix in (".nbi", ".nbc")}
    assert (files[".nbc"].parent / (files[".nbc"].name + ".sha256")).is_file()
    assert set(files) == {".nbi", ".nbc"}
    return where, cache, {k: f.read_bytes() for k, f in files.items()}, files


def _damage(data: bytes, how: str, at: float, bit: int) -> bytes:
    i = min(len(data) - 1, int(at * len(data)))
    if how == "truncate":
        return data[:i]
    if how == "flip":
        return data[:i] + bytes([data[i] ^ (1 << bit)]) + data[i + 1:]
    if how == "empty":
        return b""
    if how == "noise":
        return bytes((31 * j + bit) % 256 for j in range(len(data)))
    return b"\x80\x04\x95garbage" + data[i:]  # a header that is not numba's pickle


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from([".nbi", ".nbc"]), how=st.sampled_from(["truncate", "flip", "empty", "noise", "header"]),
       at=st.floats(0.0, 1.0), bit=st.integers(0, 7))
def test_a_damaged_cache_file_is_a_compile_and_one_line(cached, which, how, at, bit):
    where, cache, good, files = cached
    damaged = _damage(good[which], how, at, bit)
    files[which].write_bytes(damaged)
    try:
        got = _call(where, cache)
        assert got.returncode == 0 and got.stdout.split() == ["6.0"], got.stderr
        lines = got.stderr.splitlines()
        # An entry carries its checksum, so any damage to it is seen; a flipped bit of the index that still
        # unpickles (a byte of a string numba never compares) is no damage it sees: no line then.
        assert len(lines) <= 1 and "Traceback" not in got.stderr, got.stderr
        if how in ("truncate", "empty", "header") or which == ".nbc":
            assert len(lines) == 1 and lines[0].startswith("mjtrack: numba's cache") and "unreadable" in lines[0]
        again = _call(where, cache)  # healed: written over by the compile
        assert again.returncode == 0 and again.stdout.split() == ["6.0"] and again.stderr == "", again.stderr
    finally:
        for k, f in files.items():
            f.write_bytes(good[k])


@pytest.mark.parametrize("which", [".nbi", ".nbc", ".nbc.sha256"])
@pytest.mark.parametrize("kind", ["fifo", "link to a fifo", "directory"])
def test_a_cache_file_that_is_not_a_file_is_a_compile_and_one_line_not_a_hang(cached, tmp_path, which, kind):
    # The fifth pass: a FIFO in place of the loop's index hung every command in numba's open(), where SIGTERM
    # and SIGINT could not stop it. Each file of an entry, replaced by what is not a regular file.
    where, cache, good, files = cached
    path = files[".nbi"] if which == ".nbi" else files[".nbc"].parent / (files[".nbc"].name + which[4:])
    saved = path.read_bytes()
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        os.mkfifo(tmp_path / "fifo")
        path.symlink_to(tmp_path / "fifo")
    try:
        got = _call(where, cache, timeout=120)  # a compile of one function takes a few seconds here
        assert got.returncode == 0 and got.stdout.split() == ["6.0"], got.stderr
        lines = got.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("mjtrack: numba's cache") and "unreadable" in lines[0], lines
    finally:
        if path.is_dir() and not path.is_symlink():
            path.rmdir()
        elif os.path.lexists(path):
            path.unlink()
        path.write_bytes(saved)
        for k, f in files.items():
            f.write_bytes(good[k])


@pytest.mark.parametrize("kind", ["a file in the way", "under a file"])
def test_an_unusable_cache_directory_gives_way_to_a_private_one(tmp_path, kind):
    # A cache directory numba cannot write made it refuse to compile ("no locator available"), or a traceback.
    blocker = tmp_path / "blocker"
    blocker.write_text("not a directory")
    cache = blocker if kind == "a file in the way" else blocker / "cache"
    where = tmp_path / "m"
    where.mkdir()
    (where / "cached_triple.py").write_text(MODULE)
    code = CALL + "; import os; print(os.environ['NUMBA_CACHE_DIR'])"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    got = subprocess.run([sys.executable, "-c", code, str(where)], env=env, capture_output=True, text=True, timeout=300)
    assert got.returncode == 0, got.stderr
    value, private = got.stdout.split()
    assert value == "6.0" and private != str(cache)
    assert not os.path.exists(private)  # the private cache was this process's, and went with it
    lines = got.stderr.splitlines()
    assert len(lines) == 1 and f"numba's cache directory {cache} is unusable" in lines[0], got.stderr
    assert blocker.read_text() == "not a directory"


def test_a_change_numba_would_not_notice_is_seen_by_the_entrys_checksum(cached):
    # A flipped bit numba unpickles without complaint (here in the source annotation an entry carries; in machine
    # code it was a segfault) is damage only the checksum sees: one line, a compile, the right answer.
    where, cache, good, files = cached
    data = good[".nbc"]
    i = data.index(b"return 3.0 * x") + 3  # a letter of the annotation: the pickle still loads
    files[".nbc"].write_bytes(data[:i] + bytes([data[i] ^ 1]) + data[i + 1:])
    try:
        got = _call(where, cache)
        assert got.returncode == 0 and got.stdout.split() == ["6.0"], got.stderr
        lines = got.stderr.splitlines()
        assert len(lines) == 1 and "unreadable" in lines[0] and "ValueError" in lines[0], got.stderr
    finally:
        files[".nbc"].write_bytes(good[".nbc"])
