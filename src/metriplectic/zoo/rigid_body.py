r"""The free rigid body with the metriplectic servo-motor (MSM), in angular-momentum space.

Seed paper (Materassi & Morrison), section 3, eqs. (7)-(14). State :math:`L \in \mathbb R^3`
(body-frame angular momentum), inertia :math:`\sigma = \mathrm{diag}(I_1, I_2, I_3)`,
:math:`\omega = \sigma^{-1} L`.

* Poisson bracket (8): :math:`\{L_i, L_j\} = -\varepsilon_{ij}{}^k L_k`, so
  :math:`J(L)\nabla H = L \times \omega` (Euler's equations).
* Energy (9): :math:`H = \tfrac12 L^\top \sigma^{-1} L`.
* Entropy: a Casimir :math:`S = C(L^2)`; any differentiable monotone :math:`C`.
* Metric: :math:`\Gamma = (k/\zeta)(\omega^2 \mathbf 1 - \omega\otimes\omega)`, with the paper's
  :math:`\zeta = -1` (so :math:`\zeta\Gamma = k(\omega^2\mathbf 1 - \omega\otimes\omega)\succeq 0`
  for :math:`k \ge 0`); :math:`\Gamma\,\omega = \Gamma\nabla H = 0`.
* Servo torque (14):
  :math:`\tau = \zeta\Gamma\nabla C = 2kC'(L^2)[\omega^2 L - (\omega\cdot L)\,\omega]`,
  with mechanical power :math:`\tau\cdot\omega = 0` identically.

Equation of motion (after eq. 14, re-derived):

.. math::

    \dot L = L\times\omega + g(L^2)\,[(L^\top\sigma^{-2}L)\,L - (L^\top\sigma^{-1}L)\,\sigma^{-1}L],
    \qquad g = 2kC'(L^2).

**Gain and entropy sign.** The paper's figures use a constant ``gain`` :math:`g = 2kC' = \pm 0.1`.
Here ``rigid_body(gain=g)`` takes :math:`C(x) = \mathrm{sign}(g)\,x/2` and :math:`k = |g|`, so
:math:`2kC' = g` *and* :math:`k \ge 0`: the system stays a complete metriplectic system with
non-decreasing entropy for either sign. For :math:`g > 0` the entropy is :math:`+L^2/2` and
:math:`|L|` grows on the energy ellipsoid towards the axis of largest inertia
(:math:`L^2 = 2 I_\max H`); for :math:`g < 0` it is :math:`-L^2/2` and the body is driven to the
axis of smallest inertia. Both match the paper's Figures 1-12.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..brackets import lie_poisson, so3_structure_constants
from ..system import MetriplecticSystem
from ._example import Example

enable_x64()

__all__ = [
    "COORDINATES",
    "DEFAULT_INERTIA",
    "EXAMPLE",
    "ZETA",
    "angular_velocity",
    "axis_angle",
    "check_inertia",
    "free_top_solution",
    "rigid_body",
    "servo_power",
    "servo_torque",
]

#: The paper's constant :math:`\zeta` (negative, eq. 13's remark).
ZETA = -1.0
#: The paper's inertias (section 3, the figures): :math:`I_1 = 10, I_2 = 5, I_3 = 1`.
DEFAULT_INERTIA = (10.0, 5.0, 1.0)
#: The servo-motor's coordinates (``simulate ... --coordinates``) and their registered examples:
#: the angular momentum L (this module) and the Euler angles with their momenta
#: (:mod:`.rigid_body_euler`).
COORDINATES = {"L": "rigid-body", "euler": "rigid-body-euler"}

_so3 = lie_poisson(so3_structure_constants())


def _J(L: jax.Array, p: Any) -> jax.Array:
    return _so3(L, p)


def _H(L: jax.Array, p: Any) -> jax.Array:
    return 0.5 * jnp.sum(L * L / p["inertia"])


def _G(L: jax.Array, p: Any) -> jax.Array:
    w = L / p["inertia"]
    return (p["k"] / ZETA) * (jnp.dot(w, w) * jnp.eye(3) - jnp.outer(w, w))


def _S_default(L: jax.Array, p: Any) -> jax.Array:
    return p["casimir_sign"] * 0.5 * jnp.dot(L, L)


def check_inertia(inertia: Any) -> np.ndarray:
    """Three positive finite inertias, or a one-line ValueError."""
    arr = np.asarray(inertia, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(
            "inertia: expected three positive finite moments of inertia; "
            f"got {np.asarray(inertia).tolist()}"
        )
    return arr


#: The largest rate (1 / time) of the servo-motor's field that an adaptive run can follow:
#: DOP853's error norm squares field values divided by atol, which float64 holds up to ~1e308.
MAX_RATE = 1e100


def check_servo_rates(inertia: Any, gain: float, L_norm: float, *, names: tuple[str, str, str] = (
        "inertia", "gain", "L0"), max_rate: float = MAX_RATE) -> None:
    r"""Refuse (one-line ValueError naming the culprit) a servo-motor whose rates float64 cannot
    hold: the rotation rate :math:`|\omega| \le |L|/I_\min` and the servo rate
    :math:`|g|\,|\omega|^2 \le |g| |L|^2/I_\min^2` must stay below ``max_rate``, and so
    must the ratio of the largest moment to the smallest.

    ``names``: how the caller calls the inertia, the gain and the momentum. The rotation rate
    is blamed on the inertia or on :math:`|L|`, whichever is further from 1 in magnitude.
    """
    arr = check_inertia(inertia)
    I_min = float(np.min(arr))
    if float(np.max(arr)) / I_min > max_rate:
        raise ValueError(f"{names[0]}: the moments {arr.tolist()} differ by more than a factor "
                         f"{max_rate:g} (float64 runs lose them); choose moments of similar "
                         f"magnitude")
    R, g = float(L_norm), abs(float(gain))
    log_rot = math.log10(R) - math.log10(I_min) if R > 0 else -math.inf
    if log_rot > math.log10(max_rate):
        culprit = names[0] if abs(math.log10(I_min)) >= abs(math.log10(R)) else names[2]
        raise ValueError(
            f"{culprit}: the rotation rate |L|/I_min = 10^{log_rot:.0f} (|L| = {R:g}, I_min = "
            f"{I_min:g}) is beyond what float64 runs hold (<= {max_rate:g}); choose moments and "
            f"|L| of similar magnitude")
    if g > 0 and math.log10(g) + 2 * log_rot > math.log10(max_rate):
        g_max = max_rate / 10 ** (2 * log_rot)
        raise ValueError(
            f"{names[1]}: the servo rate |gain| |L|^2/I_min^2 = 10^"
            f"{math.log10(g) + 2 * log_rot:.0f} is beyond what float64 runs hold "
            f"(<= {max_rate:g}); choose |gain| below {g_max:.2g} at these inertia and |L|")


def rigid_body(
    inertia: Any = DEFAULT_INERTIA,
    gain: float = 0.1,
    *,
    casimir: Callable[[jax.Array], jax.Array] | None = None,
    k: float | None = None,
) -> MetriplecticSystem:
    r"""The rigid body with the metriplectic servo-motor.

    Parameters
    ----------
    inertia:
        Principal moments :math:`(I_1, I_2, I_3)`, positive, in any order.
    gain:
        The constant :math:`g = 2kC'(L^2)` of the paper's figures (default 0.1); ``0`` gives the
        free rigid body. Ignored when ``casimir`` is given.
    casimir, k:
        A user-chosen Casimir :math:`C(x)` of :math:`x = L^2` (JAX-differentiable, increasing for
        an entropy that grows with :math:`|L|`) and the metric scale :math:`k \ge 0`; then the
        gain is :math:`2kC'(L^2)`, no longer constant.
    """
    inertia = check_inertia(inertia)
    if casimir is None:
        g = float(gain)
        if not np.isfinite(g):
            raise ValueError(f"gain: expected a finite number; got {gain!r}")
        params = {"inertia": inertia, "k": abs(g), "casimir_sign": 1.0 if g >= 0 else -1.0}
        S = _S_default
        # constant text: the description is a static field, part of the compilation key
        desc = "rigid body with servo-motor, constant gain 2kC'"
    else:
        if k is None or not np.isfinite(k) or k < 0:
            raise ValueError(f"k: a custom casimir needs a finite metric scale k >= 0; got {k!r}")
        params = {"inertia": inertia, "k": float(k)}

        def S(L: jax.Array, p: Any) -> jax.Array:
            return casimir(jnp.dot(L, L))

        desc = "rigid body with servo-motor, custom Casimir C(L^2)"
    return MetriplecticSystem(
        J=_J, G=_G, H=_H, S=S, names=("L1", "L2", "L3"), zeta=ZETA, params=params,
        name="rigid-body", description=desc,
    )


def angular_velocity(system: MetriplecticSystem, L: Any) -> jax.Array:
    r""":math:`\omega = \sigma^{-1} L` (works on batches)."""
    return jnp.asarray(L) / system.params["inertia"]


def servo_torque(system: MetriplecticSystem, L: Any) -> jax.Array:
    r"""Servo torque (14), :math:`\tau = \zeta\Gamma\nabla C`: the field's irreversible part."""
    return system.dissipative_field(L)


def servo_power(system: MetriplecticSystem, L: Any) -> jax.Array:
    r"""Mechanical power :math:`\tau\cdot\omega` of the servo (identically zero)."""
    return jnp.sum(servo_torque(system, L) * angular_velocity(system, L), axis=-1)


def axis_angle(L: Any) -> tuple[np.ndarray, np.ndarray]:
    r"""Angle (rad) between :math:`L` and its nearest principal axis, and that axis' index.

    Computed as :math:`\arctan(|L_\perp| / |L_\parallel|)` with :math:`|L_\perp|^2` summed
    from the two other components, accurate to rounding at any angle (an arccos of a dot
    product loses everything below :math:`\sqrt{\epsilon}`, and :math:`|L|^2 - L_\parallel^2`
    loses a relative :math:`\epsilon/\theta^2`: 1e-4 at :math:`\theta = 10^{-6}`).
    """
    L = np.asarray(L, dtype=float)
    a = np.abs(L)
    axis = np.argmax(a, axis=-1)
    par = np.take_along_axis(a, axis[..., None], axis=-1)[..., 0]
    others = np.arange(L.shape[-1]) != axis[..., None]
    perp = np.sqrt(np.sum(np.where(others, L * L, 0.0), axis=-1))
    return np.arctan2(perp, par), axis


def axis_angle_jax(L: jax.Array) -> jax.Array:
    """:func:`axis_angle`'s angle, traceable (for integration events)."""
    a = jnp.abs(L)
    axis = jnp.argmax(a, axis=-1)
    par = jnp.max(a, axis=-1)
    others = jnp.arange(L.shape[-1]) != axis[..., None]
    perp = jnp.sqrt(jnp.sum(jnp.where(others, L * L, 0.0), axis=-1))
    return jnp.arctan2(perp, par)


def free_top_solution(inertia: Any, L0: Any, t: Any) -> np.ndarray:
    r"""Closed-form motion of the free rigid body (gain 0), by Jacobi elliptic functions.

    Landau & Lifshitz, *Mechanics*, §37: label the axes :math:`a, b, c` so that
    :math:`I_a < I_b < I_c` when :math:`M^2 > 2EI_b` (and reversed when :math:`M^2 < 2EI_b`),
    with :math:`M^2 = L^2` and :math:`E = H`. Then

    .. math::

        \Omega_a = A_a\,\mathrm{cn}\,\tau,\quad \Omega_b = A_b\,\mathrm{sn}\,\tau,\quad
        \Omega_c = A_c\,\mathrm{dn}\,\tau,\qquad
        A_a^2 = \frac{2EI_c - M^2}{I_a(I_c - I_a)},\;
        A_b^2 = \frac{2EI_c - M^2}{I_b(I_c - I_b)},\;
        A_c^2 = \frac{M^2 - 2EI_a}{I_c(I_c - I_a)},

    with parameter :math:`m = \frac{(I_b - I_a)(2EI_c - M^2)}{(I_c - I_b)(M^2 - 2EI_a)}`.
    The rate :math:`\dot\tau` follows from Euler's equation for :math:`\Omega_b` (which fixes its
    sign for either labelling), and the phase :math:`\tau_0` from :math:`L_0` via the incomplete
    elliptic integral. Returns :math:`L(t)`, shape ``(len(t), 3)``.
    """
    from scipy.special import ellipj, ellipkinc

    inertia = check_inertia(inertia)
    L0 = np.asarray(L0, dtype=float)
    t = np.asarray(t, dtype=float)
    M2 = float(L0 @ L0)
    E = float(0.5 * np.sum(L0**2 / inertia))
    order = list(np.argsort(inertia))  # ascending: a, b, c
    ib = order[1]
    if abs(M2 - 2 * E * inertia[ib]) <= 1e-12 * M2:
        raise ValueError("L0: on the separatrix M^2 = 2 E I_b the motion is not periodic")
    if M2 < 2 * E * inertia[ib]:
        order = order[::-1]
    a, b, c = order
    Ia, Ib, Ic = inertia[a], inertia[b], inertia[c]
    w0 = L0 / inertia
    Aa = np.sqrt((2 * E * Ic - M2) / (Ia * (Ic - Ia)))
    Ab = np.sqrt((2 * E * Ic - M2) / (Ib * (Ic - Ib)))
    Ac = np.sqrt((M2 - 2 * E * Ia) / (Ic * (Ic - Ia))) * np.sign(w0[c])
    m = (Ib - Ia) * (2 * E * Ic - M2) / ((Ic - Ib) * (M2 - 2 * E * Ia))
    # Euler: dL/dt = L x omega gives (L x omega)_b = -parity (I_c - I_a) w_a w_c with
    # parity = (e_a x e_c) . e_b; with d sn/d tau = cn dn this fixes
    # tau' = -parity (I_c - I_a) A_a A_c / (I_b A_b), whichever way the axes are labelled.
    eb = np.zeros(3)
    eb[b] = 1.0
    ea = np.zeros(3)
    ea[a] = 1.0
    ec = np.zeros(3)
    ec[c] = 1.0
    parity = float(np.cross(ea, ec) @ eb)  # +1 or -1
    rate = -parity * (Ic - Ia) * Aa * Ac / (Ib * Ab)
    phi0 = np.arctan2(w0[b] / Ab, w0[a] / Aa)
    tau0 = ellipkinc(phi0, m)
    sn, cn, dn, _ = ellipj(tau0 + rate * t, m)
    omega = np.zeros(t.shape + (3,))
    omega[..., a] = Aa * cn
    omega[..., b] = Ab * sn
    omega[..., c] = Ac * dn
    return omega * inertia


def _make(inertia: Any = DEFAULT_INERTIA, gain: float = 0.1, L0: Any = (0.1, 1.0, 0.1)):
    L0 = np.asarray(L0, dtype=float)
    if L0.shape != (3,) or not np.all(np.isfinite(L0)) or not np.any(L0 != 0):
        raise ValueError(f"L0: expected three finite components, not all zero; got {L0.tolist()}")
    return rigid_body(inertia, gain), L0


def _equilibrium(system: MetriplecticSystem, L0: np.ndarray) -> np.ndarray:
    """Final state from energy conservation: the axis of largest (gain > 0) or smallest inertia."""
    inertia = np.asarray(system.params["inertia"])
    sign = float(system.params.get("casimir_sign", 1.0))
    if float(system.params["k"]) == 0:
        raise ValueError("gain: the free rigid body (gain 0) has no attracting equilibrium")
    i = int(np.argmax(inertia) if sign > 0 else np.argmin(inertia))
    H0 = float(0.5 * np.sum(L0**2 / inertia))
    out = np.zeros(3)
    out[i] = np.sign(L0[i]) * np.sqrt(2 * inertia[i] * H0) if L0[i] != 0 else np.sqrt(
        2 * inertia[i] * H0
    )
    return out


EXAMPLE = Example(
    name="rigid-body",
    description="Free rigid body with the metriplectic servo-motor (seed paper, section 3)",
    defaults={"inertia": DEFAULT_INERTIA, "gain": 0.1, "L0": (0.1, 1.0, 0.1)},
    make=_make,
    t_end=100.0,
    dt=0.1,
    reference="Materassi & Morrison, Metriplectic formalism: friction and much more, sec. 3",
    equilibrium=_equilibrium,
    coordinates=COORDINATES,
    options=("inertia", "gain", "L0"),
    json_params=("inertia", "gain"),
    json_aliases={"L": "state"},  # the state is L itself
)
