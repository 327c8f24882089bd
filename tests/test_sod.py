"""``metriplectic fluid sod-box`` and its modules: the exact Riemann solver against Toro's
numbers and its own closed forms (Rankine-Hugoniot, isentropic fan, Riemann invariant); the
Lagrangian system's structure (constant skew J, Jacobi, G(z, h)h = 0, the equations of motion);
a discrete-gradient run with exact energy, volume and mass, monotone entropy and the wall
momentum balance to round-off; a coarse Sod run against the exact solution; the relaxation to
the maximum-entropy box state; negative controls and bad input."""

from __future__ import annotations

import contextlib
import io
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic.cli import main
from metriplectic.fluids import lagrangian1d as lg
from metriplectic.fluids import riemann

EPS = np.finfo(float).eps
G14 = 1.4


def _run(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    return json.loads(buf.getvalue())


# ------------------------------------------------------------------------------ Riemann solver
@pytest.mark.parametrize("left, right, p_star, u_star", [
    # Toro (2009), Table 4.2: tests 1-5, five significant digits
    ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 0.30313, 0.92745),
    ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 0.00189, 0.0),
    ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), 460.894, 19.5975),
    ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), 46.0950, -6.19633),
    ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950), 1691.64, 8.68975),
])
def test_riemann_star_state_matches_toro(left, right, p_star, u_star):
    # Toro prints six significant digits (the 123 problem's p* and u* five decimals), from
    # inputs themselves rounded (test 5): agreement to 1e-5 relative or 5e-6 absolute
    sol = riemann.solve(left, right, G14)
    for got, ref in ((sol.p_star, p_star), (sol.u_star, u_star)):
        assert abs(got - ref) <= max(1e-5 * abs(ref), 5e-6), (got, ref)


def test_riemann_sod_closed_forms():
    sol = riemann.solve()
    (rl, ul, pl), (rr, ur, pr) = riemann.SOD
    assert (sol.left_wave, sol.right_wave) == ("rarefaction", "shock")
    assert abs(sol.p_star - 0.30313) < 5e-6 and abs(sol.u_star - 0.92745) < 5e-6
    assert abs(sol.rho_star_left - 0.42632) < 5e-6 and abs(sol.rho_star_right - 0.26557) < 5e-6
    # Rankine-Hugoniot at the right shock, in the lab frame: [rho (u - S)], [rho u (u - S) + p],
    # [E (u - S) + p u] vanish, E = p/(g-1) + rho u^2/2
    S = sol.speeds()["right_head"]
    r2, u2, p2 = sol.rho_star_right, sol.u_star, sol.p_star

    def fluxes(r, u, p):
        E = p / (G14 - 1) + 0.5 * r * u * u
        return np.array([r * (u - S), r * u * (u - S) + p, E * (u - S) + p * u])

    np.testing.assert_allclose(fluxes(r2, u2, p2), fluxes(rr, ur, pr), rtol=0, atol=1e-14)
    # the fan: u - c = xi, u + 2c/(g-1) = u_L + 2c_L/(g-1), p/rho^g = p_L/rho_L^g
    sp = sol.speeds()
    xi = np.linspace(sp["left_head"], sp["left_tail"], 9)[1:-1]
    r, u, p = riemann.sample(sol, xi)
    c = np.sqrt(G14 * p / r)
    np.testing.assert_allclose(u - c, xi, atol=1e-14)
    np.testing.assert_allclose(u + 2 * c / (G14 - 1), ul + 2 * math.sqrt(G14) / (G14 - 1),
                               atol=1e-14)
    np.testing.assert_allclose(p / r**G14, pl / rl**G14, rtol=1e-13)
    # the left star state is on the same isentrope; p and u are continuous at the contact
    assert abs(sol.p_star / sol.rho_star_left**G14 - 1.0) < 1e-14
    rc, uc, pc = riemann.sample(sol, np.array([sp["contact"] - 1e-9, sp["contact"] + 1e-9]))
    assert np.ptp(uc) == 0 and np.ptp(pc) == 0 and rc[0] > rc[1]


def test_riemann_symmetric_rarefactions_closed_form():
    # two equal rarefactions: u* = 0 and the invariant gives c* = c - (g-1) u0/2
    u0, g = 0.5, 1.4
    sol = riemann.solve((1.0, -u0, 1.0), (1.0, u0, 1.0), g)
    c = math.sqrt(g)
    assert abs(sol.u_star) < 1e-15
    assert abs(sol.p_star - ((c - 0.5 * (g - 1) * u0) / c) ** (2 * g / (g - 1))) < 1e-14
    # negative control: a shock's Hugoniot would give another p*
    with pytest.raises(ValueError, match="vacuum"):
        riemann.solve((1.0, -10.0, 1.0), (1.0, 10.0, 1.0), g)


# ------------------------------------------------------------------------- Lagrangian system
N = 12


@pytest.fixture(scope="module")
def small():
    m, z0 = lg.sod_box(N)
    system = lg.lagrangian1d_system(m, mu=0.02, kappa=0.03)
    rng = np.random.default_rng(1)
    z = {"tau": np.asarray(z0["tau"]) * (1 + 0.1 * rng.standard_normal(N)),
         "u_face": 0.3 * rng.standard_normal(N - 1),
         "s": np.asarray(z0["s"]) + 0.2 * rng.standard_normal(N)}
    return system, lg.state(z["tau"], z["u_face"], z["s"]), rng


def _flat(system, d):
    return np.asarray(system.ravel(d))


def _rand(system, rng, positive_s=False):
    v = rng.standard_normal(system.dim)
    d = system.unravel(v)
    if positive_s:
        d = {**d, "s": np.abs(np.asarray(d["s"])) + 0.5}
    return d


def test_poisson_operator_is_constant_skew_and_jacobi_holds(small):
    system, z, rng = small
    p = system.params
    a, b = _rand(system, rng), _rand(system, rng)
    Ja = _flat(system, lg.poisson_mv(z, a, p))
    Jb = _flat(system, lg.poisson_mv(z, b, p))
    A, B = _flat(system, a), _flat(system, b)
    assert abs(A @ Jb + B @ Ja) < 1e-13 * np.abs(A) @ np.abs(Jb)
    # the same matrix at another state: every derivative of J vanishes, so Jacobi is exact
    z2 = {**z, "tau": 2.0 * z["tau"], "s": z["s"] - 1.0}
    np.testing.assert_array_equal(_flat(system, lg.poisson_mv(z2, a, p)), Ja)
    # J grad S = 0 and J grad V = 0 (entropy and volume are Casimirs)
    m = np.asarray(p["m"])
    gS = {"tau": jnp.zeros(N), "u_face": jnp.zeros(N - 1), "s": jnp.asarray(m)}
    gV = {"tau": jnp.asarray(m), "u_face": jnp.zeros(N - 1), "s": jnp.zeros(N)}
    assert np.max(np.abs(_flat(system, lg.poisson_mv(z, gS, p)))) == 0
    assert np.max(np.abs(_flat(system, lg.poisson_mv(z, gV, p)))) < 1e-15
    # the Jacobiator of linear functionals (fields.jacobiator, nested forward derivatives):
    # every term is zero for this J (the brackets of linear functionals are constants); negative
    # control, the conformally scaled J(z) = (sum m tau^2) J, a state-dependent skew operator
    from metriplectic.fields.forms import jacobiator

    def J(q, g):
        return lg.poisson_mv(q, g, p)

    def J_scaled(q, g):
        return jax.tree.map(lambda v: jnp.sum(p["m"] * q["tau"] ** 2) * v, J(q, g))

    def pair(x, y):
        return sum(jnp.vdot(x[k], y[k]) for k in x)

    probes = [_rand(system, rng) for _ in range(3)]
    defect, size = jacobiator(J, pair, lambda g: g, z, *probes)
    assert defect == 0.0 and size == 0.0
    defect, size = jacobiator(J_scaled, pair, lambda g: g, z, *probes)
    assert defect > 1e-3 * size


def test_metric_is_degenerate_symmetric_psd_for_any_h(small):
    system, z, rng = small
    p = system.params
    for _ in range(3):
        h = _rand(system, rng, positive_s=True)
        a, b = _rand(system, rng), _rand(system, rng)
        Gh = _flat(system, lg.metric_mv(z, h, h, p))
        assert np.max(np.abs(Gh)) == 0.0  # B(h)h = 0 exactly, in floating point
        Ga, Gb = (_flat(system, lg.metric_mv(z, h, v, p)) for v in (a, b))
        A, B = _flat(system, a), _flat(system, b)
        assert abs(A @ Gb - B @ Ga) < 1e-13 * (np.abs(A) @ np.abs(Gb))
        assert A @ Ga >= 0


def _broken_metric(z, h, v, params):
    # negative control: the temperature of the viscous and thermal pairs read from the state,
    # not from h (a metric built from the wrong energy gradient)
    T = lg.temperature(z, params)
    m = params["m"]
    h = {**h, "s": m * T}
    return lg.metric_mv(z, h, v, params)


def test_broken_metric_fails_the_degeneracy(small):
    system, z, rng = small
    h = _rand(system, rng, positive_s=True)
    Gh = _flat(system, _broken_metric(z, h, h, system.params))
    assert np.max(np.abs(Gh)) > 1e-3


def test_equations_of_motion(small):
    system, z, _ = small
    p = system.params
    m = np.asarray(p["m"])
    mf = 0.5 * (m[:-1] + m[1:])
    mu, kappa, cv = 0.02, 0.03, 2.5
    tau, u, s = (np.asarray(z[k]) for k in ("tau", "u_face", "s"))
    T = tau ** (1 - G14) * np.exp(s / cv)
    P = T / tau
    du = np.diff(np.r_[0.0, u, 0.0])
    sigma = mu * du / (m * tau)
    dx = m * tau
    dxf = 0.5 * (dx[:-1] + dx[1:])
    q = kappa * (T[:-1] - T[1:]) / dxf
    qpad = np.r_[0.0, q, 0.0]
    rate = system.unravel(system.vector_field(system.ravel(z)))
    np.testing.assert_allclose(rate["tau"], du / m, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(rate["u_face"], (P[:-1] - P[1:] + sigma[1:] - sigma[:-1]) / mf,
                               rtol=1e-12, atol=1e-12 * np.max(np.abs(P)) / np.min(mf))
    heat = mu * du**2 / (m * tau) + qpad[:-1] - qpad[1:]
    np.testing.assert_allclose(rate["s"], heat / (m * T), rtol=1e-12, atol=1e-13)
    dS = float(np.sum(m * np.asarray(rate["s"])))
    assert abs(dS - float(lg.entropy_production(z, p))) < 1e-12 * abs(dS) and dS > 0


# ------------------------------------------------------------------------ discrete-gradient run
STEPS = 400


@pytest.fixture(scope="module")
def dg_run():
    from metriplectic.integrate import integrate

    m, z0 = lg.sod_box(N)
    system = lg.lagrangian1d_system(m, mu=0.01, kappa=0.01)
    tr = integrate(system, system.ravel(z0), 0.4, dt=1e-3, n_save=STEPS,
                   method="discrete-gradient",
                   observables={"P": lambda z: lg.momentum(z, system.params),
                                "V": lambda z: lg.volume(z, system.params),
                                "M": lambda z: lg.mass(z, system.params)})
    return system, tr


def test_dg_energy_volume_mass_exact_entropy_monotone(dg_run):
    system, tr = dg_run
    H, S = np.asarray(tr.energy), np.asarray(tr.entropy)
    assert H.size == STEPS + 1
    assert np.max(np.abs(H - H[0])) < 1e-12 * abs(H[0])
    assert abs(H[0] - 1.375) < 4 * EPS  # the step's energy: (1 + 0.1)/2/(g - 1)
    dS = np.diff(S)
    assert np.min(dS) >= -1e-14 * max(1.0, np.max(np.abs(S)))
    assert S[-1] - S[0] > 1e-3  # negative control: the run really produced entropy
    V, M = np.asarray(tr.observables["V"]), np.asarray(tr.observables["M"])
    assert np.max(np.abs(V - 1.0)) < 8 * EPS and np.max(np.abs(M - 0.5625)) < 8 * EPS
    P = np.asarray(tr.observables["P"])
    assert np.max(np.abs(P)) > 1e-3  # the walls push: momentum is not an invariant here


def test_wall_momentum_balance_to_round_off(dg_run):
    from metriplectic.integrators.dg_scheme import _energy_gradient

    system, tr = dg_run
    p = system.params
    zs = np.asarray(tr.z)
    dt = 1e-3
    worst = worst_midpoint = 0.0
    for k in range(0, STEPS, 20):
        z0, z1 = jnp.asarray(zs[k]), jnp.asarray(zs[k + 1])
        hb = system.unravel(_energy_gradient(system, z0, z1))
        d0, d1 = system.unravel(z0), system.unravel(z1)
        dP = float(lg.momentum(d1, p) - lg.momentum(d0, p))
        imp = float(lg.wall_impulse(d0, d1, hb, dt, p))
        scale = dt * float(np.max(np.abs(lg.pressure(d0, p))))
        worst = max(worst, abs(dP - imp) / scale)
        # negative control: the midpoint pressure instead of the discrete gradient's
        zm = {key: 0.5 * (d0[key] + d1[key]) for key in d0}
        hm = {**hb, "tau": -p["m"] * lg.pressure(zm, p)}
        worst_midpoint = max(worst_midpoint,
                             abs(dP - float(lg.wall_impulse(d0, d1, hm, dt, p))) / scale)
    # 900 eps: compiled unoptimised (tests/conftest.py) the worst step gives 1.35e-13
    assert worst < 2e-13
    assert worst_midpoint > 1e3 * worst


# ------------------------------------------------------------------------------ the command
COARSE = ["fluid", "sod-box", "--cells", "100", "--dt", "1e-3", "--t-end", "0.2",
          "--save-every", "50", "--json"]


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    out = tmp_path_factory.mktemp("sod") / "sod.nc"
    return _run([*COARSE, "--out", str(out)]), out


def test_coarse_sod_box_matches_the_exact_riemann_solution(coarse):
    rep, _ = coarse
    assert rep["grid"] == 100 and rep["steps"] == 200
    H, S = np.asarray(rep["energy"]), np.asarray(rep["entropy"])
    assert np.max(np.abs(H - H[0])) < 1e-12 * H[0]
    assert np.min(np.diff(S)) >= -1e-14 * max(1.0, np.max(np.abs(S)))
    prof = rep["profile"]
    assert set(prof) == {"x", "rho", "u", "p", "T"} and len(prof["x"]) == 100
    x = np.asarray(prof["x"])
    assert 0 < x[0] < x[-1] < 1 and np.all(np.diff(x) > 0)
    cmp = rep["riemann"]
    assert cmp["valid"]
    err = cmp["errors"]
    # 100 cells: within a cell or two of the exact positions, the plateau within 0.5 %
    assert err["shock_position"] < 0.01 and err["contact_position"] < 0.01
    assert err["interface_position"] < 0.01
    assert err["p_star_relative"] < 5e-3 and err["u_star_relative"] < 5e-3
    # negative control: the exact shock of a time 5 % later is outside the tolerance
    late = 0.5 + 0.21 * riemann.solve().speeds()["right_head"]
    assert abs(cmp["measured"]["shock"] - late) > 0.01


def test_sod_box_file(coarse):
    import xarray as xr

    rep, out = coarse
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        ds = ds.load()
    assert ds.attrs["command"] == "fluid" and int(ds.attrs["complete"]) == 1
    for name in ("rho", "u", "T", "p", "x_cell", "tau", "s"):
        assert ds[name].dims == ("t", "x") and ds[name].shape == (5, 100), name
    assert ds["u_face"].dims == ("t", "face") and ds["u_face"].shape == (5, 99)
    np.testing.assert_array_equal(ds["rho"].values[-1], rep["profile"]["rho"])
    np.testing.assert_array_equal(ds["energy"].values, rep["energy"])
    # the initial step: rho = 1 | 0.125 with the interface on the middle face
    np.testing.assert_array_equal(ds["rho"].values[0], np.where(np.arange(100) < 50, 1, 0.125))


def test_sod_box_resume_is_exact(coarse, tmp_path):
    import xarray as xr

    rep, out = coarse
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        ds = ds.load()
    part = tmp_path / "part.nc"
    cut = ds.isel(t=slice(0, 3))
    cut.attrs["complete"] = 0
    cut.to_netcdf(part, engine="h5netcdf")
    again = _run([*COARSE, "--out", str(part), "--resume"])
    np.testing.assert_array_equal(again["energy"], rep["energy"])
    np.testing.assert_array_equal(again["profile"]["p"], rep["profile"]["p"])


@pytest.mark.slow
def test_relaxes_to_the_maximum_entropy_box_state():
    # slow (1000 steps plus a compile); its number is printed by benchmarks/bench_fluid_sod.py
    rep = _run(["fluid", "sod-box", "--cells", "16", "--viscosity", "0.1", "--conductivity",
                "0.1", "--dt", "0.05", "--t-end", "50", "--save-every", "100", "--json"])
    eq = rep["equilibrium"]
    # closed form: M = 0.5625, V = 1, E = 1.375
    tau, T, S_max = lg.max_entropy(0.5625, 1.0, 1.375)
    assert abs(eq["entropy_max"] - S_max) < 1e-15 * abs(S_max)
    # S below S_max up to the round-off of the energy (S can exceed it by ~1e-13 there)
    assert -1e-12 * abs(S_max) < eq["deficit"] < 1e-8 * abs(S_max)
    S = np.asarray(rep["entropy"])
    assert S_max - S[0] > 0.05  # negative control: it started far from the maximum
    assert rep["riemann"]["valid"] is False
    prof = rep["profile"]
    np.testing.assert_allclose(prof["rho"], 1 / tau, rtol=1e-4)
    np.testing.assert_allclose(prof["T"], T, rtol=1e-4)
    # the uniform state is a fixed point of the system, with S there the closed form
    m, _ = lg.sod_box(16)
    system = lg.lagrangian1d_system(m, mu=0.1, kappa=0.1)
    zs = lg.max_entropy_state(m, 1.0, 1.375)
    assert np.max(np.abs(np.asarray(system.vector_field(system.ravel(zs))))) < 1e-12
    assert abs(float(lg.entropy(zs, system.params)) - S_max) < 1e-14 * abs(S_max)
    assert abs(float(lg.energy(zs, system.params)) - 1.375) < 16 * EPS
