"""The compiled-program cache: stored and reused, keyed on what is baked in, damaged entries
rebuilt, and off on request. Results are compared with a run that never touched the cache."""

from __future__ import annotations

import numpy as np
import pytest

import metriplectic as mp
from metriplectic import _cache
from metriplectic.cli import main
from metriplectic.zoo.rigid_body import free_top_solution, rigid_body


@pytest.fixture
def cache(program_cache):
    """An empty cache directory and an empty in-memory table of programs (conftest)."""
    return program_cache


def _toy(counter):
    def build():
        counter.append(1)
        return lambda x, y: (x * y + 1.0,)

    return build


def test_program_is_stored_then_loaded_not_rebuilt(cache, monkeypatch):
    calls = []
    args = (np.arange(3.0), np.full(3, 2.0))
    (out,) = _cache.compiled("toy", _toy(calls), args, key={"k": 1})(*args)
    assert calls == [1] and len(list(cache.iterdir())) == 1
    monkeypatch.setattr(_cache, "_memory", {})  # a new process: only the file is left
    (again,) = _cache.compiled("toy", _toy(calls), args, key={"k": 1})(*args)
    assert calls == [1]  # loaded, not rebuilt
    np.testing.assert_array_equal(np.asarray(again), np.arange(3.0) * 2 + 1)
    np.testing.assert_array_equal(np.asarray(out), np.asarray(again))


def test_key_covers_options_and_shapes(cache):
    calls = []
    _cache.compiled("toy", _toy(calls), (np.ones(3), np.ones(3)), key={"k": 1})
    _cache.compiled("toy", _toy(calls), (np.ones(3), np.ones(3)), key={"k": 2})
    _cache.compiled("toy", _toy(calls), (np.ones(4), np.ones(4)), key={"k": 1})
    assert len(calls) == 3 and len(list(cache.iterdir())) == 3


@pytest.mark.parametrize("damage", ["garbage", "truncated", "flipped"])
def test_damaged_entry_is_rebuilt_silently(cache, monkeypatch, damage):
    calls = []
    args = (np.arange(3.0), np.full(3, 2.0))
    _cache.compiled("toy", _toy(calls), args, key=None)
    (path,) = cache.iterdir()
    data = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not a program")
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    else:
        path.write_bytes(data[:-100] + bytes(b ^ 0xFF for b in data[-100:]))
    monkeypatch.setattr(_cache, "_memory", {})
    (out,) = _cache.compiled("toy", _toy(calls), args, key=None)(*args)
    assert calls == [1, 1]  # rebuilt
    np.testing.assert_array_equal(np.asarray(out), np.arange(3.0) * 2 + 1)
    assert path.read_bytes().startswith(_cache.FORMAT) and path.stat().st_size > 1000


def test_identity_follows_code_and_closures():
    def make(c):
        return lambda z, p: c * z

    assert _cache.identity(make(1.0)) == _cache.identity(make(1.0))
    assert _cache.identity(make(1.0)) != _cache.identity(make(2.0))  # closure value
    assert _cache.identity(lambda z, p: z + 1) != _cache.identity(lambda z, p: z - 1)  # code
    a, b = rigid_body((10, 5, 1), 0.1), rigid_body((10, 5, 1), 0.1,
                                                   casimir=lambda x: x, k=0.1)
    assert _cache.identity(a) != _cache.identity(b)


def test_integrate_from_the_cache_equals_a_run_without_it(cache, monkeypatch):
    system = rigid_body((10.0, 5.0, 1.0), 0.1)
    L0 = np.array([0.1, 1.0, 0.1])
    _cache.set_enabled(False)
    try:
        plain = mp.integrate(system, L0, 5.0, n_save=10)
    finally:
        _cache.set_enabled(None)
    assert not cache.exists()  # disabled: nothing written
    monkeypatch.setattr(_cache, "_memory", {})
    first = mp.integrate(system, L0, 5.0, n_save=10)
    assert len(list(cache.iterdir())) == 2  # the initial check and the solve
    monkeypatch.setattr(_cache, "_memory", {})
    loaded = mp.integrate(system, L0, 5.0, n_save=10)
    for traj in (first, loaded):
        np.testing.assert_array_equal(traj.z, plain.z)
        np.testing.assert_array_equal(traj.energy, plain.energy)
        assert traj.stats["steps"] == plain.stats["steps"]
    # other parameter values reuse the same programs and give their own (physical) answer:
    # the free top (gain 0) follows its closed-form elliptic-function solution
    monkeypatch.setattr(_cache, "_memory", {})
    inertia = (12.0, 4.0, 2.0)
    free = mp.integrate(rigid_body(inertia, 0.0), L0, 5.0, n_save=10)
    assert len(list(cache.iterdir())) == 2
    exact = free_top_solution(inertia, L0, free.t)
    assert np.max(np.abs(free.z - exact)) < 1e-9
    assert np.max(np.abs(loaded.z - exact)) > 1e-3  # a stale program would fail one of these


def test_no_cache_flag_and_environment_write_nothing(cache, monkeypatch, capsys):
    argv = ["simulate", "rigid-body", "--t-end", "1", "--n-save", "2", "--json"]
    assert main(argv + ["--no-cache"]) == 0
    assert main(["--no-cache"] + argv) == 0
    monkeypatch.setenv(_cache.ENV_DISABLE, "1")
    assert main(argv) == 0
    assert not cache.exists()
    monkeypatch.delenv(_cache.ENV_DISABLE)
    assert main(argv) == 0
    assert cache.exists() and any(cache.iterdir())


def _entry_sizes(cache):
    return {p.name: p.stat().st_size for p in cache.glob("*.xla")}


def test_cache_is_bounded_least_recently_used_first(cache, monkeypatch):
    import os

    calls = []
    args = [(np.full(k, 1.0), np.full(k, 2.0)) for k in (3, 4, 5)]
    _cache.compiled("toy", _toy(calls), args[0], key=0)
    _cache.compiled("toy", _toy(calls), args[1], key=0)
    files = sorted(cache.glob("*.xla"), key=lambda p: p.stat().st_mtime)
    assert len(files) == 2
    for i, path in enumerate(files):  # distinct ages, the first entry the oldest
        os.utime(path, (1e9 + i, 1e9 + i))
    first, second = files
    # loading the oldest entry in a new process makes it the most recently used ...
    monkeypatch.setattr(_cache, "_memory", {})
    _cache.compiled("toy", _toy(calls), args[0], key=0)
    assert calls == [1, 1]
    # ... so a bound that holds two entries drops the other one when a third is written
    biggest = max(_entry_sizes(cache).values())
    monkeypatch.setenv(_cache.ENV_MAX_MB, str(2.5 * biggest / 1e6))
    _cache.compiled("toy", _toy(calls), args[2], key=0)
    left = set(p.name for p in cache.glob("*.xla"))
    assert first.name in left and second.name not in left and len(left) == 2
    assert sum(_entry_sizes(cache).values()) <= 2.5 * biggest
    # a bound of zero keeps only the entry just written
    monkeypatch.setenv(_cache.ENV_MAX_MB, "0")
    monkeypatch.setattr(_cache, "_memory", {})
    _cache.compiled("toy", _toy(calls), args[1], key=1)
    assert len(list(cache.glob("*.xla"))) == 1


@pytest.mark.parametrize("bad", ["abc", "-1", "inf", "nan"])
def test_bad_cache_bound_is_named(cache, monkeypatch, bad):
    monkeypatch.setenv(_cache.ENV_MAX_MB, bad)
    with pytest.raises(ValueError, match=_cache.ENV_MAX_MB):
        _cache.compiled("toy", _toy([]), (np.ones(3), np.ones(3)), key=0)


def test_entry_that_loads_but_cannot_run_is_rebuilt(cache, monkeypatch):
    calls = []
    args = (np.arange(3.0), np.full(3, 2.0))
    _cache.compiled("toy", _toy(calls), args, key=0)
    (path,) = cache.iterdir()
    monkeypatch.setattr(_cache, "_memory", {})  # a new process ...

    def broken(*a):  # ... whose stored program deserialises but fails when run
        raise RuntimeError("NOT_FOUND: Function pad_concatenate_fusion not found")

    monkeypatch.setattr(_cache, "_read", lambda p, n: broken)
    (out,) = _cache.compiled("toy", _toy(calls), args, key=0)(*args)
    np.testing.assert_array_equal(np.asarray(out), np.arange(3.0) * 2 + 1)
    assert calls == [1, 1]  # rebuilt, and the answer came from the rebuilt program
    assert path.exists()  # and stored again in place of the broken entry
    (again,) = _cache.compiled("toy", _toy(calls), args, key=0)(*args)
    assert calls == [1, 1]  # the rebuilt program now serves the process


def test_a_stored_program_with_a_dense_solve_runs_in_a_fresh_process(tmp_path):
    """The discrete-gradient LU solve, stored by one process, loaded and run by the next.

    A fresh process that loads it has lowered no linear-algebra operation, so JAX's LAPACK
    kernels are not yet registered; the cache registers them before the program runs (without
    that the second process crashed with a segmentation fault). Both processes give the same
    trajectory as a run that never touched the cache.
    """
    import os
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, metriplectic as mp\n"
        "from metriplectic.zoo.rigid_body import rigid_body\n"
        "t = mp.integrate(rigid_body((10.0, 5.0, 1.0), 0.1), [0.1, 1.0, 0.1], 2.0,\n"
        "                 method='discrete-gradient', dt=0.1, n_save=4)\n"
        "np.save(sys.argv[1], t.z)\n"
    )
    env = dict(os.environ, **{_cache.ENV_DIR: str(tmp_path / "c")})
    env.pop(_cache.ENV_DISABLE, None)
    outs = []
    for i, disabled in enumerate(("1", "0", "0")):  # no cache, store, load
        out = tmp_path / f"z{i}.npy"
        proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True,
                              text=True, env=dict(env, **{_cache.ENV_DISABLE: disabled}))
        assert proc.returncode == 0, (i, proc.returncode, proc.stderr[-2000:])
        outs.append(np.load(out))
    stored = [p for p in (tmp_path / "c" / "programs").iterdir() if p.name.startswith("dg-solve")]
    assert stored
    np.testing.assert_array_equal(outs[1], outs[0])
    np.testing.assert_array_equal(outs[2], outs[0])
    # the stored file says it calls LAPACK, so that its loader binds the kernels first
    assert all(_header(p)["lapack"] for p in stored)


def _header(path) -> dict:
    import json

    data = path.read_bytes()[len(_cache.FORMAT):]
    return json.loads(data[:data.index(b"\n")])


def test_only_a_program_that_calls_lapack_is_marked_so():
    """A stored program is marked as calling LAPACK exactly when its compiled code does (only
    then does loading it import JAX's linear algebra, 0.2 s)."""
    import jax
    import jax.numpy as jnp

    a, b = jnp.eye(3) * 2.0, jnp.ones(3)
    solve = jax.jit(jnp.linalg.solve).lower(a, b).compile()
    plain = jax.jit(lambda a, b: a @ b + jnp.sin(b)).lower(a, b).compile()
    assert _cache._calls_lapack(solve) and not _cache._calls_lapack(plain)
