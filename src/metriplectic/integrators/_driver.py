r"""The one driver below :func:`metriplectic.integrate`: every method is one compiled
:func:`diffrax.diffeqsolve` program.

.. math::

    z(t_0) = z_0, \qquad \dot z = J(z)\nabla H(z) + \zeta G(z)\nabla S(z), \qquad
    \text{saved at } t_0 = t^{(0)} < \dots < t^{(T)} = t_\mathrm{end}.

:class:`_Plan` holds what is baked into one compiled program (method, solver options, saving,
event); :func:`_solve` runs it on flat arrays (the system's parameters, the initial states, the
save grid, and the method's dynamic inputs) through the compiled-program cache
(:mod:`metriplectic._cache`). The Runge-Kutta methods see the system as a plain vector field;
the discrete-gradient scheme is the diffrax solver
:class:`~metriplectic.integrators.dg_solver.DiscreteGradientSolver`.

Layering: this module sits below both :mod:`metriplectic.integrate` (the public driver) and
:mod:`metriplectic.integrators.discrete_gradient` (the scheme's own entry point), and above
:mod:`~metriplectic.integrators.dg_solver` and :mod:`~metriplectic.integrators.dg_scheme`, so
that no module imports one that imports it back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..system import MetriplecticSystem
from .methods import Method

enable_x64()

__all__ = ["DEFAULT_ATOL", "DEFAULT_RTOL", "bucket"]

#: Default tolerances for the adaptive solvers. Chosen so that the default 8th-order method keeps
#: the global error of the paper's servo-motor below 1e-9 and its energy error below 1e-10 over a
#: hundred time units (tests measure both); physicists should not have to know to tighten a
#: tolerance. 1e-12 was rejected: it let the energy drift to 1.2e-10 in 100 time units.
DEFAULT_RTOL = 1e-13
DEFAULT_ATOL = 1e-13


def bucket(n: int) -> int:
    """The smallest power of two not below ``n`` (at least 1).

    The sizes baked into a compiled solve are rounded up to these buckets: the number of saved
    rows (the save grid is padded with copies of its last time, the extra rows cut on the host)
    and diffrax's ``max_steps`` (the caller's limit is then checked on the host), so that runs of
    nearby sizes share one program. Powers of two bound the padding below a factor two of the
    rows asked for; finer buckets were rejected because every bucket is a compilation.
    """
    n = max(1, int(n))
    return 1 << (n - 1).bit_length()


def _rhs(t: Any, z: jax.Array, system: MetriplecticSystem) -> jax.Array:
    # Module-level (not a closure) so the compiled solve is reused for every system instance
    # with the same functions, whatever its parameter values.
    return system.vector_field(z)


class _EventCond(eqx.Module):
    fn: Callable = eqx.field(static=True)

    def __call__(self, t: Any, y: jax.Array, args: Any, **kwargs: Any) -> jax.Array:
        return self.fn(t, y, args)


class _Plan(NamedTuple):
    """Everything baked into one compiled solve (hashable; the rest are program inputs)."""

    kind: str  # "diffrax" or "discrete-gradient"
    method: str  # the method's name (the key of a diffrax solver given as an object)
    max_steps: int  # diffrax's loop bound: a bucket (see :func:`bucket`), the limit is the host's
    event: Callable | None = None
    observables: tuple[tuple[str, Callable], ...] = ()
    save_states: bool = True
    progress: bool = False
    # diffrax solvers
    info: Method | None = None
    solver: Any = None  # a diffrax solver instance given by the caller, else None
    adaptive: bool = True
    has_dt0: bool = False  # an initial (or fixed) step given: the program's input ``dyn[2]``
    # the discrete-gradient scheme
    linear: Any = None
    enforce: bool = True

    def key(self) -> dict[str, Any]:
        from .. import _cache

        key: dict[str, Any] = {
            "kind": self.kind, "method": self.method, "max_steps": self.max_steps,
            "event": None if self.event is None else _cache.identity(self.event),
            "observables": [[name, _cache.identity(fn)] for name, fn in self.observables],
            "save_states": self.save_states, "progress": self.progress,
        }
        if self.kind == "diffrax":
            key.update(adaptive=self.adaptive, has_dt0=self.has_dt0,
                       solver=None if self.solver is None else _cache.identity(self.solver))
        else:
            # a Picard preconditioner is a function: keyed by its code, as the system's are
            key.update(linear=[_cache.identity(x) if callable(x) else x for x in self.linear],
                       enforce=self.enforce)
        return key


class _Solved(NamedTuple):
    """Host arrays of one solve: rows (times ``ts``), counters, and what was saved."""

    ts: np.ndarray
    failed: np.ndarray
    steps: np.ndarray
    accepted: np.ndarray
    rejected: np.ndarray
    t_final: np.ndarray
    z: np.ndarray | None
    H: np.ndarray
    S: np.ndarray
    observables: dict[str, np.ndarray]
    dg: dict[str, np.ndarray] | None
    #: the state at the end of the solve (at t1, or at an event), for a run that saves no states
    z_end: np.ndarray | None = None
    #: the compiled program's run alone, without tracing or compiling: ``solve_wall_s``,
    #: ``solve_cpu_s`` (processor time, all threads)
    timing: dict[str, float] | None = None


def _build_solver(plan: _Plan, dyn: tuple, **saving: Any) -> tuple[Any, Any, Any]:
    """(solver, step-size controller, dt0) inside the traced program.

    ``dyn``: the scheme's ``(dt, newton_tol, max_newton)``, or a diffrax method's
    ``(rtol, atol)`` and, when one is given, ``dt0``: traced values, so that one program serves
    every tolerance and step. ``saving``: the scheme's own saving (``save_fn``, ``save_rows``,
    ``save_every`` of :class:`~metriplectic.integrators.dg_solver.DiscreteGradientSolver`).
    """
    import diffrax

    if plan.kind == "discrete-gradient":
        from .dg_solver import DiscreteGradientSolver

        dt, tol, max_newton = dyn
        solver = DiscreteGradientSolver(dt=dt, newton_tol=tol, max_newton=max_newton,
                                        linear=plan.linear, enforce=plan.enforce, **saving)
        return solver, diffrax.ConstantStepSize(), dt
    rtol, atol = dyn[0], dyn[1]
    dt0 = dyn[2] if plan.has_dt0 else None
    if plan.solver is not None:
        solver = plan.solver
        if plan.adaptive:
            controller = diffrax.PIDController(rtol=rtol, atol=atol)
        else:
            controller = diffrax.ConstantStepSize()
        return solver, controller, dt0
    assert plan.info is not None
    solver, controller = _solver_and_controller(plan.info, rtol, atol, plan.adaptive)
    return solver, controller, dt0


def _solve_impl(system: MetriplecticSystem, z0: jax.Array, ts: jax.Array, dyn: tuple,
                plan: _Plan) -> tuple:
    """One :func:`diffrax.diffeqsolve` per initial condition (vmapped over a batch).

    Returns the flat tuple ``(ts, failed, steps, accepted, rejected, t_final, [z], H, S,
    *observables, *solver counters, [z_end])`` (see :func:`_solve`; ``z_end``, the state at the
    end of the solve, when no states are saved).
    """
    import diffrax

    dg = plan.kind == "discrete-gradient"
    # a solver may step the state in other variables (its hook ``state_variables(system)``:
    # the solver for them, and the linear maps in and back): the loop then carries those, the
    # initial state is mapped in once and each saved row (and the event's argument) back
    rhs, forward, inverse = _rhs, None, None
    if not dg:
        solver, controller, dt0 = _build_solver(plan, dyn)
        if plan.kind == "diffrax" and hasattr(solver, "state_variables"):
            solver, rhs, forward, inverse = solver.state_variables(system)
    observables = plan.observables
    fields_only = not observables and plan.save_states

    def save(t: Any, y: jax.Array, args: MetriplecticSystem) -> Any:
        if inverse is not None:
            y = inverse(y)
        if fields_only:
            return y
        out: dict[str, jax.Array] = {}
        if plan.save_states:
            out["z"] = y
        else:  # H and S per row, the state itself is not kept
            out["H"] = args.H(y)
            out["S"] = args.S(y)
        structured = args.unravel(y)
        for name, fn in observables:
            out["obs:" + name] = jnp.asarray(fn(structured), dtype=jnp.float64)
        return out

    # every method saves on the grid ``ts`` (a run input, so that one program serves every step
    # size and step count); the discrete-gradient rows are its step-end states bit for bit
    # (:class:`~metriplectic.integrators.dg_solver.StepEndInterpolation`)
    deferred = dg and not fields_only and plan.event is None
    saving: dict[str, Any] = {}
    if deferred:
        # the scheme saves the run itself (its rows are step ends, ``ts`` every
        # ``save_every``-th): the save function (observables of a large state, say) runs on
        # the rows asked for only, once each, from one call site in the step (one compilation
        # of it), and diffrax keeps only the end. The grid is padded to its bucket with copies
        # of ts[-1] = t1: those rows repeat the last asked-for one, set below.
        end = ts[-1]
        last = jnp.argmax(ts == end)
        every = jnp.maximum(jnp.round((ts[1] - ts[0]) / dyn[0]), 1).astype(jnp.int64)
        saving = {"save_fn": lambda y, args: save(None, y, args), "save_rows": ts.shape[0],
                  "save_every": every}
        # diffrax keeps the end state alone: the rows are the scheme's, the end is the state
        # a run without saved states hands back (for a checkpoint, a next segment)
        saveat = diffrax.SaveAt(t1=True, solver_state=True)
    elif plan.save_states:
        saveat = diffrax.SaveAt(ts=ts, t1=True, fn=save, solver_state=dg)
    else:  # the rows of the save function, and the end state beside them (O(n), not O(n T))
        saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, t1=True, fn=save),
                                      diffrax.SubSaveAt(t1=True)], solver_state=dg)
    if dg:
        solver, controller, dt0 = _build_solver(plan, dyn, **saving)
    event_fn = plan.event
    if event_fn is not None and inverse is not None:
        def event_fn(t: Any, y: Any, args: Any) -> Any:
            return plan.event(t, inverse(y), args)
    event = None if event_fn is None else diffrax.Event(_EventCond(event_fn))
    progress = diffrax.TextProgressMeter() if plan.progress else diffrax.NoProgressMeter()

    # the program's outputs are host arrays, never differentiated: the scheme runs in plain
    # while loops (diffrax's default, recursive checkpointing, prepares reverse-mode
    # derivatives and makes a larger program to compile)
    adjoint = {"adjoint": diffrax.ForwardMode()} if dg else {}

    def one(y0: jax.Array) -> tuple:
        if forward is not None:
            y0 = forward(y0)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(rhs),
            solver,
            t0=ts[0],
            t1=ts[-1],
            dt0=dt0,
            y0=y0,
            args=system,
            saveat=saveat,
            stepsize_controller=controller,
            max_steps=plan.max_steps,
            event=event,
            throw=False,
            progress_meter=progress,
            **adjoint,
        )
        ok = (sol.result == diffrax.RESULTS.successful) | (
            sol.result == diffrax.RESULTS.event_occurred
        )
        # with an event, diffrax compacts the saved rows: those before the stop, then the state
        # at the stop, then inf; sol.ts holds the actual time of every row
        sol_ts, ys = sol.ts, sol.ys
        z_end = None
        if deferred:
            z_end = ys[-1]
        elif not plan.save_states:
            (sol_ts, _), (ys, z_end) = sol.ts, sol.ys
            z_end = z_end[-1]
        if deferred:  # every row from the last asked-for one on holds it (the t1 row too)
            rows = jax.tree_util.tree_map(
                lambda r: jnp.where((jnp.arange(r.shape[0]) >= last).reshape(
                    (-1,) + (1,) * (r.ndim - 1)), r[last], r), sol.solver_state["rows"])
            # rows the run did not reach (a failed step) are unset, as diffrax leaves them
            reached = jnp.arange(ts.shape[0]) < sol.solver_state["row"]
            sol_ts = jnp.concatenate([jnp.where(reached | (jnp.arange(ts.shape[0]) > last),
                                                ts, jnp.inf), sol_ts])
            ys = jax.tree_util.tree_map(lambda r: jnp.concatenate([r, r[last][None]]), rows)
        t_final = jnp.max(jnp.where(jnp.isfinite(sol_ts), sol_ts, -jnp.inf))
        ys = ys if not fields_only else {"z": ys}
        out = [sol_ts, ~ok, sol.stats["num_steps"], sol.stats["num_accepted_steps"],
               sol.stats["num_rejected_steps"], t_final]
        if plan.save_states:
            out += [ys["z"], system.H(ys["z"]), system.S(ys["z"])]
        else:
            out += [ys["H"], ys["S"]]
        out += [ys["obs:" + name] for name, _ in observables]
        if dg:
            out += [sol.solver_state[k] for k in _DG_COUNTERS]
        if not plan.save_states:
            out.append(z_end)
        return tuple(out)

    if z0.ndim == 1:
        return one(z0)
    return jax.vmap(one)(z0)


#: The discrete-gradient solver's counters, in the order the compiled solve returns them.
_DG_COUNTERS = ("step", "iterations", "iterations_max", "krylov", "krylov_max", "residual_max",
                "stagnated", "fail_step", "fail_status", "fail_residual", "fail_correction",
                "fail_iterations")


def _solver_and_controller(info: Method, rtol: Any, atol: Any, adaptive: bool) -> tuple:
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


def _solve(system: MetriplecticSystem, z0: np.ndarray, ts: np.ndarray, plan: _Plan,
           dyn: tuple = ()) -> _Solved:
    """The one driver: every method is one compiled :func:`diffrax.diffeqsolve` program.

    ``ts``: the save times, from ``t0`` to ``t_end`` (for the discrete-gradient scheme, every
    ``save_every``-th step end); ``dyn``: the scheme's ``(dt, newton_tol, max_newton)``, or a
    diffrax method's ``(dt0,)`` when one is given. The program takes flat arrays (the system's
    parameters, ``z0``, ``ts``, ``dyn``) and is kept in the compiled-program cache: a repeated
    call (same system functions, shapes, method and options, in this process or a later one)
    loads the executable instead of importing diffrax, tracing and compiling; see
    :mod:`metriplectic._cache`. Step sizes, step counts, tolerances and save times are inputs,
    so one program serves a whole convergence study; the number of saved rows is part of its
    shape only through its :func:`bucket`: ``ts`` is padded with copies of its last time up to
    the bucket, and the padded rows (each a copy of the state at ``ts[-1]``, or unset after an
    event) are cut here, so the result has ``len(ts) + 1`` rows as if nothing were padded.
    """
    from .. import _cache

    ts = np.asarray(ts, dtype=np.float64)
    n_rows = ts.shape[0]
    n_pad = bucket(n_rows) - n_rows
    if n_pad:
        ts = np.concatenate([ts, np.full(n_pad, ts[-1])])
    dynamic, static = eqx.partition(system, eqx.is_array)
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    n_leaves = len(leaves)
    args = (*(jnp.asarray(leaf) for leaf in leaves), jnp.asarray(z0), jnp.asarray(ts),
            *(jnp.asarray(d) for d in dyn))

    def build() -> Callable[..., tuple]:
        def program(*flat: jax.Array) -> tuple:
            values = flat[:n_leaves]
            z0_, ts_ = flat[n_leaves], flat[n_leaves + 1]
            sys_ = eqx.combine(jax.tree_util.tree_unflatten(treedef, list(values)), static)
            return _solve_impl(sys_, z0_, ts_, tuple(flat[n_leaves + 2:]), plan)

        return program

    def key() -> dict[str, Any]:
        return {"system": _cache.identity(static), **plan.key()}

    static_leaves, static_def = jax.tree_util.tree_flatten(static)
    local_key = (static_def, tuple(static_leaves), treedef, plan)
    name = "diffrax-solve" if plan.kind == "diffrax" else "dg-solve"
    program = _cache.compiled(name, build, args, key, local_key)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    out = [np.asarray(a) for a in program(*args)]
    timing = {"solve_wall_s": time.perf_counter() - wall0,
              "solve_cpu_s": time.process_time() - cpu0}
    z_end = None
    if not plan.save_states:
        z_end, out = out[-1], out[:-1]
    ts_out, failed, steps, accepted, rejected, t_final = out[:6]
    rest = out[6:]
    n_series = 2 + int(plan.save_states) + len(plan.observables)
    if n_pad:  # the rows asked for and the solve's last (the state at t1, or at an event)
        axis = 1 if np.ndim(z0) == 2 else 0
        keep = np.r_[0:n_rows, -1]
        ts_out = np.take(ts_out, keep, axis=axis)
        rest = [np.take(a, keep, axis=axis) for a in rest[:n_series]] + rest[n_series:]
    z = None
    if plan.save_states:
        z, rest = rest[0], rest[1:]
    H, S = rest[0], rest[1]
    rest = rest[2:]
    obs = {name_: rest[i] for i, (name_, _) in enumerate(plan.observables)}
    rest = rest[len(plan.observables):]
    dg = dict(zip(_DG_COUNTERS, rest)) if plan.kind == "discrete-gradient" else None
    return _Solved(ts_out, failed, steps, accepted, rejected, t_final, z, H, S, obs, dg, z_end,
                   timing)
