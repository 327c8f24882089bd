r"""The Strang-split discrete-gradient step, for systems whose entropy is not a Casimir.

The Euler-angle servo-motor (:mod:`metriplectic.zoo.rigid_body_euler`) has the canonical
:math:`J`, so :math:`J\nabla S \ne 0`: the unsplit scheme's projection :math:`\tilde J\bar s = 0`
would change the motion at O(1). The split step
:math:`\Psi^G_{\Delta t/2}\circ\Psi^H_{\Delta t}\circ\Psi^G_{\Delta t/2}` must conserve H to
round-off, never lower S in its metric sub-steps, and converge to the L-space motion (mapped by
:math:`L = D^{-\top}p`) at order 2, the fitted log-log slope. The negative control is the unsplit
scheme forced onto the same system, which does not converge at all.
"""

from __future__ import annotations

import json
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic import cli
from metriplectic.integrate import integrate
from metriplectic.integrators import discrete_gradient as dg
from metriplectic.integrators.methods import get_method
from metriplectic.zoo import rigid_body_euler as rbe
from metriplectic.zoo.rigid_body import rigid_body

EPS = float(np.finfo(np.float64).eps)
INERTIA = (10.0, 5.0, 1.0)
L0 = (1.0, 0.1, 0.1)
CHI0 = (1.2, 0.3, -0.4)
T_END = 4.0
DTS = 0.1 / 2.0 ** np.arange(4)
N_ROWS = 40  # saved intervals per run (every step at the largest dt)


@pytest.fixture(scope="module")
def euler() -> tuple:
    return rbe.make_euler(INERTIA, 0.1, L0, CHI0)


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    """L(T_END) of the L-space servo-motor, dopri8 at the driver's 1e-13 tolerances."""
    return integrate(rigid_body(INERTIA, 0.1), L0, T_END, n_save=1).z[-1]


@pytest.fixture(scope="module")
def euler_reference(euler: tuple) -> np.ndarray:
    """(chi, p)(T_END) of the Euler-angle system itself, dopri8 at 1e-13."""
    system, z0 = euler
    return rbe.integrate_euler(system, z0, T_END, n_save=1).z[-1]


@pytest.fixture(scope="module")
def split_runs(euler: tuple) -> list[dg.DGResult]:
    system, z0 = euler
    # N_ROWS saved states at every dt: one compiled program serves the whole study
    return [dg.solve(system, z0, t0=0.0, dt=float(dt), n_steps=round(T_END / dt),
                     save_every=round(T_END / dt) // N_ROWS, split=True) for dt in DTS]


def test_split_energy_is_conserved_to_round_off(euler: tuple, split_runs: list) -> None:
    system, _ = euler
    for res in split_runs:
        H = np.asarray(system.H(res.zs))
        assert np.abs(H / H[0] - 1).max() <= 32 * EPS
        assert res.stats["split"] and res.stats["newton_stagnated_steps"] == 0


def test_split_converges_to_the_L_space_motion_at_second_order(
    split_runs: list, reference: np.ndarray
) -> None:
    errs = np.array([np.abs(np.asarray(rbe.body_momentum(r.zs[-1])) - reference).max()
                     for r in split_runs])
    assert np.all(errs < 1e-4)
    slope = np.polyfit(np.log(DTS), np.log(errs), 1)[0]
    assert abs(slope - get_method("discrete-gradient").order) <= 0.1, (slope, errs)


def test_split_angles_converge_at_second_order(split_runs: list, euler_reference: np.ndarray
                                               ) -> None:
    """The whole state (chi, p), not only the mapped L, converges to the exact motion."""
    errs = np.array([np.abs(r.zs[-1] - euler_reference).max() for r in split_runs])
    slope = np.polyfit(np.log(DTS), np.log(errs), 1)[0]
    assert abs(slope - get_method("discrete-gradient").order) <= 0.1, (slope, errs)


def test_metric_substep_conserves_H_and_never_lowers_S(euler: tuple) -> None:
    """At random states, one metric sub-step: H(z1) = H(z0) to round-off, S(z1) >= S(z0)."""
    system, _ = euler
    linear = dg._Linear("lu", dense_size=True)

    @jax.jit
    def sub(z0: jax.Array) -> tuple:
        return dg._newton_step(system, z0, jnp.asarray(0.2), jnp.asarray(dg.DEFAULT_NEWTON_TOL),
                               jnp.asarray(30), True, linear, "metric")

    rng = np.random.default_rng(1)
    for _ in range(10):
        chi = np.array([rng.uniform(0.5, 2.6), rng.uniform(-3, 3), rng.uniform(-3, 3)])
        z0 = np.concatenate([chi, rbe.canonical_momentum(chi, rng.normal(size=3))])
        z1, info = sub(jnp.asarray(z0))
        assert int(info.status) == dg._CONVERGED
        H0, H1 = float(system.H(z0)), float(system.H(z1))
        assert abs(H1 - H0) <= 16 * EPS * abs(H0)
        assert float(system.S(z1)) >= float(system.S(z0))
        assert np.abs(np.asarray(z1) - z0).max() > 1e-6  # the sub-step did something


def test_negative_control_unsplit_scheme_gets_the_motion_wrong(
    euler: tuple, euler_reference: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Forced past its Casimir check, the unsplit scheme keeps H and even L, but its angles do
    not converge: the projection removed the rotation about L from the motion."""
    system, z0 = euler
    monkeypatch.setattr(dg, "_require_casimir", lambda *a: None)
    errs = []
    for dt in DTS[:2]:
        res = dg.solve(system, z0, t0=0.0, dt=float(dt), n_steps=round(T_END / dt),
                       save_every=round(T_END / dt) // N_ROWS)
        errs.append(np.abs(res.zs[-1] - euler_reference).max())
    assert min(errs) > 1e-2  # an O(1) change of the motion, not a discretisation error


def test_integrate_and_cli_run_the_split_form(euler: tuple, capsys: pytest.CaptureFixture
                                              ) -> None:
    system, z0 = euler
    traj = rbe.integrate_euler(system, z0, 2.0, method="discrete-gradient", dt=0.05, n_save=40)
    assert traj.method == "discrete-gradient (Strang split)"
    assert traj.energy_error().max() <= 32 * EPS
    rc = cli.main(["simulate", "rigid-body", "--coordinates", "euler", "--chi0", *map(str, CHI0),
                   "--L0", *map(str, L0), "--method", "discrete-gradient", "--dt", "0.05",
                   "--t-end", "2", "--n-save", "40", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "discrete-gradient (Strang split)"
    np.testing.assert_allclose(out["L"], traj.extras["L"], rtol=0, atol=1e-14)
    # the unsplit scheme still refuses the system, naming the split form
    with pytest.raises(ValueError, match="Casimir.*split=True"):
        integrate(system, z0, 1.0, method="discrete-gradient", dt=0.1, n_save=10)


# ------------------------------------------------ the generic composition, with caller flows
# A damped oscillator with a heat bath, z = (q, p, s): H = (q^2 + p^2)/2 + e^s, S = s,
# J the canonical pair, G = gamma [[0, 0, 0], [0, T, -p], [0, -p, p^2/T]], T = e^s, so that
# G grad H = 0, J grad S = 0 and dz/dt = (p, -q - gamma p, gamma p^2 / T). Each part has a
# closed-form flow: J grad H rotates (q, p); G grad S gives p(t) = p0 e^{-gamma t}, and
# d e^s/dt = gamma p^2, so e^{s(t)} = e^{s0} + p0^2 (1 - e^{-2 gamma t})/2. The whole flow is
# (q, p)(t) = expm(A t)(q0, p0), A = [[0, 1], [-1, -gamma]], with e^{s(t)} from H conserved.
GAMMA = 0.3
BATH_Z0 = np.array([1.0, 0.5, 0.2])
BATH_T = 3.2
BATH_DTS = 0.2 / 2.0 ** np.arange(4)


def _bath(has_metric: bool = True):
    from metriplectic.system import MetriplecticSystem

    def H(z, p):
        return 0.5 * (z[0] ** 2 + z[1] ** 2) + jnp.exp(z[2])

    def J(z, p):
        return jnp.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])

    def G(z, p):
        T, m = jnp.exp(z[2]), z[1]
        return p["gamma"] * jnp.array([[0.0, 0.0, 0.0], [0.0, T, -m], [0.0, -m, m * m / T]])

    return MetriplecticSystem(J=J, G=G if has_metric else None, H=H, S=lambda z, p: z[2],
                              names=("q", "p", "s"), params={"gamma": GAMMA}, name="bath")


def rotation(system, z, dt):
    """The exact flow of J grad H."""
    c, s = jnp.cos(dt), jnp.sin(dt)
    return jnp.array([c * z[0] + s * z[1], -s * z[0] + c * z[1], z[2]])


def friction(system, z, dt):
    """The exact flow of zeta G grad S."""
    g = system.params["gamma"]
    decay = jnp.exp(-g * dt)
    return jnp.array([z[0], z[1] * decay,
                      jnp.log(jnp.exp(z[2]) + 0.5 * z[1] ** 2 * (1 - decay**2))])


def wrong_rotation(system, z, dt):
    """Negative control: the flow of a Hamiltonian 1 % too stiff."""
    return rotation(system, z, 1.01 * dt)


def euler_rotation(system, z, dt):
    """An explicit Euler step of J grad H (not a group: two half-steps are not one step)."""
    return jnp.array([z[0] + dt * z[1], z[1] - dt * z[0], z[2]])


def _bath_exact(t: float) -> np.ndarray:
    from scipy.linalg import expm

    q, p = expm(np.array([[0.0, 1.0], [-1.0, -GAMMA]]) * t) @ BATH_Z0[:2]
    e_s = np.exp(BATH_Z0[2]) + 0.5 * (BATH_Z0[0] ** 2 + BATH_Z0[1] ** 2 - q * q - p * p)
    return np.array([q, p, np.log(e_s)])


def _bath_errors(method: dg.DiscreteGradient) -> np.ndarray:
    """Errors at BATH_T of the engine's split step (:func:`dg_scheme._step`, the step the
    diffrax solver makes) at every dt, one small compiled loop per method."""
    system, exact = _bath(), _bath_exact(BATH_T)
    linear = dg._Linear("lu", dense_size=True, split=dg.split_name(method.split),
                        hamiltonian_flow=method.hamiltonian_flow, metric_flow=method.metric_flow)

    @jax.jit
    def run(z0: jax.Array, dt: jax.Array, n: jax.Array) -> jax.Array:
        def body(_: Any, z: jax.Array) -> jax.Array:
            return dg._step(system, z, dt, jnp.asarray(dg.DEFAULT_NEWTON_TOL), jnp.asarray(30),
                            True, linear)[0]

        return jax.lax.fori_loop(0, n, body, z0)

    return np.array([np.abs(np.asarray(run(jnp.asarray(BATH_Z0), dt, round(BATH_T / dt)))
                            - exact).max() for dt in BATH_DTS])


def _slope(errs: np.ndarray) -> float:
    return float(np.polyfit(np.log(BATH_DTS), np.log(errs), 1)[0])


@pytest.mark.parametrize("split", ["strang", "strang-hamiltonian", "lie"])
def test_composition_of_exact_flows_has_its_declared_order(split: str) -> None:
    """Exact sub-flows leave only the splitting error: the fitted slope is the method's
    declared order (2 for both Strang forms, 1 for Lie), against the closed form."""
    method = dg.DiscreteGradient(split=split, hamiltonian_flow=rotation, metric_flow=friction)
    errs = _bath_errors(method)
    assert np.all(errs < 0.05) and np.all(np.diff(errs) < 0), errs
    assert abs(_slope(errs) - method.order) <= 0.15, (split, _slope(errs), errs)


def test_lie_composition_of_engine_substeps_conserves_H_and_raises_S() -> None:
    """Without flows the engine's own discrete-gradient sub-steps are composed: H exact,
    S never falling (the Hamiltonian sub-step leaves s alone), converging to the closed
    form."""
    method = dg.DiscreteGradient(split="lie")
    assert method.order == 1 and method.name == "discrete-gradient (Lie split)"
    system = _bath()
    linear = dg._Linear("lu", dense_size=True, split="lie")

    def body(z: jax.Array, _: Any) -> tuple:
        z = dg._step(system, z, jnp.asarray(0.1), jnp.asarray(dg.DEFAULT_NEWTON_TOL),
                     jnp.asarray(30), True, linear)[0]
        return z, z

    zs = np.asarray(jax.jit(lambda z: jax.lax.scan(body, z, None, length=32)[1])(
        jnp.asarray(BATH_Z0)))
    H = np.asarray(system.H(zs))
    assert np.abs(H / float(system.H(BATH_Z0)) - 1).max() <= 16 * EPS
    assert np.all(np.diff(zs[:, 2]) >= 0) and zs[-1, 2] > BATH_Z0[2] + 0.1
    assert np.abs(zs[-1] - _bath_exact(3.2)).max() < 0.05


def test_negative_control_a_wrong_flow_does_not_converge() -> None:
    """The order test fails for a Hamiltonian flow of the wrong frequency (its error is
    O(1), the slope near 0), and for Lie measured against Strang's order."""
    bad = dg.DiscreteGradient(split="strang", hamiltonian_flow=wrong_rotation,
                              metric_flow=friction)
    errs = _bath_errors(bad)
    assert abs(_slope(errs) - bad.order) > 1.5 and errs.min() > 1e-2, errs
    lie = _bath_errors(dg.DiscreteGradient(split="lie", hamiltonian_flow=rotation,
                                           metric_flow=friction))
    assert abs(_slope(lie) - 2) > 0.5


def test_a_system_without_a_metric_makes_one_hamiltonian_step() -> None:
    """With G = None the composition is one Hamiltonian step of the whole dt (not two
    halves), bit for bit the caller's flow; bad options are one-line errors."""
    system = _bath(has_metric=False)
    method = dg.DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=euler_rotation)
    traj = integrate(system, BATH_Z0, 0.25, method=method, dt=0.25, n_save=1)
    assert traj.stats["splitting"] == "strang-hamiltonian" and traj.stats["split"] is True
    z1 = traj.z[-1]
    np.testing.assert_array_equal(z1, np.asarray(euler_rotation(system, BATH_Z0, 0.25)))
    halves = euler_rotation(system, euler_rotation(system, BATH_Z0, 0.125), 0.125)
    assert np.abs(z1 - np.asarray(halves)).max() > 1e-3  # what a split would have given
    with pytest.raises(ValueError, match="^split: expected"):
        integrate(system, BATH_Z0, 1.0, method=dg.DiscreteGradient(split="yoshida"), dt=0.1)
    with pytest.raises(ValueError, match="^hamiltonian_flow: replaces a sub-step"):
        integrate(system, BATH_Z0, 1.0, method=dg.DiscreteGradient(hamiltonian_flow=rotation),
                  dt=0.1)


def test_a_run_of_caller_flows_checks_its_start_on_the_first_row(monkeypatch) -> None:
    """Every sub-step a caller flow: the engine never evaluates the field, so no program of
    the start's field is compiled, and H, S at z0 are checked on the run's first row, the same
    one-line error as for any run: a bath entropy s = 800 overflows e^s in H. The negative
    control: the same start with the engine's own sub-steps is refused by the usual check."""
    from metriplectic import _cache

    system = _bath()
    method = dg.DiscreteGradient(split="strang", hamiltonian_flow=rotation, metric_flow=friction)
    names: list[str] = []
    compiled = _cache.compiled

    def recording(name: str, *args: Any, **kwargs: Any) -> Any:
        names.append(name)
        return compiled(name, *args, **kwargs)

    monkeypatch.setattr(_cache, "compiled", recording)
    traj = integrate(system, BATH_Z0, 0.4, method=method, dt=0.2, n_save=2)
    assert names == ["dg-solve"], names
    np.testing.assert_allclose(traj.z[-1], _bath_exact(0.4), rtol=0, atol=1e-3)
    hot = np.array([1.0, 0.5, 800.0])
    for m in (method, dg.DiscreteGradient(split="strang")):
        with pytest.raises(ValueError, match=r"^z0: H\(z0\) is not finite") as info:
            integrate(system, hot, 0.4, method=m, dt=0.2, n_save=2)
        assert "\n" not in str(info.value)
