"""The matrix-free (probe) path of :func:`metriplectic.check_structure`.

* It gives the dense path's verdicts on every zoo system and every control of test_checks.py.
* Large-n controls: so(3)^K and se(3)^K chains pass; the same chain with exactly one block
  broken (Jacobi, G from the wrong H, an indefinite G, a non-Casimir S) fails exactly that axiom.
* Size mismatches do not hide a defect, on the probe path and on the dense path: an indefinite
  block next to PSD blocks 10^12 times larger, and a Casimir violation in a block whose variables
  are 10^6 times smaller.
* Memory: the traced probe check holds no array larger than a few probe batches of n numbers.
"""

from __future__ import annotations

import functools

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import docs_tables, largest_intermediate
from test_checks import CONTROLS, _around, conformal_poisson, rigid_body, se3_system

import metriplectic as m
from metriplectic.checks import AXIOMS, check_structure
from metriplectic.probes import probe_values
from metriplectic.zoo import examples

GAIN = 0.1
ALGEBRAS = {
    # structure constants, block inertia, the block Casimir S_b
    "so3": (m.so3_structure_constants(), (10.0, 5.0, 1.0), lambda z: 0.5 * jnp.sum(z * z, -1)),
    "se3": (m.se3_structure_constants(), (3.0, 2.0, 1.0, 1.5, 2.5, 0.5),
            lambda z: 0.5 * jnp.sum(z[..., 3:] ** 2, -1)),
}


def _energy(inertia):
    inv = 1.0 / jnp.asarray(inertia)
    return lambda z, p: 0.5 * jnp.sum(z * z * inv)


def indefinite_metric(H, d: int, scale: float = 1.0) -> m.Operator:
    """k |g|^2 P diag(1, -1, 1, ...) P with P = 1 - g g^T/|g|^2, g = grad H: symmetric,
    G grad H = 0, one negative eigenvalue."""
    sign = jnp.ones(d).at[1].set(-1.0)

    def mv(z, v, p):
        g = jax.grad(H)(z, p)
        gg = g @ g
        w = sign * (v - g * (g @ v) / gg)
        return scale * GAIN * gg * (w - g * (g @ w) / gg)

    def dense(z, p):
        return jax.jacfwd(lambda v: mv(z, v, p))(jnp.zeros(d))

    return m.Operator(mv, dense, name="indefinite")


def jacobi_breaker():
    """(J, H, S, size) of a 5-dim Lie-Poisson block from random antisymmetric structure constants
    with the fifth direction central (S = z_5^2/2 an exact Casimir): only Jacobi fails."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4, 5))
    c = np.zeros((5, 5, 5))
    c[:4, :4, :] = a - a.transpose(1, 0, 2)
    return m.lie_poisson(c), _energy((1.0, 2.0, 3.0, 4.0, 5.0)), lambda z: 0.5 * z[4] ** 2, 5


def chain(K: int, algebra: str = "so3", broken: str | None = None) -> m.MetriplecticSystem:
    """K identical metriplectic Lie-Poisson bodies; with ``broken``, the last one is replaced."""
    c, inertia, casimir = ALGEBRAS[algebra]
    d = len(inertia)
    Hb = _energy(inertia)
    Jb, Gb = m.lie_poisson(c), m.metric_from_energy(Hb, GAIN)
    J_last, G_last, H_last, S_last, d_last = Jb, Gb, Hb, casimir, d
    if broken == "Jacobi":
        J_last, H_last, S_last, d_last = jacobi_breaker()
        G_last = m.metric_from_energy(H_last, GAIN)
    elif broken == "wrong H":
        G_last = m.metric_from_energy(_energy(inertia[::-1]), GAIN)
    elif broken == "indefinite G":
        G_last = indefinite_metric(Hb, d)
    elif broken == "tiny indefinite G":  # next to PSD blocks 10^12 times larger
        G_last = indefinite_metric(Hb, d, scale=1e-12)
    elif broken in ("non-Casimir S", "small non-Casimir S"):
        S_last = lambda z: 0.5 * z[0] ** 2  # noqa: E731 - not a Casimir of so(3) or se(3)
    elif broken is not None:
        raise ValueError(broken)
    n_head = d * (K - 1)
    inv = jnp.tile(1.0 / jnp.asarray(inertia), K - 1)

    def H(z, p):
        return 0.5 * jnp.sum(z[:n_head] ** 2 * inv) + H_last(z[n_head:], p)

    def S(z, p):
        return jnp.sum(casimir(z[:n_head].reshape(K - 1, d))) + S_last(z[n_head:])

    J = m.direct_sum([(Jb, d)] * (K - 1) + [(J_last, d_last)])
    G = m.direct_sum([(Gb, d)] * (K - 1) + [(G_last, d_last)])
    return m.MetriplecticSystem(J=J, G=G, H=H, S=S, shape=(n_head + d_last,),
                                name=f"{algebra}^{K}" + (f", {broken}" if broken else ""))


def chain_states(system: m.MetriplecticSystem, n_samples: int = 3, small_last: float = 1.0,
                 seed: int = 0) -> np.ndarray:
    """Samples with every component perturbed by 20% of itself, so that the last body, scaled
    by ``small_last``, stays that much smaller than the others."""
    rng = np.random.default_rng(seed)
    base = 1.0 + 0.5 * rng.standard_normal(system.dim)
    base[-3:] *= small_last
    return base * (1.0 + 0.2 * rng.standard_normal((n_samples, system.dim)))


#: broken block -> (rows that must fail, rows whose outcome depends on the samples)
BROKEN = {
    "Jacobi": ({"Jacobi identity"}, set()),
    "wrong H": ({"H null for G", "dH/dt = 0"}, set()),
    "indefinite G": ({"G semi-definite"}, {"dS/dt >= 0"}),
    "non-Casimir S": ({"S Casimir"}, {"dS/dt >= 0"}),
    "tiny indefinite G": ({"G semi-definite"}, {"dS/dt >= 0"}),
    "small non-Casimir S": ({"S Casimir"}, {"dS/dt >= 0"}),
}

K_LARGE = 300


def _assert_exactly(report, must_fail, undetermined):
    failed = set(report.failed())
    assert must_fail <= failed, report.format_table()
    assert not (failed - must_fail - undetermined), report.format_table()
    for axiom in must_fail:
        # structural rows are per component: of order one. dH/dt is one sum over all K bodies,
        # of which one is broken: of order 1/K
        floor = 1e-3 if axiom in AXIOMS[:6] else 0.1 / K_LARGE
        assert abs(report[axiom].residual) > floor, report.format_table()


# ---------------------------------------------------------------------------- agreement


def _small_systems():
    systems = {f"zoo {name}": ex.build() for name, ex in examples().items()}
    positives = {"rigid body": rigid_body(), "conformal J": rigid_body(J=conformal_poisson),
                 "se(3)": se3_system()}
    for label, system in {**positives, **{k: v[0] for k, v in CONTROLS.items()}}.items():
        systems[label] = (system, _around(system))
    return systems


SMALL = _small_systems()


@pytest.mark.parametrize("label", list(SMALL))
def test_probe_path_gives_the_dense_verdicts(label):
    system, z0 = SMALL[label]
    # the samples of test_checks.py and test_zoo_thermo.py (which share the dense compilation)
    kw = dict(n_samples=8, radius=0.05) if label.startswith("zoo") else dict(n_samples=16,
                                                                             radius=0.5)
    dense = check_structure(system, around=z0, method="dense", **kw)
    probe = check_structure(system, around=z0, method="probe", **kw)
    assert (dense.method, probe.method) == ("dense", "probe")
    assert probe.failed() == dense.failed(), dense.format_table() + "\n" + probe.format_table()
    for d, p in zip(dense.rows, probe.rows, strict=True):
        if d.passed and d.bound == "upper":
            assert p.residual < 1e-13, (d, p)
        elif not d.passed:  # the same defect, estimated: within a factor of a few
            assert 0.1 < p.residual / d.residual < 10, (d, p)


# ---------------------------------------------------------------------------- large n


@functools.cache
def large_report(algebra: str, broken: str | None = None):
    """The probe check of the K_LARGE chain (one block ``broken``): computed once, asserted on
    by the tests below and printed in docs/checks.md (:func:`residual_table`)."""
    system = chain(K_LARGE, algebra, broken)
    small = 1e-6 if broken == "small non-Casimir S" else 1.0
    return system, check_structure(system, chain_states(system, small_last=small), method="auto")


@pytest.mark.parametrize("algebra", ["so3", "se3"])
def test_large_chains_pass_every_axiom_on_the_probe_path(algebra):
    _, report = large_report(algebra, None)
    assert report.method == "probe" and report.n_probes == 8
    assert report.passed, report.format_table()
    for row in report.rows:
        if row.bound == "upper":
            assert row.residual < 1e-11, row
        else:
            assert row.residual > -1e-13, row


@pytest.mark.parametrize("broken", list(BROKEN))
def test_large_chain_with_one_broken_block_fails_exactly_that_axiom(broken):
    _, report = large_report(_algebra(broken), broken)
    assert report.method == "probe"
    _assert_exactly(report, *BROKEN[broken])


@pytest.mark.parametrize("broken", ["tiny indefinite G", "small non-Casimir S"])
def test_size_mismatch_fails_on_the_dense_path_too(broken):
    system = chain(2, "so3", broken)
    small = 1e-6 if broken == "small non-Casimir S" else 1.0
    states = chain_states(system, n_samples=4, small_last=small)
    dense = check_structure(system, states, method="dense")
    _assert_exactly(dense, *BROKEN[broken])
    # the defect really is below the global scale: 1e-12 of the largest eigenvalue, or a
    # Casimir residual of 1e-12 against the largest terms of J grad S
    z = states[0]
    if broken == "tiny indefinite G":
        eig = np.linalg.eigvalsh(np.asarray(system.G(z)))
        assert -1e-10 < eig[0] / eig[-1] < 0
    else:
        JgS = np.asarray(system.apply_J(z, system.grad_S(z)))
        assert np.abs(JgS).max() < 1e-10 * np.abs(np.asarray(system.J(z))).max()


def test_dense_request_on_a_matrix_free_system_is_an_error():
    J = m.lie_poisson(m.so3_structure_constants())
    H = _energy((10.0, 5.0, 1.0))
    free = m.MetriplecticSystem(J=m.Operator(J.mv), G=m.Operator(m.metric_from_energy(H).mv),
                                H=H, S=lambda z, p: 0.5 * z @ z, names=("a", "b", "c"))
    with pytest.raises(ValueError, match="method: 'dense' needs dense forms"):
        check_structure(free, method="dense")
    assert check_structure(free, around=[1.0, 0.1, 0.1]).method == "probe"  # auto
    with pytest.raises(ValueError, match="method: expected"):
        check_structure(free, method="lanczos")
    with pytest.raises(ValueError, match="n_probes"):
        check_structure(free, method="probe", n_probes=1)




def test_probe_check_memory_is_linear_in_n():
    system = chain(2000, "so3")
    n = system.dim
    states = jnp.asarray(chain_states(system, n_samples=4))
    key = jax.random.PRNGKey(0)
    largest = largest_intermediate(lambda s: probe_values(system, s, key, 8), states)
    assert largest <= 4 * 8 * n  # a few probe batches (P, 3, n); never n**2 = 3.6e7
    # negative control for the probe: the dense check of a small chain does form n^3
    small = chain(10, "so3")
    from metriplectic.checks import _all_sample_values

    assert largest_intermediate(lambda s: _all_sample_values(small, s),
                                 jnp.ones((1, small.dim))) >= small.dim**3


def test_example_chain_checks_through_the_command_line(capsys, tmp_path):
    from pathlib import Path

    from metriplectic.cli import main

    root = Path(__file__).resolve().parents[1]
    wrapper = tmp_path / "chain.py"
    wrapper.write_text(
        "import importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('so3_chain', {str(root)!r} + "
        "'/examples/so3_chain.py')\n"
        "mod = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(mod)\n"
        "def small():\n    return mod.make(100)\n"
    )
    assert main(["check", f"{wrapper}:small", "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "300 components" in out and "probe path" in out and "all axioms pass" in out


def _algebra(broken: str) -> str:
    return "se3" if broken == "Jacobi" else "so3"  # so(3) is Jacobi whatever is perturbed


@pytest.mark.slow  # every large-n report again, compiled optimised: 90 s of processor time
@pytest.mark.optimized
def test_docs_table_is_this_computation():
    """docs/checks.md's table "checks-probe" is the residual table of the reports above.

    A long rerun of a documented table, so marked slow (``pytest -m slow``); ``python
    docs/tables.py checks-probe`` prints the same table."""
    tables = docs_tables()
    large_report.cache_clear()  # recomputed optimised (the mark), as the page's table was
    problems = tables.check("checks-probe", residual_table().splitlines())
    assert not problems, "\n".join(problems)
    # the comparison bites: one residual of the page's table changed is caught
    _, lines = tables.printed("checks-probe")
    stale = lines[:2] + [lines[2].replace("e-1", "e+1", 1)] + lines[3:]
    assert stale != lines and tables.compare(stale, residual_table().splitlines())


def residual_table() -> str:
    """The probe residuals of every large-n control (docs/checks.md)."""
    header = "| system | " + " | ".join(AXIOMS) + " | failed |"
    lines = [header, "|" + "---|" * (len(AXIOMS) + 2)]
    cases = [("so3", None), ("se3", None)] + [(_algebra(b), b) for b in BROKEN]
    for algebra, broken in cases:
        system, report = large_report(algebra, broken)
        cells = [f"**{r.residual:.1e}**" if not r.passed else f"{r.residual:.1e}"
                 for r in report.rows]
        lines.append(f"| {system.name} | " + " | ".join(cells)
                     + f" | {', '.join(report.failed())} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(residual_table())
