r"""The servo-motor rigid body in Euler angles and their conjugate momenta (seed paper, eqs. 15-21).

State :math:`z = (\chi_1, \chi_2, \chi_3, p_1, p_2, p_3)`: the z-x-z Euler angles
:math:`\chi = (\theta, \varphi, \psi)` and their canonical momenta. The body-frame angular velocity
is :math:`\omega = D(\chi)\,\dot\chi` with (the paper's matrix, columns
:math:`\dot\theta, \dot\varphi, \dot\psi`)

.. math::

    D(\chi) = \begin{pmatrix} \cos\chi_3 & \sin\chi_1\sin\chi_3 & 0 \\
                              -\sin\chi_3 & \sin\chi_1\cos\chi_3 & 0 \\
                              0 & \cos\chi_1 & 1 \end{pmatrix}, \qquad \det D = \sin\chi_1 .

From the Lagrangian :math:`\tfrac12\dot\chi^\top D^\top\sigma D\dot\chi` the momenta are
:math:`p = D^\top\sigma D\dot\chi = D^\top L`, so

.. math::

    L = D^{-\top} p, \qquad \omega = A p, \quad A = \sigma^{-1} D^{-\top}, \qquad
    H(\chi, p) = \tfrac12 p^\top A^\top \sigma A\, p = \tfrac12 L^\top\sigma^{-1}L ,

and Hamilton's equations with the canonical :math:`J` are the paper's (15):
:math:`\dot\chi = A^\top\sigma A p = D^{-1}\omega`, :math:`\dot p = -\partial H/\partial\chi`.

**The servo term (derived, not eq. 20).** With :math:`\Delta_\chi = 0`,
:math:`\dot L = \frac{d}{dt}(D^{-\top}) p + D^{-\top}\dot p`; the Hamiltonian part reproduces
Euler's :math:`L\times\omega`, so the servo adds :math:`D^{-\top}\Delta_p` to :math:`\dot L`.
Requiring this to be the L-space torque (14), :math:`\tau = \zeta\Gamma\nabla_L C`, gives

.. math::

    \Delta_p = D^\top\tau = 2kC'\,D^\top[\omega^2 L - (\omega\cdot L)\,\omega] .

The printed eq. (20), :math:`\Delta_p = 2\zeta C' A^{-1}\Gamma\sigma^2 A p
= D^\top\sigma\,(2\zeta C'\Gamma)\,\sigma L`, maps to :math:`\sigma\tau_\Gamma\sigma L` instead
and does not conserve :math:`H` (:func:`paper_eq20_delta_p`; see ``docs/euler-angles.md``).

**As a metriplectic system.** :math:`J` canonical (6x6), :math:`H(\chi, p)` above,
:math:`S = C(L^2)` with :math:`L = D^{-\top}p` (the same Casimir as :mod:`.rigid_body`,
:math:`C = \mathrm{sign}(g) L^2/2`, :math:`k = |g|`, :math:`\zeta = -1`), and the lifted metric

.. math::

    G(\chi, p) = \begin{pmatrix} 0 & 0 \\ 0 & D^\top\Gamma D \end{pmatrix}: \qquad
    \zeta G\nabla S = (0,\ D^\top\zeta\Gamma\nabla_L C) = (0, \Delta_p), \qquad
    G\nabla H = (0,\ D^\top\Gamma\,\omega) = 0,

because :math:`\nabla_p S = D^{-1}\nabla_L C` and :math:`\nabla_p H = D^{-1}\omega`. The canonical
bracket is nondegenerate, so :math:`S` is *not* a Casimir (:math:`J\nabla S\ne0`); it is an
integral of this particular :math:`H` (:math:`\{S, H\} = 0`), which is all that
:math:`\dot H = 0`, :math:`\dot S\ge0` need.

**Gimbal lock.** :math:`\det D = \sin\chi_1`: the chart is singular where the body 3-axis is
parallel to the space Z axis. The system's chart (:func:`euler_chart`, a
:class:`metriplectic.chart.Chart` declared by the registered example ``rigid-body-euler``)
ends there: :func:`integrate_euler` and ``metriplectic simulate rigid-body-euler`` stop and
raise :class:`GimbalLockError` (see :data:`GIMBAL_LOCK_TOL`).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..chart import Chart, ChartError, integrate_in_chart
from ..system import MetriplecticSystem
from ..trajectory import Trajectory
from ._example import Example
from .rigid_body import COORDINATES, DEFAULT_INERTIA, ZETA, check_inertia

enable_x64()

__all__ = [
    "DEFAULT_CHI0",
    "DERIVED",
    "EULER_NAMES",
    "EXAMPLE",
    "GIMBAL_LOCK_TOL",
    "GimbalLockError",
    "body_momentum",
    "canonical_momentum",
    "euler_A",
    "euler_D",
    "euler_D_inv",
    "euler_chart",
    "integrate_euler",
    "make_euler",
    "paper_eq20_delta_p",
    "paper_eq20_system",
    "paper_eq20_vector_field",
    "rigid_body_euler",
    "servo_delta_p",
]

#: Default initial Euler angles :math:`(\theta, \varphi, \psi) = (\pi/2, 0, 0)`: there
#: :math:`D = \mathbf 1`, so :math:`p_0 = L_0`; it is the chart point of the paper's cycle (18).
DEFAULT_CHI0 = (math.pi / 2, 0.0, 0.0)

#: Component names of the state.
EULER_NAMES = ("chi1", "chi2", "chi3", "p1", "p2", "p3")

#: Integration stops when :math:`\chi_1` comes within :math:`\arcsin` of this of a multiple of
#: :math:`\pi` (or crosses one). Rationale (measured in ``docs/euler-angles.md``): the map
#: :math:`L = D^{-\top}p` amplifies errors by about :math:`1/|\sin\chi_1|`; for near misses at
#: tolerances 1e-12 the mapped :math:`L` is accurate to 1e-10 at closest approach
#: 1e-5, 1.7e-9 at 1e-6, 1.7e-7 at 1e-7 and 1.5e-5 at 1e-8, with ten times more steps per
#: decade; below 1e-6 the chart no longer gives the 1e-8 accuracy the library promises.
#: Change with ``integrate_euler(gimbal_tol=...)``.
GIMBAL_LOCK_TOL = 1e-6


class GimbalLockError(ChartError):
    r"""The motion reached the Euler-angle singularity :math:`\sin\chi_1 = 0` (gimbal lock).

    Attributes: ``t``, the time at which :math:`|\sin\chi_1|` reached the threshold
    (interpolated between saved states); ``state``, the last saved state inside the chart;
    ``t_detected``, the end of the solver step that detected it; ``trajectory``, the saved
    motion up to there. A :class:`metriplectic.chart.ChartError`, hence a RuntimeError.
    """


# ---------------------------------------------------------------------------- kinematics


def euler_D(chi: jax.Array) -> jax.Array:
    r""":math:`D(\chi)` of :math:`\omega = D\dot\chi` (z-x-z, the paper's matrix);
    :math:`\det D = \sin\chi_1`."""
    s1, c1 = jnp.sin(chi[0]), jnp.cos(chi[0])
    s3, c3 = jnp.sin(chi[2]), jnp.cos(chi[2])
    zero, one = jnp.zeros_like(s1), jnp.ones_like(s1)
    return jnp.array([[c3, s1 * s3, zero], [-s3, s1 * c3, zero], [zero, c1, one]])


def euler_D_inv(chi: jax.Array) -> jax.Array:
    r""":math:`D^{-1} = \begin{pmatrix} c_3 & -s_3 & 0\\ s_3/s_1 & c_3/s_1 & 0\\
    -c_1 s_3/s_1 & -c_1 c_3/s_1 & 1\end{pmatrix}` in closed form (singular at :math:`s_1 = 0`)."""
    s1, c1 = jnp.sin(chi[0]), jnp.cos(chi[0])
    s3, c3 = jnp.sin(chi[2]), jnp.cos(chi[2])
    zero, one = jnp.zeros_like(s1), jnp.ones_like(s1)
    return jnp.array(
        [[c3, -s3, zero], [s3 / s1, c3 / s1, zero], [-c1 * s3 / s1, -c1 * c3 / s1, one]]
    )


def euler_A(chi: jax.Array, inertia: Any) -> jax.Array:
    r""":math:`A(\chi) = \sigma^{-1} D^{-\top}` of :math:`\omega = A p` (the paper's A)."""
    return euler_D_inv(chi).T / jnp.asarray(inertia)[:, None]


def body_momentum(z: Any) -> jax.Array:
    r"""Body angular momentum :math:`L = D(\chi)^{-\top} p` of a state (or batch) ``(..., 6)``.

    In closed form :math:`L_1 = c_3 p_1 + s_3 (p_2 - c_1 p_3)/s_1`,
    :math:`L_2 = -s_3 p_1 + c_3 (p_2 - c_1 p_3)/s_1`, :math:`L_3 = p_3`.
    """
    z = jnp.asarray(z, dtype=jnp.float64)
    th, ps = z[..., 0], z[..., 2]
    p1, p2, p3 = z[..., 3], z[..., 4], z[..., 5]
    s1, c1, s3, c3 = jnp.sin(th), jnp.cos(th), jnp.sin(ps), jnp.cos(ps)
    q = (p2 - c1 * p3) / s1
    return jnp.stack([c3 * p1 + s3 * q, -s3 * p1 + c3 * q, p3], axis=-1)


def canonical_momentum(chi: Any, L: Any) -> np.ndarray:
    r""":math:`p = D(\chi)^\top L`: the momenta of body angular momentum L at angles chi."""
    chi = jnp.asarray(chi, dtype=jnp.float64)
    return np.asarray(euler_D(chi).T @ jnp.asarray(L, dtype=jnp.float64))


# ---------------------------------------------------------------------------- the system


def _L(z: jax.Array) -> jax.Array:
    return body_momentum(z)


def _omega(z: jax.Array, params: Any) -> jax.Array:
    return _L(z) / params["inertia"]


def _J(z: jax.Array, params: Any) -> jax.Array:
    eye = jnp.eye(3)
    zero = jnp.zeros((3, 3))
    return jnp.block([[zero, eye], [-eye, zero]])


def _H(z: jax.Array, params: Any) -> jax.Array:
    L = _L(z)
    return 0.5 * jnp.sum(L * L / params["inertia"])


def _S(z: jax.Array, params: Any) -> jax.Array:
    L = _L(z)
    return params["casimir_sign"] * 0.5 * jnp.dot(L, L)


def _Gamma(z: jax.Array, params: Any) -> jax.Array:
    w = _omega(z, params)
    return (params["k"] / ZETA) * (jnp.dot(w, w) * jnp.eye(3) - jnp.outer(w, w))


def _G(z: jax.Array, params: Any) -> jax.Array:
    D = euler_D(z[:3])
    zero = jnp.zeros((3, 3))
    return jnp.block([[zero, zero], [zero, D.T @ _Gamma(z, params) @ D]])


def rigid_body_euler(inertia: Any = DEFAULT_INERTIA, gain: float = 0.1) -> MetriplecticSystem:
    r"""The servo-motor rigid body on :math:`z = (\chi, p)` as a :class:`MetriplecticSystem`.

    :math:`J = \begin{pmatrix}0 & \mathbf 1\\ -\mathbf 1 & 0\end{pmatrix}`,
    :math:`H = \tfrac12 L^\top\sigma^{-1}L`, :math:`S = \mathrm{sign}(g)\,L^2/2`,
    :math:`G = \mathrm{blockdiag}(0, D^\top\Gamma D)`, :math:`\zeta = -1`, with
    :math:`L = D(\chi)^{-\top}p`, :math:`\Gamma = (k/\zeta)(\omega^2\mathbf 1 - \omega\omega^\top)`
    and :math:`k = |g|`, so that :math:`2kC' = g` exactly as in
    :func:`metriplectic.zoo.rigid_body.rigid_body`.
    """
    inertia = check_inertia(inertia)
    g = float(gain)
    if not math.isfinite(g):
        raise ValueError(f"gain: expected a finite number; got {gain!r}")
    params = {"inertia": inertia, "k": abs(g), "casimir_sign": 1.0 if g >= 0 else -1.0}
    return MetriplecticSystem(
        J=_J, G=_G, H=_H, S=_S, names=EULER_NAMES, zeta=ZETA, params=params,
        name="rigid-body-euler",
        # no parameter values in the (static) description: one compiled solver serves every
        # inertia and gain (the values are in params)
        description="rigid body with servo-motor in Euler angles and conjugate momenta",
    )


def servo_delta_p(system: MetriplecticSystem, z: Any) -> jax.Array:
    r"""The derived servo term :math:`\Delta_p = D^\top\tau`,
    :math:`\tau = 2kC'[\omega^2 L - (\omega\cdot L)\omega]` (equals the p-part of
    :math:`\zeta G\nabla S`)."""
    z = jnp.asarray(z, dtype=jnp.float64)
    p = system.params
    g = p["k"] * p["casimir_sign"]
    L = _L(z)
    w = L / p["inertia"]
    tau = g * (jnp.dot(w, w) * L - jnp.dot(w, L) * w)
    return euler_D(z[:3]).T @ tau


def paper_eq20_delta_p(system: MetriplecticSystem, z: Any) -> jax.Array:
    r"""The printed eq. (20), literally: :math:`\Delta_p = 2\zeta C' A^{-1}\Gamma\sigma^2 A p`.

    With :math:`A = \sigma^{-1}D^{-\top}` this is :math:`D^\top\sigma(2\zeta C'\Gamma)\sigma L`:
    it adds :math:`\sigma\,(2\zeta C'\Gamma)\,\sigma L` to :math:`\dot L`, not
    :math:`2\zeta C'\Gamma L`. Kept only to test it (it does not conserve :math:`H`).
    """
    z = jnp.asarray(z, dtype=jnp.float64)
    p = system.params
    chi, mom = z[:3], z[3:]
    inertia = p["inertia"]
    sigma = jnp.diag(inertia)
    A = euler_A(chi, inertia)
    two_zeta_cprime = 2.0 * ZETA * 0.5 * p["casimir_sign"]  # C = sign(g) L^2 / 2
    return two_zeta_cprime * jnp.linalg.inv(A) @ _Gamma(z, p) @ sigma @ sigma @ A @ mom


def _G20(z: jax.Array, params: Any) -> jax.Array:
    D = euler_D(z[:3])
    sigma = jnp.diag(params["inertia"])
    zero = jnp.zeros((3, 3))
    return jnp.block([[zero, zero], [zero, D.T @ sigma @ _Gamma(z, params) @ sigma @ D]])


def paper_eq20_system(inertia: Any = DEFAULT_INERTIA, gain: float = 0.1) -> MetriplecticSystem:
    r"""The paper's eqs. (20)-(21) written as a would-be metriplectic system, to test them.

    Its metric is :math:`G_{20} = \mathrm{blockdiag}(0, D^\top\sigma\Gamma\sigma D)`: with
    :math:`\nabla_p S = D^{-1}\nabla_L C` this gives :math:`\zeta G_{20}\nabla S` = the printed
    :math:`\Delta_p`. It is symmetric and :math:`\zeta G_{20}\succeq 0`, but
    :math:`G_{20}\nabla H = (0, D^\top\sigma\Gamma L) \ne 0`: the axiom that makes the servo
    workless fails, so :math:`H` is not conserved.
    """
    base = rigid_body_euler(inertia, gain)
    return MetriplecticSystem(
        J=_J, G=_G20, H=_H, S=_S, names=EULER_NAMES, zeta=ZETA, params=base.params,
        name="rigid-body-euler-paper-eq20",
        description="Euler-angle servo-motor with the printed eq. (20) (not energy-conserving)",
    )


def paper_eq20_vector_field(system: MetriplecticSystem, z: Any) -> jax.Array:
    r"""The paper's eq. (21): Hamilton's equations (15) plus the printed :math:`\Delta_p` (20)."""
    z = jnp.asarray(z, dtype=jnp.float64)
    return system.hamiltonian_field(z) + jnp.concatenate(
        [jnp.zeros(3), paper_eq20_delta_p(system, z)]
    )


# ---------------------------------------------------------------------------- building, running


def _check_chi(chi0: Any, tol: float = GIMBAL_LOCK_TOL) -> np.ndarray:
    chi = np.asarray(chi0, dtype=float).reshape(-1)
    if chi.shape != (3,) or not np.all(np.isfinite(chi)):
        raise ValueError(
            f"chi0: expected three finite Euler angles (theta, phi, psi); "
            f"got {np.asarray(chi0).tolist()}"
        )
    if abs(math.sin(chi[0])) < tol:
        raise ValueError(
            f"chi0: sin(theta) = {math.sin(chi[0]):.3g} is below {tol:g}: the z-x-z Euler angles "
            "are singular (gimbal lock) when the body 3-axis is along the space Z axis; "
            "choose theta away from 0 and pi"
        )
    return chi


def make_euler(
    inertia: Any = DEFAULT_INERTIA,
    gain: float = 0.1,
    L0: Any = (0.1, 1.0, 0.1),
    chi0: Any = DEFAULT_CHI0,
) -> tuple[MetriplecticSystem, np.ndarray]:
    r"""``(system, z0)`` with :math:`z_0 = (\chi_0, D(\chi_0)^\top L_0)`.

    ``chi0`` with :math:`|\sin\chi_1| <` :data:`GIMBAL_LOCK_TOL` is a ValueError (the chart is
    singular there).
    """
    system = rigid_body_euler(inertia, gain)
    L = np.asarray(L0, dtype=float).reshape(-1)
    if L.shape != (3,) or not np.all(np.isfinite(L)) or not np.any(L != 0):
        raise ValueError(
            f"L0: expected three finite components, not all zero; got {np.asarray(L0).tolist()}"
        )
    chi = _check_chi(chi0)
    return system, np.concatenate([chi, canonical_momentum(chi, L)])


def _chart_sector(z0: Any) -> int:
    r"""The k with :math:`k\pi < \chi_1 < (k+1)\pi`: the chart sector a start lies in."""
    return math.floor(float(np.asarray(z0)[0]) / math.pi)


def _chart_margin(tol: float) -> Any:
    r"""Margin ``(z, k) -> ...``: the distance of :math:`\chi_1` from the edges
    :math:`k\pi + \arcsin(tol)` and :math:`(k+1)\pi - \arcsin(tol)` of its sector, negative
    beyond them.

    Testing the unwrapped angle rather than :math:`\sin\chi_1` also catches a step that jumps
    over the singular set (even twice: an exactly uniform rotation lets dopri8 take steps of
    tens of time units).
    """
    delta = math.asin(tol)

    def margin(z: Any, sector: Any) -> Any:
        x = z[..., 0] - sector * math.pi
        xp = jnp if isinstance(z, jax.Array) else np
        return xp.minimum(x - delta, math.pi - delta - x)

    return margin


def _describe(z: np.ndarray) -> str:
    chi, p = z[:3], z[3:]
    return (f"chi = ({chi[0]:.6g}, {chi[1]:.6g}, {chi[2]:.6g}), p = ({p[0]:.6g}, {p[1]:.6g}, "
            f"{p[2]:.6g}), sin(chi1) = {math.sin(chi[0]):.3g}")


@functools.cache
def euler_chart(gimbal_tol: float = GIMBAL_LOCK_TOL) -> Chart:
    r"""The Euler-angle chart of :func:`rigid_body_euler`: :math:`|\sin\chi_1| \ge` ``gimbal_tol``
    within the interval :math:`(k\pi, (k+1)\pi)` of :math:`\chi_1` a run starts in.

    Declared by the registered example ``rigid-body-euler`` and used by
    :func:`integrate_euler`; reaching its edge raises :class:`GimbalLockError`. One chart per
    tolerance (cached), so one compiled stopping event per tolerance and sector.
    """
    tol = float(gimbal_tol)
    if not (math.isfinite(tol) and 0 < tol < 1):
        raise ValueError(f"gimbal_tol: expected a number in (0, 1); got {gimbal_tol!r}")
    return Chart(
        name="z-x-z Euler-angle",
        margin=_chart_margin(tol),
        reference=_chart_sector,
        limit=f"gimbal lock: sin(chi1) reached {tol:g} (the Euler-angle singularity "
              "sin(chi1) = 0)",
        describe=_describe,
        advice="The z-x-z angles are singular when the body 3-axis is along the space Z axis: "
               "integrate in L coordinates or start from other Euler angles",
        error=GimbalLockError,
    )


def integrate_euler(
    system: MetriplecticSystem,
    z0: Any,
    t_end: float,
    *,
    method: Any = "dopri8",
    dt: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    n_save: int | None = None,
    gimbal_tol: float = GIMBAL_LOCK_TOL,
) -> Trajectory:
    r"""Integrate :func:`rigid_body_euler` from one state ``z0 = (chi, p)``, guarding the chart.

    The run is guarded by the chart :func:`euler_chart` (``gimbal_tol``), the property the
    registered example ``rigid-body-euler`` declares: the solver stops at the end of the first
    step where :math:`\chi_1` comes within :math:`\arcsin(\text{gimbal\_tol})` of the ends of
    its starting interval :math:`(k\pi, (k+1)\pi)`, or has left it (a step across the singular
    set), and a :class:`GimbalLockError` giving the time and the state is raised (see
    :func:`metriplectic.chart.integrate_in_chart`). The discrete-gradient
    scheme runs in its Strang-split form (``DiscreteGradient(split=True)``, method label
    ``"discrete-gradient (Strang split)"``): the unsplit scheme's projected Poisson tensor assumes
    :math:`J\nabla S = 0`, false here, and would remove the rotation about :math:`L` from the
    motion; its fixed steps are checked for the chart on the saved states. The returned
    trajectory's
    ``extras`` hold ``"chi"`` (T, 3), ``"p"`` (T, 3) and ``"L"`` (T, 3), the mapped body angular
    momentum :math:`L = D(\chi)^{-\top}p`.
    """
    if not isinstance(system, MetriplecticSystem) or system.names != EULER_NAMES:
        raise TypeError("system: expected the Euler-angle rigid body of rigid_body_euler()")
    try:
        tol = float(gimbal_tol)
    except (TypeError, ValueError):
        raise ValueError(f"gimbal_tol: expected a number in (0, 1); got {gimbal_tol!r}") from None
    chart = euler_chart(tol)  # validates the tolerance
    z0 = system.check_state(z0, "z0")
    if z0.shape != (6,):
        raise ValueError(f"z0: expected one state of shape (6,); got shape {z0.shape}")
    _check_chi(z0[:3], tol)
    # S is not a Casimir of the canonical J here: the unsplit discrete-gradient scheme's
    # projected Poisson tensor would remove the rotation about L; the Strang split needs no
    # such projection (EXAMPLE.entropy_casimir is False)
    traj = integrate_in_chart(system, z0, t_end, chart, method=EXAMPLE.configure(method), dt=dt,
                              rtol=rtol, atol=atol, n_save=n_save)
    for key, fn in DERIVED.items():
        traj.extras[key] = fn(traj.z)
    return traj


def _chi(z: np.ndarray) -> np.ndarray:
    return np.array(z[..., :3])


def _p(z: np.ndarray) -> np.ndarray:
    return np.array(z[..., 3:])


def _body_L(z: np.ndarray) -> np.ndarray:
    return np.asarray(body_momentum(z))


#: Quantities kept with every saved run: the angles, the momenta and the mapped body angular
#: momentum :math:`L = D(\chi)^{-\top}p`, each ``(T, 3)``.
DERIVED = {"chi": _chi, "p": _p, "L": _body_L}

EXAMPLE = Example(
    name="rigid-body-euler",
    description="Rigid body with the servo-motor in Euler angles and their momenta "
    "(seed paper, eqs. 15-21)",
    defaults={"inertia": DEFAULT_INERTIA, "gain": 0.1, "L0": (0.1, 1.0, 0.1),
              "chi0": DEFAULT_CHI0},
    make=make_euler,
    t_end=100.0,
    dt=0.1,
    reference="Materassi & Morrison, Metriplectic formalism: friction and much more, sec. 3",
    chart=euler_chart(GIMBAL_LOCK_TOL),
    entropy_casimir=False,
    derived=DERIVED,
    coordinates=COORDINATES,
    options=("inertia", "gain", "L0", "chi0"),
    json_params=("inertia", "gain"),
)
