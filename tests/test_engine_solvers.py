"""The discrete gradient's nonlinear solvers: dense Newton, Newton-Krylov, Picard (with a
preconditioner and Anderson acceleration).

Each solves the same step equation R(z1) = z1 - z0 - dt Phi(z0, z1) = 0 to round-off, so the
three give one trajectory (to the solve's round-off, amplified by a few steps) with the energy
exact; they differ in cost and memory, which the last tests measure in bytes.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import metriplectic as m
from metriplectic.integrators import discrete_gradient as dg
from metriplectic.integrators.discrete_gradient import NewtonConvergenceError
from metriplectic.zoo.conduction import conduction_chain

EPS = np.finfo(float).eps
N_CHAIN = 300  # above the dense limit of "auto" (256): the default would be Newton-Krylov
DT = 0.05


def _chain_z0(n):
    i = np.arange(n)
    return np.log(1.5 + 0.5 * np.cos(2 * np.pi * i / n) + 0.2 * np.sin(6 * np.pi * i / n))


@pytest.fixture(scope="module")
def chain_runs():
    system = conduction_chain(N_CHAIN)
    z0 = _chain_z0(N_CHAIN)
    out = {}
    # dense Newton is the reference of the bath runs below (and Newton-Krylov's in
    # tests/test_discrete_gradient.py); here the two matrix-free solvers against each other
    for name, solver in (("newton-krylov", "newton-krylov"), ("picard", m.Picard(anderson=5)),
                         ("linearized", m.NewtonKrylov(linearize=True))):
        out[name] = m.integrate(system, z0, 1.0, method="discrete-gradient", dt=DT,
                                solver=solver, n_save=20)
    return out


def test_krylov_and_picard_give_one_trajectory(chain_runs):
    ref = chain_runs["newton-krylov"].z
    assert np.abs(chain_runs["picard"].z - ref).max() <= 1e-12 * np.abs(ref).max()


def test_linearized_products_give_the_same_trajectory(chain_runs):
    """NewtonKrylov(linearize=True): the same products (one linearisation per correction, not
    a fresh jvp each), so the same Newton corrections to round-off and the same counts."""
    ref, run = chain_runs["newton-krylov"], chain_runs["linearized"]
    assert np.abs(run.z - ref.z).max() <= 64 * EPS * np.abs(ref.z).max()
    assert run.stats["iterations"] == ref.stats["iterations"]
    assert run.stats["krylov_iterations"] == ref.stats["krylov_iterations"]
    H = run.energy
    assert np.abs(H - H[0]).max() <= 1e-13 * abs(H[0])
    assert np.diff(run.entropy).min() >= 0


@pytest.mark.parametrize("name", ["newton-krylov", "picard"])
def test_every_solver_keeps_the_structure_and_reports(chain_runs, name):
    run = chain_runs[name]
    H = run.energy
    assert np.abs(H - H[0]).max() <= 1e-13 * abs(H[0])  # a few eps of the 300-term sum
    assert np.diff(run.entropy).min() >= 0
    st = run.stats
    assert st["solver"] == name
    assert st["iterations"] >= st["steps"] and st["iterations_max"] <= 200
    assert 0 <= st["residual_max"] <= 1e-12 * np.abs(run.z).max()
    if name == "picard":
        assert st["anderson"] == 5 and st["jacobian_evaluations"] == 0
        assert "newton_iterations" not in st
    else:
        assert st["newton_iterations"] == st["iterations"]


# ------------------------------------------------------------------ Picard's preconditioner
GAMMA = 0.3


def _H(z, p):
    return 0.5 * (z[0] ** 2 + z[1] ** 2) + jnp.exp(z[2])


def _mv(z, h, v, p):
    a = h[2] * v[1] - v[2] * h[1]
    return jnp.stack([0.0 * a, p["gamma"] * a, -p["gamma"] * h[1] * a / h[2]])


def _bath():
    return m.MetriplecticSystem(
        J=m.canonical_poisson(1, 1), G=m.GradientMetric(_mv), H=_H, S=lambda z, p: z[2],
        names=("q", "p", "S"), params={"gamma": GAMMA}, name="bath-oscillator")


def _midpoint_inverse(z0, v, dt, params):
    # (1 - dt A / 2)^-1 on the mechanical rows, A = [[0, 1], [-1, -gamma]]; 1 on S
    a, b = 0.5 * dt, 1.0 + 0.5 * dt * params["gamma"]
    det = b + a * a
    return jnp.stack([(b * v[0] + a * v[1]) / det, (-a * v[0] + v[1]) / det, v[2]])


Z0 = np.array([1.0, 0.5, 0.2])


@pytest.fixture(scope="module")
def bath_runs():
    kw = {"method": "discrete-gradient", "dt": 0.4}
    return {
        "newton": m.integrate(_bath(), Z0, 8.0, **kw),
        "plain": m.integrate(_bath(), Z0, 8.0, solver="picard", **kw),
        "preconditioned": m.integrate(
            _bath(), Z0, 8.0, solver=m.Picard(preconditioner=_midpoint_inverse), **kw),
    }


def test_the_preconditioner_cuts_the_iterations(bath_runs):
    assert bath_runs["newton"].stats["solver"] == "newton"
    plain, pre = bath_runs["plain"].stats, bath_runs["preconditioned"].stats
    assert pre["preconditioned"] and not plain["preconditioned"]
    # the linear part solved exactly leaves only the bath's weak nonlinearity to iterate on
    assert pre["iterations_mean"] < 0.5 * plain["iterations_mean"]
    ref = bath_runs["newton"].z
    H = bath_runs["newton"].energy
    newton_error = np.abs(H - H[0]).max()  # 17 eps of H: the discrete gradient's round-off
    assert newton_error <= 32 * EPS * abs(H[0])
    for key in ("plain", "preconditioned"):
        assert np.abs(bath_runs[key].z - ref).max() <= 1e-13
        H = bath_runs[key].energy
        assert np.abs(H - H[0]).max() <= newton_error + 4 * EPS * abs(H[0])


def test_a_solver_that_does_not_converge_names_the_step():
    with pytest.raises(NewtonConvergenceError,
                       match=r"^discrete-gradient Picard failed at step 0, t = 0: no conv"):
        m.integrate(_bath(), Z0, 8.0, method="discrete-gradient", dt=0.4,
                    solver=m.Picard(max_iter=2))


# ------------------------------------------------------------------ options and refusals
@pytest.mark.parametrize(("kwargs", "message"), [
    ({"rtol": 1e-9}, "^rtol: the discrete-gradient scheme has no error tolerance"),
    ({"atol": 1e-9}, "^atol: the discrete-gradient scheme has no error tolerance"),
    ({"solver": "broyden"}, "^solver: expected one of 'auto', 'newton', 'newton-krylov'"),
    ({"method": m.DiscreteGradient(newton_tol=1e-14), "solver": "picard"},
     "^newton_tol: with solver= the tolerance and iteration limit are the solver's"),
    ({"method": "dopri8", "solver": "picard"},
     "^solver: only the discrete-gradient scheme takes a nonlinear solver"),
])
def test_bad_options_are_one_line_errors(kwargs, message):
    kwargs = {"method": "discrete-gradient", **kwargs}
    with pytest.raises(ValueError, match=message):
        m.integrate(_bath(), Z0, 8.0, dt=0.4, **kwargs)


@pytest.mark.parametrize(("make", "message"), [
    (lambda: m.Picard(anderson=-1), "^anderson: expected an integer >= 0"),
    (lambda: m.Picard(preconditioner=3), "^preconditioner: expected a function"),
    (lambda: m.Newton(tol=0.0), "^tol: expected a finite relative tolerance > 0"),
    (lambda: m.NewtonKrylov(restart=0), "^restart: expected an integer >= 1"),
    (lambda: m.NewtonKrylov(linearize=1), "^linearize: expected True or False"),
])
def test_solver_objects_validate(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# ------------------------------------------------------------------ memory
N_MEM = 512


def _temp_bytes(fn, *args):
    return jax.jit(fn).lower(*args).compile().memory_analysis().temp_size_in_bytes


def _step_temp_bytes(linear):
    system = conduction_chain(N_MEM)
    step = functools.partial(dg._step, enforce=True, linear=linear)
    return _temp_bytes(step, system, jnp.asarray(_chain_z0(N_MEM)), jnp.asarray(DT),
                       jnp.asarray(8 * EPS), jnp.asarray(30))


def test_krylov_and_picard_steps_use_linear_memory():
    n2 = N_MEM * N_MEM * 8
    # positive control: the measure sees an (n, n) temporary (the dense Newton step holds
    # such Jacobians; a program that forms one outer product is the cheap stand-in)
    x = jnp.asarray(_chain_z0(N_MEM))
    assert _temp_bytes(lambda v: jnp.sin(jnp.outer(v, v)).sum(axis=0), x) >= n2
    for linear in (dg._Linear("gmres", dense_size=False),
                   dg._Linear("picard", dense_size=False, anderson=5)):
        assert _step_temp_bytes(linear) <= 100 * N_MEM * 8, linear.kind


# ------------------------------------------------------------------ Picard's energy-mode test
def test_energy_mode_keeps_h_and_s_exact_with_a_looser_state(chain_runs):
    """Picard(state_tol=...): the state to 1e-8 only, the energy and entropy to round-off (their
    errors are h.R and s.R, tested directly); with the extrapolated start, fewer iterations."""
    system = conduction_chain(N_CHAIN)
    z0 = _chain_z0(N_CHAIN)
    kw = {"method": "discrete-gradient", "dt": DT, "n_save": 20}
    runs = {ex: m.integrate(system, z0, 1.0, solver=m.Picard(anderson=5, state_tol=1e-8,
                                                                extrapolate=ex), **kw)
            for ex in (False, True)}
    ref = chain_runs["newton-krylov"]
    strict = chain_runs["picard"].stats["iterations_mean"]
    for run in runs.values():
        H = run.energy
        assert np.abs(H - H[0]).max() <= 1e-13 * abs(H[0])  # as the strict solve's
        assert np.diff(run.entropy).min() >= 0
        # the state is only as good as asked: within state_tol, not at round-off
        err = np.abs(run.z - ref.z).max() / np.abs(ref.z).max()
        assert err <= 1e-7
        assert run.stats["iterations_mean"] < strict
    assert runs[True].stats["iterations_mean"] < runs[False].stats["iterations_mean"]
    # negative control: the same loose state test without the energy projection drifts
    loose = m.integrate(system, z0, 1.0, solver=m.Picard(anderson=5, tol=1e-8), **kw)
    assert np.abs(loose.energy - loose.energy[0]).max() > 2 * np.abs(
        runs[False].energy - runs[False].energy[0]).max()


def test_energy_mode_options_are_checked():
    with pytest.raises(ValueError, match=r"^state_tol: expected a finite relative tolerance"):
        m.Picard(state_tol=-1.0)
    for bad in (1, 5, 2.0, "4"):
        with pytest.raises(ValueError, match=r"^extrapolate: expected True/False or a degree"):
            m.Picard(extrapolate=bad)
