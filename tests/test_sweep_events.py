"""Event times of ``metriplectic sweep`` are located inside the solver's steps.

Reference: SciPy's ``solve_ivp`` (DOP853, rtol 1e-12, atol 1e-14) with a located event, its
step capped (0.05; 1e-3 for the shallow dip) so that no dip escapes its own sign test. One
start is built so that its first nutation dip below 1 degree is shallow (1e-4 below the
threshold, about a tenth of a time unit long): the ends of DOP853's steps at rtol 1e-10
straddle it, and the detector that looks only at step ends (the negative control) misses it
by half a nutation period.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from metriplectic.sweep import ANGLE_TOL, fibonacci_sphere, sweep

INERTIA = np.array([10.0, 5.0, 1.0])
GAIN = 0.1
DEG = math.radians(1.0)


def _field(t, L):
    w = L / INERTIA
    return np.cross(L, w) + GAIN * ((w @ w) * L - (L @ w) * w)


def _angle(L):
    a = np.abs(L)
    i = int(np.argmax(a))
    return math.atan2(math.hypot(*np.delete(L, i)), a[i])  # |L_perp| from the other two


def _scipy_first_crossings(L0, t_max=2e3, max_step=0.05):
    """(time to 1 degree, time to ANGLE_TOL) from located events."""
    deg = lambda t, L: _angle(L) - DEG  # noqa: E731
    tol = lambda t, L: _angle(L) - ANGLE_TOL  # noqa: E731
    deg.direction = tol.direction = -1
    tol.terminal = True
    sol = solve_ivp(_field, (0.0, t_max), L0, method="DOP853", rtol=1e-12, atol=1e-14,
                    events=[deg, tol], max_step=max_step)
    return float(sol.t_events[0][0]), float(sol.t_events[1][0])


def _scipy_shallow_crossing(L0):
    """The shallow dip's crossing: a step cap of 1e-3 (the dip is ~0.1 long), up to t = 8."""
    deg = lambda t, L: _angle(L) - DEG  # noqa: E731
    deg.direction, deg.terminal = -1, True
    sol = solve_ivp(_field, (0.0, 8.0), L0, method="DOP853", rtol=1e-12, atol=1e-14,
                    events=[deg], max_step=1e-3)
    return float(sol.t_events[0][0])


def _shallow_dip_start(depth=1e-4):
    """L0 = (cos a, sin a, 0): near e1 the angle swings between a and about a/3 (the ellipse
    of the linearised precession has semi-axes in the ratio sqrt(0.9 / 0.1) = 3); a is chosen
    so that the first minimum is (1 - depth) degrees."""

    def first_min(a):
        L0 = np.array([math.cos(a), math.sin(a), 0.0])
        sol = solve_ivp(_field, (0.0, 8.0), L0, method="DOP853", rtol=1e-12, atol=1e-14,
                        dense_output=True)
        res = minimize_scalar(lambda t: _angle(sol.sol(t)), bounds=(3.0, 8.0),
                              method="bounded", options={"xatol": 1e-10})
        return res.fun

    a = brentq(lambda a: first_min(a) - (1 - depth) * DEG, math.radians(2.9),
               math.radians(3.3), xtol=1e-14)
    return np.array([math.cos(a), math.sin(a), 0.0])


def _step_end_first_crossing(L0, threshold, rtol=1e-10):
    """The earlier detector: the angle tested at the ends of the accepted steps only."""
    from metriplectic._ensemble import solve_ensemble, system_field
    from metriplectic.sweep import _angle as angle_soa
    from metriplectic.zoo.rigid_body import rigid_body

    field = system_field(rigid_body(INERTIA, GAIN))

    def monitor(m, t_old, z_old, t_new, z_new, accepted):
        first = accepted & jnp.isnan(m) & (angle_soa(z_new) < threshold)
        la, lb = jnp.log(angle_soa(z_old)), jnp.log(angle_soa(z_new))
        return jnp.where(first, t_old + (la - math.log(threshold)) / (la - lb)
                         * (t_new - t_old), m)

    res = solve_ensemble(field, jnp.asarray(L0[:, None]), jnp.asarray([[200.0]]), rtol=rtol,
                         atol=rtol / 100, stop=lambda Z: angle_soa(Z) < threshold,
                         monitor=monitor, monitor_init=lambda Z: jnp.full(1, jnp.nan))
    return float(res["monitor"][0])


@pytest.fixture(scope="module")
def starts_and_sweep():
    shallow = _shallow_dip_start()
    L0 = np.vstack([shallow, fibonacci_sphere(200)[[0, 123]]])
    return L0, sweep(INERTIA, GAIN, L0, t_max=1e4)


@pytest.mark.slow  # SciPy's capped-step references: minutes; bench_sweep_events.py prints it
def test_sweep_event_times_match_located_scipy_events(starts_and_sweep):
    L0, res = starts_and_sweep
    for k in range(1, len(L0)):
        ref = _scipy_first_crossings(L0[k])
        for key, t_ref in zip(("time_to_1deg", "time_to_angle_tol"), ref, strict=True):
            assert abs(res[key][k] / t_ref - 1) < 1e-6, (k, key, res[key][k], t_ref)


def test_shallow_dip_lies_inside_a_step_and_the_step_end_detector_misses_it(starts_and_sweep):
    L0, res = starts_and_sweep
    ref = _scipy_shallow_crossing(L0[0])
    assert 4.0 < ref < 7.0  # the first dip, a quarter precession period from the start
    assert abs(res["time_to_1deg"][0] / ref - 1) < 1e-6
    missed = _step_end_first_crossing(L0[0], DEG)
    assert missed > ref + 3.0, (missed, ref)  # a later dip: half a nutation period on
