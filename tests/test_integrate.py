"""The driver: declared orders, saving, batches, events and errors."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import compiles, dop853, loglog_slope, servo_field

from metriplectic.integrate import IntegrationError, integrate
from metriplectic.integrators.methods import METHODS, get_method
from metriplectic.zoo.rigid_body import axis_angle_jax, rigid_body

I = (10.0, 5.0, 1.0)
L0 = (0.1, 1.0, 0.1)
STEPS = {"tsit5": [0.4, 0.2, 0.1, 0.05], "dopri5": [0.4, 0.2, 0.1, 0.05],
         "dopri8": [1.6, 1.2, 0.8, 0.6, 0.4], "kvaerno5": [0.4, 0.2, 0.1, 0.05]}


@pytest.mark.parametrize("name", sorted(n for n, m in METHODS.items() if m.family == "diffrax"))
def test_declared_order_is_reached(name):
    """Fixed-step runs on the nonlinear servo-motor: the fitted slope is the declared order."""
    T = 8.0
    ref = dop853(servo_field(I, 0.1), L0, [T], rtol=2.3e-14, atol=1e-16)[-1]
    system = rigid_body(I, 0.1)
    errs = []
    for dt in STEPS[name]:
        traj = integrate(system, L0, T, method=name, dt=dt, adaptive=False, n_save=1,
                         rtol=1e-12, atol=1e-13)
        errs.append(np.abs(traj.z[-1] - ref).max())
    slope = loglog_slope(STEPS[name], errs)
    assert abs(slope - get_method(name).order) < 0.4, (slope, errs)


def test_one_compilation_serves_every_fixed_step(program_cache):
    """dt is an input of the compiled solve: the runs of an order study compile once, while a
    number of saved rows in another bucket (2 rows, then 3, padded to 4) compiles anew (the
    control)."""
    system = rigid_body(I, 0.1)

    def run(dt, n_save=1):
        return integrate(system, L0, 2.0, method="tsit5", dt=dt, adaptive=False, n_save=n_save)

    first, n_first = compiles(lambda: run(0.2))
    assert n_first >= 1
    more, n_more = compiles(lambda: [run(0.1), run(0.05)])
    assert n_more == 0
    assert [r.stats["steps"] for r in [first, *more]] == [10, 20, 40]
    assert len({float(r.z[-1, 0]) for r in [first, *more]}) == 3  # three different runs
    _, n_rows = compiles(lambda: run(0.05, n_save=2))
    assert n_rows >= 1


def test_order_test_catches_a_wrong_declaration():
    """Negative control: tsit5 measured against a claimed order 8 fails the same criterion."""
    T = 8.0
    ref = dop853(servo_field(I, 0.1), L0, [T], rtol=2.3e-14, atol=1e-16)[-1]
    errs = [np.abs(integrate(rigid_body(I, 0.1), L0, T, method="tsit5", dt=dt, adaptive=False,
                             n_save=1).z[-1] - ref).max() for dt in STEPS["tsit5"]]
    assert abs(loglog_slope(STEPS["tsit5"], errs) - 8) > 0.4


@pytest.mark.parametrize("name", ["tsit5", "dopri8", "kvaerno5"])
def test_adaptive_methods_agree_with_dop853(name):
    traj = integrate(rigid_body(I, 0.1), L0, 50.0, method=name, n_save=50)
    ref = dop853(servo_field(I, 0.1), L0, traj.t)
    assert np.abs(traj.z - ref).max() < 1e-8
    assert traj.stats["steps"] > 0 and traj.stats["rejected_steps"] >= 0


def test_n_save_gives_n_plus_one_equally_spaced_times_inclusive():
    traj = integrate(rigid_body(I, 0.1), L0, 3.0, n_save=7)
    assert len(traj.t) == 8 and traj.t[0] == 0.0 and traj.t[-1] == 3.0
    np.testing.assert_allclose(np.diff(traj.t), 3.0 / 7, rtol=1e-13)
    assert traj.z.shape == (8, 3) and traj.energy.shape == (8,)


def test_batch_equals_separate_runs():
    starts = np.array([[0.1, 1.0, 0.1], [1.0, 0.1, 0.1], [0.1, 0.1, 1.0]])
    system = rigid_body(I, -0.1)
    batch = integrate(system, starts, 20.0, n_save=10)
    assert batch.z.shape == (3, 11, 3) and batch.batched
    for b, z0 in enumerate(starts):
        single = integrate(system, z0, 20.0, n_save=10)
        # vmapped round-off can shift one adaptive step, so agreement is at the tolerance level
        np.testing.assert_allclose(batch.z[b], single.z, rtol=0, atol=1e-9)


def test_event_stops_the_run():
    def near_axis(t, L, system):
        return axis_angle_jax(L) < 1e-3

    traj = integrate(rigid_body(I, 0.1), L0, 1e5, n_save=100, event=near_axis)
    t_final = traj.stats["t_final"]
    assert 100 < t_final < 1e5 and traj.t[-1] == t_final
    L = traj.z[-1]
    assert np.arctan2(np.hypot(L[1], L[2]), abs(L[0])) < 1e-3


def test_errors():
    system = rigid_body(I, 0.1)
    with pytest.raises(ValueError, match="method: unknown method 'rk4'; valid:"):
        integrate(system, L0, 1.0, method="rk4")
    with pytest.raises(ValueError, match="t_end: expected a finite time greater than t0"):
        integrate(system, L0, -1.0)
    with pytest.raises(ValueError, match="n_save: expected a positive integer"):
        integrate(system, L0, 1.0, n_save=0)
    with pytest.raises(ValueError, match="z0: expected 3 components"):
        integrate(system, [1.0, 2.0], 1.0)
    with pytest.raises(IntegrationError, match="increase max_steps"):
        integrate(system, L0, 100.0, max_steps=5)
    with pytest.raises(ValueError, match="dt: the discrete-gradient scheme uses a fixed step"):
        integrate(system, L0, 1.0, method="discrete-gradient")
    with pytest.raises(ValueError, match="^event: expected a function"):
        integrate(system, L0, 1.0, method="discrete-gradient", dt=0.1, event=3)


# ----------------------------------------------------------------------------- declared traits
def _bath():
    """Damped oscillator heating a bath (non-quadratic H; see tests/test_discrete_gradient.py)."""
    from test_discrete_gradient import BATH_Z0, heat_bath_oscillator

    return heat_bath_oscillator(), BATH_Z0


@pytest.mark.parametrize("name", sorted(METHODS))
def test_declared_energy_and_entropy_traits_hold(name):
    """conserves_energy: the energy error is a few eps over 20 time units; entropy_monotone:
    S never falls by more than 2 ulp on any step. Methods declaring neither are only required
    to stay finite here (their accuracy is the order and tolerance tests' business)."""
    m = get_method(name)
    system, z0 = _bath()
    kw = {"dt": 0.05} if m.family == "discrete-gradient" else {}
    traj = integrate(system, z0, 20.0, method=name, n_save=400, **kw)
    assert np.all(np.isfinite(traj.z))
    if m.conserves_energy:
        assert traj.energy_error().max() <= 64 * np.finfo(float).eps
    if m.entropy_monotone:
        S = np.asarray(traj.entropy)
        assert np.all(np.diff(S) >= -2 * np.spacing(np.abs(S[1:])))


def test_trait_check_fails_for_an_undeclared_property():
    """Negative control: dopri5 at its default tolerances does not conserve H to 64 eps."""
    system, z0 = _bath()
    traj = integrate(system, z0, 20.0, method="dopri5", n_save=400, rtol=1e-8, atol=1e-8)
    assert traj.energy_error().max() > 64 * np.finfo(float).eps


def test_configured_discrete_gradient_objects():
    import metriplectic as mp

    system, z0 = _bath()
    plain = integrate(system, z0, 5.0, method="discrete-gradient", dt=0.05, n_save=10)
    kr = integrate(system, z0, 5.0, method=mp.DiscreteGradient(linear_solver="gmres"),
                   dt=0.05, n_save=10)
    assert plain.stats["linear_solver"] == "lu" and kr.stats["linear_solver"] == "gmres"
    assert kr.method == "discrete-gradient"
    np.testing.assert_allclose(kr.z, plain.z, rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="^newton_tol: "):
        integrate(system, z0, 5.0, method=mp.DiscreteGradient(newton_tol=-1.0), dt=0.05)
    with pytest.raises(TypeError, match="^method: expected a method name"):
        integrate(system, z0, 5.0, method=3, dt=0.05)


def test_simulate_solver_option(capsys):
    """``metriplectic simulate --solver``: Picard and the default Newton solve the same
    discrete-gradient equation (one motion to round-off, H exact); with an adaptive method, or
    a name that is no solver, it is a one-line error (exit 2)."""
    import json

    from metriplectic.cli import main
    from metriplectic.cli.simulate import SOLVER_CHOICES
    from metriplectic.integrators.solvers import SOLVERS

    assert SOLVER_CHOICES == ("auto", *SOLVERS)
    base = ["simulate", "rigid-body", "--method", "discrete-gradient", "--t-end", "2",
            "--dt", "0.1", "--n-save", "4", "--json"]
    runs = {}
    for name in ("auto", "picard"):
        assert main(base + ["--solver", name]) == 0
        runs[name] = json.loads(capsys.readouterr().out)
    assert runs["picard"]["stats"]["solver"] == "picard"
    assert runs["auto"]["stats"]["solver"] == "newton"
    z_newton, z_picard = (np.asarray(runs[k]["state"]) for k in ("auto", "picard"))
    assert np.abs(z_picard - z_newton).max() < 1e-12
    H = np.asarray(runs["picard"]["energy"])
    assert np.abs(H - H[0]).max() < 32 * np.finfo(float).eps * abs(H[0])
    for bad in (["simulate", "rigid-body", "--t-end", "1", "--solver", "picard"],
                base + ["--solver", "broyden"]):
        try:
            code = main(bad)
        except SystemExit as exc:  # argparse's choices
            code = exc.code
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and "--solver" in err, err
