"""Plain SciPy + matplotlib script doing what ``metriplectic reproduce --out DIR`` does.

    python benchmarks/baseline_reproduce.py OUTDIR

The paper's six servo-motor runs (inertia 10, 5, 1; gain +-0.1; three starts), each integrated
with DOP853 at rtol = atol = 1e-13 until L is within 1e-6 rad of a principal axis (an event),
then again to that time with 20001 saved samples; twelve figures (components of L(t) and the
phase portrait with the energy ellipsoid) saved as PNG and SVG, and a JSON summary.
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

I = np.array([10.0, 5.0, 1.0])
STARTS = [(1.0, 0.1, 0.1), (0.1, 1.0, 0.1), (0.1, 0.1, 1.0)]
RUNS = [(g, L0) for g in (0.1, -0.1) for L0 in STARTS]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "baseline-output")
out.mkdir(parents=True, exist_ok=True)


def angle(L):
    a = np.abs(L)
    par = a.max(axis=0)
    return np.arctan2(np.sqrt(np.maximum((L * L).sum(axis=0) - par**2, 0)), par)


summary = []
for k, (g, L0) in enumerate(RUNS):
    def f(t, L, g=g):
        w = L / I
        return np.cross(L, w) + g * ((w @ w) * L - (L @ w) * w)

    def near(t, L):
        return angle(L) - 1e-6

    near.terminal = True
    L0 = np.asarray(L0)
    first = solve_ivp(f, (0, 1e6), L0, method="DOP853", rtol=1e-13, atol=1e-13, events=near)
    t_end = float(first.t[-1])
    ts = np.linspace(0, t_end, 20001)
    sol = solve_ivp(f, (0, t_end), L0, method="DOP853", rtol=1e-13, atol=1e-13, t_eval=ts)
    L = sol.y
    H = 0.5 * np.sum(L * L / I[:, None], axis=0)
    summary.append({"gain": g, "L0": L0.tolist(), "t_end": t_end, "L_final": L[:, -1].tolist(),
                    "axis": int(np.argmax(np.abs(L[:, -1]))) + 1,
                    "energy_rel_error_max": float(np.max(np.abs(H / H[0] - 1)))})

    fig, ax = plt.subplots(figsize=(7.0, 4.2), constrained_layout=True)
    for i in range(3):
        ax.plot(ts, L[i], lw=0.8, label=f"$L_{i + 1}$")
    ax.set_xlabel("time $t$")
    ax.set_ylabel("$L_i(t)$")
    ax.set_title(f"Figure {2 * k + 1}: $2kC' = {g:g}$, $L(0) = {tuple(L0)}$")
    ax.legend()
    for suffix in ("png", "svg"):
        fig.savefig(out / f"figure{2 * k + 1:02d}.{suffix}", dpi=150)
    plt.close(fig)

    fig = plt.figure(figsize=(6.0, 5.6), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 41), np.linspace(0, np.pi, 21))
    a = np.sqrt(2 * I * H[0])
    ax.plot_wireframe(a[0] * np.cos(u) * np.sin(v), a[1] * np.sin(u) * np.sin(v),
                      a[2] * np.cos(v), color="0.75", lw=0.3)
    ax.plot(L[0], L[1], L[2], lw=0.6)
    ax.scatter(*L[:, 0], color="tab:green")
    ax.scatter(*L[:, -1], color="black", marker="X")
    ax.set_box_aspect(a)
    ax.set_title(f"Figure {2 * k + 2}: phase portrait, $2kC' = {g:g}$")
    for suffix in ("png", "svg"):
        fig.savefig(out / f"figure{2 * k + 2:02d}.{suffix}", dpi=150)
    plt.close(fig)

(out / "summary.json").write_text(json.dumps({"runs": summary}, indent=2))
print(json.dumps([(r["axis"], round(r["t_end"], 1)) for r in summary]))
