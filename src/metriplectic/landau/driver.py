r"""A Landau run: the case's system integrated by the engine, and the diagnostics of its states.

The path of a run is

.. math::

    \text{case} \xrightarrow{\ \texttt{landau\_system}\ } (J = 0,\ \mathsf G,\ H,\ S,\ W),
    \ v_0
    \xrightarrow{\ \texttt{integrate}\ } \texttt{Trajectory}
    \to \text{observables} \to \text{NetCDF}.

:func:`simulate` calls :func:`metriplectic.integrate` (or, with a checkpoint,
:func:`metriplectic.checkpoint.integrate_checkpointed`) on the system of
:func:`metriplectic.landau.system.landau_system`: ``method="discrete-gradient"`` with the
engine's matrix-free :class:`~metriplectic.integrators.solvers.NewtonKrylov` (GMRES on
Jacobian-vector products, memory :math:`O(N)`), or an explicit diffrax method at the fixed step.
No time loop, solver or checkpoint lives here. :class:`LandauResult` is a view of the returned
:class:`~metriplectic.Trajectory` in velocities, with the invariants, both entropies, moments
and, where the case has one, the errors against the exact density (:func:`observables`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import reduce
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..kinetic_defaults import LANDAU
from .cases import Case
from .system import LandauProblem, landau_system, setup

enable_x64()

__all__ = ["EXPLICIT", "METHODS", "LandauProblem", "LandauResult", "observables", "setup",
           "simulate", "solver"]

#: explicit diffrax solvers offered by name (fixed step ``dt``)
EXPLICIT = {"euler": "Euler", "heun": "Heun", "midpoint": "Midpoint", "tsit5": "Tsit5",
            "dopri5": "Dopri5", "dopri8": "Dopri8"}
METHODS = ("discrete-gradient", *EXPLICIT)


def solver() -> Any:
    r"""The discrete-gradient scheme's nonlinear solver for Landau runs: the engine's
    Jacobian-free :class:`~metriplectic.integrators.solvers.NewtonKrylov` (restarted GMRES on
    :func:`jax.jvp` products of the step residual, memory :math:`O(N)`), with its defaults.

    Each Newton correction solves :math:`R'(z^1)\delta = -R(z^1)` to the Eisenstat-Walker
    forcing term; Newton stops when :math:`\max_i|\delta_i| \le 8\epsilon\max|v|` (or the
    corrections stagnate at that rounding level), two to three corrections per step at
    :math:`\Delta t = 0.01`.

    The products come from one :func:`jax.linearize` of the residual per correction
    (``linearize=True``): a few hundred particles make a small state with an expensive
    residual (the entropy on the grid and its derivatives at three points, the metric's pair
    sum), which the compiled program then holds once instead of once more inside the product;
    the states agree with fresh :func:`jax.jvp` products to round-off.
    """
    from ..integrators.solvers import NewtonKrylov

    return NewtonKrylov(linearize=True)


@dataclass
class LandauResult:
    """Saved times, velocities (T, N, d) and observables of one run."""

    problem: LandauProblem
    method: str
    dt: float
    t: np.ndarray
    v: np.ndarray
    obs: dict[str, np.ndarray]
    stats: dict[str, Any] = field(default_factory=dict)
    record: dict[str, Any] | None = None  # what identifies the run (see run_record)
    trajectory: Any = None  # the engine's Trajectory (its states are the velocities), when run here

    @classmethod
    def from_trajectory(cls, problem: LandauProblem, traj: Any, method: str, dt: float,
                        rows: np.ndarray, record: dict[str, Any] | None = None
                        ) -> LandauResult:
        """The view of ``traj`` (its states are the velocities) at its saved ``rows``, with
        :func:`observables` and the run's statistics."""
        N, d = problem.v0.shape
        z = np.asarray(traj.z)[rows].reshape(len(rows), N, d)
        v = z
        t = np.asarray(traj.t)[rows]
        obs = observables(problem, t, v)
        return cls(problem, method, float(dt), t, v, obs, _stats(traj.stats, obs), record,
                   traj)

    def _repr_html_(self) -> str:
        r"""A notebook summary: case, particles, method, times, the invariants' drifts and the
        entropy.

        Energy: :math:`\max_t |E(t) - E(0)|/|E(0)|` with :math:`E = \tfrac12\sum_i w_i|v_i|^2`;
        momentum (about zero): :math:`\max_t |P(t) - P(0)|_\infty / \sum_i w_i |v_i(0)|`, the
        scale without cancellation; entropy: :math:`S(t_\mathrm{end}) - S(0)` and the smallest
        change between saved times (negative only if S fell).
        """
        from .._html import summary_table

        p, v, w = self.problem, np.asarray(self.v, dtype=float), np.asarray(self.problem.w)
        E = 0.5 * np.einsum("p,tpd->t", w, v * v)
        P = np.einsum("p,tpd->td", w, v)
        pscale = float(w @ np.linalg.norm(v[0], axis=1))
        rows: list[tuple[str, Any]] = [
            ("case", p.case.name), ("d", p.case.d), ("cells per direction", p.n),
            ("particles", int(w.size)), ("method", self.method), ("dt", f"{self.dt:g}"),
            ("saved times", self.t.size),
            ("t", f"{float(self.t[0]):g} to {float(self.t[-1]):g}" if self.t.size else ""),
            ("max |E - E(0)| / |E(0)|", f"{np.max(np.abs(E - E[0])) / abs(E[0]):.3e}"),
            ("max |P - P(0)| / sum w |v|", f"{np.max(np.abs(P - P[0])) / pscale:.3e}")]
        S = np.asarray(self.obs.get("entropy", []), dtype=float)
        if S.size > 1:
            rows += [("S(end) - S(0)", f"{S[-1] - S[0]:.6g}"),
                     ("smallest S step", f"{np.min(np.diff(S)):.3e}")]
        if np.size(self.obs.get("l2_error", [])):
            rows.append(("L2 error at t(end)", f"{float(self.obs['l2_error'][-1]):.3e}"))
        return summary_table(rows, "metriplectic-landau")

    def to_json(self) -> dict[str, Any]:
        p = self.problem
        out: dict[str, Any] = {
            "case": p.case.name, "d": p.case.d, "n": p.n, "particles": int(p.w.size),
            "method": self.method, "dt": self.dt, "entropy_kind": p.entropy,
            "C": p.case.C, "gamma": p.case.gamma, "eps": p.eps, "h": p.grid.h,
            "t": self.t,
        }
        out.update(self.obs)
        out["stats"] = self.stats
        return out

    def to_dataset(self) -> Any:
        import xarray as xr

        p = self.problem
        dims_t = ("time",)
        data = {"velocity": (("time", "particle", "component"), self.v),
                "weight": (("particle",), p.w)}
        for k, val in self.obs.items():
            val = np.asarray(val)
            if k.endswith("_max") or val.ndim == 0:
                continue
            extra = tuple(f"{k}_{i}" for i in range(val.ndim - 1))
            data[k] = (dims_t + extra, val)
        attrs = {"command": "landau", "case": p.case.name, "method": self.method, "dt": self.dt,
                 "n": p.n, "C": p.case.C, "gamma": p.case.gamma, "eps": p.eps,
                 "entropy_kind": p.entropy, "lo": p.case.lo, "hi": p.case.hi}
        attrs.update({k: float(v) for k, v in self.obs.items() if k.endswith("_max")})
        return xr.Dataset(data, coords={"time": self.t}, attrs=attrs)


def _stats(engine: dict[str, Any], obs: dict[str, np.ndarray]) -> dict[str, Any]:
    """The engine's statistics, with the Landau names of before: ``newton`` (corrections),
    ``newton_max`` (on one step), ``gmres`` (Krylov products, counted per restart cycle),
    their means per step, and, between saved times, ``dS_min`` (smallest entropy increment),
    ``dH_max``, ``dP_max`` (largest change of the energy and of a momentum component)."""
    # numbers only (the CLI writes them as floats); the solver's name is the method's
    st = {k: v for k, v in engine.items()
          if isinstance(v, (int, float, np.integer, np.floating)) and np.ndim(v) == 0}
    steps = max(int(st.get("steps", 1)), 1)
    if "newton_iterations" in st:
        st["newton"] = int(st["newton_iterations"])
        st["newton_max"] = int(st["newton_iterations_max"])
        st["gmres"] = int(st.get("krylov_iterations", 0))
        st["newton_mean"] = st["newton"] / steps
        st["gmres_mean"] = st["gmres"] / steps
    if len(obs["entropy"]) > 1:
        st["dS_min"] = float(np.min(np.diff(obs["entropy"])))
        st["dH_max"] = float(np.max(np.abs(np.diff(obs["energy"]))))
        st["dP_max"] = float(np.max(np.abs(np.diff(obs["momentum"], axis=0))))
    return st


def observables(p: LandauProblem, ts: np.ndarray, vs: np.ndarray) -> dict[str, np.ndarray]:
    """Invariants, entropies, moments and exact-solution errors at every saved state."""
    # one compiled program per set-up for the grid quantities (not op-by-op density work)
    diagnostics = p.compiled("diagnostics")
    c = p.case
    pts = p.grid.points()
    o: dict[str, list] = {k: [] for k in ("mass", "momentum", "energy", "entropy", "f_log_f",
                                          "fourth_moment", "covariance")}
    ex: dict[str, list] = {k: [] for k in ("fourth_moment_exact", "l2_error", "l1_error",
                                           "linf_error", "covariance_exact",
                                           "maxwellian_l2_distance")}
    for t, v in zip(ts, vs):
        m = float(p.w.sum())
        mom = p.w @ v
        r2 = np.sum(v * v, axis=1)
        mean = mom / m
        dv = v - mean
        o["mass"].append(m)
        o["momentum"].append(mom)
        o["energy"].append(0.5 * float(p.w @ r2))
        S, flogf, density = diagnostics(jnp.asarray(v))
        o["entropy"].append(float(S))
        o["f_log_f"].append(float(flogf))
        o["fourth_moment"].append(float(p.w @ (r2 * r2)))
        o["covariance"].append((p.w[:, None] * dv).T @ dv / m)
        ft = np.asarray(density).ravel()
        if c.exact is not None:
            fe = c.exact(float(t), pts)
            ex["l2_error"].append(math.sqrt(np.sum((ft - fe) ** 2) / np.sum(fe ** 2)))
            ex["l1_error"].append(np.sum(np.abs(ft - fe)) / np.sum(np.abs(fe)))
            ex["linf_error"].append(np.max(np.abs(ft - fe)) / np.max(np.abs(fe)))
        if c.fourth_moment is not None:
            ex["fourth_moment_exact"].append(c.fourth_moment(float(t)))
        if c.covariance is not None:
            ex["covariance_exact"].append(c.covariance(float(t) - c.t0, np.diag(c.cov0), 1.0))
        if c.equilibrium:
            T = np.trace(o["covariance"][-1]) / c.d
            fm = m * np.exp(-np.sum((pts - mean) ** 2, axis=1) / (2 * T)) / (2 * np.pi * T) ** (
                c.d / 2)
            ex["maxwellian_l2_distance"].append(
                math.sqrt(np.sum((ft - fm) ** 2) / np.sum(fm ** 2)))
    out = {k: np.asarray(val) for k, val in o.items()}
    out.update({k: np.asarray(val) for k, val in ex.items() if val})
    e0, p0 = out["energy"][0], out["momentum"][0]
    out["energy_error"] = np.abs(out["energy"] - e0) / abs(e0)
    # momentum is ~0 here: measure it against the no-cancellation scale sum_i w_i |v_i|
    pscale = float(p.w @ np.linalg.norm(vs[0], axis=1))
    out["momentum_error"] = np.max(np.abs(out["momentum"] - p0), axis=1) / pscale
    out["energy_error_max"] = np.asarray(out["energy_error"].max())
    out["momentum_error_max"] = np.asarray(out["momentum_error"].max())
    return out


def _check_run(c: Case, dt: float, t_end: float, n_save: int) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"--dt: expected a positive step; got {dt}")
    if not (math.isfinite(t_end) and t_end > c.t0):
        raise ValueError(f"--t-end: expected a final time after the case's start t0 = {c.t0:g};"
                         f" got {t_end}")
    if n_save < 2:
        raise ValueError(f"--n-save: expected at least 2 saved times; got {n_save}")
    steps = (t_end - c.t0) / dt
    if not steps <= 1e9:  # also inf: a run that would not finish in a lifetime
        dt_extreme = abs(math.log10(dt)) > abs(math.log10(t_end - c.t0))
        who, fix = (("--dt", f"--dt >= {(t_end - c.t0) / 1e9:.3g}") if dt_extreme
                    else ("--t-end", f"--t-end <= {c.t0 + 1e9 * dt:.3g}"))
        raise ValueError(f"{who}: (t_end - t0) / dt = {steps:.3g} steps, more than 1e9; "
                         f"choose {fix}")
    n_steps = int(round(steps))
    if n_steps < 1 or abs(n_steps * dt - (t_end - c.t0)) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"--dt: (t_end - t0) = {t_end - c.t0:g} must be a whole number of "
                         f"steps dt = {dt:g}")
    return n_steps


def run_record(problem: LandauProblem, method: str, dt: float, t_end: float,
               n_save: int) -> dict[str, Any]:
    """What identifies a run (the checkpoint of another run is never continued)."""
    from ..checkpoint import state_digest

    c = problem.case
    return {"command": "landau", "case": c.name, "n": problem.n, "entropy": problem.entropy,
            "moments": bool(problem.moments), "particles": int(problem.w.size),
            "state_sha256": state_digest(problem.v0, problem.w), "method": method, "dt": float(dt),
            "t_end": float(t_end), "n_save": int(n_save)}



def _is_landau_file(path: Path) -> bool:
    """A finished file of ``metriplectic landau`` (velocities and observables)."""
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return "velocity" in ds.variables and bool(int(ds.attrs.get("complete", 0)))


def _explicit(system: Any, z0: Any, t_end: float, *, t0: float, dt: float, **options: Any
              ) -> Any:
    """:func:`metriplectic.integrate` at the fixed step ``dt`` in local time: the field is
    autonomous, so a segment ``[t0, t_end]`` is integrated over ``[0, k dt]``, ``k`` its whole
    number of steps (from ``t0`` itself the rounding of ``t_end - t0`` can add a sliver step,
    e.g. from 0.2 to 0.30000000000000004), and its times are shifted back."""
    import dataclasses

    from ..integrate import integrate

    k = round((t_end - t0) / dt)
    traj = integrate(system, z0, k * dt, t0=0.0, dt=dt, adaptive=False, **options)
    return dataclasses.replace(traj, t=t0 + np.asarray(traj.t))


def simulate(problem: LandauProblem, method: str = LANDAU.method, dt: float = LANDAU.dt,
             t_end: float | None = None, n_save: int = LANDAU.n_save + 1, *, checkpoint: Any = None,
             resume: bool = False) -> LandauResult:
    """Integrate from the case's t0 to ``t_end`` with fixed step ``dt``, saving ``n_save``
    evenly spaced states (rounded to whole steps).

    One call of :func:`metriplectic.integrate` on :func:`~.system.landau_system`'s system: the
    discrete-gradient scheme with :func:`solver`, or the explicit diffrax method ``method``
    (fixed step). The saved times are every :math:`g`-th step, :math:`g` the greatest common
    divisor of the rounded saving intervals, and the rows asked for are taken from them.

    With ``checkpoint`` (a ``.nc`` path) the run goes through
    :func:`metriplectic.checkpoint.integrate_checkpointed`: the states so far are written
    atomically after every saved interval, marked incomplete and stamped ``command=landau``;
    ``resume=True`` continues such a file written by the same run from its last saved state
    (a fixed step, every segment from its own start: bit for bit the uninterrupted run), and a
    finished file of the same run (checked against :func:`run_record`) is read, not rerun.
    """
    import diffrax

    from ..checkpoint import integrate_checkpointed, read_partial
    from ..integrate import integrate

    c = problem.case
    t_end = c.t_end if t_end is None else float(t_end)
    if method not in METHODS:
        raise ValueError(f"--method: unknown {method!r}; valid: {list(METHODS)}")
    n_steps = _check_run(c, dt, t_end, n_save)
    idx = np.unique(np.round(np.linspace(0, n_steps, min(n_save, n_steps + 1))).astype(int))
    stride = reduce(math.gcd, np.diff(idx).tolist(), n_steps)
    rows = idx // stride
    record = run_record(problem, method, dt, t_end, n_save)
    path = None if checkpoint is None else Path(checkpoint)
    if resume and path is not None and path.exists() and _is_landau_file(path):
        import json

        ds, _ = read_partial(path, record)
        return LandauResult(problem, method, dt, np.asarray(ds["time"]),
                            np.asarray(ds["velocity"]),
                            observables(problem, np.asarray(ds["time"]),
                                        np.asarray(ds["velocity"])),
                            json.loads(ds.attrs.get("stats_json", "{}")), record)
    system, v0 = landau_system(problem=problem)
    if method == "discrete-gradient":
        how: dict[str, Any] = {"method": method, "solver": solver()}
        call = integrate
    else:
        how = {"method": getattr(diffrax, EXPLICIT[method])()}
        call = _explicit
    t_start = time.perf_counter()
    args = dict(t0=c.t0, dt=dt, n_save=n_steps // stride, **how)
    if path is None:
        traj = call(system, v0, t_end, **args)
    else:
        traj = integrate_checkpointed(system, v0, t_end, out=path, resume=resume,
                                      integrate_fn=call, command="landau", **args)
    wall = time.perf_counter() - t_start
    if not np.all(np.isfinite(traj.z)):
        raise RuntimeError(f"{method}: the state became non-finite; reduce --dt")
    result = LandauResult.from_trajectory(problem, traj, method, dt, rows, record)
    result.stats["steps"] = n_steps
    result.stats["wall_time_s"] = wall
    return result
