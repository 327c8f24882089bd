"""The Landau particle system: kernel, moment path, metric structure, entropies, integrators."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS, loglog_slope

from metriplectic.landau.cases import CASES
from metriplectic.landau.driver import setup, simulate, solver
from metriplectic.landau.entropy import Grid, blob_density, blob_entropy, particle_entropy
from metriplectic.landau.kernel import apply_metric, kernel_matrix, moment_apply, pair_apply
from metriplectic.landau.system import landau_system


def numpy_metric(v, w, C, gamma, broken=0.0):
    """Dense (Nd, Nd) metric from its blocks, in plain NumPy: G_ij = -A(v_i - v_j) (i != j),
    G_ii = sum_j (w_j / w_i) A(v_i - v_j). ``broken`` adds -broken * z z^T / |z|^2 * C|z|^{2+g}
    to A, a symmetric kernel with A(z) z != 0 (the negative control)."""
    N, d = v.shape
    G = np.zeros((N * d, N * d))
    for i in range(N):
        for j in range(N):
            if i == j:
                continue
            z = v[i] - v[j]
            r2 = z @ z
            A = C * r2 ** (0.5 * gamma) * (r2 * np.eye(d) - (1.0 - broken) * np.outer(z, z))
            G[i * d:(i + 1) * d, j * d:(j + 1) * d] = -A
            G[i * d:(i + 1) * d, i * d:(i + 1) * d] += (w[j] / w[i]) * A
    return G


def random_state(rng, N, d):
    return rng.normal(size=(N, d)) + 0.5, rng.uniform(0.2, 1.5, N)


def degeneracy(G, g):
    """|G g| relative to the no-cancellation size |G| |g| (entry by entry)."""
    return np.linalg.norm(G @ g) / np.linalg.norm(np.abs(G) @ np.abs(g))


# ------------------------------------------------------------------ kernel and metric

@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("gamma", [0.0, -3.0])
def test_pair_sum_equals_numpy_dense(rng, d, gamma):
    v, w = random_state(rng, 37, d)
    u = rng.normal(size=v.shape)
    G = numpy_metric(v, w, 0.3, gamma)
    ref = (G @ u.ravel()).reshape(v.shape)
    got = pair_apply(v, u / w[:, None], v, u / w[:, None], w, 0.3, gamma, tile=8, row_tile=16)
    assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()


@pytest.mark.parametrize("d", [2, 3])
def test_moment_path_equals_pair_sum(rng, d):
    # off-centre velocities: the moment path must not lose digits to the mean
    v, w = random_state(rng, 300, d)
    v = v + 3.0
    u = rng.normal(size=v.shape) * w[:, None]
    pair = np.asarray(apply_metric(v, u, w, 1 / 16, 0.0, moments=False))
    mom = np.asarray(moment_apply(v, u, w, 1 / 16))
    assert np.abs(mom - pair).max() <= 50 * EPS * np.abs(pair).max()
    # and it is no identity: a kernel with a different C gives a different answer
    assert np.abs(np.asarray(moment_apply(v, u, w, 1 / 15)) - pair).max() > 1e-3 * np.abs(
        pair).max()


@pytest.mark.parametrize("d", [2, 3])
def test_moment_path_centres_each_component_on_its_own_mean(rng, d):
    """A drift of opposite signs per component (mean (30, -30, 0)): centring by the mean of
    each component keeps the moment path at round-off; a shift that is not the mean vector
    (e.g. the mean of all components together, here 0) loses digits to the drift."""
    v, w = random_state(rng, 300, d)
    v = v + np.array([30.0, -30.0, 0.0][:d])
    u = rng.normal(size=v.shape) * w[:, None]
    pair = np.asarray(apply_metric(v, u, w, 1 / 16, 0.0, moments=False))
    mom = np.asarray(moment_apply(v, u, w, 1 / 16))
    assert np.abs(mom - pair).max() <= 50 * EPS * np.abs(pair).max()


@pytest.mark.parametrize("d,gamma", [(2, 0.0), (2, -3.0), (3, 0.0), (3, -3.0)])
def test_dense_metric_symmetric_psd_degenerate(rng, d, gamma):
    N = 200 // d
    v, w = random_state(rng, N, d)
    G = numpy_metric(v, w, 1.0, gamma)
    # the library's matrix-free apply is this matrix
    u = rng.normal(size=v.shape)
    got = np.asarray(apply_metric(v, u, w, 1.0, gamma))
    assert np.abs(got - (G @ u.ravel()).reshape(v.shape)).max() < 1e-12 * np.abs(got).max()
    assert np.abs(G - G.T).max() <= 4 * EPS * np.abs(G).max()
    lam = np.linalg.eigvalsh(0.5 * (G + G.T))
    assert lam.min() >= -1e-13 * lam.max()
    gH = (w[:, None] * v).ravel()
    assert degeneracy(G, gH) < 1e-14
    for k in range(d):
        gP = np.zeros_like(v)
        gP[:, k] = w
        assert degeneracy(G, gP.ravel()) < 1e-14
    # library apply annihilates grad H too
    gHa = np.asarray(apply_metric(v, w[:, None] * v, w, 1.0, gamma))
    scale = np.asarray(apply_metric(v, np.abs(w[:, None] * v), w, 1.0, gamma))
    assert np.abs(gHa).max() < 1e-13 * (np.abs(scale).max() + np.abs(G).max() * np.abs(v).max())


def test_negative_control_kernel_not_annihilating(rng):
    v, w = random_state(rng, 40, 2)
    G = numpy_metric(v, w, 1.0, 0.0, broken=0.1)  # A(z) z = 0.1 C |z|^2 z != 0
    assert np.abs(G - G.T).max() <= 4 * EPS * np.abs(G).max()  # symmetry survives the error
    lam = np.linalg.eigvalsh(G)
    assert lam.min() >= -1e-13 * lam.max()  # and so does positivity (|z|^2 I - 0.9 zz^T > 0)
    assert degeneracy(G, (w[:, None] * v).ravel()) > 1e-3  # only the degeneracy check catches it


def test_kernel_matrix_is_c_times_z_to_the_gamma_times_the_projector():
    """A(z) = C |z|^gamma (|z|^2 I - z z^T): A z = 0, and on a vector orthogonal to z it is
    C |z|^(gamma + 2)."""
    z = np.array([1.0, -2.0, 0.5])
    r = np.linalg.norm(z)
    for gamma in (0.0, -3.0, 1.5):
        A = kernel_matrix(z, 0.3, gamma)
        np.testing.assert_allclose(A @ z, 0.0, atol=1e-14 * r ** (gamma + 3))
        y = np.cross(z, [0.0, 0.0, 1.0])
        np.testing.assert_allclose(A @ y, 0.3 * r ** (gamma + 2) * y, rtol=1e-14)
    assert not np.any(kernel_matrix(np.zeros(3), 0.3, -3.0))  # the pair i = j


def test_sharded_pair_sum_on_two_host_devices():
    code = textwrap.dedent("""
        import json, numpy as np, jax
        from metriplectic.landau.kernel import pair_apply_sharded, apply_metric
        rng = np.random.default_rng(0)
        v = rng.normal(size=(301, 3)); u = rng.normal(size=(301, 3)); w = rng.uniform(.5, 1, 301)
        a = pair_apply_sharded(v, u, w, 0.1, -3.0, tile=64)
        b = apply_metric(v, u, w, 0.1, -3.0)
        print(json.dumps({"devices": jax.device_count(),
                          "used": len(a.sharding.device_set) if hasattr(a, "sharding") else 1,
                          "err": float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())}))
    """)
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = dict(os.environ, XLA_FLAGS=flags.strip(), JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["devices"] == 2 and res["used"] == 2
    assert res["err"] < 1e-14


# ------------------------------------------------------------------ entropies

def test_blob_entropy_is_the_potential_of_the_published_force(rng):
    """Autodiff of S_blob equals w_i h^d sum_g log f~(x_g) grad psi(x_g - v_i), written out in
    NumPy; the gradient of -h^d sum f~ log f~ alone does not (on a truncated grid)."""
    grid = Grid(-3.0, 3.0, 12, 2)
    eps = 0.64 * grid.h ** 1.98
    v = rng.uniform(-3, 3, size=(60, 2))
    w = rng.uniform(0.1, 1, 60) / 60
    x = grid.points()
    diff = x[None, :, :] - v[:, None, :]  # (N, M, d)
    psi = np.exp(-np.sum(diff ** 2, axis=2) / (2 * eps)) / (2 * np.pi * eps)
    f = w @ psi
    grad_psi = -diff / eps * psi[:, :, None]  # gradient of psi at x_g - v_i
    force = w[:, None] * grid.volume * np.einsum("g,igk->ik", np.log(f), grad_psi)
    auto = np.asarray(jax.grad(lambda vv: blob_entropy(vv, jnp.asarray(w), grid, eps))(v))
    assert np.abs(auto - force).max() <= 1e-12 * np.abs(force).max()

    def flogf_only(vv):
        ff = blob_density(vv, jnp.asarray(w), grid, eps)
        return -grid.volume * jnp.sum(ff * jnp.log(ff))

    other = np.asarray(jax.grad(flogf_only)(v))
    assert np.abs(other - force).max() > 1e-3 * np.abs(force).max()


def test_blob_density_on_the_grid_is_the_gaussian_sum_at_its_centres():
    """The separable (tensor-product) blob density equals sum_q w_q psi(x - v_q) evaluated
    point by point, for an anisotropic cloud (each axis its own spread and offset)."""
    from metriplectic.landau.entropy import particle_density

    rng = np.random.default_rng(3)
    for d in (2, 3):
        grid = Grid(-3.0, 3.0, 5, d)
        v = rng.normal(size=(40, d)) * np.array([0.5, 1.0, 1.5][:d]) + np.array(
            [0.7, -0.4, 0.1][:d])
        w = rng.uniform(0.2, 1.0, 40)
        f = np.asarray(blob_density(jnp.asarray(v), jnp.asarray(w), grid, 0.3))
        direct = np.asarray(particle_density(jnp.asarray(grid.points()), jnp.asarray(v),
                                             jnp.asarray(w), 0.3)).reshape((5,) * d)
        np.testing.assert_allclose(f, direct, rtol=1e-13, atol=1e-15 * direct.max())


def test_particle_entropy_matches_numpy(rng):
    v = rng.normal(size=(50, 2))
    w = rng.uniform(0.1, 1, 50) / 50
    eps = 0.1
    diff = v[:, None, :] - v[None, :, :]
    f = (np.exp(-np.sum(diff ** 2, axis=2) / (2 * eps)) / (2 * np.pi * eps)) @ w
    assert abs(float(particle_entropy(v, w, eps, tile=7)) + w @ np.log(f)) < 1e-13
    g = jax.grad(lambda x: particle_entropy(x, jnp.asarray(w), eps, tile=7))(v)
    h = 1e-6
    e = np.zeros_like(v)
    e[3, 1] = h
    fd = (float(particle_entropy(v + e, w, eps)) - float(particle_entropy(v - e, w, eps))) / (2 * h)
    assert abs(float(g[3, 1]) - fd) < 1e-7 * max(1.0, abs(fd))


# ------------------------------------------------------------------ the discrete gradient

@pytest.fixture(scope="module")
def one_step():
    """One engine step (discrete gradient, Newton-Krylov) of each case/entropy, dt = 0.01.

    One saved interval (two rows): the shape of the compiled program that the checkpointed runs
    below (one interval a segment) use too, so that a case at n = 10 compiles once per module.
    """
    import metriplectic as mp

    out = {}

    def run(case, entropy, n=10, dt=0.01):
        key = (case, entropy, n, dt)
        if key not in out:
            p = setup(case, n, entropy=entropy)
            system, v0 = landau_system(problem=p)
            tr = mp.integrate(system, v0, p.case.t0 + dt, t0=p.case.t0, dt=dt, n_save=1,
                              method="discrete-gradient", solver=solver())
            out[key] = p, system, v0, tr.z[-1].reshape(v0.shape), tr
        return out[key]

    return run


@pytest.mark.parametrize("case,entropy", [("bkw2d", "blob"), ("bkw2d", "particles"),
                                          ("coulomb-two-gaussians", "blob"),
                                          ("coulomb-two-gaussians", "particles")])
def test_dg_step_conserves_and_increases_entropy(one_step, case, entropy):
    p, _, v0, v1, tr = one_step(case, entropy)
    v0, v1 = jnp.asarray(v0), jnp.asarray(v1)
    H0, H1 = float(p.H(v0)), float(p.H(v1))
    pscale = float(p.w @ np.linalg.norm(p.v0, axis=1))
    assert abs(H1 - H0) / H0 < 1e-13
    assert float(np.abs(np.asarray(p.P(v1) - p.P(v0))).max()) / pscale < 1e-14
    assert float(p.S(v1) - p.S(v0)) > 0
    assert tr.stats["newton_iterations_max"] <= 10


def _weighted_residual(p, v0, v1, dt, weighted=True):
    r"""R(v1) = v1 - v0 - dt G(vm) (grad S(vm) + coef W dv): the particle scheme in velocities,
    written out (``weighted=False``: the Euclidean correction coef dv of the same form)."""
    w = jnp.asarray(p.w)[:, None]
    dv, vm = v1 - v0, 0.5 * (v0 + v1)
    g = jax.grad(p.S)(vm)
    m = w if weighted else jnp.ones_like(w)
    coef = (p.S(v1) - p.S(v0) - jnp.sum(g * dv)) / jnp.sum(m * dv * dv)
    return v1 - v0 - dt * p.apply_G(vm, g + coef * m * dv)


@pytest.mark.parametrize("case", ["bkw2d", "coulomb-two-gaussians"])
def test_engine_step_is_the_weighted_particle_scheme(one_step, case):
    """The engine's discrete gradient with the system's pairing W = diag(w) is the particle
    scheme's: its step solves that scheme's equation, written out here, to round-off, and not
    the equation with the Euclidean correction (the negative control)."""
    p, _, v0, v1, _ = one_step(case, "blob")
    v0, v1 = jnp.asarray(v0), jnp.asarray(v1)
    w = p.w[:, None]

    def energy_norm(x):  # relative to |v1|_W, the norm the energy error is measured in
        return float(np.sqrt(np.sum(w * x * x) / np.sum(w * np.asarray(v1) ** 2)))

    r_w = energy_norm(np.asarray(_weighted_residual(p, v0, v1, 0.01)))
    r_e = energy_norm(np.asarray(_weighted_residual(p, v0, v1, 0.01, weighted=False)))
    # the written-out residual carries the cancellation of S(v1) - S(v0) - grad S . dv
    # divided by dv.W dv (~1e-5): 1e-13 measured on bkw2d, 2e-14 on the Coulomb case
    assert r_w < 1e-12, r_w
    assert r_e > 1e3 * r_w, (r_e, r_w)


def test_energy_is_conserved_by_the_metric_not_only_the_projection(one_step):
    """h.Phi = 0 for the plain midpoint field (no projection) of the Landau metric, whose
    degeneracy G grad H = 0 holds at every state; a symmetric PSD metric without it (negative
    control) gives h.Phi of the size of the field."""
    import metriplectic as mp
    from metriplectic.integrators.dg_scheme import _discrete_field, _energy_gradient

    p, system, v0, v1, _ = one_step("bkw2d", "blob")
    mv = system.metric_op.mv
    broken = mp.MetriplecticSystem(
        J=None, G=mp.Operator(lambda z, u, prm: mv(z, u, prm) + 0.05 * u / prm["w"][:, None]),
        H=system.energy_fn, S=system.entropy_fn, shape=v0.shape, params=system.params)
    a, b = jnp.asarray(v0).ravel(), jnp.asarray(v1).ravel()
    for sys_, small in ((system, True), (broken, False)):
        h = _energy_gradient(sys_, a, b)
        phi = _discrete_field(sys_, a, b, enforce=False)
        rel = abs(float(h @ phi)) / float(jnp.linalg.norm(h) * jnp.linalg.norm(phi))
        assert (rel < 1e-14) if small else (rel > 1e-3), rel


def _count(jaxpr, primitive):
    """Equations of ``primitive`` in a jaxpr and every sub-jaxpr (loop bodies, branches)."""
    n = 0
    for eqn in jaxpr.eqns:
        n += eqn.primitive.name == primitive
        for param in eqn.params.values():
            for sub in param if isinstance(param, (list, tuple)) else [param]:
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    n += _count(inner, primitive)
    return n


def test_newton_krylov_step_holds_the_entropy_a_few_times():
    """What the Landau step compiles: the blob density takes d exponentials per evaluation,
    and the step's program holds the density at three call sites only (the predictor's
    gradient, the residual's two values and its three gradients, each from one loop body; the
    products reuse the residual's linearisation); fresh jvp products (the negative control)
    add the residual's copy inside GMRES."""
    from metriplectic.integrators import dg_scheme as dg

    system, v0 = landau_system("bkw2d", 6)
    d = v0.shape[1]
    z0 = jnp.asarray(v0).ravel()

    def exps(linear):
        def step(z):
            return dg._newton_step(system, z, 0.01, dg.DEFAULT_NEWTON_TOL, 20, True, linear)
        return _count(jax.make_jaxpr(step)(z0).jaxpr, "exp")

    cfg = solver()
    assert cfg.linearize
    assert exps(dg._Linear("gmres", dense_size=False, linearize=True)) == 3 * d
    assert exps(dg._Linear("gmres", dense_size=False)) > 3 * d


def test_explicit_conserves_momentum_not_energy():
    r = simulate(setup("bkw2d", 10), "euler", 0.02, 0.2, 2)
    pscale = float(r.problem.w @ np.linalg.norm(r.v[0], axis=1))
    assert np.abs(r.problem.w @ r.v[-1] - r.problem.w @ r.v[0]).max() / pscale < 1e-14
    assert abs(r.obs["energy"][-1] - r.obs["energy"][0]) / r.obs["energy"][0] > 1e-8


def test_sign_flipped_entropy_gradient_lowers_entropy():
    """Negative control: a force that is not the gradient of S (here -grad S) makes the
    entropy production grad S . G g negative, and an explicit run loses entropy."""
    p = setup("bkw2d", 10)
    v0 = jnp.asarray(p.v0)
    gS = jax.grad(p.S)(v0)
    assert float(jnp.sum(gS * p.apply_G(v0, gS))) > 0
    assert float(jnp.sum(gS * p.apply_G(v0, -gS))) < 0
    v1 = v0 + 0.01 * p.apply_G(v0, -gS)  # one explicit Euler step with the wrong force
    assert float(p.S(v1)) < float(p.S(v0))


# ------------------------------------------------------------------ runs of the cases

def test_bkw2d_run_invariants_and_entropy_monotone(tmp_path):
    # checkpointed (one saved interval a segment): the program of the one-step fixture
    r = simulate(setup("bkw2d", 10), "discrete-gradient", 0.01, 0.3, 4,
                 checkpoint=tmp_path / "run.nc")
    o = r.obs
    assert o["energy_error_max"] < 1e-13
    assert o["momentum_error_max"] < 1e-14
    assert r.stats["dS_min"] > 0
    assert r.stats["dH_max"] < 1e-13 * o["energy"][0]
    assert np.all(np.diff(o["entropy"]) > 0)
    # the statistics are the largest changes between saved times, not a stuck value: the
    # energy and momentum recomputed from the saved velocities change by round-off
    w = r.problem.w[:, None]
    E = 0.5 * np.sum(w * r.v * r.v, axis=(1, 2))
    P = np.sum(w * r.v, axis=1)
    assert r.stats["dH_max"] == np.abs(np.diff(o["energy"])).max()
    assert r.stats["dP_max"] == np.abs(np.diff(o["momentum"], axis=0)).max()
    assert 0 < r.stats["dH_max"] < 1e-13 * E[0] and 0 < np.abs(np.diff(E)).max() < 1e-13 * E[0]
    assert 0 < np.abs(np.diff(P, axis=0)).max() < 1e-14
    # the run is the engine's: its Trajectory, at the same times
    tr = r.trajectory
    np.testing.assert_array_equal(tr.t, r.t)
    np.testing.assert_array_equal(tr.z.reshape(r.v.shape), r.v)
    assert tr.stats["solver"] == "newton-krylov" and r.stats["newton_mean"] <= 6


def _initial_l2_error(n, exponent=1.98):
    """The relative L2 error of the blob density at t = 0 (the BKW density at n^2 particles,
    blob variance 0.64 h^exponent) against the exact one on the cell centres."""
    from metriplectic.landau.entropy import blob_density

    p = setup("bkw2d", n)
    pts = p.grid.points()
    ft = np.asarray(blob_density(jnp.asarray(p.v0), jnp.asarray(p.w), p.grid,
                                 0.64 * p.grid.h ** exponent)).ravel()
    fe = p.case.exact(0.0, pts)
    return math.sqrt(np.sum((ft - fe) ** 2) / np.sum(fe ** 2))


def test_bkw_initial_l2_error_order_two():
    """The L2 error of the blob reconstruction of the BKW density falls at order ~2 in h (the
    default run's order check, no integration: 1.86 measured over n = 28 to 80, local slopes
    1.77 to 1.92; below n = 28 it is pre-asymptotic, 1.45 over 14 to 28). The error of the
    evolved density is the slow test below, whose runs the benchmark prints. A blob variance
    of 0.64 h instead of 0.64 h^1.98 (negative control) converges at order 0.74."""
    ns = np.asarray([28, 40, 56, 80])
    errs = [_initial_l2_error(n) for n in ns]
    assert 1.7 < loglog_slope(8.0 / ns, errs) < 2.5, errs
    wide = [_initial_l2_error(n, exponent=1.0) for n in ns]
    assert loglog_slope(8.0 / ns, wide) < 1.3, wide


@pytest.mark.slow
def test_bkw_l2_error_order_two_and_fourth_moment():
    """Three discrete-gradient runs (a compilation each, minutes): slow. The same runs and
    their fitted order: ``python benchmarks/bench_landau.py --skip-pairs --runs 14 20 28 --dt
    0.1 --t-end 0.5`` (the column l2(T) and the line ``order of l2(T)``)."""
    ns = [14, 20, 28]  # n = 10 is pre-asymptotic (local slope 1.1)
    runs = [simulate(setup("bkw2d", n), "discrete-gradient", 0.1, 0.5, 2) for n in ns]
    errs = [r.obs["l2_error"][-1] for r in runs]
    slope = loglog_slope(8.0 / np.asarray(ns), errs)
    assert 1.7 < slope < 2.5, (errs, slope)
    # the fourth moment follows 8K(2-K): its increment over [0, 0.5] is 21 % short at n = 28,
    # and the shortfall shrinks with n (its rate converges at order 2, see the next test)
    incr = [r.obs["fourth_moment"][-1] - r.obs["fourth_moment"][0] for r in runs]
    ex = runs[-1].obs["fourth_moment_exact"]
    short = 1.0 - np.asarray(incr) / (ex[-1] - ex[0])
    assert np.all(np.diff(short) < 0) and 0 < short[-1] < 0.25, short


def test_fourth_moment_rate_converges_to_bkw():
    """d/dt sum w|v|^4 at t = 0 against d/dt 8K(2-K) = 1/2: the error falls at order ~2."""
    rates = []
    for n in (20, 40, 80):
        p = setup("bkw2d", n)
        v = jnp.asarray(p.v0)
        vd = np.asarray(p.compiled("field")(v))
        r2 = np.sum(p.v0 ** 2, axis=1)
        rates.append(float(p.w @ (4 * r2 * np.sum(p.v0 * vd, axis=1))))
    err = np.abs(np.asarray(rates) - 0.5)
    assert err[-1] < 0.03
    assert loglog_slope([1 / 20, 1 / 40, 1 / 80], err) > 1.5


def _aniso_rate(n):
    p = setup("maxwell-anisotropic", n)
    vd = np.asarray(p.compiled("field")(jnp.asarray(p.v0)))
    m = p.w.sum()
    dv = p.v0 - p.w @ p.v0 / m
    cov = (p.w[:, None] * dv).T @ dv / m
    dcov = ((p.w[:, None] * vd).T @ dv + (p.w[:, None] * dv).T @ vd) / m
    return -(dcov[0, 0] - dcov[1, 1]) / (cov[0, 0] - cov[1, 1])


def test_anisotropic_covariance_rate_converges_to_maxwell_rate():
    """-d/dt log(S11 - S22) at t = 0 against 4 C m d = 1/2: within 1 % at n = 192 (the blob
    of variance 0.64 h^1.98 must be small against the narrow variance 0.2), order ~2."""
    c = CASES["maxwell-anisotropic"]
    exact = 4 * c.C * 1.0 * c.d
    ns = [48, 96, 192]
    err = np.abs(np.asarray([_aniso_rate(n) for n in ns]) - exact)
    assert err[-1] < 0.01 * exact, err
    assert loglog_slope(1.0 / np.asarray(ns), err) > 1.5
    ce = CASES["maxwell-anisotropic"].covariance(2.0, np.diag([1.8, 0.2]), 1.0)
    assert np.allclose(np.diag(ce), [1 + 0.8 / np.e, 1 - 0.8 / np.e], rtol=1e-14)


def test_bkw3d_short_run():
    r = simulate(setup("bkw3d", 8), "discrete-gradient", 0.05, 5.6, 3)
    o = r.obs
    assert o["energy_error_max"] < 1e-13 and o["momentum_error_max"] < 1e-14
    assert np.all(np.diff(o["entropy"]) > 0)
    assert np.all(np.isfinite(o["l2_error"])) and o["l2_error"][-1] < 0.5
    assert abs(o["fourth_moment"][0] - o["fourth_moment_exact"][0]) < 0.05 * 15


def test_coulomb_relaxes_towards_maxwellian(tmp_path):
    # checkpointed (one saved interval a segment): the program of the one-step fixture
    r = simulate(setup("coulomb-two-gaussians", 10), "discrete-gradient", 0.05, 0.5, 3,
                 checkpoint=tmp_path / "run.nc")
    o = r.obs
    assert o["energy_error_max"] < 1e-13 and o["momentum_error_max"] < 1e-14
    assert np.all(np.diff(o["entropy"]) > 0)
    d = o["maxwellian_l2_distance"]
    assert d[-1] < d[0]
    assert math.isclose(o["momentum"][0][0] / o["mass"][0], -1.0, rel_tol=1e-3)


# ------------------------------------------------------------------ as a MetriplecticSystem

@pytest.mark.parametrize("case,entropy", [("bkw2d", "blob"), ("coulomb-two-gaussians",
                                                                "particles")])
def test_landau_system_structure_checks(case, entropy):
    import metriplectic as mp
    from metriplectic.landau.system import landau_system

    system, v0 = landau_system(case, 4, entropy=entropy)
    report = mp.check_structure(system, around=jnp.asarray(v0), n_samples=3)
    # J = None: the checker reports the Jacobi row of an absent J as NaN; every other row is real
    rows = {r.axiom: r for r in report.rows if r.axiom != "Jacobi identity"}
    assert all(r.passed for r in rows.values()), [(r.axiom, r.residual) for r in report.rows]
    assert rows["H null for G"].residual < 1e-14
    flat = system.ravel(jnp.asarray(v0))
    field = np.asarray(system.vector_field(flat))
    p = setup(case, 4, entropy=entropy)
    assert np.allclose(field, np.asarray(p.field(jnp.asarray(v0))).ravel(), rtol=1e-13,
                       atol=1e-15)


def test_landau_system_negative_control_broken_metric():
    import metriplectic as mp
    from metriplectic.landau.system import landau_system

    system, v0 = landau_system("bkw2d", 4)
    mv = system.metric_op.mv

    def broken(z, u, params):  # symmetric, PSD, but does not annihilate grad H
        return mv(z, u, params) + 0.05 * u / params["w"][:, None]

    def dense(z, params):
        eye = jnp.eye(z.size).reshape(z.size, *z.shape)
        return jax.vmap(lambda e: broken(z, e, params).ravel())(eye).T

    bad = mp.MetriplecticSystem(J=None, G=mp.Operator(broken, dense=dense), H=system.energy_fn,
                                S=system.entropy_fn, shape=v0.shape, params=system.params)
    report = mp.check_structure(bad, around=jnp.asarray(v0), n_samples=3)
    rows = {r.axiom: r for r in report.rows}
    assert rows["G symmetric"].passed and rows["G semi-definite"].passed
    assert not rows["H null for G"].passed


@pytest.mark.optimized
@pytest.mark.slow
def test_docs_bkw2d_table_row_is_this_computation():
    """docs/landau.md's bkw2d table (``python docs/tables.py landau-bkw2d``, 500 steps at
    n = 20, 30, 40: minutes): the first row's t = 1 cells, recomputed by the first 100 steps of
    the same fixed-step run. A compilation at n = 20 and 100 steps (a minute and more): slow;
    that command prints the same cells (its first row's t = 1 columns). The default run keeps
    the BKW physics (tests above) and the table rule with its controls (test_docs_tables)."""
    from conftest import docs_tables

    tables = docs_tables()
    cells = tables.landau_cells(tables.LANDAU_NS[0], t_end=1.0)
    fresh = tables.landau_bkw2d({tables.LANDAU_NS[0]: cells})
    assert sum(line is not None for line in fresh) == 3  # header, rule and the row
    problems = tables.check("landau-bkw2d", fresh)
    assert not problems, "\n".join(problems)
    # the control: a value off in its last printed digit is caught
    stale = dict(cells, **{"f_log_f t=1": f"{float(cells['f_log_f t=1']) + 2e-6:.6f}"})
    assert tables.compare(tables.printed("landau-bkw2d")[1],
                          tables.landau_bkw2d({tables.LANDAU_NS[0]: stale}))
