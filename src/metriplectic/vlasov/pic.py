r"""Energy-conserving particle-in-cell for 1D electrostatic electrons on an ion background.

Grid: :math:`M` cells of width :math:`\Delta x = L/M` on the periodic interval :math:`[0, L)`,
nodes :math:`x_j = j\Delta x` carry the charge density, edges :math:`x_{j+1/2}` the field.
With :math:`B_1` the hat and :math:`B_2` the quadratic B-spline (unit integral, support 2 and 3),

.. math::

   n_j = \frac{1}{\Delta x}\sum_i w_i B_2\!\Big(\frac{x_j - x_i}{\Delta x}\Big),\qquad
   \frac{E_{j+1/2} - E_{j-1/2}}{\Delta x} = 1 - n_j,\qquad \sum_j E_{j+1/2} = 0,

   H = \sum_i \tfrac12 w_i |v_i|^2 + \tfrac12\Delta x \sum_j E_{j+1/2}^2 .

Because :math:`B_2'(y) = B_1(y + 1/2) - B_1(y - 1/2)`, the flux through edge :math:`j+1/2` over a
step, :math:`\Phi_{j+1/2} = \Delta x^{-1}\sum_i w_i\int_{x_i^n}^{x_i^{n+1}}
B_1((x_{j+1/2} - x)/\Delta x)\,dx`, satisfies the discrete continuity equation
:math:`n_j^{n+1} - n_j^n = -(\Phi_{j+1/2} - \Phi_{j-1/2})/\Delta x` exactly. The step
(implicit midpoint in time, Ampere's law for the field, charge :math:`-1`, mass 1)

.. math::

   x_i^{n+1} = x_i^n + \Delta t\,\bar v_{x,i},\qquad
   E^{n+1}_{j+1/2} = E^n_{j+1/2} + \Phi_{j+1/2} - \overline{\Phi},\qquad
   v_{x,i}^{n+1} = v_{x,i}^n - \Delta t\,\langle \bar E\rangle_i,

with :math:`\bar v = (v^n + v^{n+1})/2`, :math:`\bar E = (E^n + E^{n+1})/2` and
:math:`\langle\bar E\rangle_i` the average of the interpolated field :math:`\sum_j \bar E_{j+1/2}
B_1` along the straight path of particle :math:`i`, then keeps Gauss's law (the field after the
step is the Gauss field of the new positions) and conserves :math:`H` exactly:
:math:`\Delta K = -\Delta x\sum_j \bar E_j \Phi_j = -\Delta W`. The implicit system is solved by
fixed-point iteration to round-off (contraction :math:`\approx (\omega_p\Delta t)^2/4`).
The interpolated field is linear between edges, so the path integrals are exact sums over the
pieces of the path between consecutive edges (midpoint rule on each piece).
References: G. Chen, L. Chacon, D. C. Barnes, J. Comput. Phys. 230 (2011) 7018,
doi:10.1016/j.jcp.2011.05.031; M. Kraus et al., J. Plasma Phys. 83 (2017) 905830401
(GEMPIC), doi:10.1017/S002237781700040X.

Momentum: the grid breaks continuous translation invariance, so the uncorrected total x-momentum
:math:`\sum_i w_i v_{x,i}` is conserved only up to the discretisation (aliasing) error, as in every
grid PIC scheme that conserves energy exactly. The step therefore replaces the forces
:math:`F_i = w_i\langle\bar E\rangle_i` by :math:`\tilde F = F - (\sum_j F_j)\,c` with
:math:`c\cdot\Delta x = 0`, :math:`\sum_i c_i = 1` (:func:`momentum_correction`): the work
:math:`\sum_i\tilde F_i\Delta x_i = \sum_i F_i\Delta x_i` and hence the energy balance are
unchanged, and :math:`\sum_i w_i\Delta v_{x,i} = -\Delta t\sum_i\tilde F_i = 0`, so the total
x-momentum is conserved to round-off (a discrete gradient preserving a second integral:
R. I. McLachlan, G. R. W. Quispel, N. Robidoux, Phil. Trans. R. Soc. A 357 (1999) 1021,
doi:10.1098/rsta.1999.0363). The y-momentum is untouched by this step.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64

enable_x64()

__all__ = ["Grid", "density", "gauss_field", "field_energy", "kinetic_energy", "mode",
           "hamiltonian_step", "momentum_correction", "segments_needed"]


@dataclass(frozen=True)
class Grid:
    """Periodic grid of ``cells`` cells on ``[0, length)``."""

    length: float
    cells: int

    @property
    def dx(self) -> float:
        return self.length / self.cells


def _b2_weights(y):
    """Quadratic B-spline weights of the nodes ``jn-1, jn, jn+1`` at offset ``y`` in [-1/2, 1/2]."""
    return (0.5 * (0.5 - y) ** 2, 0.75 - y**2, 0.5 * (0.5 + y) ** 2)


def density(x, w, grid: Grid):
    """Electron density at the nodes, :math:`n_j` (shape ``(M,)``)."""
    s = x / grid.dx
    jn = jnp.round(s)
    y = s - jn
    jn = jn.astype(jnp.int32)
    n = jnp.zeros(grid.cells, dtype=x.dtype)
    for off, b in zip((-1, 0, 1), _b2_weights(y)):
        n = n.at[(jn + off) % grid.cells].add(w * b)
    return n / grid.dx


def gauss_field(x, w, grid: Grid):
    """The mean-free field at the edges solving Gauss's law for the ions-minus-electrons charge."""
    rho = 1.0 - density(x, w, grid)
    e = grid.dx * jnp.cumsum(rho)
    return e - jnp.mean(e)


def field_energy(E, grid: Grid):
    return 0.5 * grid.dx * jnp.sum(E**2)


def kinetic_energy(v, w):
    return 0.5 * jnp.sum(w[:, None] * v**2)


def mode(E, grid: Grid, m: int = 1):
    """Complex Fourier amplitude of the field, :math:`(2/M)\\sum_j E_{j+1/2}e^{-imkx_{j+1/2}}`."""
    xe = (jnp.arange(grid.cells) + 0.5) * grid.dx
    return 2.0 / grid.cells * jnp.sum(E * jnp.exp(-2j * jnp.pi * m * xe / grid.length))


def segments_needed(vmax: float, dt: float, grid: Grid, margin: float = 1.5) -> int:
    """Static number of path pieces: a path of ``d`` cells meets at most ``ceil(d) + 1`` pieces."""
    return int(np.ceil(margin * abs(dt) * vmax / grid.dx)) + 2


def _pieces(sa, sb, nseg: int):
    """Pieces of the paths ``sa -> sb`` (edge units) between consecutive integers: left edge index,
    fraction of the piece midpoint in its cell, length, direction, total length."""
    lo = jnp.minimum(sa, sb)
    hi = jnp.maximum(sa, sb)
    m0 = jnp.floor(lo)
    r = jnp.arange(nseg, dtype=sa.dtype)
    cell = m0[:, None] + r[None, :]
    seg_lo = jnp.maximum(lo[:, None], cell)
    seg_hi = jnp.minimum(hi[:, None], cell + 1.0)
    length = jnp.maximum(seg_hi - seg_lo, 0.0)
    frac = jnp.clip(0.5 * (seg_lo + seg_hi) - cell, 0.0, 1.0)
    sign = jnp.where(sb >= sa, 1.0, -1.0)
    return cell.astype(jnp.int32), frac, length, sign, hi - lo


def _interp(E, s, M):
    m = jnp.floor(s)
    f = s - m
    m = m.astype(jnp.int32)
    return (1 - f) * E[m % M] + f * E[(m + 1) % M]


def momentum_correction(F, d, w):
    r"""The part :math:`(\sum_j F_j)\,c` to subtract from the forces ``F`` so that they sum to
    zero without changing their work on the displacements ``d``.

    :math:`c_i = (w_i - \beta d_i)/(\sum w - \beta\sum d)`, :math:`\beta = \sum w d/\sum d^2`,
    satisfies :math:`c\cdot d = 0` and :math:`\sum c = 1`, so :math:`\tilde F = F - (\sum F)c`
    has :math:`\sum\tilde F = 0` and :math:`\tilde F\cdot d = F\cdot d`. Degenerate cases: with
    :math:`d = 0` (no displacement) :math:`c = w/\sum w`; when the denominator vanishes (every
    displacement equal, so that no such :math:`c` exists) no correction is made."""
    W = jnp.sum(w)
    d2 = jnp.sum(d * d)
    beta = jnp.where(d2 > 0, jnp.sum(w * d) / jnp.where(d2 > 0, d2, 1.0), 0.0)
    den = W - beta * jnp.sum(d)
    ok = jnp.abs(den) > 1e-8 * W
    c = (w - beta * d) / jnp.where(ok, den, 1.0)
    return jnp.where(ok, jnp.sum(F), 0.0) * c


def hamiltonian_step(x, v, E, w, dt, grid: Grid, nseg: int, maxit: int = 60,
                     momentum: bool = True):
    """One energy-conserving step of length ``dt``; returns ``x, v, E, iterations, residual,
    max_cells`` (``max_cells``: the largest path length in cells, which must stay below
    ``nseg - 1``). ``momentum=True`` removes the grid self-force from the particle forces by
    :func:`momentum_correction` (total x-momentum then conserved to round-off, the energy
    balance unchanged); ``momentum=False`` is the uncorrected scheme."""
    M, dx = grid.cells, grid.dx
    sa = x / dx - 0.5
    vx = v[:, 0]

    def solve(vbar):
        sb = sa + dt * vbar / dx
        cell, frac, length, sign, tot = _pieces(sa, sb, nseg)
        wl = (w * sign)[:, None] * length
        phi = jnp.zeros(M, dtype=x.dtype)
        phi = phi.at[cell % M].add(wl * (1 - frac)).at[(cell + 1) % M].add(wl * frac)
        E_new = E + (phi - jnp.mean(phi))
        Eb = 0.5 * (E + E_new)
        Eseg = (1 - frac) * Eb[cell % M] + frac * Eb[(cell + 1) % M]
        ssum = jnp.sum(length, axis=1)
        avg = jnp.where(ssum > 0, jnp.sum(length * Eseg, axis=1) / jnp.where(ssum > 0, ssum, 1.0),
                        _interp(Eb, sa, M))
        if momentum:
            avg = avg - momentum_correction(w * avg, dt * vbar, w) / w
        return vx - 0.5 * dt * avg, E_new, avg, tot

    def cond(c):
        _, err, err_prev, it = c
        return (it < maxit) & (err > 0) & ((err < err_prev) | (it < 3))

    def body(c):
        vbar, err, _, it = c
        new = solve(vbar)[0]
        return new, jnp.max(jnp.abs(new - vbar)), err, it + 1

    vbar0 = vx - 0.5 * dt * _interp(E, sa, M)
    init = (vbar0, jnp.asarray(jnp.inf, x.dtype), jnp.asarray(jnp.inf, x.dtype), 0)
    vbar, err, _, it = jax.lax.while_loop(cond, body, init)
    _, E_new, avg, tot = solve(vbar)
    x_new = jnp.mod(x + dt * vbar, grid.length)
    v_new = v.at[:, 0].set(vx - dt * avg)
    return x_new, v_new, E_new, it, err, jnp.max(tot)
