"""K uncoupled metriplectic servo-motors, so(3)^K, given as operators (n = 3K components).

    metriplectic check examples/so3_chain.py:make            # K = 10^4, n = 3*10^4: probe path
    python examples/so3_chain.py 1000                        # the same check from Python

Body b has the angular momentum L_b in R^3, the Lie-Poisson tensor J_b = -eps L_b (seed paper,
eq. 8), the energy H_b = sum_i L_bi^2 / (2 I_i) and the metric G_b = k (|w_b|^2 1 - w_b w_b^T),
w_b = grad H_b (`metric_from_energy`); S = sum_b |L_b|^2 / 2 is a Casimir. The tensors of the
whole chain are `direct_sum`s of K identical blocks, applied as one vmapped product: the check
never forms a (n, n) array, so its memory is linear in n (benchmarks/bench_check.py).
"""

from __future__ import annotations

import sys

import jax.numpy as jnp
import numpy as np

from metriplectic import (
    MetriplecticSystem,
    direct_sum,
    lie_poisson,
    metric_from_energy,
    so3_structure_constants,
)

INERTIA = (10.0, 5.0, 1.0)  # seed paper, figures 1-12
K_GAIN = 0.1  # 2 k C'(L^2) = 0.1 with C(L^2) = L^2 / 2


def _block_energy(L, params):
    return 0.5 * jnp.sum(L**2 / jnp.asarray(INERTIA))


def make(K: int = 10_000):
    """``(system, L0)``: the chain of ``K`` bodies and a start with every body off its axes."""
    inertia = jnp.tile(jnp.asarray(INERTIA), K)

    def H(z, params):
        return 0.5 * jnp.sum(z**2 / inertia)

    def S(z, params):
        return 0.5 * jnp.dot(z, z)

    J = direct_sum([(lie_poisson(so3_structure_constants()), 3)] * K)
    G = direct_sum([(metric_from_energy(_block_energy, K_GAIN), 3)] * K)
    system = MetriplecticSystem(J=J, G=G, H=H, S=S, shape=(3 * K,), dims=("component",),
                                zeta=1.0, name=f"so(3)^{K} servo chain")
    rng = np.random.default_rng(0)
    L0 = (np.array([1.0, 0.1, 0.1]) + 0.05 * rng.standard_normal((K, 3))).ravel()
    return system, L0


if __name__ == "__main__":
    from metriplectic import check_structure

    system, L0 = make(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
    print(check_structure(system, around=L0).format_table())
