r"""The driver: :func:`integrate` runs any method of :data:`metriplectic.METHODS` on any system.

.. math::

    z(t_0) = z_0, \qquad \dot z = J(z)\nabla H(z) + \zeta G(z) \nabla S(z), \qquad
    t \in [t_0, t_\mathrm{end}],

saving ``n_save + 1`` equally spaced times from :math:`t_0` to :math:`t_\mathrm{end}` inclusive
(or chosen observables of the state instead of the states).

One driver: every method is one compiled program per system, shapes and options (a
:func:`diffrax.diffeqsolve` call; for ``dop853``, the ensemble engine's loop), kept in the
compiled-program cache (:mod:`metriplectic._cache`).
Tolerances, the step, the start and end times and the save grid are inputs of that program, so
a second run with other values reuses it; the number of saved rows and ``max_steps`` are
rounded up to powers of two inside it (the extra rows cut, the caller's limit checked). The
Runge-Kutta solvers see the system as a plain vector field (the ``args`` of an
:class:`diffrax.ODETerm`); the discrete-gradient scheme is the diffrax solver
:class:`~metriplectic.integrators.dg_solver.DiscreteGradientSolver`, which receives the system
through the same ``args`` and uses J, G, H and S directly, stepped by
:class:`diffrax.ConstantStepSize`. Saving, events, progress and errors are therefore the same for
every diffrax method and the scheme. A batch of initial conditions ``(B, n)`` is integrated in
one compiled call, on whichever device JAX sees (CPU or GPU) without change: by default on the
ensemble engine (``method="dop853"``, :mod:`metriplectic._ensemble`: the states as one
structure-of-arrays ``(n, B)`` array, every member with its own step control, so that each
takes the steps it takes alone), with a diffrax method as one vmapped
:func:`diffrax.diffeqsolve`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._jax import enable_x64
from .integrators._driver import DEFAULT_ATOL, DEFAULT_RTOL, _Plan, _solve, _Solved, bucket
from .integrators.methods import Method, get_method
from .system import MetriplecticSystem
from .trajectory import Trajectory
from .validation import finite_float

enable_x64()

__all__ = ["DEFAULT_ATOL", "DEFAULT_RTOL", "IntegrationError", "integrate"]

DEFAULT_MAX_STEPS = 1_000_000
#: Saved intervals when ``n_save`` is not given.
DEFAULT_N_SAVE = 1000


class IntegrationError(RuntimeError):
    """An integration that could not reach its end time (step limit, step-size collapse)."""


def _cut_rows(solved: _Solved, ts: np.ndarray, event: bool, t_end: float, batched: bool,
              drop_last: bool) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray | None]:
    """The saved rows on the grid ``ts``: ``(times, {"z", "H", "S", "obs:NAME"}, z_end)``.

    Without an event every row is kept (``drop_last``: the diffrax methods' extra row at
    ``t1``). With one, a single run keeps its rows up to the stop (the stop included); a batch
    keeps the grid and marks rows past a member's stop NaN.
    """
    series = {"H": solved.H, "S": solved.S,
              **{"obs:" + k: v for k, v in solved.observables.items()}}
    if solved.z is not None:
        series["z"] = solved.z
    ts_out = solved.ts
    if not event:
        if drop_last:  # the last row repeats the state at t_end (SaveAt t1)
            last = {k: v[(slice(None),) * (1 if batched else 0) + (-1,)] for k, v in
                    series.items()}
            series = {k: v[(slice(None),) * (1 if batched else 0) + (slice(0, -1),)]
                      for k, v in series.items()}
        else:
            last = {k: v[(slice(None),) * (1 if batched else 0) + (-1,)] for k, v in
                    series.items()}
        return ts, series, last.get("z")
    if not batched:
        keep = np.isfinite(ts_out)
        times = ts_out[keep]
        times, first = np.unique(times, return_index=True)  # an event on a save time repeats
        series = {k: v[keep][first] for k, v in series.items()}
        z_end = series["z"][-1] if "z" in series else None
        return times, series, z_end
    n_grid = ts.shape[0]
    on_grid = np.isclose(ts_out[:, :n_grid], ts[None, :], rtol=0, atol=1e-12 * max(1, t_end))
    last = np.argmax(np.where(np.isfinite(ts_out), ts_out, -np.inf), axis=1)
    out = {}
    for k, v in series.items():
        mask = on_grid.reshape(on_grid.shape + (1,) * (v.ndim - 2))
        out[k] = np.where(mask, v[:, :n_grid], np.nan)
    z_end = solved.z[np.arange(solved.z.shape[0]), last] if solved.z is not None else None
    return ts, out, z_end


def largest_divisor(n: int, limit: int) -> int:
    """The largest divisor of ``n`` not above ``limit`` (at least 1): the default number of
    saved intervals (or of segments) of a run of ``n`` fixed steps."""
    return max(d for d in range(1, max(1, min(n, limit)) + 1) if n % d == 0)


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
    system: MetriplecticSystem | Sequence[MetriplecticSystem],
    z0: Any,
    t_end: Any,
    *,
    method: Any = None,
    t0: float = 0.0,
    dt: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    n_save: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    event: Callable[[Any, jax.Array, MetriplecticSystem], Any] | None = None,
    adaptive: bool | None = None,
    observables: Mapping[str, Callable[[Any], Any]] | None = None,
    save_states: bool = True,
    progress: bool = False,
    solver: Any = None,
    monitor: Any = None,
    throw: bool = True,
) -> Trajectory:
    r"""Integrate ``system`` from ``z0`` at ``t0`` to ``t_end``.

    Every method runs through one driver: a single :func:`diffrax.diffeqsolve` call per run (one
    compiled program, vmapped over a batch), with the same saving, events, progress and errors.
    The discrete-gradient scheme is a diffrax solver there
    (:class:`~metriplectic.integrators.dg_solver.DiscreteGradientSolver`, fixed step by
    :class:`diffrax.ConstantStepSize`).

    Parameters
    ----------
    system:
        A :class:`~metriplectic.MetriplecticSystem`; for a batch with ``method="dop853"``
        also a sequence of ``B`` systems that differ only in their parameters (one per
        member: a sweep over a gain, say), run by one compiled program.
    z0:
        Initial state ``(n,)`` or a batch ``(B, n)`` of them: a 2-D ``z0`` is a batch (as
        ``jax.vmap`` over its first axis would see it). The result then has a leading batch
        axis on ``z``, ``energy``, ``entropy`` and the observables, and per-member lists in
        ``stats`` (``steps``, ``t_final``, ...).
    t_end:
        Final time, ``> t0``; with ``method="dop853"`` a batch may give one per member
        ``(B,)``, and ``Trajectory.t`` is then ``(B, T)``, each member's own grid.
    method:
        A name in :data:`metriplectic.METHODS`: ``"dopri8"``, ``"dop853"``, ``"tsit5"``,
        ``"dopri5"``, ``"kvaerno5"`` (implicit, for stiff systems) or ``"discrete-gradient"``;
        a configured :class:`metriplectic.DiscreteGradient` (Newton tolerance, linear solver,
        Strang split); or any diffrax solver object, e.g. ``diffrax.Tsit5()`` (adaptive with
        ``rtol``/``atol`` unless ``adaptive=False``, then stepped with ``dt``). Default:
        ``"dopri8"`` for one state, ``"dop853"`` (the ensemble engine, one compiled
        structure-of-arrays program with per-member step control) for a batch, unless an
        option only the diffrax methods take is given (``adaptive=False``, ``progress``,
        ``save_states=False``: then ``"dopri8"``, vmapped). ``"dop853"`` gives
        every member the steps it takes alone, so a batch agrees with its members run one by
        one to round-off.
    dt:
        Fixed step. Required by the discrete-gradient scheme (``(t_end - t0)/dt`` must be an
        integer multiple of ``n_save``); for the adaptive solvers it is the initial step of the
        adaptive controller.
    rtol, atol:
        Tolerances of the adaptive solvers (defaults :data:`DEFAULT_RTOL`,
        :data:`DEFAULT_ATOL`). The discrete-gradient scheme has no error tolerance (a fixed
        step, each solved to round-off) and refuses them; its nonlinear tolerance is the
        solver's, ``solver=Newton(tol=...)``.
    solver:
        The discrete-gradient scheme's nonlinear solver (:mod:`metriplectic.integrators.solvers`):
        ``"auto"`` (default: dense Newton up to 256 unknowns, Newton-Krylov above),
        ``"newton"``, ``"newton-krylov"``, ``"picard"``, or ``metriplectic.Newton(...)``,
        ``NewtonKrylov(...)``, ``Picard(preconditioner=..., anderson=...)``. Only with the
        discrete-gradient scheme.
    n_save:
        Number of intervals between saved times: ``n_save + 1`` equally spaced times from
        ``t0`` to ``t_end`` inclusive are saved. Default :data:`DEFAULT_N_SAVE`; for the
        fixed-step scheme, the largest divisor of the number of steps not above it.
    adaptive:
        ``False`` runs an adaptive diffrax method with the constant step ``dt`` instead (used to
        measure its order); default: the method's declared ``adaptive``.
    event:
        Optional ``(t, z, system) -> bool`` (JAX-traceable). Every method, the
        discrete-gradient scheme included, stops at the end of the first step where it is true;
        ``stats["t_final"]`` holds that time and the trajectory is cut there (in a batch, rows
        past a member's stop are NaN).
    observables:
        Optional ``{name: fn}``, ``fn(z) -> array`` of the structured state (the array or dict
        of arrays of :meth:`~metriplectic.MetriplecticSystem.unravel`), JAX-traceable: moments,
        energies, profiles. Their time series are saved as ``Trajectory.observables[name]``,
        shape ``(T, *shape)`` (``(B, T, *shape)`` for a batch).
    save_states:
        ``False`` keeps no states: the trajectory carries the observables, ``H`` and ``S`` only
        (``Trajectory.z`` is ``None``), and no ``(n_save + 1, n)`` array is allocated, which is
        what a run of 10^6 components needs. The state at the end is kept
        (``Trajectory.z_final``, ``(n,)`` or ``(B, n)``), so that a run can be continued.
    progress:
        Print diffrax's text progress meter while the solve runs.
    monitor:
        ``method="dop853"`` only: a :class:`metriplectic._ensemble.StepMonitor`, run on the
        engine's structure-of-arrays states after every attempted step (with the step's dense
        output where it asks for it), e.g. to locate event times inside steps; its final state
        is ``stats["monitor"]`` (lanes last).
    throw:
        ``True`` (default): a member that cannot reach ``t_end`` (step limit, step-size
        collapse) raises :class:`IntegrationError`. ``False`` (as diffrax's ``throw``): it is
        returned with its rows NaN past its stop and its code in ``stats["status"]``
        (``method="dop853"``; :data:`metriplectic._ensemble.STATUS`).

    Returns
    -------
    Trajectory
        Times, states (or observables), energy and entropy along the path, and solver
        statistics.

    Raises
    ------
    ValueError
        Bad input (one line naming the parameter).
    IntegrationError
        A diffrax method that could not reach ``t_end``.
    NewtonConvergenceError
        A discrete-gradient step whose Newton iteration failed (step, time, residual, advice).
    """
    members = None
    if isinstance(system, (list, tuple)):
        if not system or not all(isinstance(s, MetriplecticSystem) for s in system):
            raise TypeError("system: expected a MetriplecticSystem or a sequence of them (one "
                            "per member of a batch)")
        members, system = list(system), system[0]
    if not isinstance(system, MetriplecticSystem):
        raise TypeError(f"system: expected a MetriplecticSystem; got {type(system).__name__}")
    from .integrators.discrete_gradient import DiscreteGradient

    if method is None:  # the ensemble engine for a batch, unless a diffrax-only option is given
        z_flat = system.check_state(z0, "z0")
        plain = adaptive is not False and not progress and save_states is True
        method = "dop853" if z_flat.ndim == 2 and plain else "dopri8"
    dg_config = None
    solver_obj = None
    if isinstance(method, DiscreteGradient):
        dg_config, method = method, "discrete-gradient"
    elif not isinstance(method, str):
        solver_obj = _diffrax_solver(method)
    if solver_obj is not None:
        info = _solver_info(solver_obj)
    else:
        info = get_method(method)
    if info.family == "discrete-gradient" and dg_config is None:
        dg_config = DiscreteGradient()
    if solver is not None:
        if info.family != "discrete-gradient":
            raise ValueError(f"solver: only the discrete-gradient scheme takes a nonlinear "
                             f"solver; {info.name} has its own (use method='discrete-gradient')")
        if dg_config.solver is not None:
            raise ValueError("solver: given twice, as solver= and in DiscreteGradient(solver=); "
                             "give one")
        import dataclasses

        dg_config = dataclasses.replace(dg_config, solver=solver)
    if info.family == "discrete-gradient":
        for label, value in (("rtol", rtol), ("atol", atol)):
            if value is not None:
                raise ValueError(
                    f"{label}: the discrete-gradient scheme has no error tolerance (fixed step "
                    f"dt, each step solved to round-off); leave {label} unset, and set the "
                    "nonlinear tolerance as solver=Newton(tol=...)")
    z0 = system.check_state(z0, "z0")
    if z0.ndim > 2:
        raise ValueError(f"z0: expected shape ({system.dim},) or (B, {system.dim}); got {z0.shape}")
    ensemble = info.family == "ensemble"
    if members is not None:
        if not ensemble:
            raise ValueError(f"system: a sequence of systems (one per member) runs on "
                             f"method='dop853'; {info.name} takes one system")
        if z0.ndim != 2 or z0.shape[0] != len(members):
            raise ValueError(f"z0: {len(members)} systems need a batch of {len(members)} "
                             f"states, shape ({len(members)}, {system.dim}); got {z0.shape}")
    if not ensemble:
        for label, value, unset in (("monitor", monitor, None), ("throw", throw, True)):
            if value is not unset:
                raise ValueError(f"{label}: only method='dop853' (the ensemble engine) takes "
                                 f"{label}=; got method {info.name!r}")
    t0 = finite_float("t0", t0)
    if ensemble and z0.ndim == 2 and np.ndim(t_end) == 1:
        t_end = _member_ends(t_end, t0, z0.shape[0])
    else:
        t_end = finite_float("t_end", t_end)
        if t_end <= t0:
            raise ValueError(f"t_end: expected a finite time greater than t0={t0}; got {t_end}")
    if n_save is not None and (int(n_save) != n_save or n_save < 1):
        raise ValueError(f"n_save: expected a positive integer; got {n_save!r}")
    if dt is not None:
        dt = _positive_finite("dt", dt)
    obs = _check_observables(system, z0, observables)
    if not isinstance(save_states, bool):
        raise ValueError(f"save_states: expected True or False; got {save_states!r}")
    if event is not None and not callable(event):
        raise ValueError(f"event: expected a function (t, z, system) -> bool; got {event!r}")
    # a split scheme whose every sub-step is the caller's flow never evaluates the field: H and
    # S at the start are checked on the run's first row instead (no program of their own)
    flows_only = info.family == "discrete-gradient" and _caller_flows_only(system, dg_config)
    if members is None:
        f0 = None if flows_only else _check_initial_values(system, z0)
    else:
        f0 = np.stack([_check_initial_values(s, z) for s, z in zip(members, z0)])
    # an event may stop an ensemble run long before t_end: its rate says nothing then
    explicit = info.family != "discrete-gradient" and not info.implicit and adaptive is not False
    if explicit and not (ensemble and event is not None):
        _check_explicit_rate(system, z0, f0, t0, float(np.max(t_end)), int(max_steps))
    options = {"event": event, "observables": obs, "save_states": save_states,
               "progress": bool(progress)}

    if ensemble:
        for label, bad, why in (("adaptive", adaptive is False, "it is adaptive"),
                                ("progress", bool(progress), "it has no progress meter"),
                                ("save_states", save_states is not True, "it keeps its states")):
            if bad:
                raise ValueError(f"{label}: not an option of method='dop853' ({why}); leave it "
                                 "unset, or use method='dopri8'")
        if monitor is not None and not hasattr(monitor, "update"):
            raise ValueError(f"monitor: expected a metriplectic._ensemble.StepMonitor; got "
                             f"{type(monitor).__name__}")
        if not isinstance(throw, bool):
            raise ValueError(f"throw: expected True or False; got {throw!r}")
        n_save = DEFAULT_N_SAVE if n_save is None else int(n_save)
        return _integrate_ensemble(system, members, z0, t0, t_end, info, dt, rtol, atol,
                                   n_save, max_steps, options, monitor, throw)
    if info.family == "discrete-gradient":
        return _integrate_dg(system, z0, t0, t_end, dt, n_save, info, dg_config, options)
    n_save = DEFAULT_N_SAVE if n_save is None else int(n_save)
    if adaptive is None:
        adaptive = info.adaptive
    if not adaptive and dt is None:
        raise ValueError(f"dt: a fixed-step run of {info.name} needs dt")
    return _integrate_diffrax(system, z0, t0, t_end, info, dt, rtol, atol, n_save, max_steps,
                              bool(adaptive), solver_obj, options)


#: Names a trajectory uses itself (observables may not take them).
_RESERVED = frozenset({"time", "ic", "energy", "entropy", "state", "component"})


def _check_observables(system: MetriplecticSystem, z0: np.ndarray,
                       observables: Any) -> tuple[tuple[str, Callable], ...]:
    """``{name: fn}`` as a tuple of pairs; names must be identifiers not used otherwise."""
    if observables is None:
        return ()
    if not isinstance(observables, Mapping):
        raise ValueError(f"observables: expected a dict {{name: fn(z) -> array}}; "
                         f"got {type(observables).__name__}")
    fields = {k for k, _ in system.layout.fields}
    out = []
    for name, fn in observables.items():
        if not isinstance(name, str) or not name.isidentifier() or name in _RESERVED | fields:
            raise ValueError(
                f"observables: names must be identifiers other than "
                f"{sorted(_RESERVED | fields)}; got {name!r}")
        if not callable(fn):
            raise ValueError(f"observables: {name!r} must be a function fn(z) -> array; "
                             f"got {fn!r}")
        try:
            shape = jax.eval_shape(lambda y, f=fn: jnp.asarray(f(system.unravel(y))),
                                   jax.ShapeDtypeStruct((system.dim,), jnp.float64))
        except Exception as exc:  # noqa: BLE001 - a user function: name it, keep one line
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"observables: {name!r} cannot be traced on a state of "
                             f"{system.layout.describe()}: {first}") from None
        if not jnp.issubdtype(shape.dtype, jnp.number):
            raise ValueError(f"observables: {name!r} must return numbers; got {shape.dtype}")
        out.append((name, fn))
    return tuple(out)


def _diffrax_solver(method: Any) -> Any:
    """A diffrax solver object given as ``method``; anything else is a one-line error."""
    try:
        import diffrax
    except ImportError:  # pragma: no cover - a declared dependency
        diffrax = None
    if diffrax is not None and isinstance(method, diffrax.AbstractSolver):
        return method
    raise TypeError(f"method: expected a method name, metriplectic.DiscreteGradient(...) or a "
                    f"diffrax solver (e.g. diffrax.Tsit5()); got {type(method).__name__}")


def _solver_info(solver: Any) -> Method:
    """Declared properties of a diffrax solver object, from the solver itself."""
    import diffrax

    from .integrators.dg_solver import DiscreteGradientSolver

    if isinstance(solver, DiscreteGradientSolver):
        raise TypeError("method: give the discrete-gradient scheme as "
                        "metriplectic.DiscreteGradient(...) (its step is set by dt)")
    implicit = isinstance(solver, diffrax.AbstractImplicitSolver)
    adaptive = isinstance(solver, diffrax.AbstractAdaptiveSolver)
    try:
        order = int(solver.order(None) or 0)
    except Exception:  # noqa: BLE001 - an order that needs the terms
        order = 0
    name = type(solver).__name__
    return Method(name.lower(), "diffrax", order, adaptive, implicit, False, False,
                  f"diffrax.{name} (given as an object)")


def _initial_values(system: MetriplecticSystem, z0: jax.Array) -> tuple:
    return system.H(z0), system.S(z0), system.vector_field(z0)


def _caller_flows_only(system: MetriplecticSystem, config: Any) -> bool:
    """Whether every sub-step of the split scheme ``config`` is a flow the caller gave (the
    engine then never evaluates J, G or the gradients)."""
    from .integrators.dg_scheme import _substeps, split_name

    if config is None or split_name(config.split) is False:
        return False
    flows = {"hamiltonian": config.hamiltonian_flow, "metric": config.metric_flow}
    return all(flows[part] is not None for part, _ in _substeps(system, config.split))


def _check_initial_values(system: MetriplecticSystem, z0: np.ndarray,
                          start: tuple | None = None) -> np.ndarray | None:
    """H, S and the field must be finite at the start; if not, name the inputs behind it.

    Returns the field at ``z0`` (for :func:`_check_explicit_rate`). ``start``: ``(H, S)`` at
    ``z0`` already evaluated (the first row of a run whose scheme never uses the field),
    checked without the field.
    """
    from ._cache import call_on_system
    from .validation import raise_non_finite

    if start is None:
        # one compiled (and cached) program: evaluated op by op, the field costs dozens of
        # compiles
        H, S, f = call_on_system("initial-values", _initial_values, system, np.asarray(z0))
    else:
        (H, S), f = start, None
    inputs = {"z0": z0, **{k: np.asarray(v) for k, v in system.params.items()}}
    checks = (("H(z0)", H), ("S(z0)", S)) + ((("the vector field at z0", f),) if f is not None
                                              else ())
    for label, value in checks:
        if not np.all(np.isfinite(np.asarray(value))):
            raise_non_finite(label, inputs, blame="z0",
                             advice="choose inputs where the energy, the entropy and the field "
                             "are finite")
    return None if f is None else np.asarray(f)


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
    adaptive: bool,
    solver_obj: Any,
    options: dict[str, Any],
) -> Trajectory:
    rtol = DEFAULT_RTOL if rtol is None else _positive_finite("rtol", rtol)
    atol = DEFAULT_ATOL if atol is None else _positive_finite("atol", atol)
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps: expected a positive integer; got {max_steps!r}")
    ts = _save_times(t0, t_end, n_save)
    event = options["event"]
    max_steps = int(max_steps)
    # the step limit of the program is a bucket (nearby limits share it), the caller's limit is
    # checked below; the tolerances and the step are inputs of the program: one compilation
    # serves every rtol, atol, dt, t_end and (within a bucket of rows) n_save of a study
    plan = _Plan(kind="diffrax", method=info.name, max_steps=bucket(max_steps), event=event,
                 observables=options["observables"], save_states=options["save_states"],
                 progress=options["progress"], info=info if solver_obj is None else None,
                 solver=solver_obj, adaptive=adaptive, has_dt0=dt is not None)
    dyn = (np.float64(rtol), np.float64(atol)) + (() if dt is None else (np.float64(dt),))
    solved = _solve(system, z0, ts, plan, dyn=dyn)
    steps_made = np.atleast_1d(solved.steps)
    over = steps_made > max_steps  # would have stopped at the caller's limit
    failed = np.atleast_1d(solved.failed) | over
    if np.any(failed):
        idx = int(np.argmax(failed))
        t_stop = float(np.atleast_1d(solved.t_final)[idx])
        steps = int(steps_made[idx])
        hint = (
            f"increase max_steps (now {max_steps}), loosen rtol, or use an implicit method "
            "(kvaerno5) if the system is stiff"
            if adaptive else "reduce dt (the fixed step was too large for this method)"
        )
        where = (f"needed more than max_steps = {max_steps} steps to reach t_end={t_end:.6g}"
                 if over[idx] else
                 f"stopped at t={t_stop:.6g} before t_end={t_end:.6g} after {steps} steps")
        raise IntegrationError(f"{info.name} {where} (initial condition {idx}): {hint}")
    times, series, z_end = _cut_rows(solved, ts, event is not None, t_end, z0.ndim == 2,
                                     drop_last=True)
    out_stats: dict[str, Any] = {
        "steps": solved.steps.tolist(),
        "accepted_steps": solved.accepted.tolist(),
        "rejected_steps": solved.rejected.tolist(),
        "rtol": rtol,
        "atol": atol,
        "t_final": solved.t_final.tolist(),
    }
    if info.rhs_per_step is not None:
        # every attempted step costs the tableau's new stages (FSAL), plus the first evaluation
        out_stats["rhs_evaluations"] = (info.rhs_per_step * solved.steps + 1).tolist()
    else:
        # an implicit solver's evaluations depend on its Newton iterations, which diffrax does
        # not report; say so rather than guess
        out_stats["rhs_evaluations"] = None
        out_stats["rhs_evaluations_note"] = "not reported by diffrax for implicit solvers"
    if event is not None and z_end is not None:
        out_stats["z_final"] = z_end.tolist()
    out_stats.update(solved.timing or {})
    return _trajectory(system, info.name, times, series, out_stats, solved.z_end)


def _member_ends(t_end: Any, t0: float, n_members: int) -> np.ndarray:
    """One end time per member ``(B,)``, each finite and after ``t0``."""
    try:
        ends = np.asarray(t_end, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"t_end: expected a time or one per member; got {t_end!r}") from None
    if ends.shape != (n_members,) or not np.all(np.isfinite(ends)) or np.any(ends <= t0):
        raise ValueError(f"t_end: expected one finite time greater than t0={t0} per member, "
                         f"shape ({n_members},); got shape {ends.shape}")
    return ends


def _integrate_ensemble(
    system: MetriplecticSystem,
    members: list[MetriplecticSystem] | None,
    z0: np.ndarray,
    t0: float,
    t_end: float | np.ndarray,
    info: Method,
    dt: float | None,
    rtol: float | None,
    atol: float | None,
    n_save: int,
    max_steps: int,
    options: dict[str, Any],
    monitor: Any,
    throw: bool,
) -> Trajectory:
    r"""The ensemble engine (:func:`metriplectic._ensemble.run_members`) on a batch (or one
    state as a batch of one): the save grid of every method for one ``t_end``; with one per
    member, member :math:`b` saves at :math:`t_0 + (t_{\mathrm{end},b} - t_0)\,k/n_\mathrm{save}`,
    :math:`k = 0..n_\mathrm{save}`, its last time exactly its ``t_end``."""
    from ._ensemble import STATUS, run_members

    rtol = DEFAULT_RTOL if rtol is None else _positive_finite("rtol", rtol)
    atol = DEFAULT_ATOL if atol is None else _positive_finite("atol", atol)
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps: expected a positive integer; got {max_steps!r}")
    max_steps = int(min(max_steps, np.iinfo(np.int32).max))
    batched = z0.ndim == 2
    Z0 = z0 if batched else z0[None]
    n_members = Z0.shape[0]
    ends = np.broadcast_to(np.asarray(t_end, dtype=np.float64), (n_members,))
    span = ends - t0
    if np.ndim(t_end) == 1:  # each member's own grid
        frac = np.linspace(0.0, 1.0, n_save + 1)
        frac[-1] = 1.0
        times = t0 + span[:, None] * frac[None, :]
    else:  # the grid of every method
        times = np.broadcast_to(_save_times(t0, float(t_end), n_save), (n_members, n_save + 1))
    grid = times[:, 1:] - t0  # the engine counts time from t0
    grid[:, -1] = span
    # the saved rows are padded to a bucket (copies of the end time, never stepped to): runs of
    # nearby n_save share one program; tolerances, t0, t_end and max_steps are its inputs
    n_pad = bucket(n_save) - n_save
    if n_pad:
        grid = np.concatenate([grid, np.repeat(grid[:, -1:], n_pad, axis=1)], axis=1)
    event = options["event"]
    out = run_members(system if members is None else members, Z0, grid, n_save, t0, rtol=rtol,
                      atol=atol, max_steps=max_steps, first_step=dt, event=event,
                      monitor=monitor,
                      observables=options["observables"])
    status = out["status"]
    failed = status >= 2
    if throw and np.any(failed):
        idx = int(np.argmax(failed))
        where = (f"needed more than max_steps = {max_steps} steps to reach "
                 f"t_end={ends[idx]:.6g}" if status[idx] == 2 else
                 f"stopped at t={t0 + out['t_final'][idx]:.6g} before t_end={ends[idx]:.6g}: "
                 f"{STATUS[int(status[idx])]}")
        raise IntegrationError(f"{info.name} {where} (initial condition {idx}): increase "
                               "max_steps, loosen rtol, or use an implicit method (kvaerno5) "
                               "if the system is stiff")
    rows = slice(0, n_save + 1)
    series = {"z": out["zs"][:, rows], "H": out["H"][:, rows], "S": out["S"][:, rows],
              **{k: v[:, rows] for k, v in out.items() if k.startswith("obs:")}}
    t_final = t0 + out["t_final"]
    if not batched:
        series = {k: v[0] for k, v in series.items()}
        if event is not None:  # cut at the stop, the stop's state its last row
            keep = np.isfinite(series["H"])
            stop = {"z": out["z_final"][0], "H": out["H_final"][0], "S": out["S_final"][0],
                    **{k: out[k + "_final"][0] for k in series if k.startswith("obs:")}}
            series = {k: v[keep] for k, v in series.items()}
            times = times[:, keep]
            if times[0, -1] != t_final[0]:
                series = {k: np.concatenate([v, np.asarray(stop[k])[None]])
                          for k, v in series.items()}
                times = np.concatenate([times, t_final[:, None]], axis=1)
    per = (lambda a: a.tolist()) if batched else (lambda a: a[0].item())
    stats: dict[str, Any] = {
        "steps": per(out["steps"]), "accepted_steps": per(out["accepted"]),
        "rejected_steps": per(out["rejected"]), "rtol": rtol, "atol": atol,
        "t_final": per(t_final), "status": per(status),
        "rhs_evaluations": per(out["evaluations"]),
    }
    if event is not None:
        stats["z_final"] = out["z_final"].tolist() if batched else out["z_final"][0].tolist()
    if monitor is not None:
        stats["monitor"] = out["monitor"]
    ts = times if np.ndim(t_end) == 1 else times[0]
    traj = _trajectory(system, info.name, ts, series, stats)
    if members is not None:
        traj.params = {k: [np.asarray(m.params[k]).tolist() for m in members]
                       for k in system.params}
    return traj


def _trajectory(system: MetriplecticSystem, method: str, ts: np.ndarray,
                series: dict[str, np.ndarray], stats: dict[str, Any],
                z_end: np.ndarray | None = None) -> Trajectory:
    """The result; ``z_end``: the end state of a run that saved no states (``Trajectory.z_final``
    then returns it)."""
    return Trajectory(
        t=ts,
        z=series.get("z"),
        energy=np.asarray(series["H"]),
        entropy=np.asarray(series["S"]),
        names=system.names,
        layout=system.layout,
        method=method,
        system=system.name,
        params={k: np.asarray(v).tolist() for k, v in system.params.items()},
        stats=stats,
        observables={k[4:]: v for k, v in series.items() if k.startswith("obs:")},
        z_end=None if "z" in series or z_end is None else np.asarray(z_end),
    )


def _integrate_dg(
    system: MetriplecticSystem,
    z0: np.ndarray,
    t0: float,
    t_end: float,
    dt: float | None,
    n_save: int | None,
    info: Method,
    config: Any,
    options: dict[str, Any],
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
        n_save = largest_divisor(n_steps, DEFAULT_N_SAVE)
    if n_steps % n_save:
        divisors = [d for d in range(1, min(n_steps, 2000) + 1) if n_steps % d == 0]
        near = min(divisors, key=lambda d: abs(d - n_save))
        raise ValueError(
            f"n_save: must divide the number of steps ({n_steps}) of the fixed-step scheme; "
            f"got {n_save}, nearest valid {near}"
        )
    dt_exact = (t_end - t0) / n_steps
    save_every = n_steps // n_save
    cfg = discrete_gradient._Config.make(**config.options())
    event = options["event"]
    check_start = None
    if _caller_flows_only(system, config):
        def check_start(H: np.ndarray, S: np.ndarray) -> None:
            _check_initial_values(system, z0, start=(H[..., 0], S[..., 0]))

    run = discrete_gradient.run_scheme(
        system, z0, t0, dt_exact, n_steps, save_every, cfg, event=event,
        observables=options["observables"], save_states=options["save_states"],
        progress=options["progress"], check_start=check_start,
    )
    ts = run.ts.copy()
    ts[-1] = t_end  # the end the caller asked for, not t0 + n_steps dt (equal to rounding)
    solved = run.solved
    times, series, z_end = _cut_rows(solved, ts, event is not None, t_end, z0.ndim == 2,
                                     drop_last=True)
    if event is None:
        times = ts
    stats = {k: (np.asarray(v).tolist() if not isinstance(v, (int, float)) else v)
             for k, v in dict(run.stats).items()}
    stats["dt"] = dt_exact
    stats.update(solved.timing or {})  # the compiled program's run, without compiling it
    if event is not None:
        stats["t_final"] = solved.t_final.tolist()
        if z_end is not None:
            stats["z_final"] = z_end.tolist()
    return _trajectory(system, config.name, times, series, stats, solved.z_end)
