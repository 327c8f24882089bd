r"""The servo-motor's limit cycle in Euler angles (seed paper, eqs. 16-22): exponents and figures.

In canonical variables :math:`z = (\chi, p)` the body spinning about its principal axis
:math:`e_2` at rate :math:`\Omega` is the curve (18)-(19)

.. math::

    \chi^*(t) = (\pi/2,\ \Omega t + \chi_2(0),\ 0), \qquad p^* = (0,\ I_2\Omega,\ 0),

on which the vector field is exactly :math:`(0, \Omega, 0, 0, 0, 0)` (there :math:`D = \mathbf 1`,
:math:`L = p`). Because :math:`\chi_2` is cyclic (neither :math:`D` nor :math:`H`, :math:`S`,
:math:`G` depend on it), the linearisation :math:`\dot{\delta z} = \mathcal J\,\delta z`,
:math:`\mathcal J = \partial f/\partial z\,(z^*)` (by :func:`jax.jacfwd`) is autonomous and its six
eigenvalues are the Floquet exponents of the cycle (defined modulo :math:`i\Omega`; period
:math:`T = 2\pi/|\Omega|`). They are

* :math:`0, 0` (one Jordan block): the phase :math:`\chi_2(0)` and the spin rate
  (:math:`\delta\dot\chi_2 = \delta p_2/I_2`, :math:`\delta\dot p_2 = 0`);
* :math:`\pm i\Omega`, i.e. Floquet multiplier 1: the direction of the spin axis in space
  (a tilt fixed in space is seen as an oscillation of :math:`\chi_1, \chi_3` at the spin
  frequency in this chart);
* the two *deciding* exponents, equal to the two non-zero eigenvalues of the L-space
  linearisation at :math:`L = I_2\Omega e_2` (the third, 0, is the spin rate again):

.. math::

    \lambda^2 - g\Omega^2\Big(\frac{I_1 - I_2}{I_1} + \frac{I_3 - I_2}{I_3}\Big)\lambda
    + \Omega^2(1 + g^2\Omega^2)\frac{(I_1 - I_2)(I_3 - I_2)}{I_1 I_3} = 0,
    \qquad g = 2kC'.

So the cycle family attracts iff :math:`I_2` is extreme *and* the gain has the matching sign
(:math:`g > 0` for the largest, :math:`g < 0` for the smallest inertia); for :math:`I_2`
intermediate it is a saddle for either sign. The attractor is not an isolated cycle: it is the
4-dimensional invariant manifold :math:`\{L = D^{-\top}p \parallel e_2\}` (all spin-axis
directions, rates and phases), normally attracting. See ``docs/euler-angles.md``.

The code is split by concern: :mod:`.canonical` (the cycle in canonical variables and the
linearisations), :mod:`.exponents` (the exponents and the verdict, through the shared
classifier of :mod:`metriplectic.stability`), :mod:`.convergence` (a motion converging onto the
family, measured) and :mod:`.figures` (its plot).
"""

from __future__ import annotations

from .canonical import corrected_eq22_matrix, cycle_state, lspace_jacobian, paper_eq22_matrix
from .convergence import cycle_convergence_data, distance_to_family
from .exponents import (
    NEUTRAL_RTOL,
    CycleAnalysis,
    analyse_cycle,
    exponent_table,
)
from .exponents import TABLE_INERTIAS as TABLE_INERTIAS  # the cases of the docs' table
from .figures import plot_cycle_convergence

__all__ = [
    "NEUTRAL_RTOL",
    "CycleAnalysis",
    "analyse_cycle",
    "corrected_eq22_matrix",
    "cycle_convergence_data",
    "cycle_state",
    "distance_to_family",
    "exponent_table",
    "lspace_jacobian",
    "paper_eq22_matrix",
    "plot_cycle_convergence",
]
