r"""Equilibria of the servo-motor rigid body and their linear stability on the energy surface.

**Where the equilibria are.** With :math:`\omega = \sigma^{-1}L`, the field
:math:`\dot L = L\times\omega + g\,[\omega^2 L - (\omega\cdot L)\,\omega]` vanishes iff
:math:`L\parallel\omega`: the Hamiltonian part :math:`L\times\omega` is orthogonal to both
:math:`L` and :math:`\omega` while the servo part lies in their plane, so both must vanish, and
each vanishes exactly when :math:`L \parallel \omega` (for the servo part, by Cauchy-Schwarz).
Hence the equilibria are the eigen-directions of :math:`\sigma`: :math:`L = \pm R\,e_i` for
distinct inertias (for repeated inertias, whole circles of them).

**Linearisation** (by automatic differentiation of the field). At :math:`L^* = R e_i`, with
:math:`(j, k)` the other two axes and :math:`d_j = g\,\frac{R^2}{I_i}\left(\frac1{I_i} -
\frac1{I_j}\right)`, the Jacobian has

* the eigenvalue :math:`0` along :math:`e_i`: moving along the axis stays on the family of
  equilibria :math:`L = r e_i`, transverse to the energy surface. It is neutral, not a sign of
  marginal stability;
* on the energy surface (the plane :math:`\perp e_i`, invariant because
  :math:`\omega^{*\top}\,\mathrm{D}f = 0`) the block
  :math:`\begin{pmatrix} d_j & R(1/I_i - 1/I_k)\\ R(1/I_j - 1/I_i) & d_k\end{pmatrix}`
  (for the cyclic order :math:`i, j, k`), with trace :math:`d_j + d_k` and determinant
  :math:`d_j d_k + R^2 (1/I_i - 1/I_k)(1/I_i - 1/I_j)`.

For :math:`g = 0` this reproduces the free top (centre on the largest and smallest axes, saddle on
the intermediate one: the paper's stability statement). For :math:`g > 0` the largest axis is
*attracting*, the smallest *repelling*, the intermediate a *saddle*; for :math:`g < 0` the
smallest is attracting and the largest repelling. The paper's "L(1) and L(3) are stable" is the
free-body (Hamiltonian) statement; with the servo on only one of them attracts.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._jax import enable_x64
from .zoo.rigid_body import check_inertia, rigid_body

enable_x64()

__all__ = ["classify", "rigid_body_equilibria"]

#: Kinds reported for an equilibrium on its energy surface.
KINDS = ("attracting", "saddle", "repelling", "center", "degenerate")


def classify(eigenvalues: np.ndarray, scale: float, rtol: float = 1e-9) -> str:
    """Kind of a fixed point from its on-surface eigenvalues (neutral one already removed).

    Real parts within ``rtol * scale`` of zero count as zero, ``scale`` being the size of the
    Jacobian. All zero: "center" (oscillation, neither attracting nor repelling); all negative:
    "attracting"; all positive: "repelling"; both signs: "saddle"; otherwise "degenerate".
    """
    re = np.real(eigenvalues)
    tol = rtol * max(scale, np.finfo(float).tiny)
    neg, pos = re < -tol, re > tol
    if not neg.any() and not pos.any():
        return "center"
    if neg.all():
        return "attracting"
    if pos.all():
        return "repelling"
    if neg.any() and pos.any():
        return "saddle"
    return "degenerate"


def rigid_body_equilibria(inertia: Any, gain: float, L_norm: float) -> list[dict[str, Any]]:
    """The equilibria :math:`L = \\pm R e_i` with their eigenvalues and kind.

    Each entry: ``L``, ``axis`` (1-based, the paper's numbering), ``inertia`` of that axis,
    ``energy``, ``eigenvalues`` (all three, as ``[re, im]``), ``neutral_eigenvalue`` (the one
    along the family of equilibria, with how far it is from zero), ``surface_eigenvalues`` (the
    two on the energy surface), ``kind``, and ``residual`` (:math:`|f(L)|`, which must be 0).
    """
    inertia = check_inertia(inertia)
    g = float(gain)
    if not np.isfinite(g):
        raise ValueError(f"gain: expected a finite number; got {gain!r}")
    R = float(L_norm)
    if not np.isfinite(R) or R <= 0:
        raise ValueError(f"L_norm: expected a positive finite |L|; got {L_norm!r}")
    system = rigid_body(inertia, g)
    jac = jax.jit(jax.jacfwd(system.vector_field))
    out: list[dict[str, Any]] = []
    repeated = len(np.unique(inertia)) < 3
    for i in range(3):
        for sign in (1.0, -1.0):
            L = np.zeros(3)
            L[i] = sign * R
            Jm = np.asarray(jac(jnp.asarray(L)))
            if not np.all(np.isfinite(Jm)):
                from .validation import raise_non_finite

                raise_non_finite("the linearisation at L = +-L_norm e_i",
                                 {"L_norm": R, "inertia": inertia, "gain": g}, blame="L_norm")
            vals, vecs = np.linalg.eig(Jm)
            # the neutral direction is the family L = r e_i: the eigenvector closest to e_i
            along = np.abs(vecs[i, :]) / np.linalg.norm(vecs, axis=0)
            n_idx = int(np.argmax(along))
            surface = np.delete(vals, n_idx)
            scale = float(np.abs(Jm).max())
            kind = classify(surface, scale)
            if repeated and np.sum(inertia == inertia[i]) > 1:
                kind = "degenerate"  # a circle of equilibria: one more neutral direction
            out.append(
                {
                    "L": L.tolist(),
                    "axis": i + 1,
                    "inertia": float(inertia[i]),
                    "energy": float(0.5 * R * R / inertia[i]),
                    "eigenvalues": [[float(v.real), float(v.imag)] for v in vals],
                    "neutral_eigenvalue": [float(vals[n_idx].real), float(vals[n_idx].imag)],
                    "neutral_direction": "along the family of equilibria L = r e_i, "
                    "transverse to the energy surface",
                    "surface_eigenvalues": [[float(v.real), float(v.imag)] for v in surface],
                    "kind": kind,
                    "residual": float(np.linalg.norm(np.asarray(system.vector_field(L)))),
                }
            )
    return out
