"""The servo-motor as a control law: identities in units of eps, the ideal limit, the damper,
linear predictions (rate, time to 1 degree, hold-time limit), noise, and the command line."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS, docs_tables, dop853, loglog_slope, servo_field

from metriplectic.cli import main
from metriplectic.control import (
    closed_loop_jacobian,
    damper_torque,
    hold_spectral_radius,
    linearise,
    max_stable_hold,
    saturate,
    servo_torque,
    settling_time,
    simulate_control,
)
from metriplectic.equilibria import rigid_body_equilibria
from metriplectic.zoo.rigid_body import rigid_body

I = np.array([10.0, 5.0, 1.0])


def _start(deg, axis=0):
    """A start at ``deg`` degrees from principal axis ``axis``, |L| = 1."""
    th = math.radians(deg)
    L = np.zeros(3)
    others = [m for m in range(3) if m != axis]
    L[axis] = math.cos(th)
    L[others[0]], L[others[1]] = 0.6 * math.sin(th), 0.8 * math.sin(th)
    return L


def _rel_power(tau, v, terms):
    """|tau . v| in units of eps |terms| |v|: ``terms`` is the size of the terms that cancel
    in tau (g w^2 |L| for the servo, c |w| for the damper), which sets its rounding error."""
    return np.abs(np.sum(tau * v, -1)) / (EPS * terms * np.linalg.norm(v, axis=-1))


def _norm(x):
    return np.linalg.norm(x, axis=-1)


# ------------------------------------------------------------------- zero-power identities
def test_servo_power_is_zero_to_eps_with_and_without_saturation(rng):
    L = rng.normal(size=(2000, 3)) * rng.uniform(0.1, 10, size=(2000, 1))
    w = L / I
    g = 0.3
    tau = servo_torque(L, I, g)
    terms = g * _norm(w) ** 2 * _norm(L)
    assert _rel_power(tau, w, terms).max() < 8
    limit = 0.2 * np.median(_norm(tau))
    sat = saturate(tau, limit)
    factor = _norm(sat) / _norm(tau)
    assert np.all(_norm(sat) <= limit * (1 + 4 * EPS))
    assert np.mean(factor < 1) > 0.5  # the limit is really active
    assert _rel_power(sat, w, terms * factor).max() < 8
    # the damper: tau . L = 0 to eps, saturated or not, and tau . omega <= 0
    d = damper_torque(L, I, 0.7)
    dterms = 0.7 * _norm(w)
    assert _rel_power(d, L, dterms).max() < 8
    dsat = saturate(d, limit)
    assert _rel_power(dsat, L, dterms * _norm(dsat) / _norm(d)).max() < 8
    assert np.all(np.sum(d * w, -1) <= 8 * EPS * dterms * _norm(w))


def test_negative_controls_of_the_power_identity(rng):
    L = rng.normal(size=(500, 3))
    w = L / I
    tau = servo_torque(L, I, 0.3)
    terms = 0.3 * _norm(w) ** 2 * _norm(L)
    limit = 0.2 * np.median(_norm(tau))
    clipped = np.clip(tau, -limit, limit)  # component-wise clipping turns the vector
    factor = _norm(clipped) / _norm(tau)
    assert np.median(_rel_power(clipped, w, terms * factor)) > 1e6
    wrong = servo_torque(L, I * np.array([1.0, 1.1, 1.0]), 0.3)  # anisotropic model error
    assert np.median(_rel_power(wrong, w, terms)) > 1e6
    # a uniform scale error keeps the power zero: tau(I_hat = s I) = tau(I) / s^2
    scaled = servo_torque(L, 2.5 * I, 0.3)
    assert _rel_power(scaled, w, terms / 2.5**2).max() < 8
    np.testing.assert_allclose(scaled, tau / 2.5**2, rtol=1e-12)


def test_closed_loop_power_stays_at_round_off_in_a_run():
    for limit in (None, 2e-3):
        res = simulate_control(I, 0.1, (0.1, 1.0, 0.1), torque_limit=limit, t_end=60, n_save=600)
        s = res.summary
        assert s["max_relative_power"] < 1e-13
        assert abs(s["energy_drift_max"]) < 1e-10
        if limit is not None:
            assert s["peak_torque"] <= limit * (1 + 1e-12)


# ------------------------------------------------------------------------- the ideal limit
def test_exact_estimate_reproduces_the_ideal_servo():
    L0, g, T = np.array([0.1, 1.0, 0.1]), 0.1, 50.0
    ideal = simulate_control(I, g, L0, t_end=T, n_save=100)
    same = simulate_control(I, g, L0, inertia_estimate=I.copy(), t_end=T, n_save=100)
    assert np.array_equal(ideal.L, same.L) and np.array_equal(ideal.torque, same.torque)
    held = simulate_control(I, g, L0, hold=0.5, t_end=10, n_save=20)
    held_same = simulate_control(I, g, L0, hold=0.5, inertia_estimate=tuple(I), noise=0.0,
                                 t_end=10, n_save=20)
    assert np.array_equal(held.L, held_same.L)
    ref = dop853(servo_field(I, g), L0, ideal.t)
    assert np.max(np.abs(ideal.L - ref)) < 1e-9
    # negative control: a 1% error on one inertia is seen far above that tolerance
    off = simulate_control(I, g, L0, inertia_estimate=I * [1.0, 1.01, 1.0], t_end=T, n_save=100)
    assert np.max(np.abs(off.L - ref)) > 1e-5


def test_model_error_drifts_energy_but_keeps_L_growing():
    # L . tau = g |L x w_hat|^2 >= 0 for any estimate: |L| never falls, while E is not kept
    res = simulate_control(I, 0.3, (0.1, 1.0, 0.1), inertia_estimate=(7.0, 6.0, 1.5), t_end=60,
                           n_save=600)
    n = np.linalg.norm(res.L, axis=1)
    assert np.all(np.diff(n) >= -1e-11)
    assert abs(res.summary["energy_drift"]) > 1e-3
    assert res.summary["max_relative_power"] > 1e-3


def test_wrong_sign_servo_fails_to_align_with_the_largest_axis():
    L0 = (0.1, 0.1, 1.0)
    good = simulate_control(I, 1.0, L0, t_end=150, n_save=600)
    bad = simulate_control(I, -1.0, L0, t_end=150, n_save=600)
    assert good.summary["final_axis"] == 1 and good.summary["time_to_1deg"] is not None
    assert bad.summary["final_axis"] != 1


# ------------------------------------------------------------------------------ the damper
def test_damper_dissipates_energy_monotonically_and_keeps_L():
    L0 = np.array([0.1, 1.0, 0.1])
    res = simulate_control(I, 0.05, L0, controller="damper", t_end=300, n_save=1500)
    E = res.energy
    assert np.all(np.diff(E) <= 1e-12 * E[0])
    assert E[-1] < 0.6 * E[0]
    n = np.linalg.norm(res.L, axis=1)
    assert np.max(np.abs(n - n[0])) < 1e-10
    assert res.summary["final_axis"] == 1  # the major-axis rule
    # final state: |L| kept, so E_final = |L0|^2 / (2 I_max)
    assert abs(E[-1] - n[0] ** 2 / (2 * I[0])) < 1e-5 * E[-1]
    # negative control: the same torque with the wrong sign pumps energy in
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, L: np.cross(L, L / I) + damper_torque(L, I, -0.05), (0, 50), L0,
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, 50, 251))
    Ew = 0.5 * np.sum(sol.y.T**2 / I, axis=1)
    assert not np.all(np.diff(Ew) <= 1e-12 * Ew[0])


# --------------------------------------------------------------------------- linearisation
def test_jacobian_against_autodiff_and_finite_differences(rng):
    system = rigid_body(I, 0.4)
    jac = jax.jacfwd(system.vector_field)
    for _ in range(5):
        L = rng.normal(size=3)
        A, K = closed_loop_jacobian(I, 0.4, L)
        np.testing.assert_allclose(A + K, np.asarray(jac(jnp.asarray(L))), atol=1e-12)
    I_hat = np.array([8.0, 6.0, 1.3])
    for controller, law in (("servo", servo_torque), ("damper", damper_torque)):
        L = rng.normal(size=3)
        _, K = closed_loop_jacobian(I, 0.4, L, inertia_estimate=I_hat, controller=controller)
        h = 1e-6
        fd = np.stack([(law(L + h * e, I_hat, 0.4) - law(L - h * e, I_hat, 0.4)) / (2 * h)
                       for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(K, fd, atol=1e-8)


def test_surface_eigenvalues_match_the_equilibria_module():
    R = 1.3
    ref = rigid_body_equilibria(I, 0.1, R)[0]  # L = +R e_1
    got = linearise(I, 0.1, 0, R)
    a = sorted(tuple(v) for v in got["surface_eigenvalues"])
    b = sorted(tuple(v) for v in ref["surface_eigenvalues"])
    np.testing.assert_allclose(np.array(a), np.array(b), atol=1e-14)
    # trace formula of docs/rigid-body.md: rate = (d_2 + d_3) / 2, d_j = g R^2/I_1 (1/I_1 - 1/I_j)
    d = [0.1 * R**2 / I[0] * (1 / I[0] - 1 / I[j]) for j in (1, 2)]
    assert abs(got["rate"] - 0.5 * sum(d)) < 1e-15


def test_attracting_axis_under_model_error_and_damper_equivalence():
    # rate = g R^2/(2 J_1) (2/J_1 - 1/J_2 - 1/J_3): axis 1 attracts while 2/J_1 < 1/5 + 1
    R = 1.0
    for J1, attracting in ((1.6, False), (1.75, True), (4.0, True)):
        est = np.array([J1, 5.0, 1.0])
        rate = linearise(I, 0.1, 0, R, inertia_estimate=est)["rate"]
        formula = 0.1 * R**2 / (2 * J1) * (2 / J1 - 1 / 5.0 - 1 / 1.0)
        assert abs(rate - formula) < 1e-15 and (rate < 0) == attracting
    # near the axis the damper is the servo with c = g R^2 / I_hat_1
    est = np.array([9.0, 6.0, 1.2])
    servo = linearise(I, 0.3, 0, R, inertia_estimate=est)
    damper = linearise(I, 0.3 * R**2 / est[0], 0, R, inertia_estimate=est, controller="damper")
    np.testing.assert_allclose(damper["M"], servo["M"], rtol=1e-14, atol=1e-17)


def test_linearised_rate_and_time_to_one_degree_match_the_simulation():
    g = 1.0
    res = simulate_control(I, g, _start(1.5), t_end=60, n_save=1200)
    pred = res.summary["prediction"]
    # the free-body invariant D = 2 I_1 E - L^2 (>= 0, zero on the axis) decays like e^{2 rate t}
    D = 2 * I[0] * res.energy - np.sum(res.L**2, axis=1)
    slope = np.polyfit(res.t, np.log(D), 1)[0]
    assert abs(slope / (2 * pred["rate"]) - 1) < 0.03
    t_sim, t_lin = res.summary["time_to_1deg"], pred["time_to_1deg_linear"]
    assert t_sim is not None and abs(t_sim - t_lin) < 0.02 * t_lin
    # negative control: half the gain predicts a rate the simulation does not show
    half = linearise(I, g / 2, 0, pred["R"])["rate"]
    assert abs(slope / (2 * half) - 1) > 0.5


def test_hold_time_limit_agrees_with_the_linearised_prediction():
    g, L0 = 1.0, _start(0.5)
    E0 = 0.5 * np.sum(L0**2 / I)
    R = math.sqrt(2 * I[0] * E0)
    h_star = max_stable_hold(I, g, 0, R)
    assert hold_spectral_radius(I, g, 0, R, 0.99 * h_star) < 1 < hold_spectral_radius(
        I, g, 0, R, 1.01 * h_star)

    def Q(run):  # the free body's invariant 2 I_1 E - L^2 per L_1^2: transverse size, no nutation
        return (2 * I[0] * run.energy - np.sum(run.L**2, axis=1)) / run.L[:, 0] ** 2

    below = simulate_control(I, g, L0, hold=0.95 * h_star, t_end=40 * 0.95 * h_star, n_save=40)
    above = simulate_control(I, g, L0, hold=1.05 * h_star, t_end=40 * 1.05 * h_star, n_save=40)
    assert Q(below)[-1] < 0.1 * Q(below)[0]
    assert above.summary["diverged"] or Q(above)[-1] > 10 * Q(above)[0]
    # the per-period contraction of Q is the square of the spectral radius
    h = 0.7 * h_star
    rho = hold_spectral_radius(I, g, 0, R, h)
    run = simulate_control(I, g, L0, hold=h, t_end=30 * h, n_save=30)
    per_period = np.polyfit(np.arange(31)[5:], np.log(Q(run)[5:]), 1)[0] / 2
    assert abs(per_period / math.log(rho) - 1) < 0.05


def test_zero_order_hold_energy_drift_is_first_order_in_the_period():
    hs = np.array([0.025, 0.05, 0.1, 0.2])
    drift = [abs(simulate_control(I, 0.5, (0.1, 1.0, 0.1), hold=h, t_end=20,
                                  n_save=20).summary["energy_drift"]) for h in hs]
    assert abs(loglog_slope(hs, drift, floor=1e-9) - 1) < 0.25
    # negative control: the continuous loop has no such drift
    cont = simulate_control(I, 0.5, (0.1, 1.0, 0.1), t_end=20, n_save=20)
    assert abs(cont.summary["energy_drift"]) < 1e-10 < min(drift) * 1e-4


def test_torque_limit_slows_alignment():
    L0 = (0.1, 0.1, 1.0)
    free = simulate_control(I, 1.0, L0, t_end=200, n_save=2000).summary
    lim = simulate_control(I, 1.0, L0, torque_limit=0.1 * free["peak_torque"], t_end=200,
                           n_save=2000).summary
    assert free["time_to_1deg"] is not None and lim["time_to_1deg"] is not None
    assert lim["time_to_1deg"] > 1.5 * free["time_to_1deg"]
    assert abs(lim["energy_drift"]) < 1e-10


def test_noise_is_reproducible_and_drawn_per_period():
    kw = dict(hold=0.5, noise=0.02, t_end=20, n_save=80)
    a = simulate_control(I, 0.5, (0.1, 1.0, 0.1), seed=7, **kw)
    b = simulate_control(I, 0.5, (0.1, 1.0, 0.1), seed=7, **kw)
    c = simulate_control(I, 0.5, (0.1, 1.0, 0.1), seed=8, **kw)
    assert np.array_equal(a.L, b.L) and not np.array_equal(a.L, c.L)
    assert a.summary["stats"]["control_updates"] == 40
    # the torque is piecewise constant: one value per control period (2 saved times each)
    assert np.array_equal(a.torque[1::2], a.torque[2::2])


def test_settling_time_is_the_last_crossing():
    t = np.arange(6.0)
    a = np.radians([5, 0.5, 2, 0.5, 0.25, 0.1])
    assert settling_time(t, a) == pytest.approx(2.5, rel=1e-12)  # log-midway 2 and 0.5 deg
    assert settling_time(t, np.radians([5, 4, 3, 2, 1.5, 1.2])) is None


@pytest.mark.parametrize("bad, what", [
    (dict(inertia=(1, 0, 2)), "inertia"), (dict(L0=(0, 0, 0)), "L0"),
    (dict(noise=0.1), "noise"), (dict(controller="pid"), "controller"),
    (dict(torque_limit=-1.0), "torque_limit"), (dict(hold=0.0), "hold"),
    (dict(inertia_estimate=(1, 2)), "inertia_estimate"),
])
def test_bad_input_names_the_parameter(bad, what):
    kw = dict(inertia=I, gain=0.1, L0=(0.1, 1, 0.1)) | bad
    with pytest.raises(ValueError, match=f"^{what}:"):
        simulate_control(kw.pop("inertia"), kw.pop("gain"), kw.pop("L0"), **kw)


# --------------------------------------------------------------------------- command line
def test_cli_json_keys_and_outputs(capsys, tmp_path):
    import xarray as xr

    out, plots = tmp_path / "run.nc", tmp_path / "plots"
    code = main(["control", "rigid-body", "--inertia", "10", "5", "1", "--gain", "0.1", "--L0",
                 "0.1", "1", "0.1", "--t-end", "5", "--n-save", "10", "--json", "--out",
                 str(out), "--plot", str(plots)])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("t", "L", "torque", "power", "energy", "time_to_1deg", "final_axis",
                "energy_drift", "controller"):
        assert key in data
    assert data["time_to_1deg"] is None  # 5 time units are far too short
    assert data["controller"] == "servo" and len(data["t"]) == 11
    assert np.array(data["L"]).shape == (11, 3)
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        np.testing.assert_array_equal(ds["L"].values, np.array(data["L"]))
    assert (plots / "control.png").stat().st_size > 1000


def test_cli_resume_of_a_finished_run_reports_it_and_refuses_another(capsys, tmp_path):
    out = str(tmp_path / "run.nc")
    argv = ["control", "rigid-body", "--t-end", "5", "--n-save", "10", "--out", out]
    assert main(argv + ["--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    before = (tmp_path / "run.nc").stat().st_mtime_ns
    # the same run, finished: said, the file left as it is, the same numbers reported from it
    assert main(argv + ["--json", "--resume"]) == 0
    captured = capsys.readouterr()
    assert "already complete" in captured.err
    assert json.loads(captured.out) == first
    assert (tmp_path / "run.nc").stat().st_mtime_ns == before
    # an existing file without --resume or --force is refused; another run's options are named
    for extra, words in ((["--gain", "0.2", "--resume"], "differs in: gain"),
                         ([], "--force to overwrite")):
        try:
            code = main(argv + extra)
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and words in err, err


def test_cli_damper_is_matched_to_the_servo_peak(capsys):
    code = main(["control", "rigid-body", "--controller", "damper", "--gain", "0.5", "--t-end",
                 "20", "--n-save", "200", "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    m = data["matched_to_servo"]
    assert data["controller"] == "damper"
    assert abs(data["peak_torque"] / m["servo_peak_torque"] - 1) < 1e-3
    assert data["energy_drift"] < 0 and abs(m["servo_energy_drift"]) < 1e-10


@pytest.mark.optimized
def test_docs_control_tables_rows_are_this_computation():
    """Rows of docs/control.md's torque-limit and inertia-error tables, recomputed (the whole
    tables take a minute: ``python docs/tables.py control-torque-limit control-inertia-error``).
    """
    tables = docs_tables()
    c = tables._control()
    free = c.torque_limit_case(1.0, None)
    fresh = c.TORQUE_LIMIT_HEADER + [None] * len(c.TORQUE_FRACTIONS)
    for frac in (1.0, 0.1):
        r = free if frac == 1.0 else c.torque_limit_case(frac, free["peak_torque"])
        fresh[2 + c.TORQUE_FRACTIONS.index(frac)] = c.torque_limit_line(r)
    problems = tables.check("control-torque-limit", fresh)
    page, lines = tables.printed("control-torque-limit")
    assert f"unlimited peak torque {free['peak_torque']:.5g}" in page.read_text()
    inertia = c.INERTIA_ERROR_HEADER + [None] * len(c.INERTIA_CASES)
    for case in (("I1", 0.0), ("I1", 0.5)):
        inertia[2 + c.INERTIA_CASES.index(case)] = c.inertia_error_line(
            c.inertia_error_case(*case))
    problems += tables.check("control-inertia-error", inertia)
    assert not problems, "\n".join(problems)
    # the comparison bites: the recomputed row against a stale copy of the page's row
    row = 2 + c.TORQUE_FRACTIONS.index(0.1)
    stale = lines[:row] + [lines[row].replace("| 938.6 |", "| 900.0 |")] + lines[row + 1:]
    assert stale != lines and tables.compare(stale, fresh)


@pytest.mark.optimized
def test_docs_control_hold_noise_damper_rate_tables_rows_are_this_computation():
    """Rows of docs/control.md's hold, hold-limit, noise, damper and linear-rate tables,
    recomputed (the whole tables take about 80 s: ``python docs/tables.py control-hold
    control-hold-limit control-noise control-damper control-linear-rate``); a ``None`` row is
    not recomputed. The stale-cell control of the comparison is the test above."""
    tables = docs_tables()
    c = tables._control()

    def fresh(header, cases, picked, line):
        out = header + [None] * len(cases)
        for case, row in picked:
            out[len(header) + cases.index(case)] = line(row)
        return out

    problems = []
    # zero-order hold: the run that diverges (cheap: it stops at 10 |L0|); the sentence above
    # the table gives the linearised limit at the start's energy
    problems += tables.check("control-hold", fresh(
        c.HOLD_HEADER, list(c.HOLDS), [(5.0, c.hold_case(5.0))], c.hold_line))
    page, _ = tables.printed("control-hold")
    head = c.hold_sentence((0.0, 0.0)).split("; simulated")[0]
    assert head in page.read_text(), head
    # the near-axis hold limit at the largest gain (ten 80-period runs of the bisection)
    problems += tables.check("control-hold-limit", fresh(
        c.HOLD_LIMIT_HEADER, list(c.HOLD_LIMIT_GAINS), [(2.0, c.hold_limit_case(2.0))],
        c.hold_limit_line))
    # measurement noise, seeded: the level where it starts to delay the alignment
    problems += tables.check("control-noise", fresh(
        c.NOISE_HEADER, list(c.NOISES), [(0.01, c.noise_case(0.01))], c.noise_line))
    # servo against damper at equal peak torque: the paper's start at g = 0.5 (two rows)
    case = (0.5, c.L0)
    rows, _ = c.damper_case(*case)
    damper = c.DAMPER_HEADER + [None] * (2 * len(c.DAMPER_CASES))
    i = 2 + 2 * c.DAMPER_CASES.index(case)
    damper[i:i + 2] = [c.damper_line(r) for r in rows]
    problems += tables.check("control-damper", damper)
    # predicted against simulated time to 1 degree: near (1.5 deg) and far (60 deg), g = 1
    problems += tables.check("control-linear-rate", fresh(
        c.LINEAR_RATE_HEADER, list(c.LINEAR_RATE_CASES),
        [(case, c.linear_rate_case(*case)) for case in ((1.0, 1.5), (1.0, 60.0))],
        c.linear_rate_line))
    assert not problems, "\n".join(problems)



# ------------------------------------------------------------- event times inside the steps
def _last_down_crossing(f, L0, t_end, hold=None, torque=None, max_step=0.25):
    """The settling time from SciPy's located events (DOP853, rtol 1e-12, atol 1e-14): the
    last crossing of 1 degree downwards, after the last one upwards. With ``hold``, the torque
    ``torque(L)`` is held over each period and ``f(L, tau)`` is the plant. The step is capped
    (0.25, a ninetieth of the nutation period) so that no swing escapes SciPy's sign test."""
    from scipy.integrate import solve_ivp

    def angle(L):
        a = np.abs(L)
        i = int(np.argmax(a))
        return math.atan2(math.hypot(*np.delete(L, i)), a[i])

    down = lambda t, L: angle(L) - math.radians(1.0)  # noqa: E731
    up = lambda t, L: angle(L) - math.radians(1.0)  # noqa: E731
    down.direction, up.direction = -1, 1
    spans = [(0.0, t_end)] if hold is None else [
        (k * hold, min((k + 1) * hold, t_end)) for k in range(int(math.ceil(t_end / hold)))]
    L, downs, ups = np.asarray(L0, float), [], []
    for t0, t1 in spans:
        tau = None if hold is None else torque(L)
        rhs = f if hold is None else (lambda t, y, tau=tau: f(y, tau))
        sol = solve_ivp(rhs, (t0, t1), L, method="DOP853", rtol=1e-12, atol=1e-14,
                        events=[down, up], max_step=max_step)
        assert sol.success
        downs += list(sol.t_events[0])
        ups += list(sol.t_events[1])
        L = sol.y[:, -1]
    assert angle(L) < math.radians(1.0) and downs and (not ups or downs[-1] > ups[-1])
    return float(downs[-1])


def _servo_torque(g):
    def torque(L):
        w = L / I
        return g * ((w @ w) * L - (L @ w) * w)

    return torque


def _plant(L, tau):
    w = L / I
    return np.array([L[1] * w[2] - L[2] * w[1], L[2] * w[0] - L[0] * w[2],
                     L[0] * w[1] - L[1] * w[0]]) + tau


@pytest.mark.parametrize("hold", [None, 0.5])
def test_settling_time_is_the_located_last_crossing_for_any_n_save(hold):
    """3 degrees from the major axis at g = 1: the angle swings (nutation period about 21)
    while it decays, and crosses 1 degree five times. The reported settling time is the last
    crossing of the continuous solution to 1e-6, with 2500 saved intervals or with 25 (two
    per nutation period); reading it off the 25 samples (negative control) is off by > 1e-3."""
    g, L0, t_end = 1.0, _start(3.0), 50.0
    f = servo_field(I, g) if hold is None else _plant
    ref = _last_down_crossing(f, L0, t_end, hold=hold, torque=_servo_torque(g))
    assert 30.0 < ref < 50.0
    for n_save in (2500, 25):
        res = simulate_control(I, g, L0, t_end=t_end, n_save=n_save, hold=hold)
        assert abs(res.summary["time_to_1deg"] / ref - 1) < 1e-6, (n_save, res.summary, ref)
    assert abs(settling_time(res.t, res.angle) / ref - 1) > 1e-3


def test_settling_time_refined_on_a_dense_function_is_its_root():
    """On a(t) = theta* e^{2 - t} (1 - 0.3 sin pi(t - 2)) the last crossing of theta* is t = 2
    (below it after 2: both factors < 1 up to t = 3, then e^{2 - t} 1.3 < 0.48): the samples
    bracket it, Brent on the function finds it; the log interpolation (without it) does not."""
    thr = math.radians(1.0)

    def a(t):
        return thr * np.exp(2.0 - t) * (1.0 - 0.3 * np.sin(np.pi * (t - 2.0)))

    t = np.array([0.0, 0.7, 1.7, 2.9, 4.1, 6.0])
    assert abs(settling_time(t, a(t), dense=a) - 2.0) < 1e-12
    assert abs(settling_time(t, a(t)) - 2.0) > 1e-2


def test_linearised_time_to_one_degree_is_the_located_crossing_of_the_linear_flow():
    """The prediction's time to 1 degree is the last crossing of the linear flow x' = M x (M as
    linearised, whose entries the tests above check), to 1e-6 of SciPy's located event."""
    from scipy.integrate import solve_ivp

    g, L0 = 1.0, _start(1.5)
    pred = simulate_control(I, g, L0, t_end=1.0, n_save=2).summary["prediction"]
    M, R = linearise(I, g, 0, pred["R"])["M"], pred["R"]
    x0 = L0[1:] * (R / L0[0])
    ev = lambda t, x: math.atan(math.hypot(*x) / R) - math.radians(1.0)  # noqa: E731
    ev.direction = -1
    sol = solve_ivp(lambda t, x: M @ x, (0.0, 200.0), x0, method="DOP853", rtol=1e-12,
                    atol=1e-16, events=ev, max_step=0.25)
    assert abs(pred["time_to_1deg_linear"] / sol.t_events[0][-1] - 1) < 1e-6
