"""Collisionless Vlasov-Poisson PIC: dispersion root, exact energy, Gauss law, Landau damping."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import fsolve
from scipy.special import wofz

from metriplectic.vlasov import pic
from metriplectic.vlasov.dispersion import landau_root
from metriplectic.vlasov.fit import fit_damping
from metriplectic.vlasov.loading import load_landau, radical_inverse
from metriplectic.vlasov.simulation import landau_damping

EPS = np.finfo(float).eps


def _root_by_fsolve(k):
    """The Landau root from wofz by scipy's fsolve on (Re D, Im D), independent of the module."""

    def D(xy):
        om = xy[0] + 1j * xy[1]
        zeta = om / (np.sqrt(2) * k)
        val = 1 + (1 + zeta * 1j * np.sqrt(np.pi) * wofz(zeta)) / k**2
        return [val.real, val.imag]

    x = fsolve(D, [1.4, -0.1], xtol=1e-13)
    assert np.max(np.abs(D(x))) < 1e-12
    return x[0], x[1]


def test_landau_root_from_wofz():
    om, ga = _root_by_fsolve(0.5)
    root = landau_root(0.5)
    assert abs(root.real - om) < 1e-10 and abs(root.imag - ga) < 1e-10
    assert abs(om - 1.4156) < 1e-3 and abs(ga + 0.1533) < 1e-3
    # negative control: a different wavenumber has a different root
    assert abs(landau_root(0.4).imag - ga) > 0.05


def test_quiet_start_moments():
    x, v, w = load_landau(4096, 0.5, 0.01)
    L = 4 * np.pi
    assert abs(w.sum() - L) < 1e-12
    n1 = 2 * np.mean(np.exp(-0.5j * x))
    assert abs(n1 - 0.01) < 1e-6  # the loaded density has exactly the cos perturbation
    assert np.all(np.abs(np.mean(v, axis=0)) < 5e-3)
    assert np.all(np.abs(np.var(v, axis=0) - 1) < 5e-3)
    # the radical inverse is a permutation of the midpoints for a power of the base
    u = np.sort(radical_inverse(8, 2))
    assert np.allclose(u, (np.arange(8) + 0.5) / 8)


def _state(n=3000, cells=16, alpha=0.2):
    x, v, w = load_landau(n, 0.5, alpha)
    grid = pic.Grid(4 * np.pi, cells)
    x, v, w = jnp.asarray(x), jnp.asarray(v), jnp.asarray(w)
    return x, v, w, grid, pic.gauss_field(x, w, grid)


def _H(v, E, w, grid):
    return float(pic.kinetic_energy(v, w) + pic.field_energy(E, grid))


def test_energy_exact_and_gauss_law_kept():
    x, v, w, grid, E = _state()
    H0 = _H(v, E, w, grid)
    dHmax = 0.0
    step = jax.jit(lambda x, v, E: pic.hamiltonian_step(x, v, E, w, 0.2, grid, 6))
    for _ in range(20):  # a strong perturbation (alpha = 0.2), far from linear
        x, v, E, it, res, cells = step(x, v, E)
        dHmax = max(dHmax, abs(_H(v, E, w, grid) - H0) / H0)
    assert dHmax < 20 * EPS
    # the Ampere field stays the Gauss field of the new positions (charge conservation)
    assert float(jnp.max(jnp.abs(E - pic.gauss_field(x, w, grid)))) < 1e-13
    assert float(jnp.max(jnp.abs(v[:, 1] - _state()[1][:, 1]))) == 0.0  # v_y untouched


def test_energy_negative_control_unconverged_iteration():
    x, v, w, grid, E = _state()
    H0 = _H(v, E, w, grid)
    # one fixed-point sweep instead of round-off convergence: the identity no longer closes
    x1, v1, E1, *_ = pic.hamiltonian_step(x, v, E, w, 0.2, grid, 6, maxit=1)
    assert abs(_H(v1, E1, w, grid) - H0) / H0 > 1e3 * EPS


def _momentum_run(momentum, steps=60):
    x, v, w, grid, E = _state()
    step = jax.jit(lambda x, v, E: pic.hamiltonian_step(x, v, E, w, 0.2, grid, 6,
                                                        momentum=momentum))
    P0, H0 = float(jnp.sum(w * v[:, 0])), _H(v, E, w, grid)
    scale = float(jnp.sum(w[:, None] * jnp.abs(v)))
    dP = dH = 0.0
    for _ in range(steps):
        x, v, E, *_ = step(x, v, E)
        dP = max(dP, abs(float(jnp.sum(w * v[:, 0])) - P0))
        dH = max(dH, abs(_H(v, E, w, grid) - H0) / H0)
    gauss = float(jnp.max(jnp.abs(E - pic.gauss_field(x, w, grid))))
    return dP / (EPS * scale), dH, gauss


def test_momentum_round_off_with_the_self_force_removed():
    """The forces minus (sum F) c with c . dx = 0, sum c = 1: x-momentum to round-off (in units
    of eps sum|w v|), the energy balance and Gauss's law untouched (alpha = 0.2, nonlinear)."""
    dP, dH, gauss = _momentum_run(True)
    assert dP < 20, dP
    assert dH < 20 * EPS and gauss < 1e-13
    # negative control: the uncorrected forces carry the grid self-force
    dP_bad, dH_bad, _ = _momentum_run(False)
    assert dP_bad > 1e6, dP_bad
    assert dH_bad < 20 * EPS  # energy is exact either way


def test_momentum_correction_identities(rng):
    F, d, w = rng.normal(size=50), rng.normal(size=50), rng.uniform(0.5, 1.5, 50)
    Ft = F - np.asarray(pic.momentum_correction(F, d, w))
    assert abs(Ft.sum()) < 1e-13 and abs(Ft @ d - F @ d) < 1e-13
    # degenerate cases: no displacement (c = w / sum w), equal displacements (no correction)
    Fz = F - np.asarray(pic.momentum_correction(F, 0 * d, w))
    assert abs(Fz.sum()) < 1e-13
    assert np.all(np.asarray(pic.momentum_correction(F, np.full(50, 0.3), np.ones(50))) == 0)


def test_fit_on_synthetic_signal():
    t = np.arange(0, 30, 0.1)
    rng = np.random.default_rng(1)
    noise = 2e-5 * (rng.normal(size=t.size) + 1j * rng.normal(size=t.size))
    sig = 0.02 * np.exp(-0.15 * t) * np.cos(1.4 * t + 0.3) * 1j + noise
    fit = fit_damping(t, sig)
    assert abs(fit["gamma"] + 0.15) < 3e-3 and abs(fit["omega"] - 1.4) < 3e-3
    assert 15 < fit["window"][1] < 29  # stops at the noise floor (signal 2e-5 near t = 46)
    # negative control: an undamped signal is not fitted as a damped one
    flat = fit_damping(t, 0.02 * np.cos(1.4 * t) * 1j + noise)
    assert not flat["gamma"] < -1e-3  # NaN (no decaying peaks) or a rate near zero


def _ar1_noise(rng, n, rho, scale):
    e = rng.normal(size=n)
    out = np.zeros(n)
    for j in range(1, n):
        out[j] = rho * out[j - 1] + np.sqrt(1 - rho**2) * e[j]
    return scale * out


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_fit_error_bars_match_the_scatter_over_noise_realisations(rho):
    """gamma_error / omega_error (one standard error from the residuals) against the standard
    deviation of the fitted values over 150 independent noise realisations: white noise, and
    noise correlated over ten samples (AR(1), rho = 0.9), as the particle noise is."""
    t = np.arange(0, 30, 0.1)
    rng = np.random.default_rng(7)
    fits, plain = [], []
    for _ in range(150):
        sig = 0.02 * np.exp(-0.15 * t) * np.cos(1.4 * t + 0.3) + _ar1_noise(rng, t.size, rho,
                                                                           1e-4)
        fits.append(fit_damping(t, sig.astype(complex)))
        plain.append(fit_damping(t, sig.astype(complex), autocorrelation=False))
    ok = [i for i, f in enumerate(fits) if np.isfinite(f["gamma"])]
    assert len(ok) > 120
    for key in ("gamma", "omega"):
        scatter = np.std([fits[i][key] for i in ok])
        stated = np.mean([fits[i][f"{key}_error"] for i in ok])
        assert 0.6 < stated / scatter < 1.5, (key, stated, scatter)
        if rho > 0:  # negative control: the white-noise covariance is far too optimistic
            white = np.mean([plain[i][f"{key}_error"] for i in ok])
            assert white / scatter < 0.4, (key, white, scatter)
    assert "autocorrelation" in fits[0]["error_method"]


@pytest.fixture(scope="module")
def collisionless():
    return landau_damping(k=0.5, alpha=0.01, particles=20000, cells=32, dt=0.1, t_end=14.0)


def test_collisionless_landau_damping(collisionless):
    """Looser than the acceptance (3 % / 1 %, met at N = 1e5 in benchmarks/bench_vlasov.py):
    at N = 2e4 the quiet-start noise reaches the mode near t = 11."""
    r = collisionless
    om, ga = _root_by_fsolve(0.5)
    fit = fit_damping(r["t"], r["mode1"])
    assert abs(fit["gamma"] - ga) < 0.05 * abs(ga), fit
    assert abs(fit["omega"] - om) < 0.025 * om, fit
    E = r["energy"]
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-12
    P = r["momentum"]
    assert np.max(np.abs(P[:, 1] - P[0, 1])) < 1e-14  # y-momentum: exact
    scale = np.sum(np.abs(r["final"][1])) * 4 * np.pi / 20000
    assert np.max(np.abs(P[:, 0] - P[0, 0])) < 100 * EPS * scale  # x-momentum: round-off


@pytest.mark.optimized
@pytest.mark.slow
def test_docs_damping_table_row_is_this_computation():
    """The C = 0.1, N = 4e4, M = 16 row of docs/vlasov.md's damping table (the cheapest run,
    about 30 s), recomputed; the other rows take a minute each
    (``python docs/tables.py vlasov-damping`` recomputes them all)."""
    from conftest import docs_tables

    tables = docs_tables()
    run = (0.1, 40_000, 16, 0.6)
    fresh = tables.vlasov_damping({run: tables.vlasov_fit(*run)})
    assert sum(line is not None for line in fresh) == 4  # header, rule and the run's two rows
    problems = tables.check("vlasov-damping", fresh)
    assert not problems, "\n".join(problems)
    # the control: a fit off in its third digit is caught
    stale = tables.vlasov_damping({run: (-0.1408, 1.29211)})
    assert tables.compare(tables.printed("vlasov-damping")[1], stale)



def test_notebook_summary_of_a_run(collisionless):
    """The run's ``_repr_html_`` states its own drifts, recomputed here from the series."""
    import html
    import re

    r = collisionless
    page = r._repr_html_()
    assert page.startswith('<table class="metriplectic-vlasov-run">')
    cells = {html.unescape(k): html.unescape(v) for k, v in
             re.findall(r"<th[^>]*>([^<]*)</th><td[^>]*>([^<]*)</td>", page)}
    E = r["energy"]
    assert float(cells["max |E - E(0)| / |E(0)|"]) == pytest.approx(
        np.max(np.abs(E - E[0])) / E[0], rel=1e-3)
    assert float(cells["S(end) - S(0)"]) == pytest.approx(r["entropy"][-1] - r["entropy"][0],
                                                          rel=1e-5)
    assert cells["particles"] == "20000" and cells["steps"] == "140"
    assert "collisions' entropy production" in cells  # the key is kept for every run
    assert isinstance(r, dict)  # still the dict of series it was
