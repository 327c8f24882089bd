"""Physics tests of the thermodynamic zoo: friction, conduction, gases, thermoelasticity.

Each system is checked against something it does not compute itself: a closed-form solution
(damped oscillator, two-body conduction), the eigenvalues of the discrete Neumann Laplacian
(conduction chain), the equilibrium found independently by :mod:`scipy.optimize` (gas containers),
the small-amplitude limit (pendulum), and the conservation laws of the model (energy, angular
momentum), measured along integrated trajectories. Energy conservation of the discrete-gradient
scheme is measured in units of machine epsilon; entropy monotonicity at every step.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from metriplectic.checks import check_structure
from metriplectic.cli import main
from metriplectic.integrate import integrate
from metriplectic.zoo import (
    conduction,
    friction_oscillator,
    friction_pendulum,
    gas_containers,
    get_example,
)
from metriplectic.zoo import thermoelastic_pendulum as tep

EPS = float(np.finfo(float).eps)

NAMES = (
    "friction-oscillator",
    "friction-pendulum",
    "gas-containers",
    "thermoelastic-pendulum",
    "conduction-two-bodies",
    "conduction-chain",
)

#: Steps of the discrete-gradient runs (at each example's own dt): long enough to cross many
#: oscillation periods or relaxation times, short enough for the suite's time budget.
DG_STEPS = {
    "friction-oscillator": 2000,
    "friction-pendulum": 2000,
    "gas-containers": 2000,
    "thermoelastic-pendulum": 1000,
    "conduction-two-bodies": 1000,  # the whole default run, to equilibrium
    "conduction-chain": 3000,  # the whole default run, to equilibrium
}


def dopri8(name: str, **overrides):
    """The example at its defaults (or overrides), integrated with dopri8 to its t_end."""
    ex = get_example(name)
    system, z0 = ex.build(**overrides)
    traj = integrate(system, z0, ex.t_end, rtol=ex.rtol, atol=ex.atol)
    return ex, system, z0, traj


def entropy_floor(S: np.ndarray, units: float) -> float:
    """The most an exactly non-decreasing S may appear to fall by: ``units`` eps of its size."""
    return -units * EPS * max(1.0, float(np.max(np.abs(S))))


# ---------------------------------------------------------------------------- every example
def test_all_examples_are_registered():
    from metriplectic.zoo import example_names

    assert set(NAMES) <= set(example_names())


@pytest.mark.parametrize("name", NAMES)
def test_fixed_step_fits_the_default_saving(name):
    """`simulate NAME --method discrete-gradient` saves 1001 times: t_end/dt divides by 1000."""
    ex = get_example(name)
    steps = ex.t_end / ex.dt
    assert abs(steps - round(steps)) < 1e-9 * steps and round(steps) % 1000 == 0


@pytest.mark.parametrize("name", NAMES)
def test_structure(name):
    ex = get_example(name)
    system, z0 = ex.build()
    report = check_structure(system, around=z0, n_samples=8, radius=0.05)
    assert report.passed, report.format_table()
    # the samples are not degenerate: entropy is really produced at some of them
    assert float(report["dS/dt >= 0"].per_sample.max()) > 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_dopri8_energy_entropy_and_equilibrium(name):
    """Energy to 1e-10 at the example's tolerances, S non-decreasing, final state = analytic."""
    ex, system, z0, traj = dopri8(name)
    assert float(traj.energy_error().max()) < 1e-10
    # dopri8 is not structure preserving: S may dip by its local error near equilibrium
    assert float(np.diff(traj.entropy).min()) >= -1e-12
    assert traj.entropy[-1] > traj.entropy[0]
    eq = ex.equilibrium(system, z0)
    if name == "thermoelastic-pendulum":
        # a rigid rotation, unique up to its angle: compare rotation-invariant coordinates
        dist = np.abs(tep.invariant_coordinates(traj.z_final) - tep.invariant_coordinates(eq))
        assert float(dist.max()) < 1e-6
    elif name.startswith("friction"):
        # gamma = 0.01 leaves the defaults far from rest at t = 200 (e^{-1} of the amplitude,
        # S at 0.65 below S_eq; the path is tested against the closed form below), so the
        # equilibrium is tested with heavier damping in its own tests
        assert float(np.abs(traj.z_final - eq).max()) > 0.1
    else:
        assert float(np.abs(traj.z_final - eq).max()) < 1e-9
    # the equilibrium has the initial energy, and no state on the way has more entropy
    assert abs(float(system.H(eq)) - float(system.H(z0))) <= 1e-12 * abs(float(system.H(z0)))
    assert float(traj.entropy.max()) <= float(system.S(eq)) + 1e-10


def test_the_oscillators_declared_tolerances_are_needed():
    """Negative control for the example's tolerances: at the driver's generic rtol = atol = 1e-13
    dopri8 drifts by ~1.1e-10 over the oscillator's 32 periods, which is why the example declares
    rtol = atol = 1e-14 (used by `metriplectic simulate`)."""
    ex = get_example("friction-oscillator")
    system, z0 = ex.build()
    traj = integrate(system, z0, ex.t_end)
    assert float(traj.energy_error().max()) > 1e-10
    assert ex.rtol == 1e-14


@pytest.mark.parametrize("name", NAMES)
def test_discrete_gradient_energy_to_roundoff_and_entropy_every_step(name):
    ex = get_example(name)
    system, z0 = ex.build()
    n = DG_STEPS[name]
    traj = integrate(system, z0, n * ex.dt, method="discrete-gradient", dt=ex.dt, n_save=n)
    err = float(traj.energy_error().max())
    assert err < 100 * EPS * math.sqrt(n), f"{err / EPS:.1f} eps over {n} steps"
    steps = np.diff(traj.entropy)  # every step is saved
    assert float(steps.min()) >= entropy_floor(traj.entropy, 16)
    assert traj.entropy[-1] > traj.entropy[0]
    if name.startswith("conduction"):  # these runs reach equilibrium
        eq = ex.equilibrium(system, z0)
        assert float(np.abs(traj.z_final - eq).max()) < 1e-9


# ---------------------------------------------------------------------------- friction
def test_friction_oscillator_metric_is_exactly_the_damped_oscillator():
    m, k, gamma, T = 2.0, 3.0, 0.4, 1.5
    system, _ = get_example("friction-oscillator").build(m=m, k=k, gamma=gamma, T=T)
    z = np.random.default_rng(1).normal(size=(5, 3))
    q, p = z[:, 0], z[:, 1]
    w = np.stack([np.zeros_like(p), np.ones_like(p), -p / (m * T)], axis=-1)
    G = np.asarray(system.G(z))
    np.testing.assert_allclose(G, gamma * T * w[:, :, None] * w[:, None, :], rtol=1e-14,
                               atol=1e-15)
    grad_H = np.stack([k * q, p / m, np.full_like(p, T)], axis=-1)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", G, grad_H), 0.0, atol=1e-14)
    expected = np.stack([p / m, -k * q - gamma * p / m, gamma * p**2 / (m**2 * T)], axis=-1)
    np.testing.assert_allclose(np.asarray(system.vector_field(z)), expected, rtol=1e-13,
                               atol=1e-14)


@pytest.mark.parametrize("gamma", [0.01, 2.0, 3.0], ids=["under", "critical", "over"])
def test_friction_oscillator_matches_closed_form(gamma):
    ex, system, z0, traj = dopri8("friction-oscillator", gamma=gamma)
    ref = friction_oscillator.closed_form(system, z0, traj.t)
    np.testing.assert_allclose(traj.z, ref, rtol=0, atol=2e-9)
    # the bath's entropy is the dissipated mechanical energy over T
    e = friction_oscillator.mechanical_energy(system, traj.z)
    np.testing.assert_allclose(traj.z[:, 2], z0[2] + (e[0] - e), rtol=0, atol=2e-9)


def test_friction_oscillator_relaxes_to_its_equilibrium():
    ex, system, z0, traj = dopri8("friction-oscillator", gamma=0.5, q0=1.0, p0=0.7, S0=0.3)
    eq = ex.equilibrium(system, z0)
    np.testing.assert_allclose(eq, [0.0, 0.0, 0.3 + (0.7**2 / 2 + 0.5)])
    assert float(np.abs(traj.z_final - eq).max()) < 1e-9


def test_friction_pendulum_small_amplitude_is_the_oscillator():
    """At amplitude 1e-3 the pendulum is the oscillator to O(q0^2): phase error < 2e-5 rad."""
    q0 = 1e-3
    ex, system, z0, traj = dopri8("friction-pendulum", q0=q0)
    osc = friction_oscillator.friction_oscillator(m=1.0, k=1.0, gamma=0.01, T=1.0)
    ref = friction_oscillator.closed_form(osc, z0, traj.t)
    np.testing.assert_allclose(traj.z[:, :2], ref[:, :2], rtol=0, atol=2e-5 * q0)


@pytest.mark.parametrize("q0, well", [(3.0, 0.0), (2 * np.pi + 2.0, 2 * np.pi)])
def test_friction_pendulum_settles_in_its_starting_well(q0, well):
    ex, system, z0, traj = dopri8("friction-pendulum", gamma=0.5, q0=q0)
    eq = ex.equilibrium(system, z0)
    e0 = float(friction_pendulum.mechanical_energy(system, z0))
    np.testing.assert_allclose(eq, [well, 0.0, e0 + 1.0], rtol=1e-15, atol=1e-15)
    assert float(np.abs(traj.z_final - eq).max()) < 1e-9


def test_friction_pendulum_above_the_separatrix_has_no_predicted_well():
    ex = get_example("friction-pendulum")
    system, z0 = ex.build(p0=3.0)
    with pytest.raises(ValueError, match="separatrix"):
        ex.equilibrium(system, z0)


# ---------------------------------------------------------------------------- gas containers
def _gas_equilibrium_by_scipy(params: dict, H0: float) -> np.ndarray:
    """Equal temperatures and pressures at energy H0, solved by scipy from the gas laws alone."""
    from scipy.optimize import fsolve

    n1, n2, L, c_hat = params["n1"], params["n2"], params["L"], params["c_hat"]

    def residual(x):
        q, U1 = x
        U2 = H0 - U1
        T1, T2 = 2 * U1 / (3 * n1), 2 * U2 / (3 * n2)
        P1, P2 = 2 * U1 / (3 * q), 2 * U2 / (3 * (2 * L - q))
        return [T1 - T2, P1 - P2]

    q, U1 = fsolve(residual, [0.7 * L, 0.4 * H0], xtol=1e-12)
    U2 = H0 - U1
    S1 = n1 * (1.5 * np.log(U1 / n1) + np.log(c_hat * q / n1))
    S2 = n2 * (1.5 * np.log(U2 / n2) + np.log(c_hat * (2 * L - q) / n2))
    return np.array([q, 0.0, S1, S2])


@pytest.mark.parametrize("overrides", [{}, {"n2": 2.0, "q0": 0.5, "p0": 0.3}],
                         ids=["defaults", "unequal-gases"])
def test_gas_containers_equilibrium_and_entropy_gain(overrides):
    ex, system, z0, traj = dopri8("gas-containers", **overrides)
    params = {k: float(v) for k, v in system.params.items()}
    expected = _gas_equilibrium_by_scipy(params, float(system.H(z0)))
    np.testing.assert_allclose(ex.equilibrium(system, z0), expected, rtol=1e-12, atol=1e-12)
    zf = traj.z_final
    np.testing.assert_allclose(zf, expected, rtol=0, atol=1e-9)
    T = gas_containers.temperatures(system, zf)
    P = gas_containers.pressures(system, zf)
    assert abs(T[0] - T[1]) < 1e-9 and abs(P[0] - P[1]) < 1e-9
    # the total entropy gained is what energy conservation predicts
    gain = traj.entropy[-1] - traj.entropy[0]
    assert abs(gain - (expected[2] + expected[3] - z0[2] - z0[3])) < 1e-9
    assert gain > 0.01


def test_gas_containers_partial_entropies_are_not_monotone_but_their_sum_is():
    ex, system, z0, traj = dopri8("gas-containers")
    dS1, dS2 = np.diff(traj.z[:, 2]), np.diff(traj.z[:, 3])
    # the compressed gas 2 starts hotter and gives entropy to gas 1, later the flow reverses
    T0 = gas_containers.temperatures(system, z0)
    assert T0[1] > T0[0] and dS2[0] < 0
    for d in (dS1, dS2):
        assert d.min() < -1e-3 and d.max() > 1e-3
    assert float(np.diff(traj.z[:, 2] + traj.z[:, 3]).min()) >= -1e-12


def test_gas_containers_without_friction_is_the_reference_model():
    """gamma = 0 gives the GFINN/Shang-Öttinger equations written out by hand."""
    system, _ = get_example("gas-containers").build(gamma=0.0, alpha=10.0)
    rng = np.random.default_rng(3)
    z = np.stack([rng.uniform(0.3, 1.7, 4), rng.normal(size=4), rng.uniform(1, 3, 4),
                  rng.uniform(1, 3, 4)], axis=-1)
    q, p, s1, s2 = z.T
    E1 = (np.exp(s1) / q) ** (2 / 3)
    E2 = (np.exp(s2) / (2 - q)) ** (2 / 3)
    expected = np.stack([p, 2 / 3 * (E1 / q - E2 / (2 - q)),
                         9 * 10 / 4 / E1 * (1 / E1 - 1 / E2),
                         -9 * 10 / 4 / E2 * (1 / E1 - 1 / E2)], axis=-1)
    np.testing.assert_allclose(np.asarray(system.vector_field(z)), expected, rtol=1e-12)


# ---------------------------------------------------------------------------- thermoelastic
def test_thermoelastic_pendulum_conserves_angular_momentum():
    ex, system, z0, traj = dopri8("thermoelastic-pendulum")
    L = tep.angular_momentum(traj.z)
    assert abs(L[0]) > 1
    assert float(np.abs(L - L[0]).max()) < 1e-9 * abs(L[0])
    # ... and not by accident of the solver: dL/dt = grad L . zdot = 0 at any state, since
    # {L, H} = 0 (H is rotation invariant) and the metric leaves (q, p) alone
    z = z0 + 0.1 * np.random.default_rng(5).normal(size=(4, z0.size))
    x1, y1, x2, y2, px1, py1, px2, py2 = z[:, :8].T
    zero = np.zeros_like(x1)
    grad_L = np.stack([py1, -px1, py2, -px2, -y1, x1, -y2, x2, zero, zero], axis=-1)
    dL = np.sum(grad_L * np.asarray(system.vector_field(z)), axis=-1)
    assert float(np.abs(dL).max()) < 1e-13


def test_thermoelastic_pendulum_equilibrium_is_a_rigid_rotation():
    ex = get_example("thermoelastic-pendulum")
    system, z0 = ex.build()
    eq = ex.equilibrium(system, z0)
    assert abs(tep.angular_momentum(eq) - tep.angular_momentum(z0)) < 1e-12
    theta = tep.spring_temperatures(system, eq)
    assert abs(theta[0] - theta[1]) < 1e-12
    # the motion at eq is a pure rotation: zdot = omega * (rotation generator) applied to z
    omega = eq[5] / (system.params["m1"] * eq[0])
    rot = np.array([-eq[1], eq[0], -eq[3], eq[2], -eq[5], eq[4], -eq[7], eq[6], 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(system.vector_field(eq)), omega * rot, atol=1e-13)


def test_thermoelastic_pendulum_discrete_gradient_angular_momentum_is_second_order():
    """The Gonzalez discrete gradient conserves H exactly but L only to O(dt^2)."""
    ex = get_example("thermoelastic-pendulum")
    system, z0 = ex.build()
    errs = []
    for dt in (0.1, 0.05):
        traj = integrate(system, z0, 20.0, method="discrete-gradient", dt=dt, n_save=50)
        errs.append(float(np.abs(tep.angular_momentum(traj.z) - tep.angular_momentum(z0)).max()))
    assert errs[1] < 1e-3
    assert 3.0 < errs[0] / errs[1] < 5.5  # 4 for second order


# ---------------------------------------------------------------------------- conduction
def test_conduction_two_bodies_matches_exponential_relaxation():
    ex, system, z0, traj = dopri8("conduction-two-bodies")
    np.testing.assert_allclose(traj.z, conduction.two_body_exact(system, z0, traj.t),
                               rtol=0, atol=1e-9)
    T = np.exp(traj.z / np.array([1.0, 2.0]))  # c = (1, 2)
    np.testing.assert_allclose(T[-1], (1 * 2.0 + 2 * 1.0) / 3, atol=1e-12)


def _neumann_modes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Eigenpairs of the discrete Neumann Laplacian, by numpy (independent of the module)."""
    lap = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    lap[0, 0] = lap[-1, -1] = 1
    return np.linalg.eigh(lap)


def test_conduction_chain_slowest_mode_decay_rate():
    """Linear regime: a small slowest-mode perturbation decays at 4 (kappa/c) sin^2(pi/2N)."""
    n, c, kappa = 10, 1.5, 0.8
    ex = get_example("conduction-chain")
    system, _ = ex.build(N=n, c=c, kappa=kappa)
    lam, vecs = _neumann_modes(n)
    np.testing.assert_allclose(lam, 4 * np.sin(np.arange(n) * np.pi / (2 * n)) ** 2, atol=1e-13)
    T0 = 2.0 + 1e-3 * vecs[:, 1] + 1e-3 * vecs[:, 4]
    z0 = c * np.log(T0)
    for method, dt, tol in (("dopri8", None, 1e-9), ("discrete-gradient", 0.1, 2e-5)):
        traj = integrate(system, z0, 60.0, method=method, dt=dt, n_save=600)
        a1 = (np.exp(traj.z / c) - 2.0) @ vecs[:, 1]
        rate = -np.polyfit(traj.t, np.log(a1), 1)[0]
        assert abs(rate / (kappa / c * lam[1]) - 1) < tol, (method, rate)


def test_conduction_chain_default_matches_every_cosine_mode():
    """U = c exp(S/c) makes T exactly linear: the step profile decays mode by mode."""
    ex, system, z0, traj = dopri8("conduction-chain")
    lam, vecs = _neumann_modes(system.dim)
    T = np.exp(traj.z)  # c = 1
    a0 = vecs.T @ T[0]
    expected = (a0 * np.exp(-np.outer(traj.t, lam))) @ vecs.T
    np.testing.assert_allclose(T, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.z, conduction.chain_exact(system, z0, traj.t), atol=1e-9)
    np.testing.assert_allclose(T[-1], 1.5, atol=1e-12)  # half the cells at 2, half at 1


# ---------------------------------------------------------------------------- command line
@pytest.mark.parametrize("name", (*NAMES, "rigid-body"))
def test_cli_simulate_json(name, capsys):
    assert main(["simulate", name, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("t", "state", "state_names", "energy", "entropy"):
        assert key in out
    system, z0 = get_example(name).build()
    assert out["state_names"] == list(system.names)
    state = np.asarray(out["state"])
    assert state.shape == (len(out["t"]), system.dim)
    np.testing.assert_allclose(state[0], z0)
    assert out["t"][-1] == get_example(name).t_end
    assert np.all(np.diff(out["entropy"]) >= -1e-12)
    # the defaults hold energy to 1e-10 relative or better
    energy = np.asarray(out["energy"])
    assert np.abs(energy - energy[0]).max() <= 1e-10 * abs(energy[0])


def test_cli_set_changes_a_parameter(capsys):
    assert main(["simulate", "friction-oscillator", "--json", "--t-end", "50"]) == 0
    base = json.loads(capsys.readouterr().out)
    assert main(["simulate", "friction-oscillator", "--json", "--t-end", "50",
                 "--set", "gamma=0.02"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"]["gamma"] == 0.02 and base["params"]["gamma"] == 0.01
    # weak damping: E_mech ~ E0 exp(-gamma t / m), so S(50) - S0 ~ (E0/T)(1 - exp(-50 gamma))
    ratio = (out["entropy"][-1] - out["entropy"][0]) / (base["entropy"][-1] - base["entropy"][0])
    assert ratio == pytest.approx((1 - math.exp(-1.0)) / (1 - math.exp(-0.5)), rel=0.01)


def test_cli_set_vector_value(capsys):
    assert main(["simulate", "thermoelastic-pendulum", "--json", "--t-end", "1",
                 "--set", "q1=1.2,0.1"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["state"][0][:2], [1.2, 0.1])
