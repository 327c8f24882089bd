r"""Cell-local Landau collisions of Maxwell molecules: metric bracket and discrete-gradient step.

Particles with weights :math:`w_i` and velocities :math:`v_i\in\mathbb R^2` collide with the
particles of the same cell :math:`c(i)` (nearest grid node, width :math:`\Delta x`). The metric
bracket of the particle Landau operator (Carrillo, Hu, Wang, Wu, J. Comput. Phys. X 7 (2020)
100066, doi:10.1016/j.jcpx.2020.100066), localised in cells, is

.. math::

   (F, G) = \sum_c \frac{1}{2\Delta x}\sum_{i,j\in c} w_i w_j
   \Big(\frac{F_{v_i}}{w_i} - \frac{F_{v_j}}{w_j}\Big)^{\!T} A(v_i - v_j)
   \Big(\frac{G_{v_i}}{w_i} - \frac{G_{v_j}}{w_j}\Big),\qquad
   A(z) = C\,(|z|^2 I - z z^T),

symmetric and positive semi-definite, and :math:`A(z) z = 0` makes it annihilate the energy
:math:`\sum\tfrac12 w_i|v_i|^2` and every cell's momentum and number. The collision field is

.. math:: \dot v_i = \frac{1}{\Delta x}\sum_{j\in c(i)} w_j A(v_i - v_j)(g_i - g_j),
   \qquad g_i = S_{v_i}/w_i .

Moment form (Maxwell molecules, :math:`\gamma = 0`): expanding :math:`|z|^2` and :math:`z z^T`
turns the pair sum into the cell's weighted moments
:math:`W, \sum w v, \sum w|v|^2, \sum w g, \sum w g v^T, \sum w|v|^2 g, \sum w v v^T,`
:math:`\sum w v(v\cdot g)`
(see :func:`collision_field`), so one evaluation costs :math:`O(N)`. Velocities are taken relative
to the cell's mean velocity first, which changes nothing in exact arithmetic and keeps the
cancellations in the moment sums small.

Entropy: the regularised entropy :math:`S = -\sum_c\Delta x\,h^2\sum_{\rm nodes} f_c\log f_c`
with :math:`f_c = \Delta x^{-1}\sum_{i\in c} w_i\,\psi_h(v - v_i)` deposited on a velocity mesh of
spacing :math:`h` by the tensor quadratic B-spline :math:`\psi_h` (a mesh version of the blob
method, linear in :math:`N`). Its smoothing biases the collision rates by :math:`O(h^2)`
(kernel variance :math:`h^2/4`); the *extrapolated* entropy of two meshes
:math:`h_f < h_c` (:class:`ExtrapolatedMesh`),

.. math:: S^* = \frac{h_c^2 S_{h_f} - h_f^2 S_{h_c}}{h_c^2 - h_f^2},

is Richardson's extrapolation of the regularised entropy to :math:`h = 0`: its gradient, and so
the linearised collision operator, differs from the unsmoothed one by :math:`O(h^4)`. The step
below needs only a function of the velocities, so the same discrete gradient conserves the
energy and every cell's momentum exactly and raises :math:`S^*` in every step.

Step (discrete gradient, Gonzalez form, cell by cell):

.. math::

   v' - v = \Delta t\,\mathsf G(\bar v)\,\bar\nabla S,\qquad \bar v = (v + v')/2,\qquad
   \bar\nabla S = \nabla S(\bar v) + \frac{S_c(v') - S_c(v) - \nabla S(\bar v)\cdot\delta_c}
   {|\delta_c|^2}\,\delta_c,\quad \delta = v' - v,

so that :math:`S' - S = \Delta t\,\bar\nabla S^T\mathsf G(\bar v)\bar\nabla S \ge 0` and
:math:`H' - H = \Delta t\,\nabla H(\bar v)^T\mathsf G(\bar v)\bar\nabla S = 0` (the midpoint is the
exact discrete gradient of the quadratic energy), with every cell's momentum conserved. Solved by
the engine's Anderson-accelerated Picard iteration (:func:`collision_solver`,
:func:`metriplectic.integrators.dg_scheme._picard_step`) to round-off, retried in halved pieces
where it does not contract (:func:`metriplectic.integrators.dg_scheme._substepped`). This module
holds the physics only: the entropy on the velocity mesh, the collision field, the cell index.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..kinetic_defaults import VLASOV

enable_x64()

__all__ = ["KERNELS", "ExtrapolatedMesh", "VelocityMesh", "cell_index", "cell_slots",
           "collision_advance", "collision_field", "collision_field_cells",
           "collision_field_pairs", "collision_solver", "collision_step",
           "block_preconditioner", "diffusion_blocks", "entropy", "entropy_cells",
           "entropy_grad_hessian", "entropy_mesh", "entropy_self_hessian", "field", "kernel_gamma"]


@dataclass(frozen=True)
class VelocityMesh:
    """Square velocity mesh ``lo + m h``, ``m = 0..nodes-1`` in each component."""

    lo: float
    h: float
    nodes: int

    @classmethod
    def covering(cls, vmax: float, h: float = VLASOV.mesh_h,
                 margin: float = VLASOV.mesh_margin) -> VelocityMesh:
        half = margin * vmax + 3 * h
        nodes = int(np.ceil(2 * half / h)) + 1
        return cls(lo=-half, h=float(h), nodes=nodes)

    @property
    def inner(self) -> float:
        """Largest |v_k| whose spline support lies inside the mesh."""
        return -self.lo - 2 * self.h


@dataclass(frozen=True)
class ExtrapolatedMesh:
    r"""Two velocity meshes, ``fine.h < coarse.h``, whose entropies combine as
    :math:`S^* = (h_c^2 S_f - h_f^2 S_c)/(h_c^2 - h_f^2)` (Richardson's extrapolation in
    :math:`h^2` of the regularised entropy; the weights sum to one)."""

    fine: VelocityMesh
    coarse: VelocityMesh

    @classmethod
    def covering(cls, vmax: float, h: float, h_coarse: float,
                 margin: float = VLASOV.mesh_margin) -> ExtrapolatedMesh:
        if not h_coarse > h:
            raise ValueError(f"h_coarse: expected a spacing above h = {h}, got {h_coarse}")
        return cls(VelocityMesh.covering(vmax, h, margin), VelocityMesh.covering(vmax, h_coarse,
                                                                                  margin))

    @property
    def weights(self) -> tuple[float, float]:
        """The coefficients of ``S_fine`` and ``S_coarse``."""
        hf2, hc2 = self.fine.h**2, self.coarse.h**2
        return hc2 / (hc2 - hf2), -hf2 / (hc2 - hf2)

    @property
    def h(self) -> float:
        return self.fine.h

    @property
    def inner(self) -> float:
        return min(self.fine.inner, self.coarse.inner)

    def smoothing(self) -> list[tuple[float, float]]:
        """``(weight, kernel variance)`` of each entropy (for :mod:`.dispersion`)."""
        a, b = self.weights
        return [(a, self.fine.h**2 / 4), (b, self.coarse.h**2 / 4)]


def entropy_mesh(vmax: float, h: float = VLASOV.mesh_h, h_coarse: float = VLASOV.mesh_h_coarse,
                 margin: float = VLASOV.mesh_margin) -> VelocityMesh | ExtrapolatedMesh:
    """The entropy's mesh: one of spacing ``h``, or with ``h_coarse > 0`` the pair of
    :class:`ExtrapolatedMesh`."""
    if h_coarse and h_coarse > 0:
        return ExtrapolatedMesh.covering(vmax, h, h_coarse, margin)
    return VelocityMesh.covering(vmax, h, margin)


def cell_index(x, dx: float, cells: int):
    """Nearest grid node of each particle (the collision cell)."""
    return (jnp.round(x / dx).astype(jnp.int32)) % cells


def _xlogx(f):
    pos = f > 0
    return jnp.where(pos, f * jnp.log(jnp.where(pos, f, 1.0)), 0.0)


def entropy_cells(v, w, cell, cells: int, dx: float, mesh: VelocityMesh | ExtrapolatedMesh):
    """Regularised entropy of each cell, shape ``(cells,)`` (with an :class:`ExtrapolatedMesh`,
    the extrapolated combination of the two meshes' entropies)."""
    if isinstance(mesh, ExtrapolatedMesh):
        a, b = mesh.weights
        return (a * entropy_cells(v, w, cell, cells, dx, mesh.fine)
                + b * entropy_cells(v, w, cell, cells, dx, mesh.coarse))
    f = _deposit(v, w, cell, cells, mesh)[0] / (dx * mesh.h**2)
    return -dx * mesh.h**2 * jnp.sum(_xlogx(f).reshape(cells, -1), axis=1)


#: one particle's 3 x 3 block of mesh nodes, ``(cell, m_x - 1, m_y - 1)`` its corner: the
#: deposit is one windowed scatter and the nodal values one windowed gather (nine scatters of
#: single nodes cost 1.3 times as much, nine gathers twice as much: XLA's CPU scatter and
#: gather pay per index, not per element)
_DEPOSIT = jax.lax.ScatterDimensionNumbers(update_window_dims=(1, 2), inserted_window_dims=(0,),
                                           scatter_dims_to_operand_dims=(0, 1, 2))
_GATHER = jax.lax.GatherDimensionNumbers(offset_dims=(1, 2, 3), collapsed_slice_dims=(0,),
                                         start_index_map=(0, 1, 2))


def _spline_offsets(v, mesh: VelocityMesh):
    """Nearest node ``m`` (int, ``(N, 2)``) and the offset ``y = t - m`` of ``t = (v - lo)/h``."""
    t = (v - mesh.lo) / mesh.h
    mn = jnp.round(t)
    return mn.astype(jnp.int32), t - mn


def _b2(y):
    """The quadratic B-spline's weights at the offsets -1, 0, 1, shape ``y.shape + (3,)``."""
    return jnp.stack([0.5 * (0.5 - y) ** 2, 0.75 - y**2, 0.5 * (0.5 + y) ** 2], axis=-1)


def _corner(cell, mn):
    return jnp.stack([cell, mn[:, 0] - 1, mn[:, 1] - 1], axis=1)


def _deposit(v, w, cell, cells: int, mesh: VelocityMesh):
    r"""The cells' weights on the mesh nodes, :math:`\sum_{i\in c} w_i\psi_n(v_i)`, shape
    ``(cells, nodes, nodes)``, with the particles' corners and offsets. A particle's block lies
    inside the mesh while :math:`|v| \le` ``mesh.inner`` (the run stops otherwise); outside,
    its block is moved inside (``mode="clip"``)."""
    mn, y = _spline_offsets(v, mesh)
    wts = w[:, None, None] * _b2(y[:, 0])[:, :, None] * _b2(y[:, 1])[:, None, :]
    nv = mesh.nodes
    f = jax.lax.scatter_add(jnp.zeros((cells, nv, nv), v.dtype), _corner(cell, mn), wts,
                            _DEPOSIT, mode=jax.lax.GatherScatterMode.CLIP)
    return f, mn, y


def entropy(v, w, cell, cells: int, dx: float, mesh: VelocityMesh | ExtrapolatedMesh):
    return jnp.sum(entropy_cells(v, w, cell, cells, dx, mesh))


def entropy_self_hessian(v, w, cell, cells: int, dx: float,
                         mesh: VelocityMesh | ExtrapolatedMesh):
    r"""The particle-diagonal blocks :math:`\partial^2 S/\partial v_i^2` of the regularised
    entropy's Hessian, shape ``(N, 3)`` (the ``xx, xy, yy`` entries), in closed form
    (:func:`entropy_grad_hessian`)."""
    return entropy_grad_hessian(v, w, cell, cells, dx, mesh)[1]


def entropy_grad_hessian(v, w, cell, cells: int, dx: float,
                         mesh: VelocityMesh | ExtrapolatedMesh):
    r"""The gradient :math:`\partial S/\partial v_i`, shape ``(N, 2)``, and the
    particle-diagonal blocks :math:`\partial^2 S/\partial v_i^2` of the Hessian, shape
    ``(N, 3)`` (``xx, xy, yy``), of the regularised entropy, in closed form from one deposit.

    With :math:`f_n = (\Delta x h^2)^{-1}\sum_k w_k\psi_n(v_k)` the cell's nodal density and
    :math:`S = -\Delta x h^2\sum_n f_n\log f_n`,

    .. math:: \frac{\partial S}{\partial v_i} = -w_i\sum_n\log f_n\,\nabla\psi_n(v_i),\qquad
       \frac{\partial^2 S}{\partial v_i^2} = -w_i\sum_n\log f_n\,\nabla\nabla\psi_n(v_i)
       - \frac{w_i^2}{\Delta x h^2}\sum_n\frac{\nabla\psi_n(v_i)\nabla\psi_n(v_i)^T}{f_n}

    over the nine nodes of the particle's spline (:math:`\sum_n\nabla\psi_n = 0` and
    :math:`\sum_n\nabla\nabla\psi_n = 0` remove the :math:`+1` of :math:`(f\log f)'`); the
    second, self term is the stiffness :math:`\propto w_i/(\Delta x h^4 f)` of a sparsely
    populated mesh node. With an :class:`ExtrapolatedMesh`, the same combination of the two
    meshes' terms."""
    if isinstance(mesh, ExtrapolatedMesh):
        a, b = mesh.weights
        gf, hf = entropy_grad_hessian(v, w, cell, cells, dx, mesh.fine)
        gc, hc = entropy_grad_hessian(v, w, cell, cells, dx, mesh.coarse)
        return a * gf + b * gc, a * hf + b * hc
    h = mesh.h
    f, mn, y = _deposit(v, w, cell, cells, mesh)
    f = f / (dx * h**2)
    pos = f > 0
    fs = jnp.where(pos, f, 1.0)
    # log f and 1/f side by side: one windowed gather of both, (N, 3, 3, 2)
    table = jnp.stack([jnp.log(fs), jnp.where(pos, 1.0 / fs, 0.0)], axis=-1)
    nodes = jax.lax.gather(table, _corner(cell, mn), _GATHER, (1, 3, 3, 2),
                           mode=jax.lax.GatherScatterMode.CLIP)
    # values, first and second derivatives (in v) at the offsets -1, 0, 1, written out node
    # by node (reductions over the small (3, 3) axes are slow on the CPU)
    bx, by = _spline(y[:, 0], h), _spline(y[:, 1], h)
    gx_ = gy_ = hxx = hxy = hyy = 0.0
    self_scale = w / (dx * h**2)
    for a in range(3):
        for b in range(3):
            lg, iv = nodes[:, a, b, 0], nodes[:, a, b, 1]
            gx, gy = bx[1][a] * by[0][b], bx[0][a] * by[1][b]
            gx_, gy_ = gx_ - lg * gx, gy_ - lg * gy
            hxx = hxx - lg * bx[2][a] * by[0][b] - self_scale * iv * gx * gx
            hxy = hxy - lg * bx[1][a] * by[1][b] - self_scale * iv * gx * gy
            hyy = hyy - lg * bx[0][a] * by[2][b] - self_scale * iv * gy * gy
    return (w[:, None] * jnp.stack([gx_, gy_], axis=1),
            w[:, None] * jnp.stack([hxx, hxy, hyy], axis=1))


def _spline(y, h):
    """The quadratic B-spline's values, first and second derivatives (in v, spacing h) at the
    offsets -1, 0, 1 from the nearest node, ``y`` the offset of the particle from it."""
    return ((0.5 * (0.5 - y) ** 2, 0.75 - y**2, 0.5 * (0.5 + y) ** 2),
            ((y - 0.5) / h, -2 * y / h, (0.5 + y) / h),
            (1 / h**2, -2 / h**2, 1 / h**2))


def diffusion_blocks(v, w, cell, cells: int, dx: float, C: float, u=None):
    r"""The self-coefficient of the collision field,
    :math:`D_i = \Delta x^{-1}\sum_{j\in c(i)} w_j A(v_i - v_j)`, shape ``(N, 3)``
    (``xx, xy, yy``), by the cell moments :math:`W, Y_1, Y_2, T` of :func:`collision_field`:
    :math:`\sum_j w_j A = C[(W|a|^2 - 2a\cdot Y_1 + Y_2)I - (W aa^T - aY_1^T - Y_1a^T + T)]`,
    so that :math:`\dot v_i = D_i g_i - \Delta x^{-1}\sum_j w_j A(v_i - v_j) g_j`."""
    if u is None:
        u = cell_mean(v, w, cell, cells)
    a = v - u[cell]
    a2 = jnp.sum(a * a, axis=1)
    cols = jnp.stack([w, w * a[:, 0], w * a[:, 1], w * a2, w * a[:, 0] ** 2,
                      w * a[:, 0] * a[:, 1], w * a[:, 1] ** 2], axis=1)
    W_, y1x, y1y, Y2_, txx, txy, tyy = (m[:, 0] for m in jnp.split(
        _csum(cols, cell, cells)[cell], 7, axis=1))
    ax, ay = a[:, 0], a[:, 1]
    s1 = W_ * a2 - 2 * (ax * y1x + ay * y1y) + Y2_
    dxx = s1 - (W_ * ax * ax - 2 * ax * y1x + txx)
    dxy = -(W_ * ax * ay - ax * y1y - y1x * ay + txy)
    dyy = s1 - (W_ * ay * ay - 2 * ay * y1y + tyy)
    return (C / dx) * jnp.stack([dxx, dxy, dyy], axis=1)


def block_preconditioner(v, w, cell, cells: int, dx: float, C: float, dt,
                         mesh: VelocityMesh | ExtrapolatedMesh, u=None, hessian=None,
                         diffusion=None):
    r"""The particle-diagonal part of the collision step's Jacobian,
    :math:`P_i = I - 	frac{\Delta t}{2}D_i\,\partial_{v_i}g_i`,
    :math:`\partial_{v_i}g_i = w_i^{-1}\partial^2S/\partial v_i^2` (:func:`diffusion_blocks`,
    :func:`entropy_self_hessian`), at the step's start: returns ``r -> P^{-1} r`` on ``(N, 2)``
    arrays (2 x 2 solves; a block whose determinant is not above 1/2 is left out, identity).
    ``hessian``, ``diffusion``: those blocks when already computed
    (:func:`entropy_grad_hessian`, :func:`diffusion_blocks`).
    :math:`D_i` is semi-definite and the self term of the Hessian negative, so
    :math:`P_i` has eigenvalues :math:`\ge 1` where the self term dominates."""
    D = diffusion_blocks(v, w, cell, cells, dx, C, u) if diffusion is None else diffusion
    if hessian is None:
        hessian = entropy_self_hessian(v, w, cell, cells, dx, mesh)
    Hs = hessian / w[:, None]
    c = -0.5 * dt
    pxx = 1 + c * (D[:, 0] * Hs[:, 0] + D[:, 1] * Hs[:, 1])
    pxy = c * (D[:, 0] * Hs[:, 1] + D[:, 1] * Hs[:, 2])
    pyx = c * (D[:, 1] * Hs[:, 0] + D[:, 2] * Hs[:, 1])
    pyy = 1 + c * (D[:, 1] * Hs[:, 1] + D[:, 2] * Hs[:, 2])
    det = pxx * pyy - pxy * pyx
    ok = det > 0.5
    sdet = jnp.where(ok, det, 1.0)
    ixx, ixy = jnp.where(ok, pyy / sdet, 1.0), jnp.where(ok, -pxy / sdet, 0.0)
    iyx, iyy = jnp.where(ok, -pyx / sdet, 0.0), jnp.where(ok, pxx / sdet, 1.0)

    def apply(r):
        return jnp.stack([ixx * r[:, 0] + ixy * r[:, 1], iyx * r[:, 0] + iyy * r[:, 1]], axis=1)

    return apply


def _csum(a, cell, cells):
    return jax.ops.segment_sum(a, cell, num_segments=cells)


def cell_mean(v, w, cell, cells: int):
    """The weighted mean velocity of each cell, shape ``(cells, 2)`` (0 in an empty cell)."""
    s = _csum(jnp.concatenate([w[:, None], w[:, None] * v], axis=1), cell, cells)
    return s[:, 1:] / jnp.where(s[:, :1] > 0, s[:, :1], 1.0)


def collision_field(v, g, w, cell, cells: int, dx: float, C: float, u=None):
    r""":math:`\dot v_i = \Delta x^{-1}\sum_{j\in c(i)} w_j A(v_i - v_j)(g_i - g_j)` by moments.

    With :math:`a = v_i`, :math:`p = g_i` (relative to the cell mean velocity) and sums over
    :math:`j` in the cell of :math:`w_j(\cdot)` with :math:`b = v_j`, :math:`q = g_j`:

    .. math::

       \sum_j w_j|z|^2(p - q) = p\,(W|a|^2 - 2a\cdot Y_1 + Y_2) - |a|^2 G_1 + 2\,M_{gy}a - R,

       \sum_j w_j z\,z\cdot(p - q) = (a\cdot p)(W a - Y_1) - a(a\cdot G_1) + M_{gy}^T a
       - a(Y_1\cdot p) + T p + a\,\mathrm{tr}M_{gy} - K,

    :math:`Y_1 = \sum w b`, :math:`Y_2 = \sum w|b|^2`, :math:`G_1 = \sum w q`,
    :math:`M_{gy} = \sum w q b^T`, :math:`R = \sum w|b|^2 q`, :math:`T = \sum w b b^T`,
    :math:`K = \sum w b (b\cdot q)`, all gathered in one segment sum. ``u`` (cells, 2): the
    velocity each cell's velocities are measured from (default its mean; the field does not
    depend on it in exact arithmetic, the choice only keeps the cancellations small).
    """
    if u is None:
        u = cell_mean(v, w, cell, cells)
    a = v - u[cell]
    p = g
    a2 = jnp.sum(a * a, axis=1)
    ap = jnp.sum(a * p, axis=1)
    # all cell moments in one segment sum: W, Y1 (2), Y2, G1 (2), Mgy (4), R (2), T (3), K (2)
    cols = jnp.stack([w, w * a[:, 0], w * a[:, 1], w * a2, w * p[:, 0], w * p[:, 1],
                      w * p[:, 0] * a[:, 0], w * p[:, 0] * a[:, 1], w * p[:, 1] * a[:, 0],
                      w * p[:, 1] * a[:, 1], w * a2 * p[:, 0], w * a2 * p[:, 1],
                      w * a[:, 0] ** 2, w * a[:, 0] * a[:, 1], w * a[:, 1] ** 2,
                      w * a[:, 0] * ap, w * a[:, 1] * ap], axis=1)
    mom = _csum(cols, cell, cells)[cell]
    W_, y1x, y1y, Y2_, g1x, g1y = (mom[:, k] for k in range(6))
    mxx, mxy, myx, myy, rx, ry, txx, txy, tyy, kx, ky = (mom[:, k] for k in range(6, 17))
    ax, ay, px, py = a[:, 0], a[:, 1], p[:, 0], p[:, 1]
    # written out by component (batched 2 x 2 products are slow on the CPU)
    s1 = W_ * a2 - 2 * (ax * y1x + ay * y1y) + Y2_
    mga_x, mga_y = mxx * ax + mxy * ay, myx * ax + myy * ay      # M_gy a
    mgta_x, mgta_y = mxx * ax + myx * ay, mxy * ax + myy * ay    # M_gy^T a
    adg = ax * g1x + ay * g1y
    ydp = y1x * px + y1y * py
    trM = mxx + myy
    t1x = px * s1 - a2 * g1x + 2 * mga_x - rx
    t1y = py * s1 - a2 * g1y + 2 * mga_y - ry
    t2x = (ap * (W_ * ax - y1x) - ax * adg + mgta_x - ax * ydp + txx * px + txy * py
           + ax * trM - kx)
    t2y = (ap * (W_ * ay - y1y) - ay * adg + mgta_y - ay * ydp + txy * px + tyy * py
           + ay * trM - ky)
    term1 = jnp.stack([t1x, t1y], axis=1)
    term2 = jnp.stack([t2x, t2y], axis=1)
    return (C / dx) * (term1 - term2)


KERNELS = {"maxwell": 0.0, "coulomb": -3.0}


def kernel_gamma(kernel: str) -> float:
    """The exponent ``gamma`` of ``A(z) = C |z|^gamma (|z|^2 I - z z^T)`` for a kernel name."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel: expected one of {sorted(KERNELS)}, got {kernel!r}")
    return KERNELS[kernel]


def cell_slots(cell, cells: int, cap: int):
    """Slot of every particle in a ``(cells, cap)`` table of the cells' members (sorted by
    cell, stable), and the largest cell occupancy (the table is valid when it is ``<= cap``)."""
    n = cell.shape[0]
    order = jnp.argsort(cell, stable=True)
    cs = cell[order]
    counts = jnp.bincount(cell, length=cells)
    starts = jnp.cumsum(counts) - counts
    rank = jnp.arange(n) - starts[cs]
    slot = jnp.zeros(n, jnp.int32).at[order].set((cs * cap + rank).astype(jnp.int32))
    return slot, jnp.max(counts)


def collision_field_cells(v, g, w, cell, cells: int, dx: float, C: float, gamma: float,
                          cap: int, tile: int = 256):
    r"""The cell-local field :math:`\Delta x^{-1}\sum_{j\in c(i)} w_j A(v_i - v_j)(g_i - g_j)` for
    any kernel exponent, by explicit pair sums inside each cell: the members of each cell are
    gathered into a ``(cells, cap)`` table (zero-weight padding, which adds nothing) and the
    tiled pair reduction of :func:`metriplectic.landau.kernel.pair_apply` runs on every cell.
    Cost :math:`O(\sum_c n_c^2)`. Particles beyond ``cap`` in a cell would be dropped: the
    caller checks the occupancy returned by :func:`cell_slots`."""
    from ..landau.kernel import pair_apply

    slot, _ = cell_slots(cell, cells, cap)
    tab = lambda a, fill=0.0: (jnp.full((cells * cap,) + a.shape[1:], fill, a.dtype)  # noqa: E731
                               .at[slot].set(a, mode="drop").reshape((cells, cap) + a.shape[1:]))
    vt, gt, wt = tab(v), tab(g), tab(w)
    out = jax.vmap(lambda vv, gg, ww: pair_apply(vv, gg, vv, gg, ww, C, gamma,
                                                 tile=min(tile, cap)))(vt, gt, wt)
    return out.reshape(cells * cap, 2)[slot] / dx


def field(v, g, w, cell, cells: int, dx: float, C: float, gamma: float = 0.0,
          cap: int | None = None, u=None):
    """The collision field for the kernel exponent ``gamma``: the moment form for Maxwell
    molecules (``gamma = 0``), cell-local pair sums otherwise (``cap``: the table width,
    default all particles)."""
    if gamma == 0:
        return collision_field(v, g, w, cell, cells, dx, C, u)
    return collision_field_cells(v, g, w, cell, cells, dx, C, gamma,
                                 int(cap or v.shape[0]))


def collision_field_pairs(v, g, w, cell, dx: float, C: float, gamma: float = 0.0):
    """The same field by the explicit pair sum (O(N^2) memory; for tests on small N only)."""
    z = v[:, None, :] - v[None, :, :]
    dg = g[:, None, :] - g[None, :, :]
    same = (cell[:, None] == cell[None, :]).astype(v.dtype)
    z2 = jnp.sum(z * z, axis=-1)
    Adg = z2[..., None] * dg - z * jnp.sum(z * dg, axis=-1)[..., None]
    if gamma != 0:
        pos = z2 > 0
        Adg = Adg * jnp.where(pos, jnp.where(pos, z2, 1.0) ** (0.5 * gamma), 0.0)[..., None]
    return (C / dx) * jnp.sum((same * w[None, :])[..., None] * Adg, axis=1)


def collision_solver(memory: int = VLASOV.anderson_memory, maxit: int = VLASOV.collision_maxit,
                     state_tol: float = VLASOV.collision_state_tol,
                     patience: int = VLASOV.collision_patience):
    r"""The engine's solver of the collision step: :class:`metriplectic.Picard` iteration of
    the fixed point :math:`v' = v + \Delta t\,\mathsf G(\bar v)\bar\nabla S`, Anderson-
    accelerated (``memory`` last differences, least squares by the normal equations),
    ``maxit`` sweeps at most, in the energy mode:
    accepted when :math:`|\bar h\cdot R|` and :math:`|\bar\nabla S\cdot R|` (the step's
    energy error and entropy deficit) are at round-off and :math:`\|R\|_\infty \le`
    ``state_tol`` :math:`\max|v|`; a step whose residual has not reached a new minimum for
    ``patience`` sweeps fails at once (and is retried in smaller pieces by
    :func:`collision_advance`)."""
    from ..integrators.solvers import Picard

    return Picard(max_iter=maxit, anderson=memory, state_tol=state_tol, least_squares="gram",
                  patience=patience)


def collision_step(v, w, cell, dt, C, cells: int, dx: float, mesh: VelocityMesh | ExtrapolatedMesh,
                   solver=None, gamma: float = 0.0, cap: int | None = None,
                   precondition: bool = VLASOV.collision_precondition):
    r"""One discrete-gradient collision step of length ``dt``: ``v', info`` (the engine's
    :class:`~metriplectic.integrators.dg_scheme._StepInfo`: sweeps, status, residual).

    The step equation :math:`R(v') = v' - v - \Delta t\,\mathsf G(\bar v)\bar\nabla S = 0`
    with the discrete gradient taken cell by cell (module docstring) is solved by the engine's
    Picard iteration (:func:`metriplectic.integrators.dg_scheme._picard_step`) with
    ``solver`` (default :func:`collision_solver`), starting from :math:`v' = v` (whose first
    sweep is the explicit step :math:`v + \Delta t\,\mathsf G(v)\nabla S(v)`).

    ``precondition`` (Maxwell molecules only): the sweep is :math:`v' \leftarrow v' - P^{-1}R`
    with :math:`P` the particle-diagonal part of :math:`\partial R/\partial v'` at the step's
    start (:func:`block_preconditioner`), which takes out the stiffness of the entropy's self
    term; the acceptance still tests the residual :math:`R` itself (its projections on the
    discrete gradients: energy and entropy exact as without it), and :math:`P^{-1}R`
    against the state tolerance."""
    from ..integrators import dg_scheme as dg

    solver = collision_solver() if solver is None else solver
    shape = v.shape
    S_c = lambda u: entropy_cells(u, w, cell, cells, dx, mesh)  # noqa: E731
    grad_S = jax.grad(lambda u: jnp.sum(S_c(u)))
    S0 = S_c(v)
    # every sweep conserves each cell's momentum, so the mean is fixed: computed once
    u = cell_mean(v, w, cell, cells)
    pre = bool(precondition) and gamma == 0
    # D varies smoothly with the velocities (relative change O(|v' - v| / |v - u|) in a step):
    # taken at the start; the entropy's self term, which changes on the scale h, at each iterate
    D0 = diffusion_blocks(v, w, cell, cells, dx, C, u) if pre else None

    def terms(xf):
        vp = xf.reshape(shape)
        d = vp - v
        vb = 0.5 * (v + vp)
        if pre:
            gs, hess = entropy_grad_hessian(vb, w, cell, cells, dx, mesh)
        else:
            gs = grad_S(vb)
        sums = _csum(jnp.stack([jnp.sum(d * d, axis=1), jnp.sum(gs * d, axis=1)], axis=1),
                     cell, cells)
        d2, lin = sums[:, 0], sums[:, 1]
        corr = jnp.where(d2 > 0, (S_c(vp) - S0 - lin) / jnp.where(d2 > 0, d2, 1.0), 0.0)
        gbar = gs + corr[cell][:, None] * d
        phi = field(vb, gbar / w[:, None], w, cell, cells, dx, C, gamma, cap, u)
        # the energy's discrete gradient is the midpoint one, w v_bar (H is quadratic)
        r = d - dt * phi
        out = (r.reshape(-1), jnp.max(jnp.abs(phi)), (w[:, None] * vb).reshape(-1),
               gbar.reshape(-1))
        if not pre:
            return out
        mr = block_preconditioner(vb, w, cell, cells, dx, C, dt, mesh, u, hess, D0)(r)
        # every cell's momentum: the correction's weighted cell sums made those of R, so that
        # the sweep x - MR keeps them, as x - R = v + dt Phi does
        dm = _csum(jnp.concatenate([w[:, None], w[:, None] * (mr - r)], axis=1), cell, cells)
        mr = mr - (dm[:, 1:] / jnp.where(dm[:, :1] > 0, dm[:, :1], 1.0))[cell]
        return out + (mr.reshape(-1),)

    linear = dg._Linear("picard", dense_size=False, anderson=int(solver.anderson),
                        state_tol=solver.state_tol, least_squares=solver.least_squares,
                        patience=solver.patience)
    tol = jnp.asarray(dg.DEFAULT_NEWTON_TOL if solver.tol is None else solver.tol)
    z0 = v.reshape(-1)
    invariants = (0.5 * jnp.sum(w[:, None] * v * v), jnp.sum(S0))
    z1, info = dg._picard_step(None, z0, dt, tol, jnp.asarray(solver.max_iter), True, linear,
                               guess=z0, residual_terms=terms, invariants=invariants)
    return z1.reshape(shape), info


def collision_advance(v, w, cell, dt, C, cells: int, dx: float,
                      mesh: VelocityMesh | ExtrapolatedMesh,
                      substeps: int = VLASOV.collision_substeps,
                      refinements: int = VLASOV.collision_refinements,
                      memory: int = VLASOV.anderson_memory, solver=None, gamma: float = 0.0,
                      cap: int | None = None, precondition: bool = VLASOV.collision_precondition):
    """The collision sub-step of length ``dt``: ``substeps`` discrete-gradient steps, halved up to
    ``refinements`` times while a step does not converge (the engine's
    :func:`metriplectic.integrators.dg_scheme._substepped`). ``solver``: default
    :func:`collision_solver` with Anderson ``memory``. Returns ``v', info`` (sweeps of every
    attempt) and the number of steps used."""
    from ..integrators import dg_scheme as dg

    solver = collision_solver(memory) if solver is None else solver

    def solve(u, h):
        return collision_step(u, w, cell, h, C, cells, dx, mesh, solver, gamma, cap, precondition)

    return dg._substepped(solve, v, dt, int(substeps), int(refinements))
