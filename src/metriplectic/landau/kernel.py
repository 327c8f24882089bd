r"""The Landau metric of a weighted particle system, applied matrix-free.

State: velocities :math:`v_i \in \mathbb{R}^d` (:math:`d = 2, 3`) with fixed weights
:math:`w_i > 0`. The collision kernel is

.. math::

    A(z) = C\,|z|^\gamma \left(|z|^2 I - z z^\top\right), \qquad A(z)\,z = 0,

(:math:`\gamma = 0`: Maxwell molecules, :math:`\gamma = -3`: Coulomb). The metric bracket
:math:`(F, G) = \tfrac12 \sum_{ij} w_i w_j (F_i/w_i - F_j/w_j)\cdot A(v_i - v_j)
(G_i/w_i - G_j/w_j)`, with :math:`F_i = \partial F/\partial v_i`, is
:math:`\nabla F \cdot \mathsf G \nabla G` for the :math:`Nd \times Nd` operator

.. math::

    (\mathsf G u)_i = \sum_j w_j\, A(v_i - v_j)\left(\frac{u_i}{w_i} - \frac{u_j}{w_j}\right),

whose blocks are :math:`\mathsf G_{ij} = -A(v_i - v_j)` (:math:`i \ne j`) and
:math:`\mathsf G_{ii} = \sum_{j \ne i} (w_j / w_i) A(v_i - v_j)`. Here it is never assembled:
:func:`pair_apply` sums over blocks of ``tile`` partners ``j`` at a time with :func:`jax.lax.scan`,
so memory is :math:`O(N \cdot \mathrm{tile})`, and the arithmetic of one pair is written out by
hand for :math:`d = 2, 3` (no small matrix products in the inner loop).

For :math:`\gamma = 0` the pair sum collapses exactly onto a few weighted moments of the
particles (:func:`moment_apply`, :math:`O(N)`), derived in ``docs/landau.md``.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64

enable_x64()

__all__ = ["apply_metric", "kernel_matrix", "moment_apply", "pair_apply", "pair_apply_sharded"]


def _radial(r2: jax.Array, gamma: float) -> jax.Array:
    """:math:`|z|^\\gamma` from :math:`|z|^2`, set to 0 at :math:`z = 0` (the pair i = j)."""
    if gamma == 0:
        return jnp.ones_like(r2)
    pos = r2 > 0
    safe = jnp.where(pos, r2, 1.0)  # the double where keeps derivatives finite at z = 0
    if gamma == -3:
        val = 1.0 / (safe * jnp.sqrt(safe))
    elif gamma == -2:
        val = 1.0 / safe
    elif gamma == -1:
        val = jax.lax.rsqrt(safe)
    elif gamma == 1:
        val = jnp.sqrt(safe)
    elif gamma == 2:
        val = safe
    else:
        val = safe ** (0.5 * gamma)
    return jnp.where(pos, val, 0.0)


def _pair_block(vi, ai, vj, aj, wj, C: float, gamma: float, *, antisym: bool):
    """Sum over one block of partners: ``vi``/``ai`` are tuples of (Ni, 1) columns, ``vj``/
    ``aj``/``wj`` of (1, T) rows. ``antisym=False`` applies ``A(z_ij) b_i`` with ``b = ai``
    (the kernel alone, used by negative controls); otherwise ``b = a_i - a_j``."""
    d = len(vi)
    z = [vi[k] - vj[k] for k in range(d)]
    b = [ai[k] - aj[k] for k in range(d)] if antisym else list(ai)
    if d == 2:
        r2 = z[0] * z[0] + z[1] * z[1]
        zb = z[0] * b[0] + z[1] * b[1]
    else:
        r2 = z[0] * z[0] + z[1] * z[1] + z[2] * z[2]
        zb = z[0] * b[0] + z[1] * b[1] + z[2] * b[2]
    k = wj * _radial(r2, gamma)
    if C != 1.0:
        k = k * C
    return tuple(jnp.sum(k * (r2 * b[c] - z[c] * zb), axis=1) for c in range(d))


def _pad(x: jax.Array, m: int) -> jax.Array:
    pad = (-x.shape[0]) % m
    if pad == 0:
        return x
    return jnp.concatenate([x, jnp.zeros((pad,) + x.shape[1:], x.dtype)], axis=0)


def pair_apply(vi: jax.Array, ai: jax.Array, vj: jax.Array, aj: jax.Array, wj: jax.Array,
               C: float, gamma: float, tile: int = 256, row_tile: int = 1024) -> jax.Array:
    r"""Tiled pair sum :math:`\sum_j w_j A(v_i - v_j)(a_i - a_j)` for every ``i``.

    ``vi, ai``: (Ni, d); ``vj, aj``: (Nj, d); ``wj``: (Nj,). With ``a = u / w`` and the same
    particles on both sides this is :math:`(\mathsf G u)_i`. The partners are padded with zero
    weight to a multiple of ``tile`` and summed block by block (``lax.scan``); rows are taken
    ``row_tile`` at a time (``lax.map``), so the largest intermediate is (row_tile, tile) and
    stays in cache (one level of tiling loses a third of the throughput at N = 16384).
    """
    ni = vi.shape[0]
    if ni > row_tile:
        d = vi.shape[1]
        vb = _pad(vi, row_tile).reshape(-1, row_tile, d)
        ab = _pad(ai, row_tile).reshape(-1, row_tile, d)
        out = jax.lax.map(lambda x: _pair_cols(x[0], x[1], vj, aj, wj, C, gamma, tile), (vb, ab))
        return out.reshape(-1, d)[:ni]
    return _pair_cols(vi, ai, vj, aj, wj, C, gamma, tile)


def _pair_cols(vi, ai, vj, aj, wj, C, gamma, tile):
    d = vi.shape[1]
    if d not in (2, 3):
        raise ValueError(f"velocity dimension: expected d = 2 or 3; got {d}")
    nj = vj.shape[0]
    tile = int(max(1, min(tile, nj)))
    vj_p = _pad(vj, tile).reshape(-1, tile, d)
    aj_p = _pad(aj, tile).reshape(-1, tile, d)
    wj_p = _pad(wj, tile).reshape(-1, tile)
    vi_c = tuple(vi[:, k:k + 1] for k in range(d))
    ai_c = tuple(ai[:, k:k + 1] for k in range(d))

    def body(acc, blk):
        vb, ab, wb = blk
        out = _pair_block(vi_c, ai_c, tuple(vb[None, :, k] for k in range(d)),
                          tuple(ab[None, :, k] for k in range(d)), wb[None, :], C, gamma,
                          antisym=True)
        return tuple(acc[k] + out[k] for k in range(d)), None

    init = tuple(jnp.zeros_like(vi[:, 0]) for _ in range(d))  # zeros_like: same sharding type
    acc, _ = jax.lax.scan(body, init, (vj_p, aj_p, wj_p))
    return jnp.stack(acc, axis=1)


def moment_apply(v: jax.Array, u: jax.Array, w: jax.Array, C: float) -> jax.Array:
    r""":math:`\mathsf G u` for Maxwell molecules (:math:`\gamma = 0`) in :math:`O(N)`.

    With :math:`z = v_i - v_j`, :math:`a = u/w` and velocities measured from the mean
    (the kernel depends only on differences; centring keeps the cancellation small),

    .. math::

        \sum_j w_j\big(|z|^2 (a_i - a_j) - z\, z\cdot(a_i - a_j)\big)
        = a_i\,(m_0|v_i|^2 - 2 v_i\cdot m_1 + e) - (|v_i|^2 s - 2 K v_i + q)
          - v_i\big(m_0\, v_i\cdot a_i - v_i\cdot s - a_i\cdot m_1 + \operatorname{tr}K\big)
          + m_1\, v_i\cdot a_i - K^\top v_i - M a_i + t,

    with the moments :math:`m_0 = \sum w`, :math:`m_1 = \sum w v`, :math:`e = \sum w|v|^2`,
    :math:`M = \sum w v v^\top`, :math:`s = \sum u`, :math:`K = \sum u v^\top`,
    :math:`q = \sum |v|^2 u`, :math:`t = \sum v\, (v\cdot u)`.
    """
    m0 = jnp.sum(w)
    v = v - jnp.sum(w[:, None] * v, axis=0) / m0
    a = u / w[:, None]
    m1 = jnp.sum(w[:, None] * v, axis=0)
    vv = jnp.sum(v * v, axis=1)
    e = jnp.sum(w * vv)
    M = (w[:, None] * v).T @ v
    s = jnp.sum(u, axis=0)
    K = u.T @ v  # K_ab = sum_j u_ja v_jb
    q = jnp.sum(vv[:, None] * u, axis=0)
    t = jnp.sum(v * jnp.sum(v * u, axis=1, keepdims=True), axis=0)
    va = jnp.sum(v * a, axis=1)
    first = a * (m0 * vv - 2.0 * (v @ m1) + e)[:, None] - (vv[:, None] * s - 2.0 * v @ K.T + q)
    second = (v * (m0 * va - v @ s - a @ m1 + jnp.trace(K))[:, None]
              - (m1[None, :] * va[:, None] - v @ K - a @ M + t))
    return C * (first - second)


def apply_metric(v: jax.Array, u: jax.Array, w: jax.Array, C: float, gamma: float,
                 tile: int = 256, moments: bool = True) -> jax.Array:
    r""":math:`\mathsf G(v)\,u` (shape (N, d)): the moment path for :math:`\gamma = 0` unless
    ``moments=False``, the tiled pair sum otherwise."""
    if gamma == 0 and moments:
        return moment_apply(v, u, w, C)
    return pair_apply(v, u / w[:, None], v, u / w[:, None], w, C, gamma, tile)


def kernel_matrix(z: np.ndarray, C: float, gamma: float) -> np.ndarray:
    """:math:`A(z)` for one difference vector (NumPy; for small tests and documentation)."""
    z = np.asarray(z, float)
    r2 = float(z @ z)
    rad = 0.0 if r2 == 0 else r2 ** (0.5 * gamma)
    return C * rad * (r2 * np.eye(z.size) - np.outer(z, z))


@functools.lru_cache(maxsize=8)
def _sharded_fn(n_dev: int, C: float, gamma: float, tile: int) -> Any:
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.devices()[:n_dev]), ("i",))
    rows = NamedSharding(mesh, PartitionSpec("i", None))
    rep = NamedSharding(mesh, PartitionSpec())

    def local(vi, ai, vj, aj, wj):  # one device: its own rows against every partner
        return pair_apply(vi, ai, vj, aj, wj, C, gamma, tile)

    fn = jax.shard_map(local, mesh=mesh,
                       in_specs=(PartitionSpec("i", None),) * 2 + (PartitionSpec(),) * 3,
                       out_specs=PartitionSpec("i", None))
    return jax.jit(fn), rows, rep


def pair_apply_sharded(v: jax.Array, u: jax.Array, w: jax.Array, C: float, gamma: float,
                       tile: int = 256, devices: int | None = None) -> jax.Array:
    r""":math:`\mathsf G u` by the pair sum with the rows ``i`` split over ``devices`` JAX devices
    (all of them by default); every device holds all partners ``j`` (O(N) memory each) and
    computes its own rows, so no reduction crosses devices. ``N`` is padded with zero-weight,
    far-away rows to a multiple of the device count and the padding is dropped."""
    n_dev = int(devices or jax.device_count())
    if n_dev < 1 or n_dev > jax.device_count():
        raise ValueError(f"devices: expected 1..{jax.device_count()}; got {devices}")
    fn, rows, rep = _sharded_fn(n_dev, float(C), float(gamma), int(tile))
    n = v.shape[0]
    a = u / w[:, None]
    vi, ai = _pad(v, n_dev), _pad(a, n_dev)
    out = fn(jax.device_put(vi, rows), jax.device_put(ai, rows), jax.device_put(v, rep),
             jax.device_put(a, rep), jax.device_put(w, rep))
    return out[:n]
