r"""The discrete-gradient integrator: conservation laws, order, generality, negative controls.

Two systems are used:

* the servo rigid body (so(3) Lie-Poisson :math:`J`, :math:`H = \tfrac12\sum L_i^2/I_i`,
  :math:`G = k(|\nabla H|^2\mathbf 1 - \nabla H\nabla H^\top)`, :math:`S = L\cdot L/2`,
  :math:`\zeta = 1`, so the gain is :math:`2kC' = 2k = 0.1`);
* a damped oscillator coupled to a heat bath of constant heat capacity :math:`C`, state
  :math:`(q, p, S)`, :math:`H = p^2/2m + \kappa q^2/2 + C T_0 e^{S/C}` (temperature
  :math:`T = T_0 e^{S/C}`), :math:`J` canonical padded with a zero row/column, and
  :math:`G = \gamma T\,a a^\top` with :math:`a = (0, 1, -v/T)`, :math:`v = p/m`. Then
  :math:`a\cdot\nabla H = v - (v/T)T = 0` so :math:`G\nabla H = 0`, :math:`G \succeq 0` for
  :math:`\gamma \ge 0`, :math:`J\nabla S = Je_3 = 0`, and the motion is
  :math:`\dot q = v`, :math:`\dot p = -\kappa q - \gamma v`, :math:`\dot S = \gamma v^2/T`.
  Its energy is not quadratic, which is what makes the degeneracy-enforcing modification
  matter (see ``test_negative_control_plain_midpoint_tensors_lose_energy``).
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import compiles
from scipy.integrate import solve_ivp

import metriplectic as m
from metriplectic.integrators import discrete_gradient as dg
from metriplectic.integrators.discrete_gradient import (
    DGResult,
    NewtonConvergenceError,
    solve,
)
from metriplectic.integrators.methods import get_method

EPS = float(np.finfo(np.float64).eps)
INERTIA = np.array([10.0, 5.0, 1.0])
L0 = np.array([0.1, 1.0, 0.1])
BATH_Z0 = np.array([1.0, 0.0, 0.0])
DECLARED_ORDER = get_method("discrete-gradient").order


# ----------------------------------------------------------------------------- systems
def _rb_H(L: jax.Array, p: Any) -> jax.Array:
    return 0.5 * jnp.sum(L * L / p["I"])


def _rb_S(L: jax.Array, p: Any) -> jax.Array:
    return 0.5 * jnp.dot(L, L)


_RB_J = m.lie_poisson(m.so3_structure_constants())
_RB_G = m.metric_from_energy(_rb_H, "k")


def servo_body(k: float = 0.05, zeta: float = 1.0) -> m.MetriplecticSystem:
    """Rigid body with the metriplectic servo; gain 2k (zeta = 1)."""
    return m.MetriplecticSystem(
        J=_RB_J, G=_RB_G, H=_rb_H, S=_rb_S, names=("L1", "L2", "L3"), zeta=zeta,
        params={"I": INERTIA, "k": k}, name="servo-body",
    )


def _bath_H(z: jax.Array, p: Any) -> jax.Array:
    q, mom, s = z
    return mom**2 / (2 * p["m"]) + 0.5 * p["kappa"] * q**2 + p["C"] * p["T0"] * jnp.exp(s / p["C"])


def _bath_S(z: jax.Array, p: Any) -> jax.Array:
    return z[2]


def _bath_G(z: jax.Array, p: Any) -> jax.Array:
    _, mom, s = z
    T = p["T0"] * jnp.exp(s / p["C"])
    a = jnp.array([0.0, 1.0, -(mom / p["m"]) / T])
    return p["gamma"] * T * jnp.outer(a, a)


_BATH_J = m.canonical_poisson(1, 1)


def heat_bath_oscillator(gamma: float = 0.2, zeta: float = 1.0) -> m.MetriplecticSystem:
    """Damped oscillator whose friction heats a bath of heat capacity C (non-quadratic H)."""
    return m.MetriplecticSystem(
        J=_BATH_J, G=_bath_G, H=_bath_H, S=_bath_S, names=("q", "p", "S"), zeta=zeta,
        params={"m": 1.0, "kappa": 1.0, "C": 1.0, "T0": 1.0, "gamma": gamma},
        name="heat-bath-oscillator",
    )


# ----------------------------------------------------------------------------- helpers
def rel_energy_error(system: m.MetriplecticSystem, zs: np.ndarray) -> np.ndarray:
    """(H(z_n) - H(z_0)) / |H(z_0)| along a trajectory."""
    Hs = np.asarray(system.H(zs))
    return (Hs - Hs[0]) / abs(Hs[0])


def assert_nondecreasing(values: np.ndarray, slack: np.ndarray | float = 0.0) -> float:
    """Every increment >= -slack; returns the smallest increment."""
    inc = np.diff(values)
    allowed = np.broadcast_to(np.asarray(slack, dtype=float), inc.shape)
    worst = int(np.argmin(inc + allowed))
    assert np.all(inc >= -allowed), (
        f"decrease of {inc[worst]:.3e} at step {worst} (allowed {allowed[worst]:.3e})"
    )
    return float(inc.min())


def drift_over_run(ts: np.ndarray, err: np.ndarray) -> float:
    """Least-squares secular drift: fitted slope of the error times the run length."""
    return float(np.polyfit(ts - ts[0], err, 1)[0] * (ts[-1] - ts[0]))


def servo_gain_per_step(zs: np.ndarray, dt: float, k: float) -> np.ndarray:
    r"""Predicted :math:`\Delta|L|^2 \approx 2\,dt\,k(|\omega|^2|L|^2 - (\omega\cdot L)^2)`."""
    w = zs / INERTIA
    L2 = np.sum(zs * zs, axis=-1)
    return 2 * dt * k * (np.sum(w * w, axis=-1) * L2 - np.sum(w * zs, axis=-1) ** 2)


@pytest.fixture(scope="module")
def long_run() -> tuple[DGResult, float]:
    """The 40,000-step servo run (dt = 0.1, every step saved), with its wall time."""
    system = servo_body()
    start = time.perf_counter()
    res = solve(system, L0, t0=0.0, dt=0.1, n_steps=40_000)
    return res, time.perf_counter() - start


# ----------------------------------------------------------------------------- servo body
def test_servo_energy_conserved_to_round_off_over_40000_steps(long_run: tuple) -> None:
    res, wall = long_run
    assert res.zs.shape == (40_001, 3) and res.ts.shape == (40_001,)
    assert res.zs.dtype == np.float64 and res.ts[-1] == pytest.approx(4000.0)
    err = np.abs(rel_energy_error(servo_body(), res.zs))
    assert err.max() <= 1e-13, err.max()
    assert res.stats["steps"] == 40_000 and res.stats["newton_stagnated_steps"] == 0
    assert res.stats["newton_iterations_max"] <= 5
    assert res.stats["newton_residual_max"] <= 4 * EPS * np.abs(res.zs).max()
    # speed is measured by benchmarks/, not asserted here (compile + 40,000 steps: about 4 s)


def test_servo_L2_never_decreases_beyond_the_float_grid(long_run: tuple) -> None:
    r"""|L|^2 is non-decreasing, strictly while the gain per step is resolvable.

    Once the state is within the float grid of the equilibrium (axis 1) the exact gain per step,
    :math:`2\Delta t\,k(|\omega|^2|L|^2 - (\omega\cdot L)^2)`, falls below :math:`2\epsilon|L|^2`,
    while merely storing :math:`L_1` changes :math:`L_1^2` in quanta of
    :math:`2L_1\,\mathrm{ulp}(L_1) \approx 1.4\,\epsilon|L|^2`; so one or two ulps of
    :math:`|L|^2` (tolerance :math:`2\epsilon|L|^2`) is the honest resolution there. Wherever the
    gain exceeds :math:`4\epsilon|L|^2` (two thirds of the run) every increment must be > 0.
    """
    res, _ = long_run
    L2 = np.sum(res.zs**2, axis=1)
    assert_nondecreasing(L2, slack=2 * EPS * L2[1:])
    gain = servo_gain_per_step(res.zs, 0.1, 0.05)[:-1]
    resolvable = gain > 4 * EPS * L2[:-1]
    assert resolvable.sum() > 25_000
    assert np.all(np.diff(L2)[resolvable] > 0)
    # the relaxation ends on the energy shell at the axis of largest inertia: L^2 = 2 I_1 H_0
    H0 = float(servo_body().H(L0))
    assert L2[-1] == pytest.approx(2 * INERTIA[0] * H0, rel=1e-12)
    assert L2[-1] > L2[0]


def test_servo_energy_has_no_secular_drift(long_run: tuple) -> None:
    """The energy error is a bounded random walk, not a drift (fitted slope x run length).

    A bias of even 0.1 eps per step would give a drift of 4000 eps ~ 9e-13 over the run.
    """
    res, _ = long_run
    err = rel_energy_error(servo_body(), res.zs)
    assert abs(drift_over_run(res.ts, err)) <= 1e-13
    # and the error of the last quarter is not systematically larger than a random walk allows
    quarter = len(err) // 4
    assert np.abs(err[-quarter:]).max() <= 4 * max(np.abs(err[:quarter]).max(), 10 * EPS)


def test_negative_control_slack_newton_tolerance_drifts(long_run: tuple) -> None:
    """Stopping Newton at 1e-6 shows up as energy drift that the checks above would catch."""
    system = servo_body()
    tight = np.abs(rel_energy_error(system, long_run[0].zs)).max()
    slack = solve(system, L0, t0=0.0, dt=0.1, n_steps=40_000, newton_tol=1e-6)
    err = rel_energy_error(system, slack.zs)
    assert np.abs(err).max() > 10 * tight
    assert np.abs(err).max() > 1e-13  # fails the conservation test
    assert abs(drift_over_run(slack.ts, err)) > 1e-13  # and the drift test
    assert slack.stats["newton_iterations"] < long_run[0].stats["newton_iterations"]


def test_plain_midpoint_tensors_suffice_for_the_quadratic_servo_body() -> None:
    r"""For this system dropping the degeneracy enforcement changes nothing (derived, checked).

    :math:`H` is quadratic, so Gonzalez's :math:`\bar h = \nabla H(z_m)` exactly, and
    :math:`G(z_m)` is built from :math:`\nabla H(z_m)`, so :math:`G(z_m)\bar h = 0` already;
    likewise :math:`\bar s = L_m` and :math:`J(L_m)L_m = 0`. The negative control for the
    modification therefore needs a non-quadratic energy: see the heat-bath test below.
    """
    system = servo_body()
    a = solve(system, L0, t0=0.0, dt=0.1, n_steps=2000)
    b = solve(system, L0, t0=0.0, dt=0.1, n_steps=2000, _enforce_degeneracy=False)
    assert np.abs(a.zs - b.zs).max() <= 1e-13
    assert np.abs(rel_energy_error(system, b.zs)).max() <= 1e-13


def _order_errors(system: m.MetriplecticSystem, z0: np.ndarray, t_end: float,
                  dts: np.ndarray) -> np.ndarray:
    field = jax.jit(lambda z: system.vector_field(z))
    ref = solve_ivp(
        lambda t, z: np.asarray(field(z)), (0.0, t_end), z0, method="DOP853",
        rtol=1e-13, atol=1e-15,
    ).y[:, -1]
    errs = []
    for dt in dts:
        n = int(round(t_end / dt))
        res = solve(system, z0, t0=0.0, dt=float(dt), n_steps=n, save_every=n)
        errs.append(np.abs(res.zs[-1] - ref).max())
    return np.array(errs)


@pytest.mark.parametrize(
    ("make", "z0", "t_end"),
    [(servo_body, L0, 10.0), (heat_bath_oscillator, BATH_Z0, 5.0)],
    ids=["servo-body", "heat-bath"],
)
def test_order_matches_declaration(make: Any, z0: np.ndarray, t_end: float) -> None:
    """Least-squares log-log slope of the global error at t_end over 5 halvings of dt."""
    dts = 0.2 / 2.0 ** np.arange(5)
    errs = _order_errors(make(), z0, t_end, dts)
    keep = errs > 1e-10  # drop points at the reference's / round-off floor
    assert keep.sum() >= 4
    slope = np.polyfit(np.log(dts[keep]), np.log(errs[keep]), 1)[0]
    assert abs(slope - DECLARED_ORDER) <= 0.2, (slope, errs)


# ----------------------------------------------------------------------------- generality
def test_heat_bath_energy_conserved_and_entropy_nondecreasing() -> None:
    system = heat_bath_oscillator()
    res = solve(system, BATH_Z0, t0=0.0, dt=0.1, n_steps=2000)
    err = rel_energy_error(system, res.zs)
    assert np.abs(err).max() <= 1e-13
    assert abs(drift_over_run(res.ts, err)) <= 1e-13
    assert_nondecreasing(res.zs[:, 2])  # strict: no tolerance needed
    # all mechanical energy ends in the bath: C T0 exp(S/C) = H0  =>  S = C ln(H0 / (C T0))
    H0 = float(system.H(BATH_Z0))
    assert res.zs[-1, 2] == pytest.approx(np.log(H0), abs=1e-12)
    assert np.abs(res.zs[-1, :2]).max() < 1e-6


def test_negative_control_plain_midpoint_tensors_lose_energy() -> None:
    """Without the projected G~ (plain G(z_m)) the non-quadratic system's energy drifts."""
    system = heat_bath_oscillator()
    good = solve(system, BATH_Z0, t0=0.0, dt=0.1, n_steps=2000)
    bad = solve(system, BATH_Z0, t0=0.0, dt=0.1, n_steps=2000, _enforce_degeneracy=False)
    e_good = np.abs(rel_energy_error(system, good.zs)).max()
    e_bad = np.abs(rel_energy_error(system, bad.zs)).max()
    assert e_bad > 1e-10
    assert e_bad > 1e4 * e_good


def test_discrete_identities_hold_at_arbitrary_point_pairs() -> None:
    r"""The algebra of the module docstring, at random pairs that are *not* step solutions.

    :math:`\bar h\cdot\delta z = \Delta H`, :math:`\bar h\cdot\Phi = 0`,
    :math:`\bar s\cdot\Phi = \zeta(P\bar s)^\top G(P\bar s) \ge 0`; with the plain midpoint
    tensors :math:`\bar h\cdot\Phi \ne 0`.
    """
    system = heat_bath_oscillator(gamma=0.7)

    @jax.jit
    def parts(z0: jax.Array, z1: jax.Array) -> tuple[jax.Array, ...]:
        h = dg._discrete_gradient(system.H, system.grad_H, z0, z1)
        s = dg._discrete_gradient(system.S, system.grad_S, z0, z1)
        dH = system.H(z1) - system.H(z0)
        scale = jnp.abs(system.H(z0)) + jnp.abs(system.H(z1))
        phi = dg._discrete_field(system, z0, z1)
        plain = dg._discrete_field(system, z0, z1, enforce=False)
        P = jnp.eye(3) - jnp.outer(h, h) / (h @ h)
        production = system.zeta * (P @ s) @ system.G(0.5 * (z0 + z1)) @ (P @ s)
        return h, s, dH, scale, phi, plain, production

    rng = np.random.default_rng(3)
    for _ in range(20):
        z0 = jnp.asarray(rng.normal(size=3) * [1.0, 1.0, 0.5])
        z1 = z0 + jnp.asarray(rng.normal(size=3) * 0.3)
        h, s, dH, scale, phi, plain, production = (np.asarray(v) for v in parts(z0, z1))
        assert abs(h @ (z1 - z0) - dH) <= 8 * EPS * scale
        hn = np.linalg.norm(h) * np.linalg.norm(phi)
        assert abs(h @ phi) <= 16 * EPS * hn
        assert production >= 0
        assert s @ phi == pytest.approx(production, rel=1e-12, abs=1e-15)
        assert abs(h @ plain) > 1e6 * EPS * hn


def test_step_is_symmetric() -> None:
    """One step with dt followed by one with -dt returns to the start (round-off)."""
    for system, z0 in ((servo_body(), L0), (heat_bath_oscillator(), BATH_Z0)):

        @jax.jit
        def there_and_back(z0: jax.Array, system: m.MetriplecticSystem = system) -> tuple:
            args = (jnp.asarray(dg.DEFAULT_NEWTON_TOL), jnp.asarray(30), True)
            z1, _ = dg._newton_step(system, z0, jnp.asarray(0.3), *args)
            back, info = dg._newton_step(system, z1, jnp.asarray(-0.3), *args)
            return z1, back, info.status

        z1, back, status = there_and_back(jnp.asarray(z0))
        assert int(status) == dg._CONVERGED
        assert np.abs(np.asarray(z1) - z0).max() > 0.01
        assert np.abs(np.asarray(back) - z0).max() <= 1e-14


# ----------------------------------------------------------------------------- negative control (c)
@pytest.mark.parametrize(
    ("make", "z0", "entropy"),
    [
        (servo_body, L0, lambda zs: np.sum(zs**2, axis=1)),
        (heat_bath_oscillator, BATH_Z0, lambda zs: zs[:, 2]),
    ],
    ids=["servo-body", "heat-bath"],
)
def test_negative_control_sign_flipped_metric_makes_entropy_fall(
    make: Any, z0: np.ndarray, entropy: Any
) -> None:
    """With zeta G negative semi-definite the monotonicity check fails (energy still holds)."""
    system = make(zeta=-1.0)
    res = solve(system, z0, t0=0.0, dt=0.1, n_steps=20)
    S = entropy(res.zs)
    assert S[-1] < S[0]
    with pytest.raises(AssertionError, match="decrease"):
        assert_nondecreasing(S, slack=2 * EPS * np.abs(S[1:]))
    assert np.abs(rel_energy_error(system, res.zs)).max() <= 1e-13


# ----------------------------------------------------------------------------- robustness
def test_equilibria_and_zero_state_stay_finite_and_fixed() -> None:
    system = servo_body()
    jacobian = jax.jit(jax.jacfwd(lambda z1, z0: dg._discrete_field(system, z0, z1)))
    for z0 in (np.array([1.3, 0.0, 0.0]), np.zeros(3)):  # dz = 0; and |h| = |s| = 0 as well
        res = solve(system, z0, t0=0.0, dt=0.1, n_steps=5)
        assert np.all(np.isfinite(res.zs))
        np.testing.assert_array_equal(res.zs, np.broadcast_to(z0, res.zs.shape))
        assert res.stats["newton_iterations_max"] == 1
        assert np.all(np.isfinite(np.asarray(jacobian(jnp.asarray(z0), jnp.asarray(z0)))))


@pytest.mark.parametrize("tiny", [1e-60, 1e-100, 1e-155, 1e-200, 1e-300, 1e-310])
def test_tiny_steps_and_gradients_do_not_overflow_the_jacobian(tiny: float) -> None:
    """Squares of tiny numbers underflow; the step, Jacobian and projections must stay finite.

    (A 720,720-step servo run reaches perturbations of 1e-166 around the final axis; before the
    corrections were written without such squares its Jacobian turned into inf * 0 = NaN.)
    """
    cases = (
        (servo_body(), np.array([1.3, tiny, 0.3 * tiny])),  # near the equilibrium: tiny dz
        (servo_body(), np.array([tiny, 0.5 * tiny, 0.3 * tiny])),  # tiny h and s as well
        (heat_bath_oscillator(), np.array([tiny, 0.3 * tiny, 0.0])),
    )
    for system, z0 in cases:
        res = solve(system, z0, t0=0.0, dt=0.1, n_steps=30)
        assert np.all(np.isfinite(res.zs))
        Hs = np.asarray(system.H(res.zs))
        assert np.abs(Hs - Hs[0]).max() <= 4 * EPS * abs(Hs[0])


def test_newton_failure_is_reported() -> None:
    with pytest.raises(NewtonConvergenceError) as info:
        solve(servo_body(), L0, t0=1.0, dt=1000.0, n_steps=10)
    msg = str(info.value)
    err = info.value
    assert f"step {err.step}" in msg and f"t = {1.0 + 1000.0 * err.step:.6g}" in msg
    assert "residual" in msg and "reduce dt (--dt)" in msg
    assert isinstance(err, RuntimeError) and np.isfinite(err.residual) and err.residual > 0
    # one Newton iteration cannot reach round-off from the Euler predictor: fails on step 0
    with pytest.raises(NewtonConvergenceError, match=r"step 0, t = 2\.5: no convergence in 1 "):
        solve(servo_body(), L0, t0=2.5, dt=0.1, n_steps=3, max_newton=1)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"dt": 0.0}, r"^dt: expected a finite step size > 0"),
        ({"dt": -0.1}, r"^dt: "),
        ({"dt": float("nan")}, r"^dt: "),
        ({"dt": float("inf")}, r"^dt: "),
        ({"dt": "0.1"}, r"^dt: "),
        ({"n_steps": 0}, r"^n_steps: expected an integer >= 1"),
        ({"n_steps": 2.5}, r"^n_steps: "),
        ({"n_steps": True}, r"^n_steps: "),
        ({"save_every": 3}, r"^save_every: must divide n_steps=10; got 3 \(valid: 1, 2, 5, 10\)"),
        ({"save_every": 0}, r"^save_every: expected an integer >= 1"),
        ({"newton_tol": 0.0}, r"^newton_tol: "),
        ({"newton_tol": float("nan")}, r"^newton_tol: "),
        ({"max_newton": 0}, r"^max_newton: "),
        ({"t0": float("nan")}, r"^t0: "),
        ({"z0": np.zeros(4)}, r"^z0: expected 3 components"),
        ({"z0": np.array([0.1, np.nan, 0.0])}, r"^z0: every component must be finite"),
        ({"z0": np.zeros((2, 2, 3))}, r"^z0: expected one state"),
    ],
)
def test_bad_input_raises_one_line_value_error(kwargs: dict, pattern: str) -> None:
    args = {"z0": L0, "t0": 0.0, "dt": 0.1, "n_steps": 10} | kwargs
    z0 = args.pop("z0")
    with pytest.raises(ValueError, match=pattern) as info:
        solve(servo_body(), z0, **args)
    assert "\n" not in str(info.value)


def test_batch_equals_separate_runs() -> None:
    system = servo_body()
    batch = np.array([L0, [1.0, 0.2, -0.3], [-0.4, 0.1, 0.9]])
    res = solve(system, batch, t0=0.5, dt=0.1, n_steps=400, save_every=4)
    assert res.zs.shape == (3, 101, 3) and res.ts.shape == (101,)
    assert res.stats["trajectories"] == 3
    total = 0
    for i, z0 in enumerate(batch):
        one = solve(system, z0, t0=0.5, dt=0.1, n_steps=400, save_every=4)
        np.testing.assert_allclose(res.zs[i], one.zs, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(res.ts, one.ts)
        total += one.stats["newton_iterations"]
    assert res.stats["newton_iterations"] == total


def test_save_every_keeps_every_kth_state() -> None:
    system = heat_bath_oscillator()
    full = solve(system, BATH_Z0, t0=0.0, dt=0.05, n_steps=60)
    sparse = solve(system, BATH_Z0, t0=0.0, dt=0.05, n_steps=60, save_every=20)
    assert sparse.zs.shape == (4, 3)
    np.testing.assert_allclose(sparse.ts, full.ts[::20], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(sparse.zs, full.zs[::20])
    assert sparse.stats["rhs_evaluations"] == full.stats["rhs_evaluations"]


def test_one_compilation_serves_every_parameter_and_step_size() -> None:
    traces = []

    def H(L: jax.Array, p: Any) -> jax.Array:
        traces.append(1)  # runs only while JAX traces
        return _rb_H(L, p)

    system = m.MetriplecticSystem(
        J=_RB_J, G=_RB_G, H=H, S=_rb_S, names=("L1", "L2", "L3"), params={"I": INERTIA, "k": 0.05}
    )
    first = solve(system, L0, t0=0.0, dt=0.1, n_steps=20)
    n_traces = len(traces)
    assert n_traces > 0
    second = solve(system.replace(k=0.2, I=[3.0, 2.0, 1.0]), L0, t0=1.0, dt=0.05, n_steps=20,
                   newton_tol=1e-14, max_newton=12)
    assert len(traces) == n_traces
    assert not np.allclose(first.zs, second.zs)


def test_one_compilation_serves_every_step_count(program_cache) -> None:
    """The step count and saving stride are inputs too: the same 11 saved rows of 40 and of 80
    steps (a convergence study over dt) compile once, while 21 rows compile anew (the control)."""
    system = servo_body()
    coarse, n_first = compiles(lambda: solve(system, L0, t0=0.0, dt=0.1, n_steps=40,
                                             save_every=4))
    assert n_first >= 1
    fine, n_more = compiles(lambda: solve(system, L0, t0=0.0, dt=0.05, n_steps=80,
                                          save_every=8))
    assert n_more == 0 and fine.stats["steps"] == 80
    np.testing.assert_allclose(fine.zs, coarse.zs, rtol=0, atol=1e-3)  # one motion, two dt
    assert np.abs(fine.zs - coarse.zs).max() > 0
    _, n_rows = compiles(lambda: solve(system, L0, t0=0.0, dt=0.05, n_steps=80, save_every=4))
    assert n_rows >= 1


# ----------------------------------------------------------------------------- measured numbers
def _report() -> None:  # pragma: no cover - run by hand: python tests/test_discrete_gradient.py
    """Print the numbers quoted in docs/integrators.md."""
    system = servo_body()
    for label in ("cold (compile + run)", "warm"):
        start = time.perf_counter()
        res = solve(system, L0, t0=0.0, dt=0.1, n_steps=40_000)
        print(f"40,000 steps, {label}: {time.perf_counter() - start:.2f} s")
    err = rel_energy_error(system, res.zs)
    L2 = np.sum(res.zs**2, axis=1)
    inc = np.diff(L2)
    gain = servo_gain_per_step(res.zs, 0.1, 0.05)[:-1]
    resolvable = gain > 4 * EPS * L2[:-1]
    first = int(np.argmax(inc <= 0))
    print(f"max |H - H0|/H0 = {np.abs(err).max():.3e} ({np.abs(err).max() / EPS:.0f} eps); "
          f"fitted drift over the run = {drift_over_run(res.ts, err):.2e}")
    print(f"min increment of |L|^2 = {inc.min():.3e} = {inc.min() / (EPS * L2[-1]):.2f} eps|L|^2; "
          f"{np.sum(inc < 0)} decreases, {np.sum(inc == 0)} zero changes, all after step {first} "
          f"(t = {res.ts[first]:.1f}, predicted gain there {gain[first] / (EPS * L2[first]):.2f} "
          f"eps|L|^2)")
    print(f"steps with predicted gain > 4 eps|L|^2: {resolvable.sum()}, of which increasing: "
          f"{np.sum(inc[resolvable] > 0)}; final |L|^2 = {L2[-1]:.15f} "
          f"(2 I1 H0 = {2 * INERTIA[0] * float(system.H(L0)):.15f})")
    print("stats:", res.stats)
    slack = solve(system, L0, t0=0.0, dt=0.1, n_steps=40_000, newton_tol=1e-6)
    e_slack = rel_energy_error(system, slack.zs)
    print(f"newton_tol=1e-6: max energy error {np.abs(e_slack).max():.3e}, drift "
          f"{drift_over_run(slack.ts, e_slack):.2e}, mean iterations "
          f"{slack.stats['newton_iterations_mean']:.2f}")
    plain = solve(system, L0, t0=0.0, dt=0.1, n_steps=40_000, _enforce_degeneracy=False)
    print(f"servo body, plain midpoint tensors: max energy error "
          f"{np.abs(rel_energy_error(system, plain.zs)).max():.3e}")
    bath = heat_bath_oscillator()
    for enforce in (True, False):
        r = solve(bath, BATH_Z0, t0=0.0, dt=0.1, n_steps=2000, _enforce_degeneracy=enforce)
        print(f"heat bath (2000 steps, enforce={enforce}): max energy error "
              f"{np.abs(rel_energy_error(bath, r.zs)).max():.3e}, min dS "
              f"{np.diff(r.zs[:, 2]).min():.3e}, S_final - ln(H0) "
              f"{r.zs[-1, 2] - np.log(float(bath.H(BATH_Z0))):.2e}, "
              f"iterations max {r.stats['newton_iterations_max']}")
    for name, make, z0, t_end in (("servo body", servo_body, L0, 10.0),
                                  ("heat bath", heat_bath_oscillator, BATH_Z0, 5.0)):
        dts = 0.2 / 2.0 ** np.arange(5)
        errs = _order_errors(make(), z0, t_end, dts)
        slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
        print(f"order, {name} (t = {t_end}): errors {np.array2string(errs, precision=3)}, "
              f"slope {slope:.4f}")


if __name__ == "__main__":  # pragma: no cover
    _report()


def test_newton_converges_for_a_state_near_zero():
    """A chain whose entropies are all near 0 (T = 1 + 1e-3 cos mode): the Newton floor must be
    set by the size of the step's terms, not only by |z| (which would demand 1e-18)."""
    from metriplectic.zoo import conduction

    system = conduction.conduction_chain(10)
    z0 = np.log(1 + 1e-3 * conduction.chain_modes(10)[1])
    traj = m.integrate(system, z0, 60.0, method="discrete-gradient", dt=0.1, n_save=600)
    assert traj.energy_error().max() < 100 * np.finfo(float).eps
    assert np.all(np.diff(traj.entropy) >= 0)


def test_refuses_a_system_whose_entropy_is_not_a_casimir():
    """Projecting J onto J~ s = 0 would silently change such a motion at O(1)."""
    H = lambda z, p: 0.5 * (z[0] ** 2 + z[1] ** 2)  # noqa: E731
    system = m.MetriplecticSystem(
        J=m.canonical_poisson(1), G=lambda z, p: jnp.zeros((2, 2)), H=H,
        S=lambda z, p: z[0], names=("q", "p"),
    )
    with pytest.raises(ValueError, match="needs S to be a Casimir of J"):
        m.integrate(system, [1.0, 0.0], 1.0, method="discrete-gradient", dt=0.1, n_save=10)


# ----------------------------------------------------------------------------- matrix-free Newton
def _chain_operator_only(n: int) -> m.MetriplecticSystem:
    """The conduction chain with no dense form at all: only the O(N) product of G."""
    from metriplectic.zoo import conduction

    dense = conduction.conduction_chain(n)
    return m.MetriplecticSystem(
        J=None, G=m.Operator(conduction._chain_G_mv), H=dense.energy_fn, S=dense.entropy_fn,
        shape=(n,), params=dense.params, name="chain-operator-only",
    )


@pytest.mark.parametrize(
    ("make", "z0"), [(servo_body, L0), (heat_bath_oscillator, BATH_Z0)],
    ids=["servo-body", "heat-bath"],
)
def test_jacobian_free_newton_krylov_matches_dense_lu(make: Any, z0: np.ndarray) -> None:
    """GMRES on Jacobian-vector products reaches the same steps as the dense LU solve."""
    system = make()
    lu = solve(system, z0, t0=0.0, dt=0.1, n_steps=300, linear_solver="lu")
    kr = solve(system, z0, t0=0.0, dt=0.1, n_steps=300, linear_solver="gmres")
    assert lu.stats["linear_solver"] == "lu" and kr.stats["linear_solver"] == "gmres"
    np.testing.assert_allclose(kr.zs, lu.zs, rtol=0, atol=1e-13)
    assert np.abs(rel_energy_error(system, kr.zs)).max() <= 1e-13
    assert kr.stats["newton_iterations_max"] <= 5 and kr.stats["newton_stagnated_steps"] == 0
    assert 0 < kr.stats["krylov_iterations_max"] <= 5 * 3  # at most one 3-vector cycle/Newton


@pytest.mark.slow
def test_matrix_free_chain_conserves_energy_and_matches_the_dense_chain() -> None:
    """N = 300 > DENSE_MAX: "auto" picks GMRES; a system with only G.v gives the same steps.
    (Slow, about 45 s: ``python benchmarks/bench_dg_solvers.py`` prints the same agreement of
    the dense, Newton-Krylov and Picard chains at N = 1000; tests/test_engine_solvers.py checks
    the solvers on one trajectory in the default run.)"""
    from metriplectic.zoo import conduction

    n = 300
    assert n > dg.DENSE_MAX
    dense = conduction.conduction_chain(n)
    z0 = np.log(np.where(np.arange(n) < n // 2, 2.0, 1.0))
    ref = solve(dense, z0, t0=0.0, dt=0.1, n_steps=50, save_every=5, linear_solver="lu")
    free = _chain_operator_only(n)
    res = solve(free, z0, t0=0.0, dt=0.1, n_steps=50, save_every=5)
    assert res.stats["linear_solver"] == "gmres" and res.stats["jacobian_evaluations"] == 0
    np.testing.assert_allclose(res.zs, ref.zs, rtol=0, atol=1e-13)
    H = np.asarray(free.H(res.zs))
    assert np.abs(H - H[0]).max() <= 16 * EPS * abs(H[0])
    S = np.asarray(free.S(res.zs))
    assert np.all(np.diff(S) > 0)
    # about ten Krylov vectors per Newton correction: the forcing does not over-solve
    assert res.stats["krylov_iterations"] <= 12 * res.stats["newton_iterations"]


def test_unknown_linear_solver_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match=r"^linear_solver: expected one of auto, lu, gmres"):
        solve(servo_body(), L0, t0=0.0, dt=0.1, n_steps=2, linear_solver="cg")


def test_saved_rows_are_the_step_states_bit_for_bit() -> None:
    """Every saved row is the state the scheme's step map gives, iterated by hand, bit for bit.
    The control: at a save time an ulp off a step's end, diffrax's plain linear interpolation
    gives y0 + (1 - eps)(y1 - y0), not y1; the scheme's interpolation gives y1."""
    import diffrax

    from metriplectic.integrators import dg_solver

    system = servo_body()
    res = solve(system, L0, t0=0.3, dt=0.1, n_steps=60, save_every=3)
    lin = dg._Linear("lu", dense_size=system.has_dense)
    step = jax.jit(lambda z: dg._step(system, z, jnp.asarray(0.1),
                                      jnp.asarray(dg.DEFAULT_NEWTON_TOL),
                                      jnp.asarray(30), True, lin)[0])  # solve()'s max_newton
    z, rows = jnp.asarray(L0), [np.asarray(L0)]
    for k in range(1, 61):
        z = step(z)
        if k % 3 == 0:
            rows.append(np.asarray(z))
    np.testing.assert_array_equal(res.zs, np.stack(rows))
    # the control: a save time an ulp before a step's end (the grid and the controller's times
    # differ by rounding) gets y0 + (1 - eps)(y1 - y0) from linear interpolation, not y1
    y0 = jnp.asarray([0.1, 0.7, -0.3])
    y1 = y0 + jnp.asarray([4.9, -3.1, 2.2])
    plain = diffrax.LocalLinearInterpolation(t0=0.3, t1=0.4, y0=y0, y1=y1)
    exact = dg_solver.StepEndInterpolation(t0=0.3, t1=0.4, y0=y0, y1=y1)
    t_near = float(np.nextafter(0.4, 0.0))
    assert not np.array_equal(np.asarray(plain.evaluate(t_near)), np.asarray(y1))
    np.testing.assert_array_equal(np.asarray(exact.evaluate(t_near)), np.asarray(y1))
    np.testing.assert_array_equal(np.asarray(exact.evaluate(np.nextafter(0.3, 1.0))),
                                  np.asarray(y0))
    np.testing.assert_allclose(np.asarray(exact.evaluate(0.35)), np.asarray(plain.evaluate(0.35)),
                               rtol=0, atol=0)


def test_more_steps_than_one_run_makes_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match=r"^dt: 1073741825 steps of the fixed-step scheme, more "
                                         r"than the 1073741824 one run can make"):
        solve(servo_body(), L0, t0=0.0, dt=1e-9, n_steps=2**30 + 1)


def test_cli_default_saving_divides_the_steps(capsys):
    """`simulate --method discrete-gradient` saves every step of dt by default (t_end / dt
    intervals), and integrate's default saving for a dt that does not divide t_end is dt."""
    import json

    from metriplectic.cli import main
    from metriplectic.integrate import integrate
    from metriplectic.zoo.rigid_body import rigid_body

    assert main(["simulate", "rigid-body", "--method", "discrete-gradient", "--t-end", "50",
                 "--dt", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["t"]) == 501 and out["t"][-1] == 50.0
    traj = integrate(rigid_body(), [0.1, 1.0, 0.1], 1.3, method="discrete-gradient", dt=0.1)
    np.testing.assert_allclose(np.diff(traj.t), 0.1, rtol=1e-12)
