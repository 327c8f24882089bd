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
