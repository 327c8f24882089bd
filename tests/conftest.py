"""Shared test helpers: float64 everywhere, an independent servo-motor field, scipy references."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

# The suite compiles some hundreds of small programs and runs each briefly, so most of its time
# is XLA compiling. XLA's classic CPU code generator compiles in about half the time of its
# default MLIR fusion emitters, for slower code (1.8 times, measured on the ensemble loop), with
# the same semantics: the tests use it (their subprocesses inherit it). The benchmarks and the
# library never set it. METRIPLECTIC_TEST_DEFAULT_XLA=1 runs the suite with XLA's defaults.
#
# On top of it, the tests compile with JAX's "disable most optimizations" option (LLVM's
# optimisation level 0 and no expensive LLVM passes, for each compilation; the environment
# variable is inherited by the commands the tests run as subprocesses): the Landau
# discrete-gradient step (bkw2d, n = 10) compiles in 0.4 of the processor time (20 s against
# 52 s) and runs 3 times slower, which is a gain for a suite that runs each program briefly.
# Its results differ from the optimised programs' at round-off (another vectorisation of the
# same sums), so a test that recomputes numbers printed in docs/ to their last digit
# (round-off-sized residuals and tolerance-sized errors among them) is marked
# ``@pytest.mark.optimized``: it compiles with the optimisations, as docs/tables.py does
# (the fixture ``_optimized_compiles`` below). METRIPLECTIC_TEST_OPTIMIZED=1 compiles the whole
# suite optimised (only the code generator chosen above), METRIPLECTIC_TEST_DEFAULT_XLA=1 with
# XLA's defaults throughout.
TEST_XLA_FLAGS = {"xla_cpu_use_fusion_emitters": "false"}
#: JAX's option (environment variable) for the tests' cheaper compilations.
UNOPTIMIZED = "JAX_DISABLE_MOST_OPTIMIZATIONS"
if not os.environ.get("METRIPLECTIC_TEST_DEFAULT_XLA"):
    _flags = os.environ.get("XLA_FLAGS", "")
    for _name, _value in TEST_XLA_FLAGS.items():
        if _name not in _flags:
            _flags = f"{_flags} --{_name}={_value}".strip()
    os.environ["XLA_FLAGS"] = _flags
    if not os.environ.get("METRIPLECTIC_TEST_OPTIMIZED"):
        os.environ.setdefault(UNOPTIMIZED, "1")

import jax  # noqa: E402  (after XLA_FLAGS)
import jax.monitoring  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
# The test process never reads or writes JAX's persistent compilation cache (the command line
# turns it on for its own processes): a suite compiles hundreds of programs, and a test must not
# depend on what an earlier run left on disk.
jax.config.update("jax_enable_compilation_cache", False)
# Nor does it share the library's compiled-program cache with other runs: one directory per test
# session (its child processes inherit it), removed at exit, unless one is chosen explicitly.
if not os.environ.get("METRIPLECTIC_CACHE_DIR"):
    _SESSION_CACHE = tempfile.mkdtemp(prefix="metriplectic-test-programs-")
    os.environ["METRIPLECTIC_CACHE_DIR"] = _SESSION_CACHE
    atexit.register(shutil.rmtree, _SESSION_CACHE, ignore_errors=True)

EPS = np.finfo(float).eps

#: At most this many test workers (``-n auto``): each holds its own JAX and compiled programs.
MAX_WORKERS = 8


def pytest_xdist_auto_num_workers(config):
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


#: Test files of the longest total time, longest first (measured with ``--durations``). The
#: workers take whole files (``--dist loadfile``) in collection order as they become free, so
#: these are collected first: the long files start at once, side by side, and the many short
#: ones fill in after them (longest-first scheduling), instead of a long file starting last.
LONG_FILES = ("test_observables.py", "test_learn.py", "test_docs_tables.py", "test_euler.py",
              "test_euler_example.py", "test_vlasov.py", "test_attractors_cli.py",
              "test_notebooks.py", "test_landau.py", "test_control.py", "test_zoo_thermo.py",
              "test_discrete_gradient.py", "test_figures.py", "test_fluids.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files stay whole


_COMPILES: list[float] = []


def _on_compile(event: str, duration: float, **kwargs) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILES.append(duration)


jax.monitoring.register_event_duration_secs_listener(_on_compile)


def compiles(fn):
    """``(fn(), number of XLA compilations it made)``."""
    before = len(_COMPILES)
    out = fn()
    return out, len(_COMPILES) - before


def docs_tables():
    """The module docs/tables.py (the generators and the comparison of the docs' tables)."""
    import importlib.util
    import sys
    from pathlib import Path

    if "docs_tables" not in sys.modules:
        path = Path(__file__).resolve().parents[1] / "docs" / "tables.py"
        spec = importlib.util.spec_from_file_location("docs_tables", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules["docs_tables"] = module
        spec.loader.exec_module(module)
    return sys.modules["docs_tables"]


def servo_field(inertia, gain):
    """The seed paper's MSM equation of motion written out by hand (not through the library)."""
    I = np.asarray(inertia, dtype=float)

    def f(t, L):
        w = L / I
        return np.cross(L, w) + gain * ((w @ w) * L - (L @ w) * w)

    return f


def dop853(f, y0, t_eval, rtol=1e-13, atol=1e-15):
    """scipy's DOP853 at tight tolerances: the independent reference."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(f, (0.0, float(t_eval[-1])), np.asarray(y0, float), method="DOP853",
                    rtol=rtol, atol=atol, t_eval=t_eval)
    assert sol.success
    return sol.y.T


def loglog_slope(h, err, floor=1e-13):
    """Least-squares slope of log(err) against log(h), dropping points at the round-off floor."""
    h, err = np.asarray(h, float), np.asarray(err, float)
    keep = err > floor
    assert keep.sum() >= 3, f"too few points above the round-off floor: {err}"
    return float(np.polyfit(np.log(h[keep]), np.log(err[keep]), 1)[0])


def largest_intermediate(fn, *args) -> int:
    """Largest number of elements of any array in the traced program of ``fn`` (no (n, n)?)."""
    import jax.extend

    jaxpr = jax.make_jaxpr(fn)(*args)
    sizes = [0]

    def walk(jp):
        for eqn in jp.eqns:
            for var in eqn.outvars:
                sizes.append(int(np.prod(getattr(var.aval, "shape", ()) or (1,))))
            for sub in jax.extend.core.jaxprs_in_params(eqn.params):
                walk(sub)

    walk(jaxpr.jaxpr)
    return max(sizes)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module.

    Every compiled XLA program keeps its own memory mappings alive; a whole suite compiles
    thousands of them in one process, and without this the last modules' compilations crash
    once the process nears the kernel's limit on mappings (vm.max_map_count, 65530 here).
    """
    yield
    import gc

    jax.clear_caches()
    gc.collect()


#: Whether this session compiles unoptimised (``UNOPTIMIZED`` above), and what a test marked
#: ``optimized`` switched: the variables and the library's table of compiled programs.
_SESSION_UNOPTIMIZED = bool(jax.config.read("jax_disable_most_optimizations"))
_switched: dict = {}


@pytest.fixture(autouse=True)
def _optimized_compiles(request, tmp_path_factory):
    """A test marked ``optimized`` compiles with XLA's optimisations, as the docs' numbers were
    computed: none of the programs compiled before it (unoptimised) is reused, from JAX's
    caches or from the library's compiled-program cache (an empty one of its own), and its
    subprocesses inherit the setting. The next unmarked test switches back (the optimised
    programs left in JAX's caches give the same results to the tests' tolerances)."""
    from metriplectic import _cache

    wanted = _SESSION_UNOPTIMIZED and request.node.get_closest_marker("optimized") is not None
    if wanted and not _switched:
        _switched.update(env={k: os.environ.get(k) for k in (UNOPTIMIZED, _cache.ENV_DIR)},
                         memory=_cache._memory)
        os.environ[UNOPTIMIZED] = "0"
        os.environ[_cache.ENV_DIR] = str(tmp_path_factory.mktemp("optimized-programs"))
        _cache._memory = {}
        jax.clear_caches()
        jax.config.update("jax_disable_most_optimizations", False)
    elif not wanted and _switched:
        for key, value in _switched["env"].items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        _cache._memory = _switched["memory"]
        _switched.clear()
        jax.config.update("jax_disable_most_optimizations", True)
    yield


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def program_cache(tmp_path, monkeypatch):
    """An empty compiled-program cache directory (its ``programs`` folder is returned) and an
    empty in-memory table of programs: a test of the cache as a new process would see it."""
    from metriplectic import _cache

    monkeypatch.setenv(_cache.ENV_DIR, str(tmp_path / "c"))
    monkeypatch.delenv(_cache.ENV_DISABLE, raising=False)
    monkeypatch.setattr(_cache, "_memory", {})
    return tmp_path / "c" / "programs"
