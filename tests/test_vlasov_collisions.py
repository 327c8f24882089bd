"""Cell-local Maxwell-molecule collisions: moment form, conservation, entropy, relaxation rate,
and the linearised operator of the Hermite reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic.vlasov import collisions as col
from metriplectic.vlasov.dispersion import collision_matrix, collisional_root
from metriplectic.vlasov.loading import load_anisotropic
from metriplectic.vlasov.simulation import relaxation

EPS = np.finfo(float).eps


@pytest.fixture
def cloud(rng):
    n, cells = 240, 4
    v = jnp.asarray(rng.normal(size=(n, 2)) * [1.3, 0.7] + [0.4, -0.2])
    g = jnp.asarray(rng.normal(size=(n, 2)))
    w = jnp.asarray(rng.uniform(0.5, 1.5, n))
    cell = jnp.asarray(rng.integers(0, cells, n))
    return v, g, w, cell, cells


def test_moment_form_equals_pair_sum(cloud):
    v, g, w, cell, cells = cloud
    a = col.collision_field(v, g, w, cell, cells, 0.3, 0.7)
    b = col.collision_field_pairs(v, g, w, cell, 0.3, 0.7)
    assert float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))) < 1e-13
    # negative control: pairs from all cells (no localisation) give a different field
    c = col.collision_field_pairs(v, g, w, jnp.zeros_like(cell), 0.3, 0.7)
    assert float(jnp.max(jnp.abs(c - b)) / jnp.max(jnp.abs(b))) > 0.1


def test_metric_degeneracy_and_symmetry(cloud):
    v, g, w, cell, cells = cloud
    # G grad H = 0: grad H / w = v
    f = col.collision_field(v, v, w, cell, cells, 0.3, 1.0)
    assert float(jnp.max(jnp.abs(f))) < 1e-13 * float(jnp.max(jnp.abs(v))) ** 3 * 240
    # symmetric, semi-definite in the w-weighted pairing: <h, G g> = <g, G h>, <g, G g> >= 0
    h = jnp.asarray(np.random.default_rng(7).normal(size=v.shape))
    Gg = col.collision_field(v, g, w, cell, cells, 0.3, 1.0)
    Gh = col.collision_field(v, h, w, cell, cells, 0.3, 1.0)
    a, b = float(jnp.sum(w[:, None] * h * Gg)), float(jnp.sum(w[:, None] * g * Gh))
    assert abs(a - b) < 1e-12 * abs(a)
    assert float(jnp.sum(w[:, None] * g * Gg)) > 0
    # each cell's momentum is unchanged by the field
    dP = jax.ops.segment_sum(w[:, None] * Gg, cell, num_segments=cells)
    assert float(jnp.max(jnp.abs(dP))) < 1e-12 * float(jnp.max(jnp.abs(Gg)))
    # negative control: A(z) = C |z|^2 I (no projector) does not annihilate grad H
    z = v[:, None, :] - v[None, :, :]
    same = (cell[:, None] == cell[None, :]) * w[None, :]
    bad = jnp.sum(same[..., None] * jnp.sum(z * z, -1)[..., None] * z, axis=1)
    assert float(jnp.max(jnp.abs(bad))) > 1.0


def test_explicit_sweep_breaks_energy_negative_control():
    """One explicit sweep v + dt G(v) grad S(v) (what an unconverged solve returns) changes the
    energy by O(dt^2): the exactness below comes from the discrete gradient, not from G."""
    _, v, w = load_anisotropic(2000, 1.0, 1.6, 0.6)
    x = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    cells, dx = 4, 2 * np.pi / 4
    v, w = jnp.asarray(v), jnp.asarray(w)
    cell = col.cell_index(jnp.asarray(x), dx, cells)
    mesh = col.VelocityMesh.covering(float(jnp.max(jnp.abs(v))), 0.6)
    gS = jax.grad(lambda u: col.entropy(u, w, cell, cells, dx, mesh))(v)
    v1 = v + 0.1 * col.collision_field(v, gS / w[:, None], w, cell, cells, dx, 0.1)
    H = lambda u: float(0.5 * jnp.sum(w[:, None] * u**2))  # noqa: E731
    assert abs(H(v1) - H(v)) / H(v) > 1e4 * EPS


def test_hermite_operator_structure():
    L, basis = collision_matrix(12, 1.0)
    assert np.max(np.abs(L - L.T)) < 1e-12 * np.max(np.abs(L))
    ev = np.linalg.eigvalsh(0.5 * (L + L.T))
    assert ev.max() < 1e-10 and np.sum(np.abs(ev) < 1e-10) == 3  # 1, v_x, |v|^2 (n even)
    i, j = basis.index((2, 0)), basis.index((0, 2))
    aniso = np.zeros(len(basis))
    aniso[[i, j]] = [1, -1]
    assert np.allclose(L @ aniso, -8 * aniso, atol=1e-10)  # the closed-form moment law


def test_hermite_root_converges_and_depends_on_C():
    a = collisional_root(0.5, 0.1, degree=24)
    b = collisional_root(0.5, 0.1, degree=32)
    assert abs(a - b) < 1e-6
    c = collisional_root(0.5, 0.05, degree=32)
    assert c.imag < b.imag < 0 and b.real < c.real  # more collisions: less damping, lower omega


def test_homogeneous_relaxation_conserves_and_relaxes():
    """Anisotropy of Maxwell molecules decays as exp(-8 C n t) for any f. For a Gaussian the
    particle field with the smoothed entropy (kernel variance s^2 = h^2/4) gives exactly
    d(Tx - Ty)/dt = -8 C n (Tx - Ty) Tx Ty / ((Tx + s^2)(Ty + s^2)): integrated by scipy here."""
    from scipy.integrate import solve_ivp

    tx, ty, C, h, t_end = 1.5, 0.5, 0.1, 0.6, 1.0
    r = relaxation(particles=4000, cells=4, collisions=C, tx=tx, ty=ty, dt=0.1, t_end=t_end, h=h,
                   h_coarse=0.0)
    _, v0, _ = load_anisotropic(4000, 1.0, tx, ty)
    v1 = r["final"][1]
    d0 = np.var(v0[:, 0]) - np.var(v0[:, 1])
    d1 = np.var(v1[:, 0]) - np.var(v1[:, 1])
    T = np.var(v0[:, 0]) + np.var(v0[:, 1])
    s2 = h**2 / 4

    def rhs(t, d):
        a, b = T / 2 + d / 2, T / 2 - d / 2
        return -8 * C * d * a * b / ((a + s2) * (b + s2))

    smoothed = solve_ivp(rhs, (0, t_end), [d0], rtol=1e-10).y[0, -1]
    # exact conservation and entropy production in every collision sub-step
    E = r["energy"]
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-13
    assert np.all(r["collision_entropy_change"] > 0)
    x0 = load_anisotropic(4000, 1.0, tx, ty)[0]
    cell = np.asarray(col.cell_index(jnp.asarray(x0), 2 * np.pi / 4, 4))
    w = np.full(4000, 2 * np.pi / 4000)
    P0 = np.array([np.sum((w[:, None] * v0)[cell == c], axis=0) for c in range(4)])
    P1 = np.array([np.sum((w[:, None] * v1)[cell == c], axis=0) for c in range(4)])
    assert np.max(np.abs(P1 - P0)) < 1e-13  # every cell's momentum
    assert r["newton_C"].max() < 60
    assert abs(d1 / smoothed - 1) < 0.04
    assert d1 / (d0 * np.exp(-8 * C * t_end)) > 1.1  # the smoothing bias is real (16 % here)


def test_one_cell_field_matches_the_homogeneous_landau_operator(cloud):
    """With every particle in one cell of unit width, the localised field is the homogeneous
    Maxwell-molecule field of metriplectic.landau (an independent moment implementation)."""
    from metriplectic.landau.kernel import moment_apply, pair_apply

    v, g, w, _, _ = cloud
    u = g * w[:, None]  # their argument is grad S, ours grad S / w
    one = jnp.zeros(v.shape[0], dtype=jnp.int32)
    ours = col.collision_field(v, g, w, one, 1, 1.0, 0.3)
    theirs = moment_apply(v, u, w, 0.3)
    pairs = pair_apply(v, g, v, g, w, 0.3, 0.0, 64)
    scale = float(jnp.max(jnp.abs(theirs)))
    assert float(jnp.max(jnp.abs(ours - theirs))) < 1e-13 * scale
    assert float(jnp.max(jnp.abs(ours - pairs))) < 1e-13 * scale


def test_coulomb_cell_table_equals_the_pair_sum(cloud):
    """The Coulomb kernel (gamma = -3) by per-cell tables of the tiled pair reduction equals the
    explicit O(N^2) pair sum; a table too narrow for the fullest cell drops particles and fails."""
    v, g, w, cell, cells = cloud
    fullest = int(np.max(np.bincount(np.asarray(cell), minlength=cells)))
    a = col.field(v, g, w, cell, cells, 0.3, 0.7, -3.0, cap=fullest + 3)
    b = col.collision_field_pairs(v, g, w, cell, 0.3, 0.7, -3.0)
    assert float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))) < 1e-13
    assert float(jnp.max(jnp.abs(col.field(v, v, w, cell, cells, 0.3, 0.7, -3.0,
                                          cap=fullest)))) < 1e-12 * float(jnp.max(jnp.abs(b)))
    narrow = col.field(v, g, w, cell, cells, 0.3, 0.7, -3.0, cap=fullest - 5)
    assert float(jnp.max(jnp.abs(narrow - b)) / jnp.max(jnp.abs(b))) > 1e-3
    # the kernel matters: Maxwell molecules give another field
    m = col.collision_field_pairs(v, g, w, cell, 0.3, 0.7, 0.0)
    assert float(jnp.max(jnp.abs(m - b)) / jnp.max(jnp.abs(b))) > 0.1


def test_coulomb_one_cell_matches_the_homogeneous_landau_operator(cloud):
    from metriplectic.landau.kernel import apply_metric

    v, g, w, _, _ = cloud
    one = jnp.zeros(v.shape[0], dtype=jnp.int32)
    ours = col.field(v, g, w, one, 1, 1.0, 0.3, -3.0)
    theirs = apply_metric(v, g * w[:, None], w, 0.3, -3.0)
    assert float(jnp.max(jnp.abs(ours - theirs))) < 1e-13 * float(jnp.max(jnp.abs(theirs)))


def test_coulomb_homogeneous_relaxation():
    """Anisotropic Maxwellian, Coulomb kernel, collisions only: energy and every cell's momentum
    to round-off, the entropy up in every collision sub-step, the anisotropy falling."""
    n, cells, tx, ty = 400, 4, 1.5, 0.5
    r = relaxation(particles=n, cells=cells, collisions=0.2, tx=tx, ty=ty, dt=0.1, t_end=1.0,
                   kernel="coulomb", h=0.6, h_coarse=0.0)
    E = r["energy"]
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-13
    assert np.all(r["collision_entropy_change"] > 0)
    x0, v0, _ = load_anisotropic(n, 1.0, tx, ty)
    v1 = r["final"][1]
    cell = np.asarray(col.cell_index(jnp.asarray(x0), 2 * np.pi / cells, cells))
    w = np.full(n, 2 * np.pi / n)
    P = lambda v: np.array([np.sum((w[:, None] * v)[cell == c], axis=0)  # noqa: E731
                            for c in range(cells)])
    assert np.max(np.abs(P(v1) - P(v0))) < 1e-13
    d0 = np.var(v0[:, 0]) - np.var(v0[:, 1])
    d1 = np.var(v1[:, 0]) - np.var(v1[:, 1])
    assert 0 < d1 < 0.97 * d0


def _gaussian_entropy_errors(h, hc, n=20000):
    """|S - S_exact| of a quiet unit Maxwellian in one cell (dx = 1): one mesh of spacing h, and
    the extrapolated entropy of the meshes h, hc. Exact: 1 + log(2 pi T) per unit mass (2D)."""
    _, v, _ = load_anisotropic(n, 1.0, 1.0, 1.0)
    v, w = jnp.asarray(v), jnp.full(n, 1.0 / n)
    cell = jnp.zeros(n, jnp.int32)
    T = float(np.mean(np.var(np.asarray(v), axis=0)))
    exact = 1 + np.log(2 * np.pi * T)
    one = float(col.entropy(v, w, cell, 1, 1.0, col.VelocityMesh.covering(5.0, h)))
    ext = float(col.entropy(v, w, cell, 1, 1.0, col.ExtrapolatedMesh.covering(5.0, h, hc)))
    return abs(one - exact), abs(ext - exact)


def test_extrapolated_entropy_removes_the_smoothing_bias():
    """The B-spline mesh entropy of a Gaussian is that of the Gaussian of variance T + h^2/4
    (bias log(1 + h^2/4) ~ h^2/4); the extrapolation (hc^2 S_h - h^2 S_hc)/(hc^2 - h^2) cancels
    the h^2 term, and its residual falls at least as h^4 from h = 0.8 to 0.4."""
    m = col.ExtrapolatedMesh.covering(4.0, 0.5, 0.8)
    assert abs(sum(m.weights) - 1) < 1e-15 and m.h == 0.5 and m.inner < 4 * 1.3 + 3 * 0.8
    e1, x1 = _gaussian_entropy_errors(0.8, 1.2)
    e2, x2 = _gaussian_entropy_errors(0.4, 0.6)
    assert abs(e1 - np.log(1 + 0.8**2 / 4)) < 0.1 * e1  # one mesh: the smoothing bias
    assert x1 < e1 / 5 and x2 < e2 / 5
    assert np.log(x1 / x2) / np.log(2) > 3.5  # at least O(h^4) (5.7 measured)
    with pytest.raises(ValueError, match="h_coarse"):
        col.ExtrapolatedMesh.covering(4.0, 0.6, 0.5)


def _anisotropic_cells():
    """1200 anisotropic particles (T 1.6 / 0.4) dealt round-robin into 3 cells of width 1, and
    the two-mesh (0.5 / 0.8) extrapolated entropy mesh covering them."""
    n, cells, dx = 1200, 3, 1.0
    _, v, _ = load_anisotropic(n, 1.0, 1.6, 0.4)
    v = jnp.asarray(v)
    w = jnp.full(n, cells * dx / n)
    cell = jnp.asarray(np.arange(n) % cells, jnp.int32)
    mesh = col.entropy_mesh(float(jnp.max(jnp.abs(v))), 0.5, 0.8)
    return n, cells, dx, v, w, cell, mesh


def test_extrapolated_collision_step_conserves_and_raises_its_entropy():
    """The discrete gradient of the extrapolated entropy (one coefficient negative): energy and
    every cell's momentum to round-off, and the extrapolated entropy rises."""
    n, cells, dx, v, w, cell, mesh = _anisotropic_cells()
    assert isinstance(mesh, col.ExtrapolatedMesh)
    v1, info = col.collision_step(v, w, cell, 0.1, 0.1, cells, dx, mesh,
                                  solver=col.collision_solver(memory=6, maxit=200))
    assert int(info.status) == 1 and float(info.residual) < 1e-12  # converged (the engine's code)
    E0, E1 = float(jnp.sum(w * jnp.sum(v * v, 1))), float(jnp.sum(w * jnp.sum(v1 * v1, 1)))
    assert abs(E1 - E0) < 20 * EPS * E0
    dP = jax.ops.segment_sum(w[:, None] * (v1 - v), cell, num_segments=cells)
    assert float(jnp.max(jnp.abs(dP))) < 1e-14
    S0, S1 = (float(col.entropy(u, w, cell, cells, dx, mesh)) for u in (v, v1))
    assert S1 > S0
    aniso = lambda u: float(np.var(np.asarray(u)[:, 0]) - np.var(np.asarray(u)[:, 1]))  # noqa: E731
    assert aniso(v1) < aniso(v)


def test_extrapolated_reference_is_nearer_the_landau_mode():
    """The Hermite mode of L (a T_f + b T_c) (the operator of the extrapolated entropy) lies
    within 2 % of the unsmoothed Landau mode at C = 0.1 for h = 0.5 / 0.8, where one mesh of
    h = 0.5 is 7 % off."""
    exact = collisional_root(0.5, 0.1, degree=24)
    mesh = col.ExtrapolatedMesh.covering(4.0, 0.5, 0.8)
    ext = collisional_root(0.5, 0.1, degree=24, sigma2=mesh.smoothing())
    one = collisional_root(0.5, 0.1, degree=24, sigma2=0.5**2 / 4)
    assert abs(ext.imag / exact.imag - 1) < 0.02
    assert abs(one.imag / exact.imag - 1) > 0.05


def test_collision_step_retries_in_halved_pieces_through_the_engine():
    """A collision step too long for the fixed point to contract fails in the engine's Picard
    iteration (the residual stops falling: an early, reported failure, not a silent inexact
    step); the engine's substep retry then halves it until it converges, with energy and every
    cell's momentum exact and the entropy raised; a short step needs one piece."""
    n, cells, dx = 1200, 3, 1.0
    _, v, _ = load_anisotropic(n, 1.0, 1.6, 0.4)
    v = jnp.asarray(v)
    w = jnp.full(n, cells * dx / n)
    cell = jnp.asarray(np.arange(n) % cells, jnp.int32)
    mesh = col.entropy_mesh(float(jnp.max(jnp.abs(v))), 0.6, h_coarse=0.0)
    C, long = 0.5, 1.0
    one = jax.jit(lambda dt: col.collision_step(v, w, cell, dt, C, cells, dx, mesh))
    adv = jax.jit(lambda dt: col.collision_advance(v, w, cell, dt, C, cells, dx, mesh, 1, 4))
    _, info = one(long)
    assert int(info.status) == 0 and int(info.iterations) < col.collision_solver().max_iter
    for dt, pieces in ((0.05, 1), (long, None)):
        v1, info, used = adv(dt)
        assert int(info.status) == 1, dt  # converged
        if pieces is not None:
            assert int(used) == pieces
        else:
            assert int(used) >= 2
        E0, E1 = (float(jnp.sum(w * jnp.sum(u * u, 1))) for u in (v, v1))
        assert abs(E1 - E0) < 20 * EPS * E0
        dP = jax.ops.segment_sum(w[:, None] * (v1 - v), cell, num_segments=cells)
        assert float(jnp.max(jnp.abs(dP))) < 1e-14
        S0, S1 = (float(col.entropy(u, w, cell, cells, dx, mesh)) for u in (v, v1))
        assert S1 > S0


@pytest.mark.parametrize("kw, match", [
    ({"least_squares": "qr"}, "^least_squares: expected 'svd' or 'gram'"),
    ({"patience": 0}, "^patience: expected an integer >= 1"),
    ({"patience": True}, "^patience: expected an integer >= 1"),
])
def test_collision_solver_options_are_checked(kw, match):
    from metriplectic.integrators.solvers import Picard

    with pytest.raises(ValueError, match=match):
        Picard(**kw)
    assert col.collision_solver().least_squares == "gram"


def _numpy_entropy_cells(v, w, cell, cells, dx, mesh):
    """The regularised entropy of each cell by an explicit NumPy deposit, node by node."""
    v, w, cell = np.asarray(v), np.asarray(w), np.asarray(cell)
    t = (v - mesh.lo) / mesh.h
    m = np.round(t).astype(int)
    y = t - m
    spline = lambda y: [0.5 * (0.5 - y) ** 2, 0.75 - y**2, 0.5 * (0.5 + y) ** 2]  # noqa: E731
    bx, by = spline(y[:, 0]), spline(y[:, 1])
    f = np.zeros((cells, mesh.nodes, mesh.nodes))
    for a in range(3):
        for b in range(3):
            np.add.at(f, (cell, m[:, 0] + a - 1, m[:, 1] + b - 1), w * bx[a] * by[b])
    f = f / (dx * mesh.h**2)
    fl = np.where(f > 0, f * np.log(np.where(f > 0, f, 1.0)), 0.0)
    return -dx * mesh.h**2 * fl.sum(axis=(1, 2))


def test_windowed_deposit_is_the_node_by_node_entropy():
    """The entropy's deposit (one windowed scatter of each particle's 3 x 3 block) equals an
    explicit NumPy deposit node by node to round-off, for both meshes of the extrapolated
    entropy; negative control: the block moved by one node is visibly another entropy."""
    n, cells, dx = 900, 3, 0.7
    _, v, _ = load_anisotropic(n, 1.0, 1.6, 0.4)
    w = np.full(n, cells * dx / n)
    cell = np.arange(n) % cells
    mesh = col.entropy_mesh(float(np.max(np.abs(v))), 0.5, 0.8)
    for m in (mesh.fine, mesh.coarse):
        got = np.asarray(col.entropy_cells(jnp.asarray(v), jnp.asarray(w), jnp.asarray(cell),
                                           cells, dx, m))
        ref = _numpy_entropy_cells(v, w, cell, cells, dx, m)
        assert np.max(np.abs(got - ref)) < 50 * EPS * np.max(np.abs(ref)), (got, ref)
        shifted = _numpy_entropy_cells(v + [0.5 * m.h, 0.0], w, cell, cells, dx, m)
        assert np.max(np.abs(shifted - ref)) > 1e-6 * np.max(np.abs(ref))


def test_default_state_tolerance_keeps_energy_and_entropy_exact():
    """At the default state tolerance (``VLASOV.collision_state_tol``, looser than round-off)
    the collision step still conserves the energy to round-off and every cell's momentum, and
    raises the extrapolated entropy: both depend on the residual's projections on the discrete
    gradients, which the engine holds to 8 eps. The state is within the tolerance of the
    tightly solved one (and not equal to it: the looser tolerance is in effect). Negative
    control: the same iteration stopped at half its sweeps misses the energy by far more than
    round-off."""
    from metriplectic.kinetic_defaults import VLASOV

    n, cells, dx, v, w, cell, mesh = _anisotropic_cells()

    def step(solver):
        return col.collision_step(v, w, cell, 0.1, 0.1, cells, dx, mesh, solver=solver)

    E = lambda u: float(jnp.sum(w * jnp.sum(u * u, 1)))  # noqa: E731
    v1, info = step(col.collision_solver())
    tight, info_t = step(col.collision_solver(state_tol=1e-14, maxit=200))
    assert int(info.status) == 1 and int(info_t.status) == 1
    assert abs(E(v1) - E(v)) < 20 * EPS * E(v)
    dP = jax.ops.segment_sum(w[:, None] * (v1 - v), cell, num_segments=cells)
    assert float(jnp.max(jnp.abs(dP))) < 1e-14
    S0, S1 = (float(col.entropy(u, w, cell, cells, dx, mesh)) for u in (v, v1))
    assert S1 > S0
    off = float(jnp.max(jnp.abs(v1 - tight)))
    assert off < 10 * VLASOV.collision_state_tol * float(jnp.max(jnp.abs(v)))
    assert int(info.iterations) < int(info_t.iterations)
    early, info_e = step(col.collision_solver(maxit=int(info.iterations) // 2))
    assert int(info_e.status) != 1 and abs(E(early) - E(v)) > 1e4 * EPS * E(v)
