"""Continuum systems: structure probes (J skew, J grad S = 0, G(z, h) symmetric, PSD and
degenerate for arbitrary h, with negative controls), the vector fields against the textbook PDEs
written independently, the Kirchhoff-Fourier cubic against the linearised discrete operator, the
maximum-entropy state, and Taylor-Green under metriplectic.integrate against its closed forms."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic import integrate
from metriplectic.fields import Grid1D, Grid2D
from metriplectic.fluids import ns2d, nsf1d

EPS = np.finfo(float).eps
RNG = np.random.default_rng(7)


def _flat_dot(a, b):
    return float(jnp.vdot(a, b))


def _norm(a):
    return float(jnp.linalg.norm(a))


# --------------------------------------------------------------------------- 2D Navier-Stokes
N2 = 16


@pytest.fixture(scope="module")
def ns():
    system = ns2d.ns2d_system(N2, nu=0.07, C=10.0)
    z = ns2d.random_vorticity(N2, seed=3, k_min=1.0, k_max=4.0, energy=0.3)
    z["S"] = jnp.array([0.4])
    return system, z


def _random_ns_vector(positive_T=True):
    """A coordinate vector: a random field (with content beyond the 2/3 mask) and a scalar."""
    S = 0.5 + RNG.random() if positive_T else RNG.standard_normal()
    return {"omega": jnp.asarray(RNG.standard_normal((N2, N2))) / N2**2, "S": jnp.array([S])}


def test_ns2d_poisson_is_antisymmetric_with_S_a_casimir(ns):
    system, z = ns
    v, w = (system.ravel(_random_ns_vector()) for _ in range(2))
    Jv, Jw = system.apply_J(z, v), system.apply_J(z, w)
    assert abs(_flat_dot(v, Jw) + _flat_dot(w, Jv)) < 100 * EPS * _norm(v) * _norm(Jw)
    JdS = system.apply_J(z, system.grad_S(z))
    assert _norm(JdS) == 0.0
    # energy and (dealiased) enstrophy are conserved by the ideal flow: zero rates to round-off
    dH = system.grad_H(z)
    ham = system.hamiltonian_field(z)
    assert abs(_flat_dot(dH, ham)) < 100 * EPS * _norm(dH) * _norm(ham)
    omega_dot = system.unravel(ham)["omega"]
    rate = float(jnp.mean(z["omega"] * omega_dot))
    assert abs(rate) < 100 * EPS * float(jnp.sqrt(jnp.mean(z["omega"] ** 2)
                                                  * jnp.mean(omega_dot**2)))


def test_ns2d_without_dealiasing_loses_enstrophy():
    """Negative control: the skew form without the 2/3 projector conserves energy but not
    enstrophy for a state with content above the mask."""
    from metriplectic.fields import poisson_2d

    g = Grid2D(N2, N2, average=True)
    omega = jnp.asarray(RNG.standard_normal((N2, N2)))
    omega = omega - omega.mean()
    phi = -g.inv_laplacian(omega)
    dot = poisson_2d(g, omega, phi, dealias=False)
    scale = float(jnp.sqrt(g.pairing(omega, omega) * g.pairing(dot, dot)))
    assert abs(float(g.pairing(phi, dot))) < 100 * EPS * scale * 10
    assert abs(float(g.pairing(omega, dot))) > 1e-6 * scale


def test_ns2d_metric_symmetric_psd_and_degenerate_for_any_h(ns):
    system, z = ns
    p = system.params
    for _ in range(3):
        h = _random_ns_vector()
        v, w = _random_ns_vector(), _random_ns_vector()
        Gv = system.ravel(ns2d.metric_mv(z, h, v, p))
        Gw = system.ravel(ns2d.metric_mv(z, h, w, p))
        fv, fw, fh = system.ravel(v), system.ravel(w), system.ravel(h)
        assert abs(_flat_dot(fw, Gv) - _flat_dot(fv, Gw)) < 100 * EPS * _norm(fw) * _norm(Gv)
        assert _flat_dot(fv, Gv) > 0
        Gh = system.ravel(ns2d.metric_mv(z, h, h, p))
        assert _norm(Gh) < 100 * EPS * _norm(Gv) / _norm(fv) * _norm(fh)
    # with h = grad H: G grad H = 0 through the system's own operator
    Gdh = system.apply_G(z, system.grad_H(z))
    dS = system.apply_G(z, system.grad_S(z))
    assert _norm(Gdh) < 100 * EPS * _norm(dS) * _norm(system.grad_H(z))


def test_ns2d_metric_negative_controls(ns):
    """A sign flip in B breaks G h = 0; a negative weight breaks PSD."""
    system, z = ns
    p = system.params
    g = ns2d.grid(z)

    def flipped(z, h, v):
        h, v = g.to_variational(h), g.to_variational(v)
        T, lap_phi = h["S"][0], g.laplacian(h["omega"])
        a = T * g.laplacian(v["omega"]) + v["S"][0] * lap_phi  # sign flipped
        w = p["nu"] / T * a
        return {"omega": g.laplacian(T * w), "S": jnp.reshape(gpair(lap_phi, w), (1,))}

    def gpair(a, b):
        return g.pairing(a, b)

    h, v = _random_ns_vector(), _random_ns_vector()
    Gh = system.ravel(flipped(z, h, h))
    Gv = system.ravel(flipped(z, h, v))
    assert _norm(Gh) > 1e-3 * _norm(Gv) / _norm(system.ravel(v)) * _norm(system.ravel(h))
    # the metric with a negative temperature read from h: indefinite
    h_neg = dict(h, S=-h["S"])
    Gv = system.ravel(ns2d.metric_mv(z, h_neg, v, p))
    assert _flat_dot(system.ravel(v), Gv) < 0


def test_ns2d_metric_temperature_cancels_in_the_vorticity_row(ns):
    """With T read from h, G(z, h) grad S has the vorticity row nu Lap omega(h_omega) whatever
    h_S is (what makes a discrete-gradient step Crank-Nicolson for the viscous term), while the
    entropy row scales as 1/T."""
    system, z = ns
    p = system.params
    g = ns2d.grid(z)
    dS = system.unravel(system.grad_S(z))
    phi = -g.inv_laplacian(z["omega"]) * g.cell  # a coordinate gradient with h_omega = phi
    rows = [ns2d.metric_mv(z, {"omega": phi, "S": jnp.array([T])}, dS, p) for T in (0.7, 1.9)]
    ref = 0.07 * g.laplacian(z["omega"])
    for r in rows:
        assert np.max(np.abs(np.asarray(r["omega"]) - ref)) < 100 * EPS * np.max(np.abs(ref))
    assert abs(float(rows[0]["S"][0]) * 0.7 - float(rows[1]["S"][0]) * 1.9) < 100 * EPS * abs(
        float(rows[0]["S"][0]))


def _textbook_ns(omega, nu, T):
    """omega_t = -Pi(u . grad omega) + nu Lap omega and T dS/dt = nu <omega^2>, in NumPy."""
    n = omega.shape[0]
    kx = np.fft.fftfreq(n, 1 / n)[:, None]
    ky = np.arange(n // 2 + 1)[None, :]
    k2 = kx**2 + ky**2
    mask = (3 * np.abs(kx) < n) & (3 * ky < n)
    wh = np.fft.rfft2(omega)
    ph = np.where(k2 > 0, wh / np.where(k2 > 0, k2, 1), 0)
    u = np.fft.irfft2(1j * ky * ph, s=(n, n))
    v = np.fft.irfft2(-1j * kx * ph, s=(n, n))
    wx = np.fft.irfft2(1j * kx * wh, s=(n, n))
    wy = np.fft.irfft2(1j * ky * wh, s=(n, n))
    adv = np.fft.irfft2(np.fft.rfft2(-(u * wx + v * wy)) * mask, s=(n, n))
    return adv + np.fft.irfft2(-nu * k2 * wh, s=(n, n)), nu * np.mean(omega**2) / T


def test_ns2d_vector_field_is_the_navier_stokes_equation(ns):
    system, z = ns
    vf = system.unravel(system.vector_field(z))
    T = float(ns2d.temperature(z, system.params))
    omega_t, S_t = _textbook_ns(np.asarray(z["omega"]), 0.07, T)
    assert np.max(np.abs(np.asarray(vf["omega"]) - omega_t)) < 1e3 * EPS * np.max(
        np.abs(omega_t))
    assert abs(float(vf["S"][0]) - S_t) < 100 * EPS * S_t
    # and T dS/dt = -dE_K/dt
    dEK = float(jnp.vdot(jax.grad(ns2d.kinetic_energy)(z)["omega"], vf["omega"]))
    assert abs(T * float(vf["S"][0]) + dEK) < 100 * EPS * abs(dEK)


def test_ns2d_taylor_green_under_integrate():
    """Taylor-Green with a diffrax method: E_K = E_K(0) e^{-4 nu t}, S = C ln(1 + (E_K(0) -
    E_K)/C), H conserved to the tolerance."""
    nu, C, n = 0.1, 10.0, 16
    system = ns2d.ns2d_system(n, nu=nu, C=C)
    traj = integrate(system, ns2d.taylor_green(n), 2.0, method="tsit5", n_save=8,
                     observables={"EK": ns2d.kinetic_energy})
    t = np.asarray(traj.t)
    EK = np.asarray(traj.observables["EK"])
    S = np.asarray(traj.z)[:, 0]  # "S" sorts before "omega" in the flat layout
    exact = ns2d.taylor_green_energy(t, nu)
    assert abs(EK[0] - 0.25) < 100 * EPS
    assert np.max(np.abs(EK - exact)) < 1e-11
    assert np.max(np.abs(S - ns2d.bath_entropy_closed_form(0.25, exact, C))) < 1e-11
    assert np.all(np.diff(S) > 0)
    H = np.asarray(traj.energy)
    assert np.max(np.abs(H - H[0])) < 1e-11


def test_ns2d_bad_input():
    with pytest.raises(ValueError, match="nu: expected"):
        ns2d.ns2d_system(8, nu=-1.0)
    with pytest.raises(ValueError, match="C: expected"):
        ns2d.ns2d_system(8, C=0.0)
    with pytest.raises(ValueError, match="k_max: expected below n/3"):
        ns2d.random_vorticity(12, k_min=3.0, k_max=4.0)
    with pytest.raises(ValueError, match="k_min, k_max: no integer wavevector"):
        ns2d.random_vorticity(12, k_min=1.2, k_max=1.3)


# --------------------------------------------------------------------------- 1D NSF
N1 = 32
NSF_PARAMS = {"gamma": 1.4, "mu": 0.03, "kappa": 0.05}


@pytest.fixture(scope="module")
def nsf():
    system = nsf1d.nsf1d_system(N1, **NSF_PARAMS)
    return system, nsf1d.relax(N1)


def _random_nsf_vector(positive_T=True):
    g = Grid1D(N1)
    v = {k: jnp.asarray(RNG.standard_normal(N1)) * g.cell for k in ("rho", "m", "sigma")}
    if positive_T:
        v["sigma"] = jnp.asarray(1.0 + 0.3 * RNG.random(N1) + 0.2 * np.cos(g.x)) * g.cell
    return v


def test_nsf1d_poisson_antisymmetric_with_casimirs(nsf):
    system, z = nsf
    v, w = (system.ravel(_random_nsf_vector(False)) for _ in range(2))
    Jv, Jw = system.apply_J(z, v), system.apply_J(z, w)
    assert abs(_flat_dot(v, Jw) + _flat_dot(w, Jv)) < 100 * EPS * _norm(v) * _norm(Jw)
    assert _norm(system.apply_J(z, system.grad_S(z))) < 100 * EPS * _norm(Jv)
    dM = system.ravel(jax.grad(nsf1d.mass)(z))
    assert _norm(system.apply_J(z, dM)) < 100 * EPS * _norm(Jv)


def test_nsf1d_metric_symmetric_psd_and_degenerate_for_any_h(nsf):
    system, z = nsf
    p = system.params
    for _ in range(3):
        h, v, w = _random_nsf_vector(), _random_nsf_vector(False), _random_nsf_vector(False)
        Gv = system.ravel(nsf1d.metric_mv(z, h, v, p))
        Gw = system.ravel(nsf1d.metric_mv(z, h, w, p))
        fv, fw, fh = system.ravel(v), system.ravel(w), system.ravel(h)
        assert abs(_flat_dot(fw, Gv) - _flat_dot(fv, Gw)) < 100 * EPS * _norm(fw) * _norm(Gv)
        assert _flat_dot(fv, Gv) > 0
        Gh = system.ravel(nsf1d.metric_mv(z, h, h, p))
        assert _norm(Gh) < 100 * EPS * _norm(Gv) / _norm(fv) * _norm(fh)
        assert _norm(system.unravel(Gv)["rho"]) == 0.0  # the metric has no mass row


def test_nsf1d_metric_built_from_the_state_velocity_is_not_degenerate(nsf):
    """Negative control: reading u from the state instead of from h keeps G symmetric and PSD
    but breaks G(z, h) h = 0 for arbitrary h."""
    system, z = nsf
    p = system.params
    g = Grid1D(N1)
    D = g.deriv

    def wrong(z, h, v):
        h, v = g.to_variational(h), g.to_variational(v)
        T, ux = h["sigma"], D(z["m"] / z["rho"])
        w = p["mu"] / T * (T * D(v["m"]) - v["sigma"] * ux)
        return {"rho": jnp.zeros(N1), "m": -D(T * w), "sigma": -w * ux}

    h, v = _random_nsf_vector(), _random_nsf_vector(False)
    Gv = system.ravel(wrong(z, h, v))
    Gh = system.ravel(wrong(z, h, h))
    fv, fh = system.ravel(v), system.ravel(h)
    assert _flat_dot(fv, Gv) > 0
    assert _norm(Gh) > 1e-3 * _norm(Gv) / _norm(fv) * _norm(fh)


def _textbook_nsf(z, gamma, mu, kappa):
    """rho_t = -(rho u)_x, m_t = -(rho u^2 + p)_x + (mu u_x)_x,
    sigma_t = -(sigma u)_x + mu u_x^2/T + (kappa T_x)_x/T, in NumPy."""
    rho, m, sigma = (np.asarray(z[k]) for k in ("rho", "m", "sigma"))
    n = rho.size
    k = np.arange(n // 2 + 1) * 1j

    def D(f):
        return np.fft.irfft(np.fft.rfft(f) * k, n=n)

    cv = 1 / (gamma - 1)
    u = m / rho
    T = rho ** (gamma - 1) * np.exp(sigma / (cv * rho))
    p = rho * T
    ux = D(u)
    return {"rho": -D(rho * u), "m": -D(rho * u**2 + p) + D(mu * ux),
            "sigma": -D(sigma * u) + mu * ux**2 / T + D(kappa * D(T)) / T}


def test_nsf1d_vector_field_is_navier_stokes_fourier():
    """The bracket form equals the conservative PDE up to the discrete chain rule (spectrally
    small for smooth data): compare at n = 32 and n = 64, where the difference falls to
    round-off."""
    diffs = []
    for n in (32, 64):
        system = nsf1d.nsf1d_system(n, **NSF_PARAMS)
        z = nsf1d.relax(n)
        vf = system.unravel(system.vector_field(z))
        ref = _textbook_nsf(z, **NSF_PARAMS)
        diffs.append(max(float(np.max(np.abs(np.asarray(vf[k]) - ref[k]))) for k in ref))
        # the rows that need no chain rule agree to round-off
        assert np.max(np.abs(np.asarray(vf["rho"]) - ref["rho"])) < 1e3 * EPS
    assert 1e-12 < diffs[0] < 1e-8 and diffs[1] < 1e-12


def test_nsf1d_momentum_is_exact_only_for_resolved_data():
    """Eulerian momentum needs the chain rule (Gibbs-Duhem): its rate is round-off for smooth
    data and far from it with grid-scale content; mass stays exact either way."""
    n = 32
    system, g = nsf1d.nsf1d_system(n, **NSF_PARAMS), Grid1D(n)
    rng = np.random.default_rng(0)
    for amp, smooth in ((0.0, True), (0.05, False)):
        z = {k: v + amp * rng.standard_normal(n) for k, v in nsf1d.relax(n).items()}
        vf = system.unravel(system.vector_field(z))
        scale = float(g.integral(jnp.abs(vf["m"])))
        dP = abs(float(g.integral(vf["m"])))
        assert (dP < 100 * EPS * scale) if smooth else (dP > 1e-6 * scale)
        assert abs(float(g.integral(vf["rho"]))) < 100 * EPS * float(
            g.integral(jnp.abs(vf["rho"])))


def test_nsf1d_energy_exact_and_entropy_production(nsf):
    system, z = nsf
    vf = system.vector_field(z)
    dH = system.grad_H(z)
    assert abs(_flat_dot(dH, vf)) < 100 * EPS * _norm(dH) * _norm(vf)
    dS = _flat_dot(system.grad_S(z), vf)
    sigma_dot = float(nsf1d.entropy_production(z, system.params))
    assert sigma_dot > 0 and abs(dS - sigma_dot) < 1e-12 * sigma_dot
    # mass is exact on the grid
    dM = system.ravel(jax.grad(nsf1d.mass)(z))
    assert abs(_flat_dot(dM, vf)) < 100 * EPS * _norm(dM) * _norm(vf)


@pytest.mark.parametrize("rho0,T0", [(1.0, 1.0), (1.3, 0.7)])
def test_nsf1d_dispersion_cubic_matches_the_linearised_operator(rho0, T0):
    n = 16
    system = nsf1d.nsf1d_system(n, **NSF_PARAMS)
    z0 = nsf1d.uniform_state(n, rho0, 0.0, T0, NSF_PARAMS["gamma"])

    def key(r):
        return (round(r.imag, 8), round(r.real, 8))

    for k in (1, 2, 5, 7):
        ev = np.array(sorted(nsf1d.linear_mode_eigenvalues(system, z0, k), key=key))
        roots = nsf1d.dispersion_roots(k, rho0=rho0, T0=T0, **NSF_PARAMS)
        both = np.array(sorted(np.concatenate([roots, roots.conj()]), key=key))
        assert np.max(np.abs(ev - both)) < 1e-9 * max(1.0, np.max(np.abs(both)))


def test_nsf1d_sound_wave_linear_theory():
    """The closed-form linear response of the sound-wave data: its matrix has the cubic as
    characteristic polynomial, and it equals the exponential of the linearised discrete operator
    (restricted to the mode) applied to the initial data."""
    import scipy.linalg

    n, k, A = 16, 2, 1e-3
    params = dict(NSF_PARAMS)
    system = nsf1d.nsf1d_system(n, **params)
    z0 = nsf1d.uniform_state(n, 1.0, 0.0, 1.0, params["gamma"])
    from metriplectic.fluids._linear import mode_matrix

    x = Grid1D(n).x
    keys = ("rho", "m", "sigma")
    basis = np.stack([np.asarray(system.ravel({q: (f if q == key else np.zeros(n))
                                               for q in keys}))
                      for key in keys for f in (np.cos(k * x), np.sin(k * x))])
    M6, _ = mode_matrix(system, z0, basis)
    init = nsf1d.sound_wave(n, A, k, params["gamma"])
    c0 = basis @ (np.asarray(system.ravel(init)) - np.asarray(system.ravel(z0))) / (n / 2)
    ts = np.array([0.0, 1.3, 4.0, 11.0])
    closed = nsf1d.sound_wave_amplitude(ts, k, A, **params)
    # sigma = -rho ln rho is nonlinear in A: compare in the linear regime, to O(A^2)
    lin = np.array([(scipy.linalg.expm(M6 * t) @ c0)[0] for t in ts])
    assert abs(closed[0] - A) < 100 * EPS
    assert np.max(np.abs(lin - closed)) < 10 * A**3  # the mode-k part of -rho ln rho is A^3
    assert abs(closed[-1]) < 0.9 * A  # damped


def test_nsf1d_weak_dissipation_limit_of_the_cubic():
    """The cubic's roots approach the textbook acoustic and entropy modes as mu, kappa -> 0:
    lambda = +-i c_s k - (k^2/2rho)[mu + kappa(1/c_v - 1/c_p)], lambda_s = -kappa k^2/(rho c_p)."""
    gamma, rho0, T0, k = 1.4, 1.2, 0.9, 2.0
    cv = 1 / (gamma - 1)
    errs = []
    for scale in (1e-3, 1e-4):
        mu, kappa = 2 * scale, 3 * scale
        roots = nsf1d.dispersion_roots(k, rho0=rho0, T0=T0, gamma=gamma, mu=mu, kappa=kappa)
        damp = -(k**2 / (2 * rho0)) * (mu + kappa * (1 / cv - 1 / (gamma * cv)))
        cs = np.sqrt(gamma * T0)
        approx = np.array([damp - 1j * cs * k, -kappa * k**2 / (rho0 * gamma * cv),
                           damp + 1j * cs * k])
        errs.append(np.max(np.abs(roots - approx)) / scale)
    assert errs[1] < errs[0] / 5 and errs[1] < 1e-2


def test_nsf1d_maximum_entropy_state(nsf):
    system, z = nsf
    p = system.params
    M, P, E = (float(f(z, p)) for f in (nsf1d.mass, nsf1d.momentum, nsf1d.energy))
    zinf = nsf1d.max_entropy_state(N1, M, P, E, p["gamma"])
    for f, target in ((nsf1d.mass, M), (nsf1d.momentum, P), (nsf1d.energy, E)):
        assert abs(float(f(zinf, p)) - target) < 100 * EPS * abs(target)
    assert _norm(system.vector_field(zinf)) < 100 * EPS * _norm(system.ravel(zinf))
    S_inf = float(nsf1d.entropy(zinf, p))
    assert S_inf > float(nsf1d.entropy(z, p))
    # every zero-mean perturbation of rho and m, with sigma shifted to restore E, lowers S
    from scipy.optimize import brentq

    g = Grid1D(N1)
    for amp in (1e-3, 1e-1):
        pert = {
            "rho": zinf["rho"] + amp * 0.3 * jnp.asarray(np.cos(2 * g.x) + RNG.standard_normal(N1)
                                                         * 0.1),
            "m": zinf["m"] + amp * jnp.asarray(np.sin(g.x)),
            "sigma": zinf["sigma"] + amp * jnp.asarray(np.cos(3 * g.x)),
        }
        pert["rho"] = pert["rho"] - float(g.mean(pert["rho"])) + M / (2 * np.pi)
        pert["m"] = pert["m"] - float(g.mean(pert["m"])) + P / (2 * np.pi)

        def excess(c, pert=pert):
            return float(nsf1d.energy(dict(pert, sigma=pert["sigma"] + c), p)) - E

        c = brentq(excess, -1.0, 1.0, xtol=1e-15)
        zp = dict(pert, sigma=pert["sigma"] + c)
        assert float(nsf1d.entropy(zp, p)) < S_inf


def test_nsf1d_bad_input():
    with pytest.raises(ValueError, match="gamma: expected"):
        nsf1d.nsf1d_system(8, gamma=1.0)
    with pytest.raises(ValueError, match="kappa: expected"):
        nsf1d.nsf1d_system(8, kappa=-0.1)
    with pytest.raises(ValueError, match="M, P, E: no equilibrium"):
        nsf1d.max_entropy_state(8, 1.0, 0.0, -1.0)


# --------------------------------------------------------------------------- 2D MHD
@pytest.fixture(scope="module")
def mhd():
    from metriplectic.fluids import mhd2d

    system = mhd2d.mhd2d_system(N2, nu=0.03, eta=0.02, C=10.0, B0=0.7)
    w = ns2d.random_vorticity(N2, seed=5, k_min=1.0, k_max=4.0, energy=0.3)["omega"]
    p = ns2d.random_vorticity(N2, seed=6, k_min=1.0, k_max=4.0, energy=0.01)["omega"]
    return mhd2d, system, mhd2d.state(w, p, 0.3)


def _random_mhd_vector():
    return {"omega": jnp.asarray(RNG.standard_normal((N2, N2))) / N2**2,
            "psi": jnp.asarray(RNG.standard_normal((N2, N2))) / N2**2,
            "S": jnp.array([0.5 + RNG.random()])}


def test_mhd2d_structure(mhd):
    mod, system, z = mhd
    p = system.params
    v, w = (system.ravel(_random_mhd_vector()) for _ in range(2))
    Jv, Jw = system.apply_J(z, v), system.apply_J(z, w)
    assert abs(_flat_dot(v, Jw) + _flat_dot(w, Jv)) < 100 * EPS * _norm(v) * _norm(Jw)
    assert _norm(system.apply_J(z, system.grad_S(z))) == 0.0
    h, a, b = _random_mhd_vector(), _random_mhd_vector(), _random_mhd_vector()
    Ga, Gb = (system.ravel(mod.metric_mv(z, h, x, p)) for x in (a, b))
    fa, fb, fh = (system.ravel(x) for x in (a, b, h))
    assert abs(_flat_dot(fb, Ga) - _flat_dot(fa, Gb)) < 100 * EPS * _norm(fb) * _norm(Ga)
    assert _flat_dot(fa, Ga) > 0
    Gh = system.ravel(mod.metric_mv(z, h, h, p))
    assert _norm(Gh) < 100 * EPS * _norm(Ga) / _norm(fa) * _norm(fh)


@pytest.mark.parametrize("B0", [0.0, 0.7])
def test_mhd2d_ideal_invariants(mhd, B0):
    """Energy and cross-helicity for any B0, <psi^2> only for B0 = 0 (to round-off, dealiased)."""
    mod, system, z = mhd
    ideal = system.replace(B0=B0)
    ham = ideal.hamiltonian_field(z)
    rates = {}  # each rate relative to its Cauchy-Schwarz bound |grad I| |z'|
    for name, f in (("H", mod.energy), ("cross", mod.cross_helicity),
                    ("psi2", lambda z, p: jnp.mean(z["psi"] ** 2))):
        grad = ideal.ravel(jax.grad(f)(z, ideal.params))
        rates[name] = abs(_flat_dot(grad, ham)) / (_norm(grad) * _norm(ham))
    assert rates["H"] < 100 * EPS
    assert rates["cross"] < 100 * EPS
    if B0 == 0.0:
        assert rates["psi2"] < 100 * EPS
    else:
        assert rates["psi2"] > 1e-5  # the B0 d_x phi source


def _textbook_mhd(omega, psi, nu, eta, B0, T):
    n = omega.shape[0]
    kx = np.fft.fftfreq(n, 1 / n)[:, None]
    ky = np.arange(n // 2 + 1)[None, :]
    k2 = kx**2 + ky**2
    mask = (3 * np.abs(kx) < n) & (3 * ky < n)

    def d(f, k):
        return np.fft.irfft2(1j * k * np.fft.rfft2(f), s=(n, n))

    def lap(f):
        return np.fft.irfft2(-k2 * np.fft.rfft2(f), s=(n, n))

    def proj(f):
        return np.fft.irfft2(mask * np.fft.rfft2(f), s=(n, n))

    wh = np.fft.rfft2(omega)
    phi = np.fft.irfft2(np.where(k2 > 0, wh / np.where(k2 > 0, k2, 1), 0), s=(n, n))
    ux, uy = d(phi, ky), -d(phi, kx)
    Bx, By = B0 + d(psi, ky), -d(psi, kx)
    j = -lap(psi)
    omega_t = proj(-(ux * d(omega, kx) + uy * d(omega, ky)) + Bx * d(j, kx) + By * d(j, ky))
    psi_t = proj(-(ux * d(psi, kx) + uy * d(psi, ky))) + B0 * d(phi, kx)
    S_t = (nu * np.mean(omega**2) + eta * np.mean(j**2)) / T
    return omega_t + nu * lap(omega), psi_t + eta * lap(psi), S_t


def test_mhd2d_vector_field_is_the_mhd_equations(mhd):
    mod, system, z = mhd
    p = {k: float(v) for k, v in system.params.items()}
    vf = system.unravel(system.vector_field(z))
    T = float(mod.temperature(z, system.params))
    w_t, p_t, S_t = _textbook_mhd(np.asarray(z["omega"]), np.asarray(z["psi"]), p["nu"],
                                  p["eta"], p["B0"], T)
    assert np.max(np.abs(np.asarray(vf["omega"]) - w_t)) < 1e3 * EPS * np.max(np.abs(w_t))
    assert np.max(np.abs(np.asarray(vf["psi"]) - p_t)) < 1e3 * EPS * np.max(np.abs(p_t))
    assert abs(float(vf["S"][0]) - S_t) < 100 * EPS * S_t


def test_mhd2d_alfven_eigenvalues_of_the_linearised_operator(mhd):
    mod, system, _ = mhd
    p = {k: float(v) for k, v in system.params.items()}

    def key(r):
        return (round(r.imag, 8), round(r.real, 8))

    cases = [(1, 0, 0.7), (2, 1, 0.7), (3, 2, 0.7), (1, 1, 0.005)]  # the last is overdamped
    for kx, ky, B0 in cases:
        ev, resid = mod.linear_mode_eigenvalues(system.replace(B0=B0), N2, kx, ky)
        lam = mod.alfven_eigenvalues(kx, ky, nu=p["nu"], eta=p["eta"], B0=B0)
        ref = np.array(sorted(np.concatenate([lam, lam.conj()]), key=key))
        ev = np.array(sorted(ev, key=key))
        assert np.max(np.abs(ev - ref)) < 1e-9 * np.max(np.abs(ref))
        assert resid < 1e-11  # the mode's span is invariant


def test_mhd2d_parallel_alfven_wave_is_an_exact_nonlinear_solution(mhd):
    """u = U sin(kx) y, b = B_b cos(kx) y at finite amplitude: every bracket term vanishes and
    U' = -k B0 B_b - nu k^2 U, B_b' = k B0 U - eta k^2 B_b, T S' = nu <w^2> + eta <j^2>."""
    mod, system, _ = mhd
    p = {k: float(v) for k, v in system.params.items()}
    nu, eta, B0, k, U, Bb = p["nu"], p["eta"], p["B0"], 2, 0.8, 0.5
    X, _ = Grid2D(N2, N2).xy
    z = mod.parallel_alfven_wave(N2, k, U, Bb, 0.2)
    vf = system.unravel(system.vector_field(z))
    dU = -k * B0 * Bb - nu * k**2 * U
    dB = k * B0 * U - eta * k**2 * Bb
    assert np.max(np.abs(np.asarray(vf["omega"]) - k * dU * np.cos(k * X))) < 100 * EPS
    assert np.max(np.abs(np.asarray(vf["psi"]) + (dB / k) * np.sin(k * X))) < 100 * EPS
    T = np.exp(0.2 / p["C"])
    dS = (nu * k**2 * U**2 / 2 + eta * k**2 * Bb**2 / 2) / T
    assert abs(float(vf["S"][0]) - dS) < 100 * EPS * dS
    # the closed form: starts at (U, Bb) with the slopes above, and decays at the Alfven rate
    h = 1e-4
    (U1, U2), (B1, B2) = mod.parallel_alfven_amplitudes([-h, h], k, U, Bb, nu=nu, eta=eta, B0=B0)
    assert abs((U2 - U1) / (2 * h) - dU) < 1e-7 and abs((B2 - B1) / (2 * h) - dB) < 1e-7
    Ut, Bt = mod.parallel_alfven_amplitudes(10.0, k, U, Bb, nu=nu, eta=eta, B0=B0)
    rate = mod.alfven_eigenvalues(k, 0, nu=nu, eta=eta, B0=B0)[0].real
    energy_ratio = (Ut[0] ** 2 + Bt[0] ** 2) / (U**2 + Bb**2)
    assert np.exp(2 * rate * 10.0) * 0.9 < energy_ratio < np.exp(2 * rate * 10.0) * 1.1


def test_collocation_brackets_satisfy_jacobi_only_for_resolved_probes():
    """Jacobi is a trait 'not expected' of collocation brackets: round-off for probes and states
    resolved well inside the mask, order one for grid-scale probes (NS2D and NSF1D)."""
    from metriplectic.fields import jacobiator

    rng = np.random.default_rng(11)
    g2 = Grid2D(N2, N2, average=True)

    def field2(kmax):
        f = rng.standard_normal((N2, N2))
        return jnp.asarray(g2.ifft(g2.fft(f) * (g2.k2 <= kmax**2))) if kmax else jnp.asarray(f)

    def J2(w, x):
        return ns2d.poisson_apply({"omega": w, "S": jnp.zeros(1)}, {"omega": x,
                                                                    "S": jnp.zeros(1)})["omega"]

    def to_var2(x):
        return x / g2.cell

    smooth = jacobiator(J2, g2.pairing, to_var2, field2(3), field2(3), field2(3), field2(3))
    rough = jacobiator(J2, g2.pairing, to_var2, field2(3), field2(None), field2(None),
                       field2(None))
    assert smooth[0] < 100 * EPS * smooth[1]
    assert rough[0] > 1e-2 * rough[1]

    g1 = Grid1D(N1)

    def state1(kmax, base=0.0):
        out = {}
        for key in ("rho", "m", "sigma"):
            f = rng.standard_normal(N1)
            f = np.asarray(g1.ifft(g1.fft(f) * (g1.index <= kmax))) if kmax else f
            out[key] = jnp.asarray(f)
        out["rho"] = out["rho"] * 0.1 + base
        return out

    z1 = state1(2, 1.0)
    smooth = jacobiator(nsf1d.poisson_apply, g1.state_pairing, g1.to_variational, z1,
                        state1(2), state1(2), state1(2))
    rough = jacobiator(nsf1d.poisson_apply, g1.state_pairing, g1.to_variational, z1,
                       state1(None), state1(None), state1(None))
    assert smooth[0] < 100 * EPS * smooth[1]
    assert rough[0] > 1e-3 * rough[1]


# ------------------------------------------------------------------ fused fields and the solver
def _composed(system, z):
    return system.hamiltonian_field(z) + system.dissipative_field(z)


def test_ns2d_fused_field_is_the_composed_structure(ns):
    """vector_field (one pass, six transforms) is J grad H + G(z, grad H) grad S built from the
    operators, to round-off; a system with another viscosity is far off (negative control)."""
    system, z = ns
    fused, composed = system.vector_field(z), _composed(system, z)
    scale = float(jnp.max(jnp.abs(composed)))
    assert float(jnp.max(jnp.abs(fused - composed))) < 100 * EPS * scale
    other = _composed(system.replace(nu=0.0701), z)
    assert float(jnp.max(jnp.abs(fused - other))) > 1e6 * EPS * scale


def test_ns2d_spectral_terms_are_the_field_in_fourier_variables(ns):
    """spectral_terms' field (Basdevant's form of the bracket, four transforms) mapped back is
    vector_field to round-off on a dealiased state, and inverse undoes forward there; the field
    of another viscosity is far off (negative control)."""
    system, z = ns
    z0 = system.ravel(z)
    forward, field, inverse = system.spectral_terms()
    ref = system.vector_field(z0)
    scale = float(jnp.max(jnp.abs(ref)))
    assert float(jnp.max(jnp.abs(inverse(field(forward(z0))) - ref))) < 100 * EPS * scale
    assert float(jnp.max(jnp.abs(inverse(forward(z0)) - z0))) < 100 * EPS * float(
        jnp.max(jnp.abs(z0)))
    other = ns2d.spectral_terms(system.replace(nu=0.0701))[1]
    assert float(jnp.max(jnp.abs(inverse(other(forward(z0))) - ref))) > 1e6 * EPS * scale


def test_transformed_rk4_is_the_tableau_rk4(ns):
    """Classical RK4 stepped in the spectral variables (what ``fluid --method rk4`` runs for
    the 2D fluid) gives the tableau RK4's states to round-off, as Runge-Kutta methods commute
    with linear changes of variables; half the step differs by the truncation error (control:
    the comparison can tell two fourth-order runs apart)."""
    from metriplectic.cli._continuum import _tableau_rk4, classical_rk4

    system, z = ns
    z0 = system.ravel(z)
    assert type(classical_rk4(system)) is not type(_tableau_rk4())

    def last(method, dt):
        traj = integrate(system, z0, 0.5, dt=dt, n_save=1, method=method, adaptive=False)
        return np.asarray(traj.z)[-1]

    ref = last(_tableau_rk4(), 0.05)
    scale = float(np.max(np.abs(ref)))
    assert float(np.max(np.abs(last(classical_rk4(system), 0.05) - ref))) < 1e3 * EPS * scale
    assert float(np.max(np.abs(last(_tableau_rk4(), 0.025) - ref))) > 1e-9 * scale


def test_transformed_rk4_rows_observables_and_events_are_the_tableau_rk4s(ns):
    """Integrated in the spectral variables (the driver maps the state in once and back at each
    saved row and event test), every saved row and observable is the tableau RK4's to
    round-off, and an event on the entropy stops at the end of the first step past its
    threshold, read off the tableau rows (control: that step is inside the run); half the step
    differs (control: the rows can tell runs apart)."""
    from metriplectic.cli._continuum import _tableau_rk4, classical_rk4

    system, z = ns
    z0 = system.ravel(z)
    obs = {"enstrophy": lambda s: jnp.mean(s["omega"] ** 2)}

    def run(method, dt, event=None):
        return integrate(system, z0, 0.4, dt=dt, n_save=8, method=method, adaptive=False,
                         observables=obs, event=event)

    ref, new = run(_tableau_rk4(), 0.05), run(classical_rk4(system), 0.05)
    scale = float(np.max(np.abs(ref.z)))
    assert np.asarray(ref.z).shape == (9, system.dim)
    assert float(np.max(np.abs(np.asarray(new.z) - np.asarray(ref.z)))) < 1e3 * EPS * scale
    ens = np.asarray(ref.observables["enstrophy"])
    assert np.max(np.abs(np.asarray(new.observables["enstrophy"]) - ens)) < 1e3 * EPS * ens[0]
    half = run(_tableau_rk4(), 0.025)
    assert float(np.max(np.abs(np.asarray(half.z) - np.asarray(ref.z)))) > 1e-9 * scale
    S, t = np.asarray(ref.entropy), np.asarray(ref.t)
    threshold = 0.5 * (S[2] + S[3])
    expected = t[np.argmax(S > threshold)]
    assert 0.0 < expected < 0.4
    stop = run(classical_rk4(system), 0.05, lambda t, y, sys_: sys_.S(y) > threshold)
    assert float(stop.stats["t_final"]) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("B0", [0.0, 0.7])
def test_mhd2d_fused_field_is_the_composed_structure(mhd, B0):
    mhd2d, system, z = mhd
    system = system.replace(B0=B0)
    fused, composed = system.vector_field(z), _composed(system, z)
    scale = float(jnp.max(jnp.abs(composed)))
    assert float(jnp.max(jnp.abs(fused - composed))) < 100 * EPS * scale
    other = _composed(system.replace(eta=0.0201), z)
    assert float(jnp.max(jnp.abs(fused - other))) > 1e6 * EPS * scale


@pytest.mark.parametrize("B0", [0.0, 0.7])
def test_mhd2d_fused_picard_residual_is_the_schemes_residual(mhd, B0):
    """The fused residual (mhd2d.picard_residual, the Picard hook) equals the engine's composed
    R = z1 - z0 - dt Phi, its h, s and M R at the iterate it returns, whose bath entropy solves
    the S row exactly (R_S = 0, with both the viscous and the Ohmic dissipation); the
    unprojected iterate's R_S does not vanish (control)."""
    mhd2d, system, z = mhd
    system = system.replace(B0=B0)
    r, x, z0 = _fused_residual_matches_the_scheme(mhd2d, system, z)
    other = mhd2d.picard_residual(system.replace(eta=0.0201), z0, 0.02,
                                  mhd2d.viscous_preconditioner)(x)
    assert float(jnp.max(jnp.abs(other.r - r))) > 1e6 * EPS * float(jnp.max(jnp.abs(z0)))


def test_anderson_least_squares_is_numpys_minimum_norm_solution():
    """The Picard step's QR + SVD least squares equals NumPy's lstsq (minimum norm), also
    with the zero columns of an unfilled Anderson history; a dropped column does not."""
    from metriplectic.integrators.dg_scheme import _min_norm_lstsq

    A = RNG.standard_normal((500, 3))
    b = RNG.standard_normal(500)
    for cols in (A, A * [1.0, 1.0, 0.0], np.zeros_like(A),
                 np.column_stack([A[:, 0], 2 * A[:, 0], A[:, 1]])):
        ref = np.linalg.lstsq(cols, b, rcond=None)[0]
        got = np.asarray(_min_norm_lstsq(jnp.asarray(cols), jnp.asarray(b)))
        assert np.max(np.abs(got - ref)) < 1e3 * EPS * max(1.0, np.max(np.abs(ref)))
    wrong = np.linalg.lstsq(A[:, :2], b, rcond=None)[0]
    assert np.max(np.abs(np.asarray(_min_norm_lstsq(jnp.asarray(A), jnp.asarray(b)))[:2]
                         - wrong)) > 1e-6


def test_ns2d_fused_picard_residual_is_the_schemes_residual(ns):
    """The fused residual (ns2d.picard_residual, the Picard hook) equals the engine's composed
    R = z1 - z0 - dt Phi, its h, s and M R at the iterate it returns, whose bath entropy is set
    from the energy balance: that iterate conserves H to round-off although its vorticity is
    off the scheme by 1e-4 (the unprojected iterate does not: control), its entropy has risen
    and it is flagged exact; iterating the hook's own map x <- x' - MR converges to the
    scheme's solution, where the whole residual, the S row included, vanishes (the balance
    row's fixed point is the discrete gradient's)."""
    system, z = ns
    dt = 0.02
    _, x, z0 = _fused_residual_matches_the_scheme(ns2d, system, z, dt, s_row_solved=False)
    hook = ns2d.picard_residual(system, z0, dt, ns2d.viscous_preconditioner)
    t = hook(x)
    H0, S0 = float(system.H(z0)), float(system.S(z0))
    assert abs(float(system.H(t.x)) - H0) < 10 * EPS * abs(H0)
    assert abs(float(system.H(x)) - H0) > 1e-8 * abs(H0)
    assert bool(t.exact) and float(system.S(t.x)) > S0
    i = system.energy_scalars[0]
    assert abs(float(t.r[i])) > 1e-8  # off the scheme, the balance row is not the S row
    for _ in range(40):
        t = hook(t.x - t.mr)
    scale = float(jnp.max(jnp.abs(z0)))
    assert float(jnp.max(jnp.abs(t.r))) < 1e3 * EPS * scale
    assert abs(float(t.r[i])) < 1e3 * EPS
    assert abs(float(system.H(t.x)) - H0) < 10 * EPS * abs(H0)


def _fused_residual_matches_the_scheme(module, system, z, dt=0.02, s_row_solved=True):
    """Assert ``module.picard_residual`` equals the engine's composed residual (R, h, s, M R)
    at the iterate it returns, with (``s_row_solved``) R_S = 0 there and not at the unprojected
    iterate; returns (R, the unprojected iterate, z0)."""
    from metriplectic.integrators import dg_scheme as dg

    z0 = system.ravel(z)
    x = z0 + dt * system.vector_field(z0) + 1e-4 * jnp.asarray(RNG.standard_normal(z0.size))
    t = module.picard_residual(system, z0, dt, module.viscous_preconditioner)(x)
    phi, _, h, s = dg._discrete_field_terms(system, z0, t.x, True, False)
    r = t.x - z0 - dt * phi
    st = system._structured
    mr = system.layout.ravel(module.viscous_preconditioner(st(z0), st(r), dt, system.params))
    for got, ref in ((t.r, r), (t.h, h), (t.s, s), (t.mr, mr)):
        assert float(jnp.max(jnp.abs(got - ref))) < 100 * EPS * float(jnp.max(jnp.abs(z0)))
    if s_row_solved:
        i = system.energy_scalars[0]
        assert abs(float(r[i])) < 10 * EPS
        raw = x - z0 - dt * dg._discrete_field_terms(system, z0, x, True, False)[0]
        assert abs(float(raw[i])) > 1e-8
    return r, x, z0


def test_extrapolated_guess_is_exact_for_polynomials_of_its_degree():
    """Newton's backward extrapolation of degree q reproduces a degree-q polynomial one step
    ahead to round-off, and misses a degree q+1 one by its (q+1)-th difference."""
    import types

    from metriplectic.integrators import dg_scheme as dg

    euler = types.SimpleNamespace(vector_field=jnp.zeros_like)  # the branch not taken
    c = RNG.standard_normal((6, 3))
    for q in (2, 3, 4):
        def z(t, deg=q):
            return jnp.asarray(sum(c[j] * t**j for j in range(deg + 1)))
        ds = tuple(z(-i) - z(-i - 1) for i in range(q))
        guess = dg._extrapolated_guess(euler, z(0.0), 1.0, ds, jnp.asarray(q), jnp.asarray(True))
        assert float(jnp.max(jnp.abs(guess - z(1.0)))) < 1e3 * EPS
        ds = tuple(z(-i, q + 1) - z(-i - 1, q + 1) for i in range(q))
        guess = dg._extrapolated_guess(euler, z(0.0, q + 1), 1.0, ds, jnp.asarray(q),
                                       jnp.asarray(True))
        assert float(jnp.max(jnp.abs(guess - z(1.0, q + 1)))) > 1e-3
