"""The servo-motor rigid body (seed paper sec. 3): closed forms, invariants, the paper's table."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import EPS, dop853, servo_field

from metriplectic.cli import main
from metriplectic.equilibria import rigid_body_equilibria
from metriplectic.integrate import integrate
from metriplectic.reproduce import PAPER_AXIS, PAPER_RUNS, run_case
from metriplectic.zoo.rigid_body import free_top_solution, rigid_body, servo_power, servo_torque

I = (10.0, 5.0, 1.0)


@pytest.mark.parametrize("inertia", [(10, 5, 1), (1, 5, 10), (5, 10, 1), (2.0, 3.0, 7.0)])
@pytest.mark.parametrize("L0", [(1, 0.1, 0.1), (0.1, 0.1, 1), (0.3, -0.5, 0.8)])
def test_closed_form_free_top_agrees_with_dop853(inertia, L0):
    """The elliptic-function reference is itself checked against an independent solver."""
    t = np.linspace(0, 100, 101)
    ref = dop853(servo_field(inertia, 0.0), L0, t)
    assert np.abs(free_top_solution(inertia, L0, t) - ref).max() < 1e-11


@pytest.mark.parametrize("L0", [(1, 0.1, 0.1), (0.1, 1, 0.1), (0.1, 0.1, 1), (0.3, -0.5, 0.8)])
def test_gain_zero_is_eulers_free_top(L0):
    traj = integrate(rigid_body(I, 0.0), L0, 100.0, n_save=200)
    exact = free_top_solution(I, L0, traj.t)
    assert np.abs(traj.z - exact).max() < 1e-9


def test_closed_form_catches_a_wrong_sign():
    """Negative control: the reversed-time free top (a sign error in J) is far from it."""
    traj = integrate(rigid_body(I, 0.0), (0.3, -0.5, 0.8), 20.0, n_save=20)
    exact = free_top_solution(I, (0.3, -0.5, 0.8), -traj.t)
    assert np.abs(traj.z - exact).max() > 1e-2


def test_default_settings_are_accurate_over_a_hundred_time_units():
    L0 = (0.1, 1.0, 0.1)
    traj = integrate(rigid_body(I, 0.1), L0, 100.0, n_save=100)
    ref = dop853(servo_field(I, 0.1), L0, traj.t, rtol=2.3e-14, atol=1e-16)
    assert np.abs(traj.z - ref).max() < 1e-9


def test_torque_does_no_work_and_energy_is_conserved(rng):
    for gain in (0.1, -0.1, 2.5):
        system = rigid_body(I, gain)
        Ls = rng.normal(size=(200, 3)) * rng.uniform(0.1, 10, size=(200, 1))
        w = Ls / np.asarray(I)
        tau = np.asarray(servo_torque(system, Ls))
        nw, nL = np.linalg.norm(w, axis=1), np.linalg.norm(Ls, axis=1)
        # round-off scale: the two cancelling terms of tau . omega are each ~ |g| |w|^3 |L|
        scale = abs(gain) * nw**3 * nL
        assert np.all(np.abs(np.asarray(servo_power(system, Ls))) <= 16 * EPS * scale)
        dH = np.sum(np.asarray(system.grad_H(Ls)) * np.asarray(system.vector_field(Ls)), axis=1)
        f_scale = nw * (nw * nL + abs(gain) * nw**2 * nL)
        assert np.all(np.abs(dH) <= 16 * EPS * f_scale)
        # eq. (14), written out independently
        tau14 = gain * (np.sum(w * w, 1)[:, None] * Ls - np.sum(w * Ls, 1)[:, None] * w)
        np.testing.assert_allclose(tau, tau14, rtol=1e-12, atol=1e-14)


def test_power_check_catches_a_torque_with_work():
    """Negative control: adding a drag -c omega to the torque gives tau . omega != 0."""
    system = rigid_body(I, 0.1)
    L = np.array([0.3, -0.5, 0.8])
    w = L / np.asarray(I)
    bad = np.asarray(servo_torque(system, L)) - 0.01 * w
    scale = 0.1 * np.linalg.norm(w) ** 3 * np.linalg.norm(L)
    assert abs(bad @ w) > 1e6 * 16 * EPS * scale


@pytest.mark.parametrize("gain,L0", PAPER_RUNS)
def test_each_run_of_the_paper_relaxes_to_the_stated_axis(gain, L0):
    res = run_case(gain, L0, I, n_save=2000)
    s = res.summary
    assert s["axis"] == PAPER_AXIS[gain]
    assert s["angle_final"] < 1e-6
    H0 = 0.5 * np.sum(np.asarray(L0) ** 2 / np.asarray(I))
    predicted = np.sqrt(2 * I[s["axis"] - 1] * H0)
    assert abs(np.linalg.norm(s["L_final"]) - predicted) < 1e-9 * predicted
    assert s["energy_rel_error_max"] < 1e-9
    assert s["entropy_monotone"]


def test_equilibria_stability_with_and_without_servo():
    def kinds(gain):
        return {e["axis"]: e["kind"] for e in rigid_body_equilibria(I, gain, 1.0)}

    assert kinds(0.0) == {1: "center", 2: "saddle", 3: "center"}
    assert kinds(0.1) == {1: "attracting", 2: "saddle", 3: "repelling"}
    assert kinds(-0.1) == {1: "repelling", 2: "saddle", 3: "attracting"}
    for e in rigid_body_equilibria((3.0, 7.0, 2.0), 0.2, 1.7):
        assert e["residual"] < 1e-15
        assert abs(complex(*e["neutral_eigenvalue"])) < 1e-12
    # the on-surface block of the docstring: trace d_j + d_k with d_j = g R^2/I_i (1/I_i - 1/I_j)
    e1 = rigid_body_equilibria(I, 0.1, 2.0)[0]
    d = [0.1 * 4 / 10 * (1 / 10 - 1 / Ij) for Ij in (5.0, 1.0)]
    assert np.isclose(sum(v[0] for v in e1["surface_eigenvalues"]), sum(d), rtol=1e-10)


def test_simulate_cli_json(capsys):
    assert main(["simulate", "rigid-body", "--inertia", "10", "5", "1", "--gain", "0.1",
                 "--L0", "0.1", "1", "0.1", "--t-end", "10", "--n-save", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("t", "L", "energy", "entropy", "method"):
        assert key in out
    assert out["gain"] == 0.1 and out["inertia"] == [10.0, 5.0, 1.0]
    assert out["t"] == [0.0, 2.5, 5.0, 7.5, 10.0]
    assert np.asarray(out["L"]).shape == (5, 3)
    ref = dop853(servo_field(I, 0.1), (0.1, 1, 0.1), np.asarray(out["t"]))
    assert np.abs(np.asarray(out["L"]) - ref).max() < 1e-9


def test_equilibria_cli_json(capsys):
    assert main(["equilibria", "rigid-body", "--inertia", "10", "5", "1", "--gain", "-0.1",
                 "--L-norm", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    kinds = {tuple(e["L"]): e["kind"] for e in out["equilibria"]}
    assert kinds[(0.0, 0.0, 2.0)] == "attracting"
    assert all(len(e["eigenvalues"]) == 3 for e in out["equilibria"])


def test_first_crossing_interpolates_an_exponential_exactly():
    from metriplectic.reproduce import first_crossing

    t = np.linspace(0.0, 10.0, 11)
    angle = 0.5 * np.exp(-0.7 * t)
    t_star = np.log(0.5 / 1e-3) / 0.7
    assert abs(first_crossing(t, angle, 1e-3) - t_star) < 1e-12
    assert np.isnan(first_crossing(t, angle, 1e-9))
