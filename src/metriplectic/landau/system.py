r"""The particle Landau system as the :class:`metriplectic.MetriplecticSystem` that is integrated.

**Particles.** :func:`setup` places one particle per cell centre of the case's box, velocity
:math:`v_i \in \mathbb R^d`, weight :math:`w_i = h^d f_0(v_i) > 0`. In velocities the system is
:math:`\dot v = \mathsf G(v)\nabla_v S`, :math:`J = 0`, :math:`H = \sum_i w_i|v_i|^2/2`, with the
metric :math:`(\mathsf G u)_i = \sum_j w_j A(v_i - v_j)(u_i/w_i - u_j/w_j)` of
:mod:`metriplectic.landau.kernel` and :math:`S` the blob or particle entropy of
:mod:`metriplectic.landau.entropy`.

**The discrete gradient's pairing.** The engine's discrete-gradient step
(:mod:`metriplectic.integrators.dg_scheme`) corrects the midpoint gradient along
:math:`W\Delta v/(\Delta v\cdot W\Delta v)` with the pairing :math:`W = \operatorname{diag}
(w_i)` this system declares (``params["dg_weight"]``, the weights repeated over the
components):

.. math::

    \bar\nabla S = \nabla S(\bar v)
      + \frac{S(v^1) - S(v^0) - \nabla S(\bar v)\cdot\Delta v}{\Delta v\cdot W\Delta v}
        \,W\Delta v,

so that :math:`\bar\nabla S\cdot\Delta v = S(v^1) - S(v^0)` still. The metric divides
particle :math:`i`'s gradient by :math:`w_i`, so the Euclidean correction would put the
rounding of the scalar coefficient, divided by the tail weights (:math:`10^{-12}` in the BKW
set-up, :math:`10^{-40}` for the Coulomb case), into every particle; with :math:`W` that
particle sees :math:`\mathrm{coef}\,\Delta v_i`. The alternative tried and rejected: the
Euclidean correction in mass-weighted coordinates :math:`z = \sqrt w\,v` (the same scheme in
exact arithmetic), whose Newton-Krylov solve in :math:`z` no longer sees the tail particles'
residuals (scaled by :math:`\sqrt{w_i}`) and did not converge on the Coulomb case.

A dense form of :math:`\mathsf G_z` is attached only for small systems (:math:`Nd \le 2000`),
where the structure checks use it; the integration itself is matrix-free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..kinetic_defaults import LANDAU
from ..operators import Operator
from ..system import MetriplecticSystem
from .cases import Case, get_case
from .entropy import (
    ENTROPIES,
    Grid,
    blob_density,
    blob_entropy,
    f_log_f,
    make_entropy,
    particle_entropy,
)
from .kernel import apply_metric

enable_x64()

__all__ = ["LandauProblem", "landau_system", "setup"]

#: largest flat dimension N d for which the dense metric is attached
DENSE_MAX = 2000

#: compiled observables, by problem key (a run of the same set-up reuses them)
_COMPILED: dict[tuple, Any] = {}


@dataclass
class LandauProblem:
    """Particles of one case: initial velocities ``v0`` (N, d), weights ``w``, the grid, eps."""

    case: Case
    n: int
    grid: Grid
    v0: np.ndarray
    w: np.ndarray
    eps: float
    entropy: str = "blob"
    moments: bool = True  # use the O(N) moment path for gamma = 0
    tile: int = 256

    def apply_G(self, v: jax.Array, u: jax.Array) -> jax.Array:
        """:math:`\\mathsf G(v)u` in velocities."""
        return apply_metric(v, u, jnp.asarray(self.w), self.case.C, self.case.gamma, self.tile,
                            self.moments)

    def S(self, v: jax.Array) -> jax.Array:
        return make_entropy(self.entropy, jnp.asarray(self.w), self.grid, self.eps)(v)

    def H(self, v: jax.Array) -> jax.Array:
        return 0.5 * jnp.sum(jnp.asarray(self.w)[:, None] * v * v)

    def P(self, v: jax.Array) -> jax.Array:
        return jnp.sum(jnp.asarray(self.w)[:, None] * v, axis=0)

    def field(self, v: jax.Array) -> jax.Array:
        """:math:`\\dot v = \\mathsf G(v)\\nabla S(v)`."""
        return self.apply_G(v, jax.grad(self.S)(v))

    def compiled(self, name: str) -> Any:
        """A compiled observable (``"S"``, ``"f_log_f"``, ``"field"``), once per key, or
        ``"diagnostics"``: ``v -> (S, f_log_f, density)``, the three per saved state in one
        program (one compilation; S and f_log_f the same numbers as their own programs)."""
        k = (*self.key, name)
        if k not in _COMPILED:
            w = jnp.asarray(self.w)

            def diagnostics(v: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
                return (self.S(v), f_log_f(v, w, self.grid, self.eps),
                        blob_density(v, w, self.grid, self.eps))

            fn = {"S": self.S, "field": self.field, "diagnostics": diagnostics,
                  "f_log_f": lambda v: f_log_f(v, w, self.grid, self.eps)}[name]
            _COMPILED[k] = jax.jit(fn)
        return _COMPILED[k]

    @property
    def key(self) -> tuple:
        """What fixes the compiled functions: two problems with equal keys share them."""
        return (self.case.name, self.n, self.entropy, self.moments, self.tile)

    def density(self, v: np.ndarray) -> np.ndarray:
        """:math:`\\tilde f` on the cell centres, shape ``(n,)*d``."""
        return np.asarray(blob_density(jnp.asarray(v), jnp.asarray(self.w), self.grid, self.eps))


def setup(case: str | Case, n: int | None = None, entropy: str = LANDAU.entropy,
          moments: bool = True, tile: int = 256) -> LandauProblem:
    """One particle per cell centre of the case's box, weight :math:`h^d f_0`."""
    c = get_case(case) if isinstance(case, str) else case
    n = c.n if n is None else int(n)
    if n < 2:
        raise ValueError(f"--n: expected at least 2 cells per direction; got {n}")
    if entropy not in ENTROPIES:
        raise ValueError(f"--entropy: unknown {entropy!r}; valid: {list(ENTROPIES)}")
    grid = Grid(c.lo, c.hi, n, c.d)
    v = grid.points()
    w = grid.volume * c.f0(v)
    keep = w > 0  # weights must be positive (the metric divides by them)
    return LandauProblem(c, n, grid, v[keep], w[keep], c.eps(grid.h), entropy, moments, tile)


def landau_system(case: str = "bkw2d", n: int | None = None, entropy: str = "blob",
                  moments: bool = True, problem: LandauProblem | None = None,
                  ) -> tuple[MetriplecticSystem, np.ndarray]:
    r"""The system of a case at ``n`` cells per direction, and its initial velocities (N, d).

    ``params``: ``w`` (the weights) and ``dg_weight`` (the discrete gradient's pairing, ``w``
    per component). The name says the case, the entropy and, with ``moments=False`` for
    :math:`\gamma = 0`, the pair sum: it is part of a checkpoint's record, so a file of another
    set-up is never continued.
    """
    p = problem or setup(case, n, entropy=entropy, moments=moments)
    c, grid, eps, tile = p.case, p.grid, p.eps, p.tile
    N, d = p.v0.shape

    def mv(z: jax.Array, u: jax.Array, params: Any) -> jax.Array:
        return apply_metric(z, u, params["w"], c.C, c.gamma, tile, p.moments)

    def dense(z: jax.Array, params: Any) -> jax.Array:
        eye = jnp.eye(N * d).reshape(N * d, N, d)
        cols = jax.vmap(lambda e: mv(z, e, params).ravel())(eye)
        return cols.T

    def H(z: jax.Array, params: Any) -> jax.Array:
        return 0.5 * jnp.sum(params["w"][:, None] * z * z)

    if p.entropy == "blob":
        def S(z: jax.Array, params: Any) -> jax.Array:
            return blob_entropy(z, params["w"], grid, eps)
    else:
        def S(z: jax.Array, params: Any) -> jax.Array:
            return particle_entropy(z, params["w"], eps)

    G = Operator(mv, dense=dense if N * d <= DENSE_MAX else None, name="landau metric")
    name = f"landau-{c.name}-{p.entropy}" + ("-pairs" if c.gamma == 0 and not p.moments else "")
    pairing = np.repeat(np.asarray(p.w, dtype=float)[:, None], d, axis=1)
    system = MetriplecticSystem(
        J=None, G=G, H=H, S=S, shape=(N, d), zeta=1.0, params={"w": p.w, "dg_weight": pairing},
        dims=("particle", "component"), name=name,
        description=f"{c.description}; {p.entropy} entropy, n = {p.n}",
    )
    return system, p.v0
