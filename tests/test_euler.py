r"""The servo-motor in Euler angles and canonical momenta (seed paper eqs. 15-21).

Physics checked here: the kinematics (:math:`\omega = D\dot\chi`, :math:`p = D^\top L`), that the
lifted system's motion mapped by :math:`L = D^{-\top}p` *is* the L-space motion (algebraically at
random states, and along integrations over 60 time units), the derived servo term
:math:`\Delta_p = D^\top\tau`, the printed eq. (20) failing it and failing energy conservation,
which metriplectic axioms survive, and the gimbal-lock guard.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import docs_tables

from metriplectic import cli
from metriplectic.checks import check_structure
from metriplectic.integrate import integrate
from metriplectic.zoo import rigid_body_euler as rbe
from metriplectic.zoo.rigid_body import rigid_body, servo_torque

INERTIA = (10.0, 5.0, 1.0)


def _random_states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    chi = np.column_stack(
        [rng.uniform(0.3, math.pi - 0.3, n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)]
    )
    return np.concatenate([chi, rng.normal(size=(n, 3))], axis=1)


def _rot(axis: int, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _euler_zxz(R: np.ndarray) -> np.ndarray:
    """(theta, phi, psi) of R = Rz(phi) Rx(theta) Rz(psi), theta in (0, pi)."""
    return np.array([
        math.acos(np.clip(R[2, 2], -1, 1)),
        math.atan2(R[0, 2], -R[1, 2]),
        math.atan2(R[2, 0], R[2, 1]),
    ])


# ---------------------------------------------------------------------------- kinematics


def test_D_is_the_zxz_angular_velocity_map_and_A_p_is_omega():
    chi = np.array([1.1, 0.4, -0.7])
    R = lambda c: _rot(2, c[1]) @ _rot(0, c[0]) @ _rot(2, c[2])  # noqa: E731
    chidot = np.array([0.3, -0.2, 0.5])
    h = 1e-6
    Rdot = (R(chi + h * chidot) - R(chi - h * chidot)) / (2 * h)
    W = R(chi).T @ Rdot  # body angular velocity as a skew matrix
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    D = np.asarray(rbe.euler_D(jnp.asarray(chi)))
    np.testing.assert_allclose(D @ chidot, omega, atol=1e-9)
    assert np.linalg.det(D) == pytest.approx(math.sin(chi[0]), rel=1e-14)
    np.testing.assert_allclose(np.asarray(rbe.euler_D_inv(jnp.asarray(chi))), np.linalg.inv(D),
                               rtol=1e-13, atol=1e-15)
    assert _euler_zxz(R(chi)) == pytest.approx(chi, abs=1e-12)
    # p = D^T sigma D chidot = D^T L and omega = A p
    sigma = np.diag(INERTIA)
    p = D.T @ sigma @ D @ chidot
    A = np.asarray(rbe.euler_A(jnp.asarray(chi), INERTIA))
    np.testing.assert_allclose(A @ p, omega, atol=1e-9)
    np.testing.assert_allclose(np.asarray(rbe.body_momentum(np.concatenate([chi, p]))),
                               sigma @ D @ chidot, rtol=1e-13)


def test_hamiltons_equations_are_the_papers_eq15():
    system = rbe.rigid_body_euler(INERTIA, 0.0)
    sigma = jnp.diag(jnp.asarray(INERTIA))

    @jax.jit
    def both(z: jax.Array) -> tuple[jax.Array, ...]:
        chi, p = z[:3], z[3:]
        A = rbe.euler_A(chi, INERTIA)
        dA = jax.jacfwd(lambda c: rbe.euler_A(c, INERTIA))(chi)  # dA[i, j, k] = d_k A_ij
        chidot = A.T @ sigma @ A @ p
        pdot = -jnp.einsum("i,ij,jlk,l->k", p, A.T @ sigma, dA, p)
        return system.vector_field(z), chidot, pdot, system.H(z), 0.5 * p @ A.T @ sigma @ A @ p

    for z in _random_states(5, seed=1):
        f, chidot, pdot, H, H15 = both(jnp.asarray(z))
        np.testing.assert_allclose(np.asarray(f[:3]), np.asarray(chidot), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(np.asarray(f[3:]), np.asarray(pdot), rtol=1e-12, atol=1e-13)
        assert float(H) == pytest.approx(float(H15), rel=1e-13)


@pytest.mark.parametrize("gain", [0.1, -0.1, 0.0])
def test_mapped_vector_field_is_the_L_space_field(gain):
    """dL/dt = (dL/dz) zdot equals the reduced model's L x omega + tau(L), at random states."""
    system = rbe.rigid_body_euler(INERTIA, gain)
    reduced = rigid_body(INERTIA, gain)
    dLdz = jax.vmap(jax.jacfwd(rbe.body_momentum))

    @jax.jit
    def fields(Z: jax.Array) -> tuple[jax.Array, jax.Array]:
        mapped = jnp.einsum("bij,bj->bi", dLdz(Z), system.vector_field(Z))
        return mapped, reduced.vector_field(rbe.body_momentum(Z))

    mapped, direct = fields(jnp.asarray(_random_states(20, seed=2)))
    np.testing.assert_allclose(np.asarray(mapped), np.asarray(direct), rtol=1e-11, atol=1e-13)


def test_servo_term_is_D_transpose_tau_and_the_lifted_metric_gives_it():
    system = rbe.rigid_body_euler(INERTIA, 0.1)
    reduced = rigid_body(INERTIA, 0.1)

    @jax.jit
    def parts(z: jax.Array) -> tuple[jax.Array, ...]:
        tau = servo_torque(reduced, rbe.body_momentum(z))
        return tau, rbe.euler_D(z[:3]), rbe.servo_delta_p(system, z), system.dissipative_field(z)

    for z in _random_states(10, seed=3):
        tau, D, dp, irr = parts(jnp.asarray(z))
        np.testing.assert_allclose(np.asarray(dp), np.asarray(D.T @ tau), rtol=1e-12, atol=1e-15)
        # irr = zeta G grad S
        assert np.all(np.asarray(irr[:3]) == 0.0)
        np.testing.assert_allclose(np.asarray(irr[3:]), np.asarray(dp), rtol=1e-11, atol=1e-15)
        # with Delta_chi = 0 the servo adds D^-T Delta_p to dL/dt: exactly tau
        np.testing.assert_allclose(np.asarray(jnp.linalg.solve(D.T, dp)), np.asarray(tau),
                                   rtol=1e-11, atol=1e-15)


def test_lifted_metric_annihilates_grad_H_and_energy_is_conserved_to_round_off():
    system = rbe.rigid_body_euler(INERTIA, 0.1)
    Z = jnp.asarray(_random_states(50, seed=4))
    G, gH, gS, f = jax.jit(
        lambda Z: (system.G(Z), system.grad_H(Z), system.grad_S(Z), system.vector_field(Z))
    )(Z)
    GgH = jnp.einsum("bij,bj->bi", G, gH)
    scale = jnp.einsum("bij,bj->bi", jnp.abs(G), jnp.abs(gH))
    assert float(jnp.max(jnp.linalg.norm(GgH, axis=1) / jnp.linalg.norm(scale, axis=1))) < 1e-14
    dH = jnp.sum(gH * f, axis=1)
    size = jnp.sum(jnp.abs(gH) * jnp.abs(f), axis=1)
    assert float(jnp.max(jnp.abs(dH) / size)) < 1e-14
    assert float(jnp.min(jnp.sum(gS * f, axis=1))) >= 0.0  # dS/dt >= 0


def test_printed_eq20_maps_to_sigma_Gamma_sigma_L_and_does_not_conserve_energy():
    """Eq. (20), 2 zeta C' A^-1 Gamma sigma^2 A p, is D^T sigma (g Gamma~) sigma L: wrong torque."""
    system = rbe.rigid_body_euler(INERTIA, 0.1)
    sigma = np.diag(INERTIA)
    parts = jax.jit(lambda z: (rbe.body_momentum(z), rbe.euler_D(z[:3]),
                               rbe.paper_eq20_delta_p(system, z), system.grad_H(z),
                               rbe.paper_eq20_vector_field(system, z)))
    rel_dH = []
    for z in _random_states(20, seed=5):
        L, D, printed, gH, f20 = (np.asarray(a) for a in parts(jnp.asarray(z)))
        w = L / np.asarray(INERTIA)
        gamma_t = 0.1 * (w @ w * np.eye(3) - np.outer(w, w))  # 2 zeta C' Gamma with g = 0.1
        np.testing.assert_allclose(printed, D.T @ sigma @ gamma_t @ sigma @ L, rtol=1e-10,
                                   atol=1e-14)
        torque_20 = np.linalg.solve(D.T, printed)
        tau = gamma_t @ L
        assert np.linalg.norm(torque_20 - tau) > 0.1 * np.linalg.norm(tau)
        rel_dH.append(abs(gH @ f20) / (np.abs(gH) @ np.abs(f20)))
        # the power of the printed torque is omega . sigma Gamma~ sigma L != 0
        assert gH @ f20 == pytest.approx(w @ torque_20, rel=1e-9, abs=1e-15)
    assert min(rel_dH) > 1e-4  # energy changes at every sample (at the ~1e-2 level)
    # on the cycle (18)-(19) both forms vanish, as the paper says
    zc = np.array([math.pi / 2, 0.3, 0.0, 0.0, INERTIA[1] * 1.0, 0.0])
    assert np.max(np.abs(np.asarray(rbe.paper_eq20_delta_p(system, zc)))) < 1e-14
    assert np.max(np.abs(np.asarray(rbe.servo_delta_p(system, zc)))) < 1e-14


def test_printed_eq20_as_a_metric_violates_G_grad_H_zero():
    """Eq. (20) is zeta G20 grad S with G20 = blockdiag(0, D^T sigma Gamma sigma D): symmetric and
    semi-definite, but G20 grad H != 0, hence dH/dt != 0 (the check fails exactly there)."""
    system, z0 = rbe.make_euler(INERTIA, 0.1, (0.3, 1.0, 0.2), (1.2, 0.3, -0.4))
    s20 = rbe.paper_eq20_system(INERTIA, 0.1)
    np.testing.assert_allclose(np.asarray(s20.vector_field(z0)),
                               np.asarray(rbe.paper_eq20_vector_field(system, z0)),
                               rtol=1e-12, atol=1e-15)
    report = check_structure(s20, around=z0)
    assert report.failed() == ["S Casimir", "H null for G", "dH/dt = 0"]
    assert report["H null for G"].residual > 0.1 and report["dH/dt = 0"].residual > 0.1


# ---------------------------------------------------------------------------- integration

STARTS = [
    ((math.pi / 2, 0.0, 0.0), (0.1, 1.0, 0.1)),
    ((1.2, 0.3, -0.4), (1.0, 0.1, 0.1)),
    ((2.0, 1.0, 2.0), (0.1, 0.1, 1.0)),
    ((0.9, -1.0, 0.5), (0.3, -0.5, 0.8)),
]


@pytest.mark.parametrize("gain", [0.1, -0.1])
def test_euler_motion_mapped_to_L_matches_the_L_space_integration(gain):
    reduced = rigid_body(INERTIA, gain)
    worst = 0.0
    for chi0, L0 in STARTS:
        system, z0 = rbe.make_euler(INERTIA, gain, L0, chi0)
        traj = rbe.integrate_euler(system, z0, 60.0, n_save=600)
        ref = integrate(reduced, L0, 60.0, n_save=600)
        assert traj.t[-1] == 60.0 and traj.extras["L"].shape == (601, 3)
        np.testing.assert_array_equal(traj.extras["chi"], traj.z[:, :3])
        np.testing.assert_array_equal(traj.extras["p"], traj.z[:, 3:])
        worst = max(worst, float(np.max(np.abs(traj.extras["L"] - ref.z))))
        assert float(np.max(traj.energy_error())) < 1e-9
        assert float(np.min(np.diff(traj.entropy))) > -1e-11 * float(np.max(np.abs(traj.entropy)))
    assert worst < 1e-8


def test_structure_checks_S_is_no_casimir_but_an_integral_of_H():
    for gain in (0.1, -0.1):
        system, z0 = rbe.make_euler(INERTIA, gain, (0.3, 1.0, 0.2), (1.2, 0.3, -0.4))
        report = check_structure(system, around=z0)
        assert report.failed() == ["S Casimir"]
        assert not report.passed
        assert report["S Casimir"].residual > 0.1
        for axiom in ("J antisymmetric", "Jacobi identity", "G symmetric", "G semi-definite",
                      "H null for G", "dH/dt = 0", "dS/dt >= 0"):
            assert report[axiom].passed, report.format_table()
        assert report["dH/dt = 0"].residual < 1e-14
        # J grad S != 0 (the canonical bracket is nondegenerate), yet {S, H} = 0
        JgS = np.asarray(system.J(z0) @ system.grad_S(z0))
        assert np.linalg.norm(JgS) > 0.1
        SH = float(system.poisson_bracket(z0, system.entropy_fn, system.energy_fn))
        scale = float(np.abs(system.grad_S(z0)) @ np.abs(system.hamiltonian_field(z0)))
        assert abs(SH) < 1e-14 * scale


# ---------------------------------------------------------------------------- gimbal lock


def test_make_euler_rejects_singular_angles():
    for theta in (0.0, math.pi, 1e-8, -2 * math.pi):
        with pytest.raises(ValueError, match="gimbal lock"):
            rbe.make_euler(INERTIA, 0.1, (1.0, 0.0, 0.0), (theta, 0.0, 0.0))
    with pytest.raises(ValueError, match="chi0"):
        rbe.make_euler(INERTIA, 0.1, (1.0, 0.0, 0.0), (1.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="L0"):
        rbe.make_euler(INERTIA, 0.1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))


def test_gimbal_lock_is_detected_even_when_a_step_jumps_over_it():
    """Uniform rotation about the body 1-axis along space X: theta = 1 + t/10 reaches pi.

    The motion is an exact steady rotation, so dopri8 takes steps of tens of time units that
    jump across theta = pi (and 2 pi); the guard must still stop and say where.
    """
    system, z0 = rbe.make_euler(INERTIA, 0.1, (1.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    with pytest.raises(rbe.GimbalLockError, match=r"gimbal lock.*t = 21\.41") as info:
        rbe.integrate_euler(system, z0, 60.0, n_save=600)
    err = info.value
    expected = (math.pi - math.asin(rbe.GIMBAL_LOCK_TOL) - 1.0) / 0.1
    assert err.t == pytest.approx(expected, abs=1e-6)
    assert err.t_detected >= err.t
    assert abs(math.sin(err.state[0])) < 0.02 and err.state.shape == (6,)
    assert isinstance(err, RuntimeError)


def test_gimbal_lock_near_miss_threshold():
    """Closest approach eps to the singular set: at 1e-5 the run finishes with the mapped L
    accurate to 1e-10; at 1e-7 (below the 1e-6 threshold) it stops."""
    L0 = (1.0, 0.0, 0.0)  # steady rotation about the body 1-axis: L stays (1, 0, 0)
    for eps, locks in ((1e-5, False), (1e-7, True)):
        chi0 = _euler_zxz(_rot(1, -eps) @ _rot(0, 1.0))  # spin axis tilted by eps from X
        system, z0 = rbe.make_euler(INERTIA, 0.1, L0, chi0)
        if locks:
            with pytest.raises(rbe.GimbalLockError):
                rbe.integrate_euler(system, z0, 40.0, n_save=600)
        else:
            traj = rbe.integrate_euler(system, z0, 40.0, n_save=600)
            assert float(np.max(np.abs(traj.extras["L"] - np.array(L0)))) < 1e-9


@pytest.mark.optimized
def test_docs_euler_tables_rows_are_this_computation():
    """docs/euler-angles.md's energy table of the printed eq. (20) and its near-miss table,
    recomputed by docs/tables.py (its derived-system runs share one compiled program); the
    1e-8 near miss (1e5 solver steps) is left to ``python docs/tables.py
    euler-gimbal-near-miss``, a ``None`` row is not compared."""
    tables = docs_tables()
    assert tables.EULER_INERTIA == INERTIA
    fresh = tables._euler_gimbal_near_miss(tables.GIMBAL_EPS[:-1])
    assert fresh[-1] is None and None not in fresh[:-1]
    problems = tables.check("euler-gimbal-near-miss", fresh)
    energy = tables._euler_eq20_energy()
    problems += tables.check("euler-eq20-energy", energy)
    assert not problems, "\n".join(problems)
    # the comparison bites: the recomputed rows against a stale copy of the page's table
    _, lines = tables.printed("euler-eq20-energy")
    stale = [line.replace("| 0.5437 |", "| 0.5438 |") for line in lines]
    assert stale != lines and tables.compare(stale, energy)
    # and the table's start is the test's near miss above
    np.testing.assert_allclose(tables._tilted_spin_chi0(1e-5),
                               _euler_zxz(_rot(1, -1e-5) @ _rot(0, 1.0)), rtol=0, atol=1e-15)


def test_discrete_gradient_runs_split_with_the_chart_guard():
    """The split discrete-gradient run (tests/test_split.py) also stops at gimbal lock."""
    chi0 = _euler_zxz(_rot(1, -1e-7) @ _rot(0, 1.0))
    system, z0 = rbe.make_euler(INERTIA, 0.1, (1.0, 0.0, 0.0), chi0)
    with pytest.raises(rbe.GimbalLockError, match="gimbal lock"):
        rbe.integrate_euler(system, z0, 40.0, method="discrete-gradient", dt=0.05, n_save=800)


# ---------------------------------------------------------------------------- command line


def test_cli_simulate_euler_json_carries_chi_p_and_mapped_L(capsys):
    rc = cli.main(["simulate", "rigid-body", "--coordinates", "euler", "--chi0", "1.2", "0.3",
                   "-0.4", "--L0", "1", "0.1", "0.1", "--t-end", "60", "--n-save", "600",
                   "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    chi, p, L = (np.asarray(out[k]) for k in ("chi", "p", "L"))
    assert chi.shape == p.shape == L.shape == (601, 3)
    assert chi[0] == pytest.approx([1.2, 0.3, -0.4])
    D = np.asarray(rbe.euler_D(jnp.asarray(chi[0])))
    assert p[0] == pytest.approx(D.T @ np.array([1.0, 0.1, 0.1]), rel=1e-14)
    ref = integrate(rigid_body(INERTIA, 0.1), (1.0, 0.1, 0.1), 60.0, n_save=600)
    assert float(np.max(np.abs(L - ref.z))) < 1e-8


def test_cli_simulate_euler_reports_gimbal_lock(capsys):
    rc = cli.main(["simulate", "rigid-body", "--coordinates", "euler", "--chi0", "1", "0", "0",
                   "--L0", "1", "0", "0", "--t-end", "60", "--n-save", "600"])
    err = capsys.readouterr().err
    assert rc == 1 and "gimbal lock" in err and err.count("\n") == 1
