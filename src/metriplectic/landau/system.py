r"""The particle Landau system as a :class:`metriplectic.MetriplecticSystem`.

State :math:`z = (v_i)_{i=1}^N`, shape ``(N, d)``, no Poisson part (:math:`J = 0`),
:math:`\zeta = 1`, :math:`H = \sum_i w_i|v_i|^2/2`, :math:`S` the blob or particle entropy of
:mod:`metriplectic.landau.entropy`, and the metric an :class:`metriplectic.Operator` whose product
is the tiled pair reduction (or the moment path for :math:`\gamma = 0`) of
:mod:`metriplectic.landau.kernel`; a dense form is attached only for small systems
(:math:`Nd \le 2000`), where the structure checks use it.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..operators import Operator
from ..system import MetriplecticSystem
from .driver import LandauProblem, setup
from .entropy import blob_entropy, particle_entropy
from .kernel import apply_metric

__all__ = ["landau_system"]

#: largest flat dimension N d for which the dense metric is attached
DENSE_MAX = 2000


def landau_system(case: str = "bkw2d", n: int | None = None, entropy: str = "blob",
                  moments: bool = True, problem: LandauProblem | None = None,
                  ) -> tuple[MetriplecticSystem, np.ndarray]:
    """The system of a case at ``n`` cells per direction, and its initial velocities (N, d)."""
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
    system = MetriplecticSystem(
        J=None, G=G, H=H, S=S, shape=(N, d), zeta=1.0, params={"w": p.w},
        dims=("particle", "component"), name=f"landau-{c.name}",
        description=f"{c.description}; {p.entropy} entropy, n = {p.n}",
    )
    return system, p.v0
