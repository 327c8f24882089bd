r"""The discrete-gradient step as a :class:`diffrax.AbstractSolver`.

:class:`DiscreteGradientSolver` makes one step of the scheme of
:mod:`metriplectic.integrators.discrete_gradient` (or of its Strang splitting) from
:math:`t_0` to :math:`t_1`, so that :func:`diffrax.diffeqsolve` drives it like any other solver,
with a :class:`diffrax.ConstantStepSize` controller: the same events, saving and errors as the
Runge-Kutta methods. The system reaches the solver as the ``args`` of the
:class:`diffrax.ODETerm` (the term's vector field is the system's field, used only by ``func``);
the step uses the system's :math:`J`, :math:`G`, :math:`H` and :math:`S` directly.

**Step size.** The scheme is run with the nominal step ``dt`` whenever :math:`t_1 - t_0` equals it
to rounding (the times of :class:`diffrax.ConstantStepSize` are :math:`t_0 + k(t_1 - t_0)/n`,
whose differences scatter by an ulp), so every step of a run uses one and the same
:math:`\Delta t`, as a fixed-step scheme should; any other interval is stepped as given.

**State.** The solver state carries the Newton counters of the run (iterations, their largest
count on one step, Krylov steps, the largest accepted residual, stagnated steps) and, for the
first step whose Newton iteration fails, its index, status, residual, last correction and
iteration count. Such a step returns :data:`diffrax.RESULTS.nonlinear_max_steps_reached` (no
convergence within ``max_newton`` iterations) or :data:`diffrax.RESULTS.nonlinear_divergence`
(a non-finite iterate), which ends the solve, and keeps the last good state;
:func:`metriplectic.integrate` turns it into a one-line
:class:`~metriplectic.integrators.discrete_gradient.NewtonConvergenceError`.

This module imports diffrax; it is loaded only when a solve is traced, never on a cached run.
"""

from __future__ import annotations

from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from . import dg_scheme as dg

__all__ = ["DiscreteGradientSolver", "StepEndInterpolation"]

#: :math:`t_1 - t_0` within this many ulps of ``|t|`` of the nominal step is the nominal step.
_STEP_ULPS = 64.0


class StepEndInterpolation(diffrax.LocalLinearInterpolation):
    r"""Linear interpolation over one step that is *exact* at the step's ends.

    The scheme's states are those at the ends of its steps; a save time within
    :data:`_STEP_ULPS` ulps of an end (the save grid :math:`t_0 + k\,m\,\Delta t` and the step
    times of :class:`diffrax.ConstantStepSize` differ by rounding only) gets that end's state
    bit for bit, not :math:`y_0 + 1\cdot(y_1 - y_0)`. Between the ends it is linear.
    """

    def evaluate(self, t0: Any, t1: Any = None, left: bool = True) -> Any:
        if t1 is not None:
            return self.evaluate(t1, left=left) - self.evaluate(t0, left=left)
        linear = super().evaluate(t0, left=left)
        scale = _STEP_ULPS * dg._EPS * jnp.maximum(jnp.abs(self.t0), jnp.abs(self.t1))
        return jnp.where(jnp.abs(t0 - self.t1) <= scale, self.y1,
                         jnp.where(jnp.abs(t0 - self.t0) <= scale, self.y0, linear))


class DiscreteGradientSolver(diffrax.AbstractSolver):
    r"""One discrete-gradient step per solver step (order 2, fixed step, implicit).

    ``dt``: the nominal step; ``newton_tol``, ``max_newton``: the Newton tolerance and iteration
    limit (arrays, so that one compiled solve serves every value); ``linear``: the linear solver
    and the split flag (static); ``enforce``: the discrete degeneracies (``False`` only for a
    negative control).

    ``save_fn(y, args)`` (static), ``save_rows`` (static) and ``save_every`` (traced): the
    solver saves the run itself, ``save_fn`` of the start and of every ``save_every``-th step
    end into the first rows of a buffer of ``save_rows`` rows in its state (``"rows"``). A
    fixed-step scheme's saved states are step ends, so this gives the rows diffrax's save loop
    would (its interpolation is exact at step ends) from one call site of ``save_fn`` in the
    step, with neither diffrax's per-step save loop nor its copy of the save function for
    :math:`t_0 = t_1`, which a run with :math:`t_1 > t_0` never takes but compiles.
    """

    dt: jax.Array
    newton_tol: jax.Array
    max_newton: jax.Array
    linear: dg._Linear = eqx.field(static=True)
    enforce: bool = eqx.field(static=True, default=True)
    save_fn: Any = eqx.field(static=True, default=None)
    save_rows: int = eqx.field(static=True, default=0)
    save_every: Any = None

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = StepEndInterpolation

    def order(self, terms: Any) -> int:
        return 2

    def init(self, terms: Any, t0: Any, t1: Any, y0: jax.Array, args: Any) -> dict:
        st = dg._initial_stats()
        if self.linear.extrapolate and not self.linear.split:
            # the last increments, for the starting iterate (dg._extrapolated_guess), and the
            # count of equal steps behind them
            st.update(increments=tuple(jnp.zeros_like(y0)
                                       for _ in range(self.linear.extrapolate)),
                      equal=jnp.asarray(0))
        if self.save_fn is not None:
            shape = jax.eval_shape(self.save_fn, y0, args)
            st.update(rows=jax.tree_util.tree_map(
                lambda s: jnp.zeros((self.save_rows,) + s.shape, s.dtype), shape),
                row=jnp.asarray(0))
        return st

    def step(self, terms: Any, t0: Any, t1: Any, y0: jax.Array, args: Any, solver_state: dict,
             made_jump: Any) -> tuple:
        system = args
        interval = t1 - t0
        near = jnp.abs(interval - self.dt) <= _STEP_ULPS * dg._EPS * jnp.maximum(
            jnp.maximum(jnp.abs(t0), jnp.abs(t1)), jnp.abs(self.dt))
        dt = jnp.where(near, self.dt, interval)
        st = solver_state
        extrapolate = "increments" in st
        guess = None
        if extrapolate:
            equal = jnp.where(near, st["equal"], 0)
            guess = dg._extrapolated_guess(system, y0, dt, st["increments"], equal,
                                           equal >= 2)
        z1, info = dg._step(system, y0, dt, self.newton_tol, self.max_newton, self.enforce,
                            self.linear, guess)
        ok = (info.status == dg._CONVERGED) | (info.status == dg._STAGNATED)
        new_fail = ~ok
        st = {
            "step": st["step"] + jnp.where(new_fail, 0, 1),
            "iterations": st["iterations"] + info.iterations,
            "iterations_max": jnp.maximum(st["iterations_max"], info.iterations),
            "krylov": st["krylov"] + info.krylov,
            "krylov_max": jnp.maximum(st["krylov_max"], info.krylov),
            "residual_max": jnp.where(
                ok, jnp.maximum(st["residual_max"], info.residual), st["residual_max"]
            ),
            "stagnated": st["stagnated"] + (info.status == dg._STAGNATED).astype(
                st["step"].dtype),
            "fail_step": jnp.where(new_fail, st["step"], st["fail_step"]),
            "fail_status": jnp.where(new_fail, info.status, st["fail_status"]),
            "fail_residual": jnp.where(new_fail, info.residual, st["fail_residual"]),
            "fail_correction": jnp.where(new_fail, info.correction, st["fail_correction"]),
            "fail_iterations": jnp.where(new_fail, info.iterations, st["fail_iterations"]),
        }
        result = diffrax.RESULTS.where(
            new_fail,
            diffrax.RESULTS.where(info.status == dg._NONFINITE,
                                  diffrax.RESULTS.nonlinear_divergence,
                                  diffrax.RESULTS.nonlinear_max_steps_reached),
            diffrax.RESULTS.successful,
        )
        # a failed step keeps the last good state
        y1 = jnp.where(new_fail, y0, z1)
        if self.save_fn is not None:
            st.update(self._saved(solver_state, y0, y1, ~new_fail, st["step"], args))
        if extrapolate:
            ds = solver_state["increments"]
            st.update(increments=(y1 - y0,) + ds[:-1],
                      equal=jnp.where(near & ~new_fail, equal + 1, 0))
        return y1, None, {"y0": y0, "y1": y1}, st, result

    def _saved(self, solver_state: dict, y0: jax.Array, y1: jax.Array, ok: Any, steps: Any,
               args: Any) -> dict:
        """The rows after one step: the start's row on the first step, then the new state's
        when this successful step is the ``save_every``-th since the last saved one (one
        loop of at most two rows, one call site of ``save_fn``)."""
        row = solver_state["row"]
        first = row == 0
        due = ok & (steps % self.save_every == 0)
        count = first.astype(row.dtype) + due.astype(row.dtype)

        def body(i: Any, carry: tuple) -> tuple:
            rows, r = carry
            y = jnp.where((i == 0) & first, y0, y1)
            vals = self.save_fn(y, args)
            rows = jax.tree_util.tree_map(
                lambda buf, v: jax.lax.dynamic_update_index_in_dim(buf, v, r, 0), rows, vals)
            return rows, r + 1

        rows, row = jax.lax.fori_loop(0, count, body, (solver_state["rows"], row))
        return {"rows": rows, "row": row}

    def func(self, terms: Any, t0: Any, y0: jax.Array, args: Any) -> Any:
        return terms.vf(t0, y0, args)
