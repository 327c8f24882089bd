r"""The driver: :func:`integrate` runs any method of :data:`metriplectic.METHODS` on any system.

.. math::

    z(t_0) = z_0, \qquad \dot z = J(z)\nabla H(z) + \zeta G(z) \nabla S(z), \qquad
    t \in [t_0, t_\mathrm{end}],

saving ``n_save + 1`` equally spaced times from :math:`t_0` to :math:`t_\mathrm{end}` inclusive.
The system, the method and the saving are kept apart: diffrax solvers see the system as a plain
vector field (``args`` of an :class:`diffrax.ODETerm`), while the discrete-gradient scheme uses
J, G, H and S directly. A batch of initial conditions ``(B, n)`` is integrated in one vmapped,
jit-compiled call, on whichever device JAX sees (CPU or GPU) without change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._jax import enable_x64
from .integrators.methods import Method, get_method
from .system import MetriplecticSystem
from .trajectory import Trajectory
from .validation import finite_float

enable_x64()

__all__ = ["DEFAULT_ATOL", "DEFAULT_RTOL", "IntegrationError", "integrate"]

#: Default tolerances for the adaptive solvers. Chosen so that the default 8th-order method keeps
#: the global error of the paper's servo-motor below 1e-9 and its energy error below 1e-10 over a
#: hundred time units (tests measure both); physicists should not have to know to tighten a
#: tolerance. 1e-12 was rejected: it let the energy drift to 1.2e-10 in 100 time units.
DEFAULT_RTOL = 1e-13
DEFAULT_ATOL = 1e-13
DEFAULT_MAX_STEPS = 1_000_000
#: Saved intervals when ``n_save`` is not given.
DEFAULT_N_SAVE = 1000


class IntegrationError(RuntimeError):
    """An integration that could not reach its end time (step limit, step-size collapse)."""


def _rhs(t: Any, z: jax.Array, system: MetriplecticSystem) -> jax.Array:
    # Module-level (not a closure) so the compiled solve is reused for every system instance
    # with the same functions, whatever its parameter values.
    return system.vector_field(z)


class _EventCond(eqx.Module):
    fn: Callable = eqx.field(static=True)

    def __call__(self, t: Any, y: jax.Array, args: Any, **kwargs: Any) -> jax.Array:
        return self.fn(t, y, args)


def _diffrax_solve_impl(
    system: MetriplecticSystem,
    z0: jax.Array,
    ts: jax.Array,
    solver: Any,
    controller: Any,
    dt0: Any,
    max_steps: int,
    event_fn: Callable | None,
) -> tuple[jax.Array, jax.Array, jax.Array, dict[str, jax.Array], jax.Array]:
    import diffrax

    event = None if event_fn is None else diffrax.Event(_EventCond(event_fn))

    def one(y0: jax.Array) -> Any:
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_rhs),
            solver,
            t0=ts[0],
            t1=ts[-1],
            dt0=dt0,
            y0=y0,
            args=system,
            saveat=diffrax.SaveAt(ts=ts, t1=True),
            stepsize_controller=controller,
            max_steps=max_steps,
            event=event,
            throw=False,
        )
        stats = {
            "steps": sol.stats["num_steps"],
            "accepted_steps": sol.stats["num_accepted_steps"],
            "rejected_steps": sol.stats["num_rejected_steps"],
        }
        ok = (sol.result == diffrax.RESULTS.successful) | (
            sol.result == diffrax.RESULTS.event_occurred
        )
        # with an event, diffrax compacts the saved rows: those before the stop, then the state
        # at the stop, then inf; sol.ts holds the actual time of every row
        t_final = jnp.max(jnp.where(jnp.isfinite(sol.ts), sol.ts, -jnp.inf))
        return sol.ys, sol.ts, ~ok, stats, t_final

    if z0.ndim == 1:
        return one(z0)
    return jax.vmap(one)(z0)


def _solver_and_controller(info: Method, rtol: float, atol: float, adaptive: bool) -> tuple:
    import diffrax

    assert info.solver is not None
    solver = info.solver()
    if adaptive:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
    else:
        controller = diffrax.ConstantStepSize()
        if info.implicit:
            # diffrax's default chord iteration (stale Jacobian) diverges when a failed step
            # cannot be rejected; a full Newton iteration converges at the same steps
            import optimistix as optx

            solver = eqx.tree_at(lambda s: s.root_finder, solver, optx.Newton(rtol, atol))
    return solver, controller


def _cached_diffrax_solve(
    system: MetriplecticSystem, z0: np.ndarray, ts: np.ndarray, info: Method, rtol: float,
    atol: float, adaptive: bool, dt: float | None, max_steps: int, event: Callable | None,
) -> tuple:
    """The solve as one compiled program of flat arrays, kept in the compiled-program cache.

    A repeated call (same system functions, shapes, method and options, in this process or a
    later one) loads the executable instead of importing diffrax, tracing and compiling; see
    :mod:`metriplectic._cache`. Returns ``(ys, ts_out, failed, steps, accepted, rejected,
    t_final, H(ys), S(ys))``.
    """
    from . import _cache

    dynamic, static = eqx.partition(system, eqx.is_array)
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    args = (*(jnp.asarray(leaf) for leaf in leaves), jnp.asarray(z0), jnp.asarray(ts))

    def build() -> Callable[..., tuple]:
        solver, controller = _solver_and_controller(info, rtol, atol, adaptive)

        def program(*flat: jax.Array) -> tuple:
            *values, z0_, ts_ = flat
            sys_ = eqx.combine(jax.tree_util.tree_unflatten(treedef, values), static)
            ys, ts_out, failed, stats, t_final = _diffrax_solve_impl(
                sys_, z0_, ts_, solver, controller, dt, max_steps, event
            )
            return (ys, ts_out, failed, stats["steps"], stats["accepted_steps"],
                    stats["rejected_steps"], t_final, sys_.H(ys), sys_.S(ys))

        return program

    key = {"system": _cache.identity(static), "method": info.name, "rtol": rtol, "atol": atol,
           "adaptive": adaptive, "dt0": dt, "max_steps": max_steps,
           "event": None if event is None else _cache.identity(event)}
    return _cache.compiled("diffrax-solve", build, args, key)(*args)


@eqx.filter_jit
def _energy_entropy(system: MetriplecticSystem, zs: jax.Array) -> tuple[jax.Array, jax.Array]:
    return system.H(zs), system.S(zs)


def _positive_finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a positive number; got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name}: expected a positive finite number; got {value!r}")
    return v


def _save_times(t0: float, t_end: float, n_save: int) -> np.ndarray:
    ts = np.linspace(t0, t_end, n_save + 1)
    ts[-1] = t_end
    return ts


def integrate(
    system: MetriplecticSystem,
    z0: Any,
    t_end: float,
    *,
    method: str = "dopri8",
    t0: float = 0.0,
    dt: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    n_save: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    event: Callable[[Any, jax.Array, MetriplecticSystem], Any] | None = None,
    adaptive: bool | None = None,
) -> Trajectory:
    r"""Integrate ``system`` from ``z0`` at ``t0`` to ``t_end``.

    Parameters
    ----------
    system:
        A :class:`~metriplectic.MetriplecticSystem`.
    z0:
        Initial state ``(n,)`` or a batch ``(B, n)`` of them.
    t_end:
        Final time, ``> t0``.
    method:
        A name in :data:`metriplectic.METHODS`: ``"dopri8"`` (default), ``"tsit5"``,
        ``"dopri5"``, ``"kvaerno5"`` (implicit, for stiff systems) or ``"discrete-gradient"``.
    dt:
        Fixed step. Required by the discrete-gradient scheme (``(t_end - t0)/dt`` must be an
        integer multiple of ``n_save``); for the diffrax solvers it is the initial step of the
        adaptive controller.
    rtol, atol:
        Tolerances of the adaptive solvers (defaults :data:`DEFAULT_RTOL`,
        :data:`DEFAULT_ATOL`).
    n_save:
        Number of intervals between saved times: ``n_save + 1`` equally spaced times from
        ``t0`` to ``t_end`` inclusive are saved. Default :data:`DEFAULT_N_SAVE`; for the
        fixed-step scheme, the largest divisor of the number of steps not above it.
    adaptive:
        ``False`` runs an adaptive diffrax method with the constant step ``dt`` instead (used to
        measure its order); default: the method's declared ``adaptive``.
    event:
        Optional ``(t, z, system) -> bool`` (JAX-traceable). The diffrax solvers stop at the end
        of the first step where it is true; ``stats["t_final"]`` holds that time and the
        trajectory is cut there (in a batch, rows past a member's stop are NaN).

    Returns
    -------
    Trajectory
        Times, states, energy and entropy along the path, and solver statistics.
    """
    if not isinstance(system, MetriplecticSystem):
        raise TypeError(f"system: expected a MetriplecticSystem; got {type(system).__name__}")
    info: Method = get_method(method)
    z0 = system.check_state(z0, "z0")
    if z0.ndim > 2:
        raise ValueError(f"z0: expected shape ({system.dim},) or (B, {system.dim}); got {z0.shape}")
    t0 = finite_float("t0", t0)
    t_end = finite_float("t_end", t_end)
    if t_end <= t0:
        raise ValueError(f"t_end: expected a finite time greater than t0={t0}; got {t_end}")
    if n_save is not None and (int(n_save) != n_save or n_save < 1):
        raise ValueError(f"n_save: expected a positive integer; got {n_save!r}")
    if dt is not None:
        dt = _positive_finite("dt", dt)
    f0 = _check_initial_values(system, z0)
    if info.family != "discrete-gradient" and not info.implicit and adaptive is not False:
        _check_explicit_rate(system, z0, f0, t0, t_end, int(max_steps))

    if info.family == "discrete-gradient":
        if event is not None:
            raise ValueError("event: supported by the diffrax methods only; the discrete-gradient"
                             " scheme runs a fixed number of steps (choose t_end instead)")
        traj = _integrate_dg(system, z0, t0, t_end, dt, n_save, info)
    else:
        n_save = DEFAULT_N_SAVE if n_save is None else int(n_save)
        if adaptive is None:
            adaptive = info.adaptive
        if not adaptive and dt is None:
            raise ValueError(f"dt: a fixed-step run of {info.name} needs dt")
        traj = _integrate_diffrax(
            system, z0, t0, t_end, info, dt, rtol, atol, n_save, max_steps, event, adaptive
        )
    return traj


def _initial_values(system: MetriplecticSystem, z0: jax.Array) -> tuple:
    return system.H(z0), system.S(z0), system.vector_field(z0)


def _check_initial_values(system: MetriplecticSystem, z0: np.ndarray) -> np.ndarray:
    """H, S and the field must be finite at the start; if not, name the inputs behind it.

    Returns the field at ``z0`` (for :func:`_check_explicit_rate`).
    """
    from ._cache import call_on_system
    from .validation import raise_non_finite

    # one compiled (and cached) program: evaluated op by op, the field costs dozens of compiles
    H, S, f = call_on_system("initial-values", _initial_values, system, np.asarray(z0))
    inputs = {"z0": z0, **{k: np.asarray(v) for k, v in system.params.items()}}
    for label, value in (("H(z0)", H), ("S(z0)", S), ("the vector field at z0", f)):
        if not np.all(np.isfinite(np.asarray(value))):
            raise_non_finite(label, inputs, blame="z0",
                             advice="choose inputs where the energy, the entropy and the field "
                             "are finite")
    return np.asarray(f)


def _check_explicit_rate(system: MetriplecticSystem, z0: np.ndarray, f: np.ndarray, t0: float,
                         t_end: float, max_steps: int) -> None:
    r"""Refuse a run an explicit method cannot finish: :math:`|f(z_0)|/|z_0|\,(t_1 - t_0)`
    steps (at least) beyond ``max_steps``, and name the inputs of extreme magnitude."""
    from .validation import extreme_inputs

    scale = max(float(np.max(np.abs(z0))), np.finfo(float).tiny)
    rate = float(np.max(np.abs(f))) / scale
    needed = rate * (t_end - t0)
    if not math.isfinite(needed) or needed > 10.0 * max_steps:
        inputs = {"z0": z0, **{k: np.asarray(v) for k, v in system.params.items()}}
        extreme = extreme_inputs(inputs)
        who = (f"{', '.join(extreme)} (extreme magnitude)" if extreme else "the inputs")
        raise ValueError(
            f"{extreme[0] if extreme else 't_end'}: the field at z0 moves the state at a rate "
            f"|f|/|z| = {rate:.3g} per unit time, so t_end - t0 = {t_end - t0:g} needs about "
            f"{needed:.3g} explicit steps, more than max_steps = {max_steps}; check {who}, "
            "or use an implicit method (kvaerno5, discrete-gradient)"
        )


def _integrate_diffrax(
    system: MetriplecticSystem,
    z0: np.ndarray,
    t0: float,
    t_end: float,
    info: Method,
    dt: float | None,
    rtol: float | None,
    atol: float | None,
    n_save: int,
    max_steps: int,
    event: Callable | None,
    adaptive: bool = True,
) -> Trajectory:
    rtol = DEFAULT_RTOL if rtol is None else _positive_finite("rtol", rtol)
    atol = DEFAULT_ATOL if atol is None else _positive_finite("atol", atol)
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps: expected a positive integer; got {max_steps!r}")
    ts = _save_times(t0, t_end, n_save)
    ys, ts_out, failed, steps, accepted, rejected, t_final, H_all, S_all = (
        np.asarray(a) for a in _cached_diffrax_solve(
            system, z0, ts, info, rtol, atol, bool(adaptive), dt, int(max_steps), event
        )
    )
    stats = {"steps": steps, "accepted_steps": accepted, "rejected_steps": rejected}
    if np.any(failed):
        idx = int(np.argmax(np.atleast_1d(failed)))
        t_stop = float(np.atleast_1d(t_final)[idx])
        steps = int(np.atleast_1d(stats["steps"])[idx])
        hint = (
            f"increase max_steps (now {max_steps}), loosen rtol, or use an implicit method "
            "(kvaerno5) if the system is stiff"
            if adaptive else "reduce dt (the fixed step was too large for this method)"
        )
        raise IntegrationError(
            f"{info.name} stopped at t={t_stop:.6g} before t_end={t_end:.6g} after {steps} steps"
            f" (initial condition {idx}): {hint}"
        )
    ts_out = np.asarray(ts_out)
    if event is None:
        zs = ys[..., :-1, :]  # the last row repeats the state at t_end (SaveAt t1)
        z_end = ys[..., -1, :]
    elif z0.ndim == 1:
        keep = np.isfinite(ts_out)
        ts, zs = ts_out[keep], ys[keep]
        ts, first = np.unique(ts, return_index=True)  # an event on a save time repeats it
        zs = zs[first]
        z_end = zs[-1]
    else:
        on_grid = np.isclose(ts_out[:, :-1], ts[None, :], rtol=0, atol=1e-12 * max(1, t_end))
        zs = np.where(on_grid[..., None], ys[:, :-1, :], np.nan)
        last = np.argmax(np.where(np.isfinite(ts_out), ts_out, -np.inf), axis=1)
        z_end = ys[np.arange(ys.shape[0]), last]
    if event is None:  # evaluated inside the compiled solve
        H, S = H_all[..., :-1], S_all[..., :-1]
    else:
        H, S = _energy_entropy(system, jnp.asarray(np.nan_to_num(zs)))
        H = np.where(np.isnan(zs[..., 0]), np.nan, H)
        S = np.where(np.isnan(zs[..., 0]), np.nan, S)
    out_stats: dict[str, Any] = {
        "steps": stats["steps"].tolist(),
        "accepted_steps": stats["accepted_steps"].tolist(),
        "rejected_steps": stats["rejected_steps"].tolist(),
        "rtol": rtol,
        "atol": atol,
        "t_final": t_final.tolist(),
    }
    if info.rhs_per_step is not None:
        # every attempted step costs the tableau's new stages (FSAL), plus the first evaluation
        out_stats["rhs_evaluations"] = (info.rhs_per_step * stats["steps"] + 1).tolist()
    else:
        # an implicit solver's evaluations depend on its Newton iterations, which diffrax does
        # not report; say so rather than guess
        out_stats["rhs_evaluations"] = None
        out_stats["rhs_evaluations_note"] = "not reported by diffrax for implicit solvers"

    if event is not None:
        out_stats["z_final"] = z_end.tolist()
    return _trajectory(system, info, ts, zs, H, S, out_stats)


def _trajectory(
    system: MetriplecticSystem, info: Method, ts: np.ndarray, zs: np.ndarray, H: Any, S: Any,
    stats: dict[str, Any],
) -> Trajectory:
    return Trajectory(
        t=ts,
        z=zs,
        energy=np.asarray(H),
        entropy=np.asarray(S),
        names=system.names,
        layout=system.layout,
        method=info.name,
        system=system.name,
        params={k: np.asarray(v).tolist() for k, v in system.params.items()},
        stats=stats,
    )


def _integrate_dg(
    system: MetriplecticSystem,
    z0: np.ndarray,
    t0: float,
    t_end: float,
    dt: float | None,
    n_save: int | None,
    info: Method,
) -> Trajectory:
    from .integrators import discrete_gradient

    if dt is None:
        raise ValueError(
            "dt: the discrete-gradient scheme uses a fixed step; give dt (--dt), e.g. 0.01"
        )
    n_steps_f = (t_end - t0) / dt
    n_steps = round(n_steps_f)
    if n_steps < 1 or abs(n_steps - n_steps_f) > 1e-9 * max(1.0, n_steps_f):
        raise ValueError(
            f"dt: (t_end - t0)/dt must be a whole number of steps; got {n_steps_f:.6g} "
            f"for t_end - t0 = {t_end - t0:g}, dt = {dt:g}"
        )
    if n_save is None:
        n_save = max(d for d in range(1, min(n_steps, DEFAULT_N_SAVE) + 1) if n_steps % d == 0)
    if n_steps % n_save:
        divisors = [d for d in range(1, min(n_steps, 2000) + 1) if n_steps % d == 0]
        near = min(divisors, key=lambda d: abs(d - n_save))
        raise ValueError(
            f"n_save: must divide the number of steps ({n_steps}) of the fixed-step scheme; "
            f"got {n_save}, nearest valid {near}"
        )
    dt_exact = (t_end - t0) / n_steps
    res = discrete_gradient.solve(
        system, z0, t0=t0, dt=dt_exact, n_steps=n_steps, save_every=n_steps // n_save
    )
    zs = np.asarray(res.zs)
    ts = np.asarray(res.ts)
    ts[-1] = t_end
    H, S = _energy_entropy(system, jnp.asarray(zs))
    stats = {k: (np.asarray(v).tolist() if not isinstance(v, (int, float)) else v)
             for k, v in dict(res.stats).items()}
    stats["dt"] = dt_exact
    return _trajectory(system, info, ts, zs, H, S, stats)
