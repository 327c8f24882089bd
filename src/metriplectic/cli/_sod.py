r"""``metriplectic fluid sod-box``: Sod's shock tube between walls, in Lagrangian coordinates
(:mod:`metriplectic.fluids.lagrangian1d`), against the exact Riemann solution
(:mod:`metriplectic.fluids.riemann`).

The report adds ``profile`` (cell positions ``x`` in :math:`[0, 1]`, ``rho``, ``u`` at the
cell centres, the mean of the two face velocities, ``p``, ``T`` at ``t_end``), ``riemann``
(shock, contact and material-interface positions, plateau :math:`p^*`, :math:`u^*`, measured
by :func:`metriplectic.fluids.riemann.compare`, with their errors; ``valid`` false once a wave
has reached a wall) and ``equilibrium`` (the maximum entropy at the run's mass, volume and
energy and the deficit :math:`\mathcal S_\infty - \mathcal S(t_\mathrm{end})`), and the series
``volume``. The defaults (800 cells, :math:`\mu = \kappa = 10^{-3}`,
:math:`\Delta t = 2.5\cdot10^{-4}`, :math:`t_\mathrm{end} = 0.2`) resolve the viscous shock
over about ten cells.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["SOD_TOL", "setup_sod", "summary_lines"]

#: The step's tolerance on the energy and entropy projections of the residual (2 eps).
SOD_TOL = 2.0 * 2.220446049250313e-16


def setup_sod(args: argparse.Namespace) -> Any:
    """The :class:`~metriplectic.cli._continuum.Setup` of a ``sod-box`` run."""
    import jax
    import numpy as np

    from ..fluids import lagrangian1d as lg
    from ..fluids import riemann
    from ..integrators.solvers import Picard
    from ._continuum import STATE_TOL, Setup

    n, gamma = args.cells, args.gamma
    m, z0 = lg.sod_box(n, gamma=gamma)
    system = lg.lagrangian1d_system(m, gamma=gamma, mu=args.viscosity, kappa=args.conductivity)
    params = system.params
    series = {"kinetic_energy": lambda z: lg.kinetic_energy(z, params),
              "internal_energy": lambda z: lg.internal_energy(z, params),
              "mass": lambda z: lg.mass(z, params), "momentum": lambda z: lg.momentum(z, params),
              "volume": lambda z: lg.volume(z, params)}
    profile = jax.vmap(lambda z: _profile_jax(z, params))

    def fields(st: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {k: np.asarray(v) for k, v in profile(st).items()}
        return {"rho": out["rho"], "u": out["u"], "T": out["T"], "p": out["p"],
                "x_cell": out["x"]}

    def extra(t: np.ndarray, series: Any, st: dict[str, np.ndarray]) -> dict[str, Any]:
        z_last = {k: jax.numpy.asarray(v[-1]) for k, v in st.items()}
        last = {k: np.asarray(v) for k, v in _profile_jax(z_last, params).items()}
        xf = np.asarray(lg.face_positions(z_last, params))
        cmp = riemann.compare(last["x"], last["rho"], last["u"], last["p"], float(t[-1]),
                              gamma=gamma, interface=float(xf[n // 2])) \
            if t[-1] > 0 else {"valid": False}
        H0 = float(series["energy"][0])
        V0 = float(series["volume"][0])
        _, _, S_max = lg.max_entropy(float(np.sum(m)), V0, H0, gamma)
        S = float(series["entropy"][-1])
        return {"profile": {k: last[k] for k in ("x", "rho", "u", "p", "T")},
                "riemann": cmp,
                "equilibrium": {"entropy_max": S_max, "entropy": S,
                                "deficit": S_max - S,
                                "relative_deficit": (S_max - S) / abs(S_max)}}

    # Picard with the two diffusions solved exactly (tridiagonal), Anderson memory 3; energy and
    # entropy held to 2 eps per step (|h.R|, |s.R|): at the engine's 8 eps the energy error grew
    # by ~3 eps per step at 800 cells (1.2e-12 after 1600 steps), at 2 eps 3e-15 after 1600
    solver = Picard(tol=SOD_TOL, preconditioner=lg.diffusion_preconditioner, anderson=3,
                    state_tol=STATE_TOL, extrapolate=True) if args.method == "dg" else None
    return Setup(system=system, z0=z0, dt=args.dt, t_end=args.t_end, solver=solver,
                 save_every=args.save_every, series=series, fields=fields, dims=("x",),
                 state_fields=("tau", "u_face", "s"), extra=extra,
                 field_dims={"u_face": ("face",)},
                 plot=lambda report, states, folder: _plot(report, folder, gamma),
                 options={"cells": n})


def _profile_jax(z: Any, params: Any) -> dict[str, Any]:
    import jax.numpy as jnp

    from ..fluids import lagrangian1d as lg

    uf = z["u_face"]
    zero = jnp.zeros(1)
    return {"x": lg.cell_positions(z, params), "rho": 1.0 / z["tau"],
            "u": 0.5 * (jnp.concatenate([zero, uf]) + jnp.concatenate([uf, zero])),
            "p": lg.pressure(z, params), "T": lg.temperature(z, params)}


def _plot(report: dict[str, Any], folder: Path, gamma: float) -> None:
    """``field.png``: density, velocity, pressure and temperature at ``t_end`` (dots, one per
    cell) over the exact Riemann solution (lines) while it applies."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._plotting import plain_ticks
    from ..fluids import riemann
    from ..io import atomic_path

    prof = report["profile"]
    t = float(report["t"][-1])
    x = np.asarray(prof["x"])
    exact = None
    if report["riemann"].get("valid"):
        xs = np.linspace(0.0, 1.0, 2001)
        r, u, p = riemann.sod_exact(xs, t, gamma=gamma)
        exact = {"rho": r, "u": u, "p": p, "T": p / r}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax, name in zip(axes.ravel(), ("rho", "u", "p", "T"), strict=True):
        if exact is not None:
            ax.plot(xs, exact[name], "k-", lw=1, label="exact (inviscid Riemann)")
        ax.plot(x, prof[name], ".", ms=2, label=f"computed ({x.size} cells)")
        ax.set_ylabel(f"{name} [dimensionless]")
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("x [dimensionless]")
    par = report.get("params", {})
    fig.suptitle(f"sod-box at t = {t:g}: {x.size} cells, dt = {report['dt']:g}, "
                 f"{report['method']}, mu = {par.get('mu', 0):g}, kappa = "
                 f"{par.get('kappa', 0):g}", fontsize=10)
    plain_ticks(fig)
    fig.tight_layout()
    with atomic_path(Path(folder) / "field.png") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def summary_lines(report: dict[str, Any]) -> str:
    """The comparison with the exact solution and the entropy deficit, as text."""
    lines = []
    cmp = report["riemann"]
    if cmp.get("valid"):
        ex, me, er = cmp["exact"], cmp["measured"], cmp["errors"]
        for key in ("shock", "contact", "interface"):
            if me.get(key) is not None:
                ref = ex["contact"] if key == "interface" else ex[key]
                lines.append(f"  {key + ' position':26s} {me[key]:.5f} (exact {ref:.5f}, "
                             f"error {er[key + '_position']:.2e})")
        for key in ("p_star", "u_star"):
            if me.get(key) is not None:
                lines.append(f"  {key:26s} {me[key]:.5f} (exact {ex[key]:.5f}, relative "
                             f"error {er[key + '_relative']:.2e})")
    else:
        lines.append("  riemann: not compared (a wave has reached a wall)")
    eq = report["equilibrium"]
    lines.append(f"  S_max - S(t_end)           {eq['deficit']:.3e} (relative "
                 f"{eq['relative_deficit']:.2e}, S_max {eq['entropy_max']:.10g})")
    return "\n".join(lines) + "\n"
