r"""Poisson operators that are antisymmetric by construction, and metrics in flux form.

**Skew forms.** An operator assembled as :math:`A - A^\top` (with :math:`A^\top` the adjoint for
the grid pairing) is antisymmetric whatever :math:`A` is, and so is each of

.. math::

    P(f)\,b = -D_x(f\,D_y b) + D_y(f\,D_x b), \qquad \langle a, P(f)b\rangle = \sum f\,(D_xa\,D_yb
    - D_ya\,D_xb)\,\Delta\mu = \int f\,[a, b],

    A_c\,g = -c\,Dg - D(c\,g), \qquad \langle a, A_c g\rangle = -\langle A_c a, g\rangle,

because :math:`D^\top = -D` and pointwise products are symmetric. In the continuum
:math:`P(f)b = [b, f]` with :math:`[a, b] = a_xb_y - a_yb_x`, and :math:`A_c g = -2c\,g_x - c_xg`.
With dealiasing the operator is :math:`\Pi P(f)\Pi`, still antisymmetric (:math:`\Pi` is a
symmetric projector).

**Flux metrics.** For fluxes :math:`\alpha` with linear maps :math:`B_\alpha(h)` (state to flux
fields), their adjoints :math:`B_\alpha(h)^\top` and pointwise weights :math:`W_\alpha \ge 0`,

.. math::

    G(z, h)\,v = \sum_\alpha B_\alpha(h)^\top\big(W_\alpha(z, h)\,B_\alpha(h)\,v\big)

is symmetric and positive semi-definite, and :math:`G(z, h)h = 0` for every :math:`h` as soon as
each :math:`B_\alpha(h)h = 0` (the pattern :math:`B(h)g = h_\sigma Dg_\xi - g_\sigma Dh_\xi`).
Nothing is ever formed as a matrix.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from .grid import Grid1D, Grid2D

__all__ = ["apply_flux_metric", "jacobiator", "poisson_2d", "poisson_2d_rows",
           "poisson_2d_rows_hat", "skew_advection_1d", "skew_part", "linear_skip_zero"]


def poisson_2d(grid: Grid2D, f: jax.Array, b: jax.Array, *, dealias: bool = True) -> jax.Array:
    r""":math:`\Pi P(f)\Pi b` with :math:`P(f)b = -D_x(f D_y b) + D_y(f D_x b)` (
    :math:`= [b, f]` in the continuum), antisymmetric in :math:`b` for every ``f``.

    Six real transforms (one forward, two inverse, two forward, one inverse, the pairs batched):
    the derivatives and projectors act in Fourier space between them, which is the same operator
    as composing :meth:`Grid2D.deriv_x` etc. (an inverse and a forward transform in a row are the
    identity on the spectra of real fields)."""
    return poisson_2d_rows(grid, (b,), ((((f, 0),),)), dealias=dealias)[0]


def poisson_2d_rows(grid: Grid2D, bs: Sequence[jax.Array],
                    rows: Sequence[Sequence[tuple[jax.Array, int]]], *,
                    linear: Sequence[Sequence[tuple[Any, int]]] | None = None,
                    dealias: bool = True) -> list[jax.Array]:
    r"""Sums of brackets sharing their arguments: row :math:`r` is

    .. math::

        \sum_{(f, j)\in\mathrm{rows}[r]} \Pi P(f)\Pi b_j
        + \sum_{(c, j)\in\mathrm{linear}[r]} c\,\Pi D_x\Pi b_j,

    with every :math:`b_j` transformed once and every row transformed back once (batched):
    :math:`1 + 2` transforms per argument and :math:`2 + 1` per row, since
    :math:`\sum_i P(f_i)b_{j_i} = -D_x(\sum_i f_iD_yb_{j_i}) + D_y(\sum_i f_iD_xb_{j_i})`.
    Each term is antisymmetric (:func:`poisson_2d`); ``c`` are scalars."""
    bh = grid.fft(jnp.stack(list(bs)))
    outs = poisson_2d_rows_hat(grid, bh, rows, linear=linear, dealias=dealias)
    back = grid.ifft(jnp.stack(outs))
    return [back[r] for r in range(len(rows))]


def poisson_2d_rows_hat(grid: Grid2D, bh: jax.Array,
                        rows: Sequence[Sequence[tuple[jax.Array, int]]], *,
                        linear: Sequence[Sequence[tuple[Any, int]]] | None = None,
                        dealias: bool = True) -> list[jax.Array]:
    r"""The rows of :func:`poisson_2d_rows` as rfft2 spectra, from the spectra ``bh``
    (``(m, nx, ny//2 + 1)``) of the arguments: :math:`2m` inverse and :math:`2r` forward
    transforms, so that a caller holding the spectra already (a right-hand side that also
    needs them for a linear term) adds its own spectral terms before one inverse transform."""
    m = grid.multipliers()
    kx, ky, mask = m["ikx"], m["iky"], m["mask"]
    if dealias:
        bh = bh * mask
    grads = grid.ifft(jnp.concatenate([bh * kx, bh * ky]))  # (2m, nx, ny): D_x b_j, D_y b_j
    nb = bh.shape[0]
    products = []
    for row in rows:
        qy = sum(f * grads[nb + j] for f, j in row)
        qx = sum(f * grads[j] for f, j in row)
        products += [qy, qx]
    qh = grid.fft(jnp.stack(products))
    outs = []
    for r in range(len(rows)):
        oh = -kx * qh[2 * r] + ky * qh[2 * r + 1]
        for c, j in (linear[r] if linear is not None else ()):
            oh = oh + c * kx * bh[j]
        outs.append(oh * mask if dealias else oh)
    return outs


def linear_skip_zero(fn: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    r"""``fn(z, g)``, linear in ``g``, evaluated only when some leaf of ``g`` is non-zero
    (else the exact zero it would give, of ``zeros_like(g)``'s structure: ``fn`` must map ``g``
    to its own structure). Derivatives stay exact, :math:`d(f(z)g) = f'(z)[dz]\,g + f(z)\,dg`:
    the first term is skipped with ``g`` (a primal), the second is always formed, so a zero
    gradient with a non-zero tangent (linearising about the zero state) is differentiated
    correctly, and the rule transposes (the branch predicate reads primals only)."""

    def nonzero(g: Any) -> jax.Array:
        leaves = jax.tree_util.tree_leaves(g)
        return functools.reduce(jnp.logical_or, [jnp.any(x != 0) for x in leaves])

    def zeros(g: Any) -> Any:
        return jax.tree_util.tree_map(jnp.zeros_like, g)

    @jax.custom_jvp
    def apply(z: Any, g: Any) -> Any:
        return jax.lax.cond(nonzero(g), fn, lambda z, g: zeros(g), z, g)

    @apply.defjvp
    def _jvp(primals: Any, tangents: Any) -> Any:
        z, g = primals
        dz, dg = tangents

        def along_z(z: Any, dz: Any) -> Any:
            return jax.jvp(lambda q: fn(q, g), (z,), (dz,))[1]

        out = apply(z, g)
        t_z = jax.lax.cond(nonzero(g), along_z, lambda z, dz: zeros(g), z, dz)
        t_g = fn(z, dg)
        return out, jax.tree_util.tree_map(jnp.add, t_z, t_g)

    return apply


def skew_advection_1d(grid: Grid1D, c: jax.Array, g: jax.Array) -> jax.Array:
    r""":math:`A_c g = -c\,Dg - D(c\,g)`, antisymmetric for every field ``c``."""
    return -c * grid.deriv(g) - grid.deriv(c * g)


def skew_part(A: Callable[[Any], Any], AT: Callable[[Any], Any]) -> Callable[[Any], Any]:
    r""":math:`v \mapsto \tfrac12(Av - A^\top v)`: the antisymmetric part of :math:`A`, given its
    adjoint for the pairing (works on any pytree state)."""

    def apply(v: Any) -> Any:
        return jax.tree_util.tree_map(lambda a, b: 0.5 * (a - b), A(v), AT(v))

    return apply


Flux = tuple[Callable[[Any], Any], Callable[[Any], Any], Any]


def apply_flux_metric(fluxes: Sequence[Flux], v: Any) -> Any:
    r""":math:`\sum_\alpha B_\alpha^\top(W_\alpha \odot B_\alpha v)` for fluxes
    ``(B, BT, W)``: ``B`` maps the state ``v`` to a flux field (or a pytree of them), ``BT`` is its
    adjoint for the pairings, ``W`` a weight broadcastable against the flux (a pytree of the
    flux's structure, or one array for all of its leaves)."""
    total = None
    for B, BT, W in fluxes:
        flux = B(v)
        if isinstance(W, (jax.Array, float, int)) or hasattr(W, "shape"):
            weighted = jax.tree_util.tree_map(lambda q, W=W: W * q, flux)
        else:
            weighted = jax.tree_util.tree_map(lambda w, q: w * q, W, flux)
        term = BT(weighted)
        total = term if total is None else jax.tree_util.tree_map(jnp.add, total, term)
    if total is None:
        raise ValueError("fluxes: expected at least one (B, BT, W) flux")
    return total


def jacobiator(J: Callable[[Any, Any], Any], pair: Callable[[Any, Any], jax.Array],
               to_variational: Callable[[Any], Any], z: Any, a: Any, b: Any,
               c: Any) -> tuple[float, float]:
    r"""Jacobi defect of a state-dependent Poisson operator on linear functionals
    :math:`F_x(z) = \langle x, z\rangle` (whose gradient is :math:`x`):

    .. math::

        \mathcal J = \sum_{\mathrm{cyc}(a,b,c)} \{F_a, \{F_b, F_c\}\}(z), \qquad
        \{F_x, F_y\}(z) = \langle x, J(z)y\rangle .

    ``J(z, g)`` applies the operator to a variational gradient, ``pair`` is the state pairing,
    ``to_variational`` turns ``jax.grad`` of a functional into its variational gradient. Returns
    ``(|J|, sum of |terms|)``; their ratio is the relative defect (zero for a Poisson bracket).
    """

    args = (J, pair, to_variational, z)
    terms = [float(_nested(*args, a, b, c)), float(_nested(*args, b, c, a)),
             float(_nested(*args, c, a, b))]
    return abs(sum(terms)), sum(abs(t) for t in terms)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _nested(J: Callable, pair: Callable, to_variational: Callable, z: Any, x: Any, y: Any,
            w: Any) -> jax.Array:
    # {F_x, {F_y, F_w}}(z) for linear functionals
    grad = to_variational(jax.grad(lambda q: pair(y, J(q, w)))(z))
    return pair(x, J(z, grad))
