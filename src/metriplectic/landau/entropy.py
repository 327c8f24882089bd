r"""Regularised entropies of a weighted particle system.

The particles :math:`(v_q, w_q)` define the mollified density

.. math::

    \tilde f(v) = \sum_q w_q\, \psi_\varepsilon(v - v_q), \qquad
    \psi_\varepsilon(v) = (2\pi\varepsilon)^{-d/2} e^{-|v|^2 / (2\varepsilon)},

(:math:`\varepsilon` is the variance of the blob). Two entropies are offered, each the exact
function whose gradient drives the particles (the particle force is obtained from it by
automatic differentiation, so force and entropy can never disagree):

* ``"blob"`` (Carrillo, Hu, Wang & Wu, J. Comput. Phys. X 7, 100066, 2020, arXiv:1910.03080):
  :math:`\tilde f` evaluated on the cell centres :math:`x_g` of a grid with cell volume
  :math:`h^d`,

  .. math::

      S_\mathrm{blob} = -h^d \sum_g \big(\tilde f(x_g)\log\tilde f(x_g) - \tilde f(x_g)\big),
      \qquad
      \frac{\partial S_\mathrm{blob}}{\partial v_i}
        = w_i\, h^d \sum_g \log\tilde f(x_g)\, \nabla\psi_\varepsilon(x_g - v_i).

  The :math:`-\tilde f` term is what makes this the potential of the published force
  :math:`-w_i (\nabla\psi_\varepsilon * \log\tilde f)(v_i)`: on a truncated grid
  :math:`h^d\sum_g \tilde f(x_g)` is not the (constant) mass, and the gradient of
  :math:`-h^d\sum_g \tilde f\log\tilde f` alone adds :math:`-w_i h^d \sum_g\nabla\psi_\varepsilon
  (x_g - v_i)`, which vanishes only far from the edges.
  The Gaussian factorises over the axes of the tensor grid, so :math:`\tilde f` on all
  :math:`n^d` centres is a product of :math:`d` matrices of shape (N, n): :math:`O(N n d)`
  exponentials and one matrix product, no (N, n^d) array.
* ``"particles"`` (Hirvijoki, Plasma Phys. Control. Fusion 63, 044003, 2021): no grid,
  :math:`S_\mathrm{part} = -\sum_i w_i \log\tilde f(v_i)`, a tiled pair sum.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from .kernel import _pad

enable_x64()

__all__ = ["ENTROPIES", "Grid", "blob_density", "blob_entropy", "f_log_f", "make_entropy",
           "particle_density", "particle_entropy"]

ENTROPIES = ("blob", "particles")


@dataclass(frozen=True)
class Grid:
    """A tensor grid of ``n`` cells per axis on ``[lo, hi]^d``; values live at cell centres."""

    lo: float
    hi: float
    n: int
    d: int

    @property
    def h(self) -> float:
        return (self.hi - self.lo) / self.n

    @property
    def volume(self) -> float:
        """Cell volume :math:`h^d`."""
        return self.h ** self.d

    @property
    def centres(self) -> np.ndarray:
        """The ``n`` cell-centre coordinates of one axis."""
        return self.lo + self.h * (np.arange(self.n) + 0.5)

    def points(self) -> np.ndarray:
        """All ``n^d`` cell centres, shape (n^d, d), in C order of the (n,)*d grid."""
        axes = np.meshgrid(*([self.centres] * self.d), indexing="ij")
        return np.stack([a.ravel() for a in axes], axis=1)


def _axis_factors(v: jax.Array, centres: jax.Array, eps: float) -> list[jax.Array]:
    """1-D Gaussian factors :math:`\\phi(x_p - v_{ik})`, one (N, n) array per axis."""
    c = 1.0 / math.sqrt(2.0 * math.pi * eps)
    return [c * jnp.exp(-((centres[None, :] - v[:, k:k + 1]) ** 2) / (2.0 * eps))
            for k in range(v.shape[1])]


def blob_density(v: jax.Array, w: jax.Array, grid: Grid, eps: float) -> jax.Array:
    r""":math:`\tilde f` on the grid's cell centres, shape ``(n,)*d``."""
    P = _axis_factors(v, jnp.asarray(grid.centres), eps)
    if v.shape[1] == 2:
        return (w[:, None] * P[0]).T @ P[1]
    n = grid.n
    # (N, n*n) outer products of the first two axes, then one matrix product with the third
    pq = ((w[:, None] * P[0])[:, :, None] * P[1][:, None, :]).reshape(v.shape[0], n * n)
    return (pq.T @ P[2]).reshape(n, n, n)


def _xlogx(f: jax.Array) -> jax.Array:
    pos = f > 0
    safe = jnp.where(pos, f, 1.0)
    return jnp.where(pos, safe * jnp.log(safe), 0.0)


def blob_entropy(v: jax.Array, w: jax.Array, grid: Grid, eps: float) -> jax.Array:
    r""":math:`S_\mathrm{blob} = -h^d \sum_g (\tilde f_g \log \tilde f_g - \tilde f_g)`."""
    f = blob_density(v, w, grid, eps)
    return -grid.volume * jnp.sum(_xlogx(f) - f)


def f_log_f(v: jax.Array, w: jax.Array, grid: Grid, eps: float) -> jax.Array:
    r""":math:`h^d \sum_g \tilde f_g \log \tilde f_g` (the quantity the literature plots)."""
    return grid.volume * jnp.sum(_xlogx(blob_density(v, w, grid, eps)))


def particle_density(x: jax.Array, v: jax.Array, w: jax.Array, eps: float,
                     tile: int = 256) -> jax.Array:
    r""":math:`\tilde f(x_i) = \sum_q w_q \psi_\varepsilon(x_i - v_q)` at the points ``x``
    (shape (M, d)), summed over blocks of ``tile`` particles (memory O(M tile)); the block
    body is rematerialised in reverse mode, so gradients also stay O(M tile)."""
    d = v.shape[1]
    tile = int(max(1, min(tile, v.shape[0])))
    vb = _pad(v, tile).reshape(-1, tile, d)
    wb = _pad(w, tile).reshape(-1, tile)
    c = (2.0 * math.pi * eps) ** (-0.5 * d)

    @jax.checkpoint
    def block(acc, blk):
        vq, wq = blk
        r2 = sum((x[:, k:k + 1] - vq[None, :, k]) ** 2 for k in range(d))
        return acc + jnp.sum(wq[None, :] * jnp.exp(-r2 / (2.0 * eps)), axis=1), None

    acc, _ = jax.lax.scan(block, jnp.zeros_like(x[:, 0]), (vb, wb))
    return c * acc


def particle_entropy(v: jax.Array, w: jax.Array, eps: float, tile: int = 256) -> jax.Array:
    r""":math:`S_\mathrm{part} = -\sum_i w_i \log \tilde f(v_i)` (Hirvijoki 2021)."""
    return -jnp.sum(w * jnp.log(particle_density(v, v, w, eps, tile)))


def make_entropy(kind: str, w: jax.Array, grid: Grid,
                 eps: float) -> Callable[[jax.Array], jax.Array]:
    """The entropy ``S(v)`` of the named kind (``"blob"`` or ``"particles"``)."""
    if kind == "blob":
        return lambda v: blob_entropy(v, w, grid, eps)
    if kind == "particles":
        return lambda v: particle_entropy(v, w, eps)
    raise ValueError(f"entropy: unknown {kind!r}; valid: {list(ENTROPIES)}")
