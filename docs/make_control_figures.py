"""Figures and tables of docs/control.md: ``python docs/make_control_figures.py [--only NAME]``.

Writes ``docs/figures/control-*.png`` and ``docs/figures/control-data.json``, and prints the
Markdown tables of docs/control.md. Each table's rows come from one function here
(``*_rows``, one row by ``*_case``, printed by ``*_line``), shared with docs/tables.py, which
writes the marked tables into the page, and tests/test_control.py, which recomputes a few rows.
Every number comes from :func:`metriplectic.control.simulate_control` and the linearisation in
the same module.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from metriplectic.control import (  # noqa: E402
    hold_spectral_radius,
    linearise,
    match_damper,
    max_stable_hold,
    simulate_control,
)

FIG = Path(__file__).resolve().parent / "figures"
I = np.array([10.0, 5.0, 1.0])
G = 0.1
L0 = (0.1, 1.0, 0.1)  # the paper's second start (Figures 3-4), 84 degrees from axis 1
STARTS = ((1.0, 0.1, 0.1), (0.1, 1.0, 0.1), (0.1, 0.1, 1.0))


def _f(v, spec=".1f", none="never"):
    return none if v is None else format(v, spec)


def _start(deg):
    th = math.radians(deg)
    return np.array([math.cos(th), 0.6 * math.sin(th), 0.8 * math.sin(th)])


def _save(fig, name):
    FIG.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(FIG / name, dpi=110)
    plt.close(fig)


INERTIA_CASES = ([("I1", e) for e in (-0.85, -0.6, -0.4, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5, 1.0)]
                 + [("I3", e) for e in (-0.5, 0.5, 7.0)] + [("all", 0.5)])
INERTIA_ERROR_HEADER = ["| error on | eps | estimate | linear target axis, rate | final axis | "
                        "time to 1 deg | energy drift | final spin-rate error | "
                        "max relative power |",
                        "|---|---|---|---|---|---|---|---|---|"]


def inertia_error_case(which, eps):
    """One row of the inertia-error table: the servo run with one estimate off by ``eps``."""
    est = I.copy()
    if which == "all":
        est *= 1 + eps
    else:
        est[int(which[1]) - 1] *= 1 + eps
    r = simulate_control(I, G, L0, inertia_estimate=est, t_end=2500, n_save=10000)
    s = r.summary
    return {"which": which, "eps": eps, "estimate": est.tolist(),
            "final_axis": s["final_axis"], "time_to_1deg": s["time_to_1deg"],
            "rate": s["prediction"].get("rate"),
            "target": s["prediction"].get("target_axis"),
            "energy_drift": s["energy_drift"], "spin_rate_error": s["spin_rate_error"],
            "max_relative_power": s["max_relative_power"]}


def inertia_error_line(r):
    return (f"| {r['which']} | {r['eps']:+.2f} | ({', '.join(f'{v:g}' for v in r['estimate'])})"
            f" | {_f(r['target'], 'd', 'none')}, {_f(r['rate'], '.5f', '-')} | "
            f"{r['final_axis']} | "
            f"{_f(r['time_to_1deg'])} | {r['energy_drift']:+.2e} | "
            f"{r['spin_rate_error']:+.2e} | {r['max_relative_power']:.1e} |")


def inertia_error():
    rows = inertia_error_rows()
    print("\n" + "\n".join(INERTIA_ERROR_HEADER + [inertia_error_line(r) for r in rows]))
    sel = [r for r in rows if r["which"] == "I1"]
    eps = [r["eps"] for r in sel]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    t1 = [np.nan if r["time_to_1deg"] is None else r["time_to_1deg"] for r in sel]
    on1 = [r["final_axis"] == 1 for r in sel]
    ax[0].plot([e for e, k in zip(eps, on1) if k], [t for t, k in zip(t1, on1) if k], "o-",
               label="aligns with axis 1")
    ax[0].plot([e for e, k in zip(eps, on1) if not k], [t for t, k in zip(t1, on1) if not k],
               "rx", ms=9, label="aligns with another axis")
    ax[0].legend(fontsize=8)
    ax[0].set_xlabel(r"relative error of $\hat I_1$")
    ax[0].set_ylabel("time to 1 degree")
    ax[0].set_title(f"servo g={G}, I=(10,5,1), L0={L0}")
    ax[1].plot(eps, [abs(r["energy_drift"]) for r in sel], "o-", label="|energy drift|")
    ax[1].plot(eps, [abs(r["spin_rate_error"]) for r in sel], "s--",
               label="|final spin-rate error|")
    ax[1].set_yscale("log")
    ax[1].set_xlabel(r"relative error of $\hat I_1$")
    ax[1].legend(fontsize=8)
    _save(fig, "control-inertia-error.png")
    return rows


TORQUE_FRACTIONS = (1.0, 0.5, 0.3, 0.2, 0.1, 0.05, 0.02)
TORQUE_LIMIT_HEADER = ["| TMAX / peak | TMAX | time to 1 deg | energy drift | "
                       "max relative power |",
                       "|---|---|---|---|---|"]


def torque_limit_case(frac, peak):
    """One row of the torque-limit table: the servo run with ``|tau| <= frac * peak``."""
    lim = None if frac == 1.0 else frac * peak
    s = simulate_control(I, G, L0, torque_limit=lim, t_end=3000, n_save=12000).summary
    return {"fraction": frac, "torque_limit": lim, "time_to_1deg": s["time_to_1deg"],
            "energy_drift": s["energy_drift"], "max_relative_power": s["max_relative_power"],
            "peak_torque": s["peak_torque"]}


def torque_limit_line(r):
    return (f"| {r['fraction']:g} | {_f(r['torque_limit'], '.3g', 'none')} | "
            f"{_f(r['time_to_1deg'])} "
            f"| {r['energy_drift']:+.1e} | {r['max_relative_power']:.1e} |")


def torque_limit_rows():
    """Every row of the torque-limit table; the unlimited run (the first) sets the peak."""
    free = torque_limit_case(1.0, None)
    return [free] + [torque_limit_case(frac, free["peak_torque"])
                     for frac in TORQUE_FRACTIONS[1:]]


def inertia_error_rows():
    return [inertia_error_case(which, eps) for which, eps in INERTIA_CASES]


def torque_limit():
    rows = torque_limit_rows()
    peak = rows[0]["peak_torque"]
    print(f"\nPeak torque without limit: {peak:.5g}\n")
    print("\n".join(TORQUE_LIMIT_HEADER + [torque_limit_line(r) for r in rows]))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot([r["fraction"] for r in rows],
            [np.nan if r["time_to_1deg"] is None else r["time_to_1deg"] for r in rows], "o-")
    ax.set_xscale("log")
    ax.set_xlabel(r"$\tau_\max$ / unlimited peak torque")
    ax.set_ylabel("time to 1 degree")
    ax.set_title(f"servo g={G}, L0={L0}")
    _save(fig, "control-torque-limit.png")
    return {"peak": peak, "rows": rows}


def _aligns(g, h, deg=0.5, periods=80):
    L = _start(deg)
    r = simulate_control(I, g, L, hold=h, t_end=periods * h, n_save=periods)
    # D = 2 I_1 E - L^2 = sum_j (I_1/I_j - 1) L_j^2 is the free body's invariant; divided by
    # L_1^2 it no longer sees the energy the hold pumps in: a transverse size, nutation-free
    Q = (2 * I[0] * r.energy - np.sum(r.L**2, axis=1)) / r.L[:, 0] ** 2
    return (not r.summary["diverged"]) and Q[-1] < Q[0]


def _R(L):
    """|L*| on axis 1 at the energy of the start ``L``: ``sqrt(2 I_1 E0)`` (the servo keeps E)."""
    return math.sqrt(2 * I[0] * 0.5 * np.sum(np.asarray(L, float) ** 2 / I))


HOLDS = (None, 0.1, 0.5, 1.0, 2.0, 3.0, 4.0, 4.5, 5.0, 6.0)
HOLD_HEADER = ["| hold DT | time to 1 deg | energy drift | spectral radius at E0 | "
               "linearised largest DT at E_final |",
               "|---|---|---|---|---|"]


def hold_case(h):
    """One row of the hold table: the servo run from ``L0`` with the torque held for ``h`` (None:
    continuous), the spectral radius of the linearised one-period map at the start's energy, and
    the linearised largest stable hold at the run's final energy (none once it diverged)."""
    R0 = _R(L0)
    s = simulate_control(I, G, L0, hold=h, t_end=3000, n_save=6000).summary
    return {"hold": h, "time_to_1deg": s["time_to_1deg"],
            "energy_drift": s["energy_drift"], "diverged": s["diverged"],
            "final_axis": s["final_axis"],
            "rho": None if h is None else hold_spectral_radius(I, G, 0, R0, h),
            "h_star_final": None if s["diverged"] else max_stable_hold(
                I, G, 0, math.sqrt(2 * I[0] * s["energy_final"]))}


def hold_line(r):
    tag = "diverged" if r["diverged"] else _f(r["time_to_1deg"])
    return (f"| {'continuous' if r['hold'] is None else r['hold']} | {tag} | "
            f"{r['energy_drift']:+.2e} | {_f(r['rho'], '.5f', '-')} | "
            f"{_f(r['h_star_final'], '.4f', '-')} |")


def hold_rows():
    """Every row of the hold table, in the order of :data:`HOLDS`."""
    return [hold_case(h) for h in HOLDS]


def hold_far_limit(lo=4.5, hi=5.0, steps=4):
    """The far start's own hold limit: bisection on "aligned within 3000 time units" from
    ``L0``; returns the bracket ``(lo, hi)``."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok = simulate_control(I, G, L0, hold=mid, t_end=3000, n_save=600).summary["aligned"]
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo, hi


HOLD_LIMIT_GAINS = (0.25, 0.5, 1.0, 2.0)
HOLD_LIMIT_HEADER = ["| gain | predicted largest DT | simulated (bisection, 80 periods from "
                     "0.5 deg) | pi / nutation frequency |",
                     "|---|---|---|---|"]


def hold_limit_case(g, steps=8):
    """One row of the hold-limit table, near the axis (0.5 degree from axis 1, ``|L| = 1``): the
    linearised largest stable hold at gain ``g``, the simulated limit bracketed by ``steps``
    bisections of ``[0.8, 1.2]`` times it (:func:`_aligns`: the transverse size smaller after 80
    periods), and the small-gain limit ``pi / nu``."""
    R = _R(_start(0.5))
    pred = max_stable_hold(I, g, 0, R)
    lo, hi = 0.8 * pred, 1.2 * pred
    assert _aligns(g, lo) and not _aligns(g, hi)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _aligns(g, mid) else (lo, mid)
    return {"gain": g, "predicted": pred, "simulated_lo": lo, "simulated_hi": hi,
            "nutation_half_period": math.pi / abs(
                linearise(I, 0.0, 0, R)["surface_eigenvalues"][0][1])}


def hold_limit_line(r):
    return (f"| {r['gain']} | {r['predicted']:.4f} | {r['simulated_lo']:.4f} - "
            f"{r['simulated_hi']:.4f} | {r['nutation_half_period']:.4f} |")


def hold_limit_rows():
    """Every row of the hold-limit table, in the order of :data:`HOLD_LIMIT_GAINS`."""
    return [hold_limit_case(g) for g in HOLD_LIMIT_GAINS]


def hold_sentence(far):
    """The line above the hold table: the linearised limit at the start's energy and the far
    start's simulated bracket ``far`` (:func:`hold_far_limit`)."""
    R0 = _R(L0)
    return (f"Linearised largest stable hold at |L*| = {R0:.6g} (the start's energy): "
            f"{max_stable_hold(I, G, 0, R0):.4f}; simulated from L0 = {L0}: between "
            f"{far[0]:.4f} and {far[1]:.4f}")


def hold():
    R0 = _R(L0)
    h_star = max_stable_hold(I, G, 0, R0)
    rows = hold_rows()
    far = hold_far_limit()
    print("\n" + hold_sentence(far) + "\n")
    print("\n".join(HOLD_HEADER + [hold_line(r) for r in rows]))
    # the limit itself, near the axis (0.5 degree), by bisection against the prediction
    limits = hold_limit_rows()
    print("\n" + "\n".join(HOLD_LIMIT_HEADER + [hold_limit_line(r) for r in limits]))
    hs = np.linspace(0.05, 25, 300)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for g in (0.1, 0.5, 1.0):
        ax[0].plot(hs, [hold_spectral_radius(I, g, 0, R0, h) for h in hs], label=f"g={g}")
    ax[0].axhline(1, color="k", lw=0.8)
    ax[0].set_xlabel("hold DT")
    ax[0].set_ylabel("spectral radius of the one-period map")
    ax[0].set_ylim(0.6, 1.4)
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"linearised at axis 1, |L*| = {R0:.3f}")
    ok = [r for r in rows if r["hold"] is not None and r["time_to_1deg"] is not None]
    ax[1].plot([r["hold"] for r in ok], [r["time_to_1deg"] for r in ok], "o-",
               label="time to 1 degree")
    ax[1].axhline(rows[0]["time_to_1deg"], color="C0", ls=":", label="continuous")
    ax[1].axvline(h_star, color="k", ls="--", lw=0.8, label="linearised limit at E0")
    ax[1].axvspan(far[0], far[1], color="r", alpha=0.3, label="simulated limit from L0")
    ax[1].set_xlabel("hold DT")
    ax[1].set_ylabel("time to 1 degree")
    ax[1].legend(fontsize=8)
    ax[1].set_title(f"servo g={G}, L0={L0}")
    _save(fig, "control-hold.png")
    return {"h_star": h_star, "far_start_limit": far, "rows": rows, "limits": limits}


DAMPER_CASES = tuple((g, L) for g in (0.1, 0.5) for L in STARTS)
DAMPER_HEADER = ["| servo g (damper c) | L(0) | controller | peak torque | time to 1 deg | "
                 "final axis | final spin rate | E_final/E0 | abs(L)_final/abs(L)_0 |",
                 "|---|---|---|---|---|---|---|---|---|"]


def damper_case(g, L):
    """The two rows (servo, then damper) of the servo-against-damper table for gain ``g`` and
    start ``L``: the servo run, then the damper whose ``c`` matches its peak torque
    (:func:`~metriplectic.control.match_damper`). Returns ``(rows, (servo_run, damper_run))``."""
    c, s, d = match_damper(I, g, L, t_end=3000, n_save=12000)
    rows = []
    for name, r in (("servo", s), ("damper", d)):
        m = r.summary
        rows.append({"gain": g, "damping": c, "L0": L, "controller": name,
                     "peak": m["peak_torque"], "time_to_1deg": m["time_to_1deg"],
                     "final_axis": m["final_axis"],
                     "final_spin_rate": m["final_spin_rate"],
                     "E_ratio": m["energy_final"] / m["energy_initial"],
                     "L_ratio": m["L_norm_final"] / m["L_norm_initial"]})
    return rows, (s, d)


def damper_line(r):
    return (f"| {r['gain']} ({r['damping']:.4f}) | {r['L0']} | {r['controller']} | "
            f"{r['peak']:.4g} | {_f(r['time_to_1deg'])} | {r['final_axis']} | "
            f"{r['final_spin_rate']:.5f} | {r['E_ratio']:.4f} | {r['L_ratio']:.4f} |")


def damper_rows():
    """Every row of the servo-against-damper table (two per case of :data:`DAMPER_CASES`), and
    the runs by case: ``(rows, {(g, L): (servo_run, damper_run)})``."""
    rows, runs = [], {}
    for g, L in DAMPER_CASES:
        pair, runs[(g, L)] = damper_case(g, L)
        rows += pair
    return rows, runs


def damper():
    rows, runs = damper_rows()
    print("\n" + "\n".join(DAMPER_HEADER + [damper_line(r) for r in rows]))
    s, d = runs[(G, L0)]
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.5))
    for r, name in ((s, "servo"), (d, "damper")):
        ax[0].semilogy(r.t, np.degrees(r.angle), label=name)
        ax[1].plot(r.t, r.energy / r.energy[0], label=name)
        ax[2].plot(r.t, np.linalg.norm(r.L, axis=1) / np.linalg.norm(r.L[0]), label=name)
    ax[0].axhline(1, color="k", lw=0.6)
    ax[0].set_ylabel("angle to nearest axis (deg)")
    ax[1].set_ylabel("E / E0")
    ax[2].set_ylabel("|L| / |L0|")
    for a in ax:
        a.set_xlabel("t")
        a.legend(fontsize=8)
        a.set_xlim(0, 1200)
    ax[1].set_title(f"equal peak torque {s.summary['peak_torque']:.4g}, L0={L0}")
    _save(fig, "control-damper.png")
    return rows


LINEAR_RATE_CASES = tuple((g, deg) for g in (0.05, 0.1, 0.2, 0.5, 1.0)
                          for deg in (1.5, 5.0, 20.0, 60.0))
LINEAR_RATE_HEADER = ["| gain | start (deg from axis 1) | rate | time to 1 deg, simulated | "
                      "linearised | ratio |",
                      "|---|---|---|---|---|---|"]


def linear_rate_case(g, deg):
    """One row of the predicted-against-simulated table: the servo run at gain ``g`` from
    ``deg`` degrees from axis 1, its settling time to one degree, and the linearised rate at
    ``R = sqrt(2 I_1 E0)`` and settling time of the linear flow from the same start (the run
    lasts 1.3 times the linear time to a tenth of a degree, plus 50)."""
    L = _start(deg)
    rate = linearise(I, g, 0, _R(L))["rate"]
    T = 1.3 * math.log(math.radians(deg) / math.radians(1.0) * 10) / -rate + 50
    s = simulate_control(I, g, L, t_end=T, n_save=8000).summary
    return {"gain": g, "start_deg": deg, "rate": rate, "simulated": s["time_to_1deg"],
            "linear": s["prediction"]["time_to_1deg_linear"]}


def linear_rate_line(r):
    ratio = (r["simulated"] / r["linear"]) if r["simulated"] and r["linear"] else None
    return (f"| {r['gain']} | {r['start_deg']:g} | {r['rate']:.5f} | {_f(r['simulated'])} | "
            f"{_f(r['linear'])} | {_f(ratio, '.3f')} |")


def linear_rate_rows():
    """Every row of the predicted-against-simulated table, in the order of
    :data:`LINEAR_RATE_CASES`."""
    return [linear_rate_case(g, deg) for g, deg in LINEAR_RATE_CASES]


def prediction():
    rows = linear_rate_rows()
    print("\n" + "\n".join(LINEAR_RATE_HEADER + [linear_rate_line(r) for r in rows]))
    fig, ax = plt.subplots(figsize=(5, 4))
    for deg, m in zip((1.5, 5.0, 20.0, 60.0), "os^v"):
        sel = [r for r in rows if r["start_deg"] == deg]
        ax.loglog([r["linear"] for r in sel], [r["simulated"] for r in sel], m,
                  label=f"start {deg:g} deg")
    lim = [min(r["linear"] for r in rows) / 1.5, max(r["simulated"] for r in rows) * 1.5]
    ax.plot(lim, lim, "k--", lw=0.8)
    ax.set_xlabel("linearised time to 1 degree")
    ax.set_ylabel("simulated time to 1 degree")
    ax.legend(fontsize=8)
    ax.set_title("servo, gains 0.05 - 1, I=(10,5,1)")
    _save(fig, "control-prediction.png")
    return rows


NOISES = (0.0, 0.001, 0.003, 0.01, 0.03, 0.1)
NOISE_HEADER = ["| noise sigma | time to 1 deg | RMS angle over the last 120 (deg) | "
                "linearised RMS (deg) | energy drift |",
                "|---|---|---|---|---|"]


def noise_case(sigma, seed=1):
    """One row of the noise table: the held servo (``g = 0.5``, ``DT = 0.5``, ``t_end = 600``)
    from ``L0`` measuring ``L + sigma xi`` with the draws of ``default_rng(seed)`` (seeded:
    reproducible), the RMS angle over the saved samples of the last 120 time units, and the
    linearised stationary RMS angle at the final energy."""
    s = simulate_control(I, 0.5, L0, hold=0.5, noise=sigma, seed=seed, t_end=600,
                         n_save=1200)
    a = np.degrees(s.angle[-240:])
    return {"noise": sigma, "time_to_1deg": s.summary["time_to_1deg"],
            "final_angle_rms_deg": float(np.sqrt(np.mean(a**2))),
            "predicted_rms_deg": s.summary["prediction"].get("noise_rms_angle_deg"),
            "energy_drift": s.summary["energy_drift"]}


def noise_line(r):
    return (f"| {r['noise']:g} | {_f(r['time_to_1deg'])} | {r['final_angle_rms_deg']:.3g} | "
            f"{'-' if r['noise'] == 0 else _f(r['predicted_rms_deg'], '.3g')} | "
            f"{r['energy_drift']:+.2e} |")


def noise_rows():
    """Every row of the noise table, in the order of :data:`NOISES`."""
    return [noise_case(sigma) for sigma in NOISES]


def noise():
    rows = noise_rows()
    print("\n" + "\n".join(NOISE_HEADER + [noise_line(r) for r in rows]))
    return rows


PARTS = {"inertia": inertia_error, "limit": torque_limit, "hold": hold, "damper": damper,
         "prediction": prediction, "noise": noise}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--only", choices=sorted(PARTS), action="append")
    args = ap.parse_args()
    data_path = FIG / "control-data.json"
    data = json.loads(data_path.read_text()) if data_path.exists() else {}
    for name in args.only or PARTS:
        t0 = time.time()
        print(f"\n## {name}")
        data[name] = PARTS[name]()
        print(f"\n({name}: {time.time() - t0:.0f} s)", file=sys.stderr)
    FIG.mkdir(parents=True, exist_ok=True)
    data_path.write_text(json.dumps(data, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
