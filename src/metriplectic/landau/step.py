r"""Time stepping for the particle Landau system :math:`\dot v = \mathsf G(v)\nabla S(v)`.

**Discrete gradient** (Gonzalez 1996; in metriplectic form Öttinger 2018): one step
:math:`v^0 \mapsto v^1` solves

.. math::

    R(v^1) = v^1 - v^0 - \Delta t\, \mathsf G(\bar v)\, \bar\nabla S(v^0, v^1) = 0,
    \qquad \bar v = \tfrac12 (v^0 + v^1),

    \bar\nabla S = \nabla S(\bar v)
      + \frac{S(v^1) - S(v^0) - \nabla S(\bar v)\cdot\Delta v}{\Delta v\cdot W\Delta v}\,W\Delta v,
    \qquad \Delta v = v^1 - v^0, \quad W = \operatorname{diag}(w_i).

Then :math:`S(v^1) - S(v^0) = \bar\nabla S\cdot\Delta v = \Delta t\,\bar\nabla S\cdot\mathsf
G(\bar v)\bar\nabla S \ge 0` because :math:`\mathsf G` is positive semi-definite. Since
:math:`H = \sum_i w_i |v_i|^2/2` is quadratic, :math:`H(v^1) - H(v^0) = \sum_i w_i \bar v_i
\cdot\Delta v_i = \nabla H(\bar v)\cdot\Delta v = \Delta t\, \bar\nabla S\cdot\mathsf G(\bar v)
\nabla H(\bar v) = 0` (:math:`\mathsf G` is symmetric and :math:`\mathsf G(\bar v)\nabla H(\bar
v) = 0` from :math:`A(z)z = 0` at the midpoint velocities), and :math:`\sum_i w_i \Delta v_i = 0`
because the pair sum is antisymmetric in :math:`(i, j)`. Both hold whatever the entropy gradient
is: only the solve's residual and rounding remain.

The fixed-point iteration :math:`v^1 \leftarrow v^0 + \Delta t\,\mathsf G\bar\nabla S` converges
only while :math:`\Delta t` times the Lipschitz constant of the right side is below one; the BKW
set-up at :math:`\Delta t = 0.01` is beyond that (the tail particles, where
:math:`\log\tilde f` is steep, set it). Newton-Krylov is used instead: each Newton correction
solves :math:`R'(v^1)\,\delta = -R(v^1)` by restarted GMRES on Jacobian-vector products
(:func:`jax.jvp` of :math:`R`, recomputed per product so that memory stays O(N)), starting from
the explicit Euler predictor, until the correction is at the rounding level of :math:`v`.

**Explicit methods** (diffrax, fixed step) integrate the same vector field; any Runge-Kutta method
keeps the linear invariants (mass, momentum) but not the quadratic energy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from .._jax import enable_x64

enable_x64()

__all__ = ["EXPLICIT", "dg_residual", "make_dg_advance", "solve_explicit"]

#: explicit diffrax solvers offered by name (fixed step ``dt``)
EXPLICIT = {"euler": "Euler", "heun": "Heun", "midpoint": "Midpoint", "tsit5": "Tsit5",
            "dopri5": "Dopri5"}

Apply = Callable[[jax.Array, jax.Array], jax.Array]


def discrete_gradient(S: Callable, grad_S: Callable, v0: jax.Array, v1: jax.Array,
                      w: jax.Array) -> jax.Array:
    r"""Gonzalez's midpoint discrete gradient in the metric :math:`W = \operatorname{diag}(w)`,

    .. math::

        \bar\nabla S = \nabla S(\bar v)
          + \frac{S(v^1) - S(v^0) - \nabla S(\bar v)\cdot\Delta v}{\Delta v\cdot W\Delta v}
            \,W\Delta v,

    so that :math:`\bar\nabla S\cdot\Delta v = S(v^1) - S(v^0)` exactly. The weighted form
    matters: the metric divides particle ``i``'s gradient by :math:`w_i`, and with the
    Euclidean form the rounding of the scalar coefficient would be divided by the tail weights
    (:math:`10^{-12}` and less in the BKW set-up), which makes the residual too noisy for
    Newton below :math:`10^{-8}`; here that particle sees :math:`\mathrm{coef}\,\Delta v_i`.
    """
    dv = v1 - v0
    g = grad_S(0.5 * (v0 + v1))
    wdv = w[:, None] * dv
    nn = jnp.sum(wdv * dv)
    safe = jnp.where(nn > 0, nn, 1.0)
    coef = jnp.where(nn > 0, (S(v1) - S(v0) - jnp.sum(g * dv)) / safe, 0.0)
    return g + coef * wdv


def dg_residual(apply_G: Apply, S: Callable, grad_S: Callable, w: jax.Array, v0: jax.Array,
                v1: jax.Array, dt: jax.Array) -> jax.Array:
    """:math:`R(v^1) = v^1 - v^0 - \\Delta t\\, G(\\bar v)\\bar\\nabla S(v^0, v^1)`."""
    return v1 - v0 - dt * apply_G(0.5 * (v0 + v1), discrete_gradient(S, grad_S, v0, v1, w))


def make_dg_advance(apply_G: Apply, S: Callable, H: Callable, P: Callable, w: jax.Array, *,
                    max_newton: int = 10, gmres_tol: float = 1e-8, restart: int = 30,
                    gmres_restarts: int = 4, solve_method: str = "incremental"
                    ) -> Callable[..., Any]:
    r"""A compiled ``advance(v, dt, k) -> (v, stats)`` taking ``k`` discrete-gradient steps.

    ``stats`` holds, over those steps: ``newton`` (total Newton corrections), ``newton_max``,
    ``delta_max`` (largest final correction in the energy norm
    :math:`\lVert x\rVert_W = (\sum_i w_i|x_i|^2)^{1/2}`, relative to that of :math:`v`; the
    norm that bounds the energy error, while the tail particles of weight
    :math:`10^{-12}` may keep a larger, harmless, unweighted residual), ``dS_min`` (smallest
    entropy increment), ``dH_max`` and ``dP_max`` (largest per-step change of :math:`H` and of
    any momentum component).
    """
    grad_S = jax.grad(S)

    def wnorm(x):  # the energy norm sqrt(sum_i w_i |x_i|^2)
        return jnp.sqrt(jnp.sum(w[:, None] * x * x))

    def step(v0, dt):
        R = lambda v1: dg_residual(apply_G, S, grad_S, w, v0, v1, dt)  # noqa: E731
        scale = wnorm(v0)
        tol = 4.0 * jnp.finfo(v0.dtype).eps * scale

        def cond(c):
            _, it, dn, prev = c
            # stop at the rounding level, or once corrections no longer shrink near it
            stalled = (it > 2) & (dn > 0.5 * prev) & (dn < 1e-11 * scale)
            return (it < max_newton) & (dn > tol) & ~stalled

        def body(c):
            v1, it, dn, _ = c
            r = R(v1)
            delta, _ = jax.scipy.sparse.linalg.gmres(
                lambda t: jax.jvp(R, (v1,), (t,))[1], -r, tol=gmres_tol, atol=0.0,
                restart=restart, maxiter=gmres_restarts, solve_method=solve_method)
            return v1 + delta, it + 1, wnorm(delta), dn

        pred = v0 + dt * apply_G(v0, grad_S(v0))
        inf = jnp.asarray(jnp.inf, v0.dtype)
        v1, it, dn, _ = jax.lax.while_loop(cond, body, (pred, 0, inf, inf))
        return v1, it, dn / scale

    def advance(v, dt, k):
        def body(_, c):
            v, st = c
            v1, it, drel = step(v, dt)
            st = {
                "newton": st["newton"] + it,
                "newton_max": jnp.maximum(st["newton_max"], it),
                "delta_max": jnp.maximum(st["delta_max"], drel),
                "dS_min": jnp.minimum(st["dS_min"], S(v1) - S(v)),
                "dH_max": jnp.maximum(st["dH_max"], jnp.abs(H(v1) - H(v))),
                "dP_max": jnp.maximum(st["dP_max"], jnp.max(jnp.abs(P(v1) - P(v)))),
            }
            return v1, st

        zero = jnp.zeros((), v.dtype)
        st0 = {"newton": 0, "newton_max": 0, "delta_max": zero, "dS_min": jnp.asarray(jnp.inf),
               "dH_max": zero, "dP_max": zero}
        return jax.lax.fori_loop(0, k, body, (v, st0))

    return jax.jit(advance)


def solve_explicit(field: Callable[[jax.Array], jax.Array], v0: jax.Array, t0: float,
                   ts: jax.Array, dt: float, method: str) -> jax.Array:
    """Integrate :math:`\\dot v = f(v)` with a fixed-step explicit diffrax solver; the states at
    ``ts`` (shape (T, N, d))."""
    import diffrax

    if method not in EXPLICIT:
        raise ValueError(f"method: unknown explicit method {method!r}; valid: {sorted(EXPLICIT)}")
    solver = getattr(diffrax, EXPLICIT[method])()
    t1 = float(ts[-1])
    n_steps = int(round((t1 - t0) / dt))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: field(y)), solver, t0, t1, dt0=dt, y0=v0,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=n_steps + 2)
    return sol.ys
