r"""Linear stability from eigenvalues: one classifier for fixed points and for cycles.

Near a fixed point (or, through its Floquet exponents, a periodic orbit) the linearisation
:math:`\dot{\delta z} = \mathcal J\,\delta z` decides stability through the real parts of the
*deciding* eigenvalues, those left after the neutral ones (directions along a family of
equilibria or cycles, the phase of a cycle) are removed:

* every real part below :math:`-\mathrm{tol}`: **attracting** (perturbations decay as
  :math:`e^{\mathrm{Re}\,\lambda\,t}`);
* every one above :math:`\mathrm{tol}`: **repelling**;
* some of each sign: **saddle**;
* none outside :math:`[-\mathrm{tol}, \mathrm{tol}]`: **center** (oscillation; neither);
* otherwise (some zero, the others of one sign): **degenerate**, undecided at linear order.

:math:`\mathrm{tol} = \mathrm{rtol}\cdot\mathrm{scale}`, the scale being the size of the Jacobian:
eigenvalues that vanish in exact arithmetic are computed as a few :math:`\varepsilon` times that
size (a Jordan block as :math:`\sqrt\varepsilon` times it), so only a relative tolerance is
meaningful. :func:`metriplectic.equilibria.rigid_body_equilibria` classifies with
:func:`classify`; :func:`metriplectic.cycle.analyse_cycle` with :func:`classify_family`, the
same classifier for a member of a family whose number of neutral exponents is known in advance.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FAMILY_KINDS", "KINDS", "classify", "classify_family"]

#: The kinds :func:`classify` returns.
KINDS = ("attracting", "saddle", "repelling", "center", "degenerate")


def classify(eigenvalues: np.ndarray, scale: float, rtol: float = 1e-9) -> str:
    """Kind of a fixed point or cycle from its deciding eigenvalues (neutral ones removed).

    Real parts within ``rtol * scale`` of zero count as zero, ``scale`` being the size of the
    Jacobian. All zero (or none left): "center" (oscillation, neither attracting nor repelling);
    all negative: "attracting"; all positive: "repelling"; both signs: "saddle"; otherwise
    "degenerate".
    """
    re = np.real(np.asarray(eigenvalues))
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


#: The kinds :func:`classify_family` returns.
FAMILY_KINDS = ("attracting", "saddle", "repelling", "unstable", "center", "degenerate")


def classify_family(deciding: np.ndarray, scale: float, rtol: float = 1e-9, *,
                    n_neutral: int, expected_neutral: int) -> str:
    r"""Kind of a member of a family (of equilibria or of cycles) from its deciding eigenvalues.

    ``n_neutral`` eigenvalues were found neutral where the family has ``expected_neutral``
    (its dimension, plus the phase of a cycle). :func:`classify` decides, but a verdict that
    needs every neutral direction accounted for does not survive a wrong count: "attracting"
    and "repelling" need ``n_neutral == expected_neutral``; with another count a growing
    deciding eigenvalue gives "unstable" and no growth "degenerate". "saddle" (growth and
    decay) and "center" (neither) hold whatever the count.
    """
    deciding = np.asarray(deciding)
    base = classify(deciding, scale, rtol)
    tol = rtol * max(scale, np.finfo(float).tiny)
    counted = n_neutral == expected_neutral
    if base == "saddle":
        return "saddle"
    if base == "repelling" or (base == "degenerate" and np.any(np.real(deciding) > tol)):
        return "repelling" if base == "repelling" and counted else "unstable"
    if base == "attracting" and counted:
        return "attracting"
    if base == "center":
        return "center"
    return "degenerate"
