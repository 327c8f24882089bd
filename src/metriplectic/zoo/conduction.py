r"""Heat conduction: two bodies, and a chain of :math:`N` cells (a discretised 1-D heat equation).

Both are purely dissipative complete metriplectic systems: :math:`J = 0`, the state is the
vector of entropies :math:`z = (S_1, \dots, S_N)`, and every body (cell) is an ideal solid of
constant heat capacity :math:`c_i`,

.. math::

    U_i(S_i) = c_i\, e^{S_i/c_i}, \qquad T_i = U_i'(S_i) = e^{S_i/c_i}, \qquad
    H = \sum_i U_i, \qquad S(z) = \sum_i S_i, \qquad \zeta = 1.

Bodies :math:`i` and :math:`j` in contact exchange heat by Fourier's law,
:math:`Q_{i\to j} = \kappa (T_i - T_j)`, through the metric

.. math::

    G = \sum_{(i,j)} \kappa\, T_i T_j\, u_{ij} u_{ij}^\top, \qquad
    u_{ij} = \frac{e_i}{T_i} - \frac{e_j}{T_j}, \qquad\text{so}\qquad
    G^{(ij)} = \kappa\begin{pmatrix} T_j/T_i & -1 \\ -1 & T_i/T_j \end{pmatrix}

on the :math:`(S_i, S_j)` block. Each term is positive semi-definite, and
:math:`u_{ij}\cdot\nabla H = T_i/T_i - T_j/T_j = 0` gives :math:`G\nabla H = 0`. The motion
:math:`\dot S = G\nabla S` is :math:`\dot S_i = \kappa\sum_{j\sim i}(T_j - T_i)/T_i`, i.e.
:math:`c_i\dot T_i = \kappa\sum_{j\sim i}(T_j - T_i)`, with entropy production
:math:`\dot S = \kappa\sum_{(i,j)} (T_i - T_j)^2/(T_iT_j) \ge 0`.

Because :math:`U_i = c_iT_i`, the temperatures obey a *linear* equation exactly, which gives
closed-form references:

* **two bodies**: :math:`T_1 - T_2` decays as :math:`e^{-rt}`, :math:`r = \kappa(1/c_1 + 1/c_2)`,
  towards :math:`T_\infty = (c_1T_1 + c_2T_2)/(c_1 + c_2)`;
* **chain** (uniform :math:`c`, insulated ends): :math:`c\dot T = -\kappa L T` with the Neumann
  Laplacian :math:`L`, whose eigenvectors are the cosine modes
  :math:`v_m(i) = \cos(m\pi(i + \tfrac12)/N)` with eigenvalues :math:`4\sin^2(m\pi/2N)`; mode
  :math:`m` decays at the rate :math:`\lambda_m = (4\kappa/c)\sin^2(m\pi/2N)` (the linearisation
  of a general :math:`U(S)` gives the same rates with :math:`c` the heat capacity at the final
  temperature; here it is exact at any amplitude). The final state is the mean temperature.

References: the seed paper (Materassi & Morrison, section 2) names thermal conduction as a
classic complete metriplectic system; the heat-conduction friction matrix of two subsystems is
that of H. C. Öttinger, *Beyond Equilibrium Thermodynamics* (Wiley, 2005),
doi:10.1002/0471727903, applied here edge by edge. Defaults
(dimensionless): two bodies :math:`c = (1, 2)`, :math:`\kappa = 1`, :math:`T = (2, 1)`; chain
:math:`N = 10`, :math:`c = \kappa = 1`, left half at :math:`T = 2`, right half at :math:`T = 1`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..operators import Operator
from ..system import MetriplecticSystem
from ._example import Example, positive

enable_x64()

__all__ = [
    "CHAIN_DENSE_MAX",
    "CHAIN_DEFAULTS",
    "EXAMPLES",
    "TWO_BODY_DEFAULTS",
    "chain_equilibrium",
    "chain_exact",
    "chain_modes",
    "chain_rates",
    "conduction_chain",
    "conduction_two_bodies",
    "temperatures",
    "two_body_equilibrium",
    "two_body_exact",
]

#: Two bodies: heat capacities, conductance, initial temperatures.
TWO_BODY_DEFAULTS: dict[str, float] = {"c1": 1.0, "c2": 2.0, "kappa": 1.0, "T1": 2.0, "T2": 1.0}
#: Chain: number of cells, heat capacity and conductance per cell, initial hot/cold halves.
CHAIN_DEFAULTS: dict[str, float] = {"N": 10, "c": 1.0, "kappa": 1.0, "T_hot": 2.0, "T_cold": 1.0}
#: Largest chain given a dense form of G (beyond it only the O(N) product exists).
CHAIN_DENSE_MAX = 2000


# ---------------------------------------------------------------------------- two bodies
def _zero2(z: jax.Array, p: Any) -> jax.Array:
    return jnp.zeros((2, 2), dtype=z.dtype)


def _two_T(z: jax.Array, p: Any) -> jax.Array:
    return jnp.exp(z / p["c"])


def _two_G(z: jax.Array, p: Any) -> jax.Array:
    T = _two_T(z, p)
    return p["kappa"] * jnp.array([[T[1] / T[0], -1.0], [-1.0, T[0] / T[1]]])


def _two_H(z: jax.Array, p: Any) -> jax.Array:
    return jnp.sum(p["c"] * jnp.exp(z / p["c"]))


def _sum_S(z: jax.Array, p: Any) -> jax.Array:
    return jnp.sum(z)


def conduction_two_bodies(
    c1: float = 1.0, c2: float = 2.0, kappa: float = 1.0
) -> MetriplecticSystem:
    r"""Two ideal solids, heat capacities :math:`c_1, c_2`, exchanging :math:`\kappa\Delta T`."""
    c = np.array([positive("c1", c1), positive("c2", c2)])
    return MetriplecticSystem(
        J=_zero2, G=_two_G, H=_two_H, S=_sum_S, names=("S1", "S2"), zeta=1.0,
        params={"c": c, "kappa": positive("kappa", kappa)}, name="conduction-two-bodies",
        description="two bodies exchanging heat by Fourier's law",
    )


def temperatures(system: MetriplecticSystem, z: Any) -> np.ndarray:
    r""":math:`T_i = e^{S_i/c_i}` for either conduction system (works on batches)."""
    return np.exp(np.asarray(z, dtype=float) / np.asarray(system.params["c"]))


def two_body_exact(system: MetriplecticSystem, z0: Any, t: Any) -> np.ndarray:
    r"""Exact entropies :math:`S_i(t) = c_i\ln T_i(t)`, shape ``(len(t), 2)``.

    :math:`T_1 = T_\infty + \frac{c_2}{c_1 + c_2}\Delta_0 e^{-rt}`,
    :math:`T_2 = T_\infty - \frac{c_1}{c_1 + c_2}\Delta_0 e^{-rt}`,
    :math:`\Delta_0 = T_1(0) - T_2(0)`, :math:`r = \kappa(1/c_1 + 1/c_2)`.
    """
    c = np.asarray(system.params["c"])
    kappa = float(system.params["kappa"])
    T0 = temperatures(system, z0)
    Tf = float(c @ T0 / c.sum())
    d = (T0[0] - T0[1]) * np.exp(-kappa * (1 / c[0] + 1 / c[1]) * np.asarray(t, dtype=float))
    T = np.stack([Tf + c[1] / c.sum() * d, Tf - c[0] / c.sum() * d], axis=-1)
    return c * np.log(T)


def two_body_equilibrium(system: MetriplecticSystem, z0: Any) -> np.ndarray:
    r"""Common final temperature :math:`T_\infty = (c_1T_1 + c_2T_2)/(c_1 + c_2)` (energy)."""
    c = np.asarray(system.params["c"])
    Tf = float(c @ temperatures(system, system.check_state(z0, "z0")) / c.sum())
    return c * np.log(Tf)


def _make_two(
    c1: float = 1.0, c2: float = 2.0, kappa: float = 1.0, T1: float = 2.0, T2: float = 1.0
) -> tuple[MetriplecticSystem, np.ndarray]:
    system = conduction_two_bodies(c1, c2, kappa)
    T = np.array([positive("T1", T1), positive("T2", T2)])
    return system, np.asarray(system.params["c"]) * np.log(T)


# ---------------------------------------------------------------------------- chain
def _chain_G_mv(z: jax.Array, v: jax.Array, p: Any) -> jax.Array:
    r""":math:`Gv` in O(N): each edge :math:`(i, i+1)` adds :math:`\kappa T_iT_{i+1}(u\cdot v)u`.

    With :math:`u\cdot v = v_i/T_i - v_{i+1}/T_{i+1}` the edge's flux is
    :math:`w = \kappa(T_{i+1}v_i - T_iv_{i+1})`, and it adds :math:`w/T_i` to cell :math:`i` and
    :math:`-w/T_{i+1}` to cell :math:`i+1`.
    """
    T = jnp.exp(z / p["c"])
    w = p["kappa"] * (T[1:] * v[:-1] - T[:-1] * v[1:])
    # shifted copies rather than scatter-adds, which XLA runs several times slower on CPU
    return jnp.pad(w / T[:-1], (0, 1)) - jnp.pad(w / T[1:], (1, 0))


def _chain_G(z: jax.Array, p: Any) -> jax.Array:
    n = z.shape[0]
    T = jnp.exp(z / p["c"])
    ratio = T[1:] / T[:-1]  # T_{i+1} / T_i on edge (i, i+1)
    diag = jnp.zeros(n, dtype=z.dtype).at[:-1].add(ratio).at[1:].add(1.0 / ratio)
    off = jnp.ones(n - 1, dtype=z.dtype)
    return p["kappa"] * (jnp.diag(diag) - jnp.diag(off, 1) - jnp.diag(off, -1))


def _chain_H(z: jax.Array, p: Any) -> jax.Array:
    return jnp.sum(p["c"] * jnp.exp(z / p["c"]))


def conduction_chain(n: int = 10, c: float = 1.0, kappa: float = 1.0) -> MetriplecticSystem:
    r"""A chain of ``n`` identical cells, nearest neighbours conducting, ends insulated."""
    if isinstance(n, bool) or float(n) != int(n) or int(n) < 2:
        raise ValueError(f"N: expected an integer number of cells >= 2; got {n!r}")
    n = int(n)
    # the product is matrix-free; the (N, N) matrix is offered only while it is small
    G = Operator(_chain_G_mv, dense=_chain_G if n <= CHAIN_DENSE_MAX else None,
                 name="conduction-chain G")
    return MetriplecticSystem(
        J=None, G=G, H=_chain_H, S=_sum_S,
        names=tuple(f"S{i + 1}" for i in range(n)), zeta=1.0,
        params={"c": positive("c", c), "kappa": positive("kappa", kappa)},
        name="conduction-chain", description=f"1-D heat conduction, {n} cells, insulated ends",
    )


def chain_modes(n: int) -> np.ndarray:
    r"""Orthonormal cosine modes of the Neumann Laplacian, rows :math:`m = 0..N-1`.

    :math:`v_m(i) \propto \cos(m\pi(i + \tfrac12)/N)` (the DCT-II basis).
    """
    i = np.arange(n)
    V = np.cos(np.pi * np.arange(n)[:, None] * (i[None, :] + 0.5) / n)
    return V / np.linalg.norm(V, axis=1, keepdims=True)


def chain_rates(system: MetriplecticSystem) -> np.ndarray:
    r"""Decay rates :math:`\lambda_m = (4\kappa/c)\sin^2(m\pi/2N)`, :math:`m = 0..N-1`."""
    n = system.dim
    kappa, c = float(system.params["kappa"]), float(system.params["c"])
    return 4 * kappa / c * np.sin(np.arange(n) * np.pi / (2 * n)) ** 2


def chain_exact(system: MetriplecticSystem, z0: Any, t: Any) -> np.ndarray:
    r"""Exact entropies: each cosine mode of :math:`T` decays as :math:`e^{-\lambda_m t}`.

    The mode amplitudes are the orthonormal DCT-II of :math:`T(0)` (the rows of
    :func:`chain_modes`), computed by :func:`scipy.fft.dct` in :math:`O(N\log N)` without the
    :math:`(N, N)` basis; shape ``t.shape + (N,)``.
    """
    from scipy.fft import dct, idct

    a0 = dct(temperatures(system, z0), type=2, norm="ortho")
    t = np.asarray(t, dtype=float)
    decay = np.exp(-np.multiply.outer(t, chain_rates(system)))
    T = idct(a0 * decay, type=2, norm="ortho", axis=-1)
    return float(system.params["c"]) * np.log(T)


def chain_equilibrium(system: MetriplecticSystem, z0: Any) -> np.ndarray:
    r"""Every cell at the mean initial temperature (energy conservation with equal :math:`c`)."""
    Tf = float(np.mean(temperatures(system, system.check_state(z0, "z0"))))
    return np.full(system.dim, float(system.params["c"]) * np.log(Tf))


def _make_chain(
    N: float = 10, c: float = 1.0, kappa: float = 1.0, T_hot: float = 2.0, T_cold: float = 1.0
) -> tuple[MetriplecticSystem, np.ndarray]:
    system = conduction_chain(N, c, kappa)
    n = system.dim
    T = np.where(np.arange(n) < n // 2, positive("T_hot", T_hot), positive("T_cold", T_cold))
    return system, float(system.params["c"]) * np.log(T)


_REFS = (
    "H. C. Öttinger, Beyond Equilibrium Thermodynamics (Wiley, 2005), doi:10.1002/0471727903; "
    "Materassi & Morrison, Metriplectic formalism: friction and much more, sec. 2"
)

EXAMPLES = (
    Example(
        name="conduction-two-bodies",
        description="Two bodies exchanging heat by Fourier's law (z = S1, S2)",
        defaults=TWO_BODY_DEFAULTS,
        make=_make_two,
        t_end=20.0,
        dt=0.02,
        reference=_REFS,
        equilibrium=two_body_equilibrium,
    ),
    Example(
        name="conduction-chain",
        description="Chain of N cells: the 1-D heat equation with insulated ends (z = S1..SN)",
        defaults=CHAIN_DEFAULTS,
        make=_make_chain,
        t_end=300.0,
        dt=0.1,
        reference=_REFS,
        equilibrium=chain_equilibrium,
    ),
)
