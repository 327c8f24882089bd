"""Labels are not part of a compiled program: two systems that differ only in their name,
description or component names run one program (counted as XLA compilations), while a change
that alters the computation compiles anew. And an executable JAX's own persistent cache hands
back is never stored (it would be stored without its code)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import compiles

import metriplectic as mp
from metriplectic import _cache
from metriplectic.state import StateLayout
from metriplectic.zoo.rigid_body import rigid_body

ROOT = Path(__file__).resolve().parents[1]
def _relabelled(system, **labels):
    kw = dict(names=system.names, name=system.name, description=system.description) | labels
    return mp.MetriplecticSystem(J=system.poisson_fn, G=system.metric_fn, H=system.energy_fn,
                                 S=system.entropy_fn, zeta=float(system.zeta),
                                 params=system.params, **kw)


L0 = np.array([0.1, 1.0, 0.1])


def test_systems_differing_only_in_labels_share_one_program(program_cache):
    a = rigid_body((10.0, 5.0, 1.0), 0.1)
    first, n_first = compiles(lambda: mp.integrate(a, L0, 2.0, n_save=4))
    assert n_first >= 2  # the initial check and the solve (the counter works)
    b = _relabelled(a, names=("La", "Lb", "Lc"), name="spinning top", description="relabelled")
    second, n_second = compiles(lambda: mp.integrate(b, L0, 2.0, n_save=4))
    assert n_second == 0
    assert len(list(program_cache.iterdir())) == 2  # nothing new stored either
    np.testing.assert_array_equal(second.z, first.z)
    # the labels of the result are the caller's, not those of the system that compiled
    assert second.names == ("La", "Lb", "Lc") and second.system == "spinning top"
    assert _cache.identity(a) == _cache.identity(b)


def test_a_change_of_the_computation_compiles_anew(program_cache):
    """Negative controls: other functions or another state size are other programs."""
    a = rigid_body((10.0, 5.0, 1.0), 0.1)
    mp.integrate(a, L0, 2.0, n_save=4)
    other_casimir = rigid_body((10.0, 5.0, 1.0), 0.1, casimir=lambda x: x, k=0.1)
    _, n = compiles(lambda: mp.integrate(other_casimir, L0, 2.0, n_save=4))
    assert n >= 1 and len(list(program_cache.iterdir())) > 2
    assert _cache.identity(other_casimir) != _cache.identity(a)


def test_layout_key_keeps_structure_and_drops_names():
    flat = StateLayout.from_args(names=("q", "p"))
    assert _cache.identity(flat) == _cache.identity(StateLayout.from_args(names=("x", "y")))
    assert _cache.identity(flat) != _cache.identity(StateLayout.from_args(names=("x", "y", "z")))
    shaped = StateLayout.from_args(shape=(4, 2), dims=("particle", "component"))
    assert _cache.identity(shaped) == _cache.identity(StateLayout.from_args(shape=(4, 2)))
    assert _cache.identity(shaped) != _cache.identity(StateLayout.from_args(shape=(2, 4)))
    # a dict state's keys are seen by the user's functions: structure, not labels
    fields = StateLayout.from_args(fields={"x": (3,), "v": (3,)}, dims={"x": ("particle",)})
    assert _cache.identity(fields) == _cache.identity(
        StateLayout.from_args(fields={"x": (3,), "v": (3,)}))
    assert _cache.identity(fields) != _cache.identity(
        StateLayout.from_args(fields={"x": (3,), "w": (3,)}))


_TOY = """
import sys
from metriplectic import _cache
if sys.argv[1] in ("unguarded", "first-call"):
    _cache._jax_cache_hits = lambda: 0  # the guard removed: store whatever compile() returns
if sys.argv[1] == "unguarded":  # and the first-call check of a loaded program removed too
    _cache._checked_on_first_call = lambda program, *rest: program
_cache.use_jax_cache()
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np

def build():
    def f(x, y):
        z = jnp.concatenate([jnp.sin(x), jnp.pad(y, 2)])
        return (jnp.cumsum(z * 2.0 + 1.0),)
    return f

args = (np.arange(5.0), np.linspace(0.0, 1.0, 7))
(out,) = _cache.compiled("toy", build, args, key=None)(*args)
print(repr(float(out[-1])))
"""


def _toy_runs(tmp_path: Path, mode: str) -> list[str]:
    """Fresh cache; run; drop our programs (a new library version: new keys) but keep JAX's
    cache; run twice more."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env.update({_cache.ENV_DIR: str(tmp_path / mode), "PYTHONPATH": str(ROOT / "src")})
    env.pop(_cache.ENV_DISABLE, None)
    env["JAX_PLATFORMS"] = "cpu"  # the stored-without-code defect is the CPU backend's
    outs = []
    for i in range(3):
        if i == 1:
            for path in (tmp_path / mode / "programs").glob("*"):
                path.unlink()
        res = subprocess.run([sys.executable, "-c", _TOY, mode], capture_output=True,
                             text=True, env=env)
        outs.append(res.stdout.strip() if res.returncode == 0 else "failed: "
                    + res.stderr.strip().splitlines()[-1])
    return outs


def test_an_executable_from_jax_cache_is_not_stored(tmp_path):
    expected = repr(float(np.cumsum(np.concatenate(
        [np.sin(np.arange(5.0)), np.pad(np.linspace(0.0, 1.0, 7), 2)]) * 2 + 1)[-1]))
    assert _toy_runs(tmp_path, "guarded") == [expected] * 3
    # negative control: without the guards the third run loads a program stored without code
    unguarded = _toy_runs(tmp_path, "unguarded")
    assert unguarded[:2] == [expected] * 2 and unguarded[2] != expected
    # the first-call check alone also recovers from such a stored program: it is rebuilt
    assert _toy_runs(tmp_path, "first-call") == [expected] * 3


def test_chart_words_are_labels_its_margin_is_not():
    from metriplectic.chart import Chart

    def chart(edge, words):
        return Chart(name=words, margin=lambda z, ref: edge - z[..., 0], limit=words,
                     advice=words, describe=lambda z: words)

    event = chart(0.5, "q < 1/2").event(None)
    assert _cache.identity(event) == _cache.identity(chart(0.5, "other words").event(None))
    assert _cache.identity(event) != _cache.identity(chart(0.25, "q < 1/2").event(None))
