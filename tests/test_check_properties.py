"""Property-based tests of the structure checks (hypothesis).

Systems drawn from the builders pass every axiom; a random perturbation of one tensor or of the
entropy fails the axiom it breaks, and only axioms that the perturbation can reach.

The drawn numbers enter as ``params`` (never as new closures), so one compilation per state
dimension serves every example.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import metriplectic as m  # noqa: E402

# derandomized (the same examples on every run, so CI is reproducible) and without shrinking
# (a failing example is printed as drawn; shrinking re-runs compiled checks for minutes)
SETTINGS = settings(max_examples=10, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow])

# ----------------------------------------------------------------------------- the base system
# canonical (q, p) pairs plus one thermal variable s: H = sum w q^2/2 + sum p^2/(2 m) + e^s,
# S = s (a Casimir of the canonical J padded with a zero row), G = k(|dH|^2 1 - dH dH^T)


def _H(z, p):
    n = p["w"].shape[0]
    q, mom, s = z[:n], z[n : 2 * n], z[2 * n]
    return 0.5 * jnp.sum(p["w"] * q**2) + 0.5 * jnp.sum(mom**2 / p["mass"]) + jnp.exp(s)


def _S(z, p):
    return z[-1]


def _S_broken(z, p):
    # a non-Casimir piece: S depends on q_1
    return z[-1] + p["eps"] * z[0]


_J = {n: m.canonical_poisson(n, 1) for n in (1, 2, 3)}
_G = m.metric_from_energy(_H, "k")


def _J_broken(n):
    base = _J[n]

    def J(z, p):
        # a symmetric constant perturbation: breaks antisymmetry, keeps dJ = 0 (Jacobi)
        return base(z, p) + p["eps"] * p["sym"]

    return J


def _G_antisym(z, p):
    return _G(z, p) + p["eps"] * p["anti"]


def _G_indefinite(z, p):
    # subtract 3 k |dH|^2 u u^T/|u|^2 with u orthogonal to dH: still G dH = 0, not PSD
    dH = jax.grad(_H)(z, p)
    u = p["u"] - dH * (p["u"] @ dH) / (dH @ dH)
    return _G(z, p) - 3.0 * p["k"] * (dH @ dH) * jnp.outer(u, u) / (u @ u)


_J_BROKEN = {n: _J_broken(n) for n in (1, 2, 3)}


def _names(n):
    return tuple(f"q{i}" for i in range(n)) + tuple(f"p{i}" for i in range(n)) + ("s",)


@st.composite
def drawn(draw):
    n = draw(st.integers(1, 3))
    floats = st.floats(0.2, 5.0)
    w = np.array([draw(floats) for _ in range(n)])
    mass = np.array([draw(floats) for _ in range(n)])
    k = draw(st.floats(0.01, 10.0))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(2 * n + 1, 2 * n + 1))
    params = {"w": w, "mass": mass, "k": k, "eps": draw(st.floats(0.05, 1.0)),
              "sym": a + a.T, "anti": a - a.T, "u": rng.normal(size=2 * n + 1)}
    z0 = np.concatenate([rng.normal(size=2 * n), [rng.uniform(-1, 1)]])
    return n, params, z0


def _report(n, params, z0, J=None, G=None, S=None):
    system = m.MetriplecticSystem(J=J or _J[n], G=G or _G, H=_H, S=S or _S, names=_names(n),
                                  zeta=1.0, params=params)
    return m.check_structure(system, around=z0, n_samples=4, radius=0.2)


@SETTINGS
@given(drawn())
def test_systems_from_the_builders_pass(case):
    n, params, z0 = case
    report = _report(n, params, z0)
    assert report.passed, report.format_table()


#: perturbation -> (the axiom it must fail, the axioms it can reach at all)
PERTURBATIONS = {
    "J + symmetric": ("J antisymmetric",
                      {"J antisymmetric", "S Casimir", "dH/dt = 0", "dS/dt >= 0"}),
    "G + antisymmetric": ("G symmetric", {"G symmetric", "H null for G", "dH/dt = 0",
                                          "dS/dt >= 0"}),
    "G indefinite": ("G semi-definite", {"G semi-definite", "dS/dt >= 0"}),
    "S not a Casimir": ("S Casimir", {"S Casimir", "dS/dt >= 0"}),
}


def _perturbed(name, n, params, z0):
    if name == "J + symmetric":
        return _report(n, params, z0, J=_J_BROKEN[n])
    if name == "G + antisymmetric":
        return _report(n, params, z0, G=_G_antisym)
    if name == "G indefinite":
        return _report(n, params, z0, G=_G_indefinite)
    return _report(n, params, z0, S=_S_broken)


@pytest.mark.parametrize("name", list(PERTURBATIONS))
@SETTINGS
@given(case=drawn())
def test_a_perturbation_fails_exactly_what_it_can_break(name, case):
    n, params, z0 = case
    must, reachable = PERTURBATIONS[name]
    report = _perturbed(name, n, params, z0)
    failed = set(report.failed())
    assert must in failed, report.format_table()
    assert failed <= reachable, (failed - reachable, report.format_table())
