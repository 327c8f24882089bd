r"""1D Navier–Stokes–Fourier in Lagrangian (mass) coordinates, in a closed tube :math:`[0, L]`.

**Continuum.** Mass coordinate :math:`\xi`, :math:`d\xi = \rho\,dx`; per unit mass the specific
volume :math:`\tau = 1/\rho`, the velocity :math:`u` and the specific entropy :math:`s`. Ideal
gas, :math:`R = 1`, :math:`c_v = 1/(\gamma - 1)`, the entropy convention of
:mod:`metriplectic.fluids.nsf1d` (:math:`s = c_v\ln T - \ln\rho = c_v\ln T + \ln\tau`):

.. math::

    e(\tau, s) = c_vT, \quad T = \tau^{1-\gamma}e^{s/c_v}, \quad
    e_\tau = -T/\tau = -p, \quad e_s = T, \qquad
    H = \int\Big[\frac{u^2}{2} + e(\tau, s)\Big]d\xi, \quad \mathcal S = \int s\,d\xi .

The equations :math:`\tau_t = u_\xi`, :math:`u_t = -p_\xi + (\mu u_\xi/\tau)_\xi`,
:math:`Ts_t = \mu u_\xi^2/\tau + (\kappa T_\xi/\tau)_\xi` (the Eulerian ones with
:math:`\partial_x = \tau^{-1}\partial_\xi`) are :math:`\dot z = J\nabla H + G(z, \nabla H)\nabla S`
with the constant Poisson operator :math:`J = \begin{pmatrix}0 & \partial_\xi\\ \partial_\xi & 0
\end{pmatrix}` on :math:`(\tau, u)` (:math:`\{F, K\} = \int F_\tau\partial_\xi K_u +
F_u\partial_\xi K_\tau\,d\xi`; skew for :math:`u = 0` at the walls) and the flux metric below.

**Staggered grid with walls.** :math:`N` cells of fixed masses :math:`m_i` carry
:math:`\tau_i, s_i`; the :math:`N - 1` interior faces :math:`f = i + \tfrac12` carry
:math:`u_f` and the face masses :math:`m_f = (m_i + m_{i+1})/2`; the wall faces have
:math:`u = 0` and are not unknowns. The state :math:`z = (\tau, u, s)` is in flat coordinates
with the Euclidean product, so the gradients are

.. math::

    H = \sum_f\tfrac12 m_fu_f^2 + \sum_i m_ie(\tau_i, s_i), \quad
    \partial_{\tau_i}H = -m_ip_i, \quad \partial_{u_f}H = m_fu_f, \quad
    \partial_{s_i}H = m_iT_i, \qquad \mathcal S = \sum_i m_is_i,\ \nabla\mathcal S = (0, 0, m).

With :math:`(Dv)_i = v_{i+1/2} - v_{i-1/2}` (faces to cells, :math:`v = 0` at the walls) and
its transpose :math:`(D^\top c)_f = c_i - c_{i+1}`,

.. math::

    J = \begin{pmatrix}0 & M_c^{-1}DM_f^{-1} & 0\\ -M_f^{-1}D^\top M_c^{-1} & 0 & 0\\
    0 & 0 & 0\end{pmatrix}, \qquad
    \dot\tau_i = \frac{(Du)_i}{m_i}, \quad \dot u_f = \frac{p_i - p_{i+1}}{m_f}, \quad
    \dot s = 0 .

:math:`J` is a constant antisymmetric matrix, so the Jacobi identity holds exactly (every
derivative of :math:`J` vanishes); :math:`J\nabla\mathcal S = 0`, and the volume
:math:`V = \sum m_i\tau_i` is a Casimir too (:math:`D^\top 1 = 0` on interior faces). In the
variables :math:`(x_f, m_fu_f)` (node positions, momenta) the same :math:`J` is canonical.

**Metric** :math:`G(z, h) = B_1^\top W_1B_1 + B_2^\top W_2B_2`, with :math:`u_f = h_{u,f}/m_f`
and :math:`T_i = h_{s,i}/m_i` read from :math:`h`, and :math:`\hat g_u = g_u/m_f`,
:math:`\hat g_s = g_s/m_c` (the variational form of a coordinate vector :math:`g`):

* viscosity, per cell: :math:`(B_1g)_i = T_i(D\hat g_u)_i - \hat g_{s,i}(Du)_i`,
  :math:`W_{1,i} = \mu/(m_i\tau_iT_i)`; :math:`(B_1^\top w)_u = M_f^{-1}D^\top(Tw)`,
  :math:`(B_1^\top w)_s = -M_c^{-1}w\,Du`;
* conduction, per interior face (two-point, nothing through the walls):
  :math:`(B_2g)_f = T_i\hat g_{s,i+1} - T_{i+1}\hat g_{s,i}`,
  :math:`W_{2,f} = \kappa/(\Delta x_fT_iT_{i+1})`, :math:`\Delta x_f =
  \tfrac12(m_i\tau_i + m_{i+1}\tau_{i+1})` the distance of the cell centres.

:math:`B_1(h)h = T\,Du - T\,Du = 0` and :math:`B_2(h)h = T_iT_{i+1} - T_{i+1}T_i = 0` for every
:math:`h`, in floating point too, so :math:`G(z, h)h = 0`; :math:`G` is symmetric and PSD
where :math:`\tau T > 0`. With :math:`h = \nabla H`, :math:`\sigma_i = \mu(Du)_i/(m_i\tau_i)`
(the viscous stress, :math:`\mu\,\partial_xu`) and :math:`q_f = \kappa(T_i - T_{i+1})/\Delta x_f`:

.. math::

    \dot u_f \mathrel{+}= \frac{\sigma_{i+1} - \sigma_i}{m_f}, \qquad
    m_iT_i\dot s_i = \frac{\mu(Du)_i^2}{m_i\tau_i} + q_{i-1/2} - q_{i+1/2}, \qquad
    \dot{\mathcal S} = \sum_i\frac{\mu(Du)_i^2}{m_i\tau_iT_i}
    + \sum_f\frac{\kappa(T_i - T_{i+1})^2}{\Delta x_fT_iT_{i+1}} \ge 0 .

**Momentum and the walls.** :math:`P = \sum_f m_fu_f` is not conserved: both sums telescope
to the two wall cells, :math:`\dot P = \Pi_1 - \Pi_N`, :math:`\Pi_i = p_i - \sigma_i` (pressure
minus viscous stress; the walls push). A discrete-gradient step
:math:`z_1 - z_0 = \Delta t\,[J\bar h + G(z_m, \bar h)\nabla\mathcal S]` telescopes the same
way, so

.. math::

    P(z_1) - P(z_0) = \Delta t\,(\bar\Pi_1 - \bar\Pi_N), \qquad
    \bar\Pi_i = -\frac{\bar h_{\tau,i}}{m_i} - \frac{\mu(D\bar u)_i}{m_i\tau_{m,i}}, \quad
    \bar u = \bar h_u/m_f,

with :math:`\bar h` the step's discrete energy gradient and :math:`\tau_m` the midpoint
(:func:`wall_impulse`): the wall-force series of the run. Mass is the fixed sum of the
:math:`m_i`; the energy is exact with a discrete gradient, the volume is exact (a linear
Casimir), :math:`\mathcal S` never falls.

**Maximum entropy** at fixed mass :math:`M = \sum m_i`, volume :math:`V` and energy :math:`E`:
stationarity of :math:`\mathcal S - \beta(H - E) - \alpha(V - \cdot)` gives :math:`u = 0`,
:math:`1/T_i = \beta` and :math:`p_i/T_i = \alpha`, so :math:`T` and :math:`\tau` are uniform:
:math:`\tau_\infty = V/M`, :math:`T_\infty = E/(Mc_v)`,
:math:`\mathcal S_\infty = M(c_v\ln T_\infty + \ln\tau_\infty)`; concavity of
:math:`s(e, \tau)` makes it the global maximum, the same on every grid (:func:`max_entropy`).

The energy is passed as :class:`~metriplectic.SeparableEnergy` (kinetic, quadratic in
:math:`u`; internal, a function of :math:`\tau, s`), so :math:`\bar u` is the midpoint velocity
and :math:`(\bar h_\tau, \bar h_s)` Gonzalez's discrete gradient of the internal energy.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..operators import GradientMetric, Operator

enable_x64()

__all__ = [
    "DEFAULTS", "cell_positions", "density", "diffusion_preconditioner", "energy", "entropy",
    "entropy_production",
    "face_positions", "internal_energy", "kinetic_energy", "lagrangian1d_system", "mass",
    "max_entropy", "max_entropy_state", "metric_mv", "momentum", "poisson_mv", "pressure",
    "sod_box", "sod_masses", "state", "temperature", "volume", "wall_impulse",
]

#: Parameter defaults of the ``sod-box`` command: adiabatic index, viscosity, conductivity.
DEFAULTS: dict[str, float] = {"gamma": 1.4, "mu": 1e-3, "kappa": 1e-3}


def _cv(params: Any) -> Any:
    return 1.0 / (params["gamma"] - 1.0)


def _masses(params: Any) -> tuple[Any, Any]:
    m = params["m"]
    return m, 0.5 * (m[:-1] + m[1:])


def _D(v: Any) -> Any:
    """Faces to cells, :math:`(Dv)_i = v_{i+1/2} - v_{i-1/2}` with zero wall velocities."""
    return jnp.diff(jnp.pad(v, 1))


def _DT(c: Any) -> Any:
    """The transpose, :math:`(D^\\top c)_f = c_i - c_{i+1}`."""
    return -jnp.diff(c)


def temperature(z: Any, params: Any) -> jax.Array:
    r""":math:`T = \tau^{1-\gamma}e^{s/c_v}` per cell."""
    return z["tau"] ** (1.0 - params["gamma"]) * jnp.exp(z["s"] / _cv(params))


def pressure(z: Any, params: Any) -> jax.Array:
    r""":math:`p = T/\tau` per cell."""
    return temperature(z, params) / z["tau"]


def density(z: Any, params: Any = None) -> jax.Array:
    r""":math:`\rho = 1/\tau` per cell."""
    return 1.0 / z["tau"]


def kinetic_energy(z: Any, params: Any) -> jax.Array:
    r""":math:`\sum_f\tfrac12m_fu_f^2`."""
    return 0.5 * jnp.sum(_masses(params)[1] * z["u_face"] ** 2)


def internal_energy(z: Any, params: Any) -> jax.Array:
    r""":math:`\sum_i m_ic_vT_i`."""
    return jnp.sum(params["m"] * _cv(params) * temperature(z, params))


def energy(z: Any, params: Any) -> jax.Array:
    """Total energy, kinetic plus internal."""
    return kinetic_energy(z, params) + internal_energy(z, params)


def entropy(z: Any, params: Any) -> jax.Array:
    r""":math:`\mathcal S = \sum_i m_is_i`."""
    return jnp.sum(params["m"] * z["s"])


def mass(z: Any, params: Any) -> jax.Array:
    r""":math:`M = \int\rho\,dx = \sum_i\rho_i\Delta x_i`, :math:`\Delta x_i = m_i\tau_i`
    (:math:`\sum_i m_i` to rounding: the cell masses are fixed)."""
    return jnp.sum(params["m"] * z["tau"] / z["tau"])


def momentum(z: Any, params: Any) -> jax.Array:
    r""":math:`P = \sum_f m_fu_f`."""
    return jnp.sum(_masses(params)[1] * z["u_face"])


def volume(z: Any, params: Any) -> jax.Array:
    r""":math:`V = \sum_i m_i\tau_i` (the tube's length)."""
    return jnp.sum(params["m"] * z["tau"])


def face_positions(z: Any, params: Any) -> jax.Array:
    r"""All :math:`N + 1` face positions, :math:`x_{i+1/2} = \sum_{j\le i}m_j\tau_j`,
    from the left wall at 0."""
    return jnp.concatenate([jnp.zeros(1), jnp.cumsum(params["m"] * z["tau"])])


def cell_positions(z: Any, params: Any) -> jax.Array:
    """Cell centres, midway between their faces."""
    xf = face_positions(z, params)
    return 0.5 * (xf[:-1] + xf[1:])


def poisson_mv(z: Any, v: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`Jv` on a coordinate vector (the constant matrix of the module docstring)."""
    m, mf = _masses(params)
    return {"tau": _D(v["u_face"] / mf) / m, "u_face": -_DT(v["tau"] / m) / mf,
            "s": jnp.zeros_like(v["s"])}


def metric_mv(z: Any, h: Any, v: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`G(z, h)v = B_1^\top W_1B_1v + B_2^\top W_2B_2v` (coordinate vectors; velocity and
    temperature read from ``h``)."""
    m, mf = _masses(params)
    u = h["u_face"] / mf
    T = h["s"] / m
    du = _D(u)
    vu, vs = v["u_face"] / mf, v["s"] / m
    # viscosity, per cell
    w1 = params["mu"] / (m * z["tau"] * T) * (T * _D(vu) - vs * du)
    out_u = _DT(T * w1) / mf
    out_s = -w1 * du / m
    # conduction, per interior face (two-point; no face at the walls)
    Tl, Tr = T[:-1], T[1:]
    dx = m * z["tau"]
    dxf = 0.5 * (dx[:-1] + dx[1:])
    w2 = params["kappa"] / (dxf * Tl * Tr) * (Tl * vs[1:] - Tr * vs[:-1])
    out_s = out_s + (jnp.pad(w2 * Tl, (1, 0)) - jnp.pad(w2 * Tr, (0, 1))) / m
    return {"tau": jnp.zeros_like(v["tau"]), "u_face": out_u, "s": out_s}


def entropy_production(z: Any, params: Any) -> jax.Array:
    r""":math:`\dot{\mathcal S}` at ``z`` (the closed form of the module docstring)."""
    m, mf = _masses(params)
    T = temperature(z, params)
    du = _D(z["u_face"])
    dx = m * z["tau"]
    dxf = 0.5 * (dx[:-1] + dx[1:])
    return (jnp.sum(params["mu"] * du**2 / (m * z["tau"] * T))
            + jnp.sum(params["kappa"] * (T[:-1] - T[1:]) ** 2 / (dxf * T[:-1] * T[1:])))


def wall_impulse(z0: Any, z1: Any, h_bar: Any, dt: float, params: Any) -> jax.Array:
    r""":math:`\Delta t\,(\bar\Pi_1 - \bar\Pi_N)`: the impulse of the walls over one step, from
    the step's discrete energy gradient ``h_bar`` (structured like the state); the step changes
    the momentum by exactly this."""
    m, mf = _masses(params)
    tau_m = 0.5 * (z0["tau"] + z1["tau"])
    du = _D(h_bar["u_face"] / mf)
    Pi = -h_bar["tau"] / m - params["mu"] * du / (m * tau_m)
    return dt * (Pi[0] - Pi[-1])


def diffusion_preconditioner(z0: Any, v: Any, dt: Any, params: Any) -> dict[str, jax.Array]:
    r"""An approximate inverse of the step's Jacobian :math:`1 - \Delta t\,\partial\Phi/\partial
    z_1` for :class:`~metriplectic.Picard`: the two stiff diffusions at ``z0``, each a
    tridiagonal solve (O(N)),

    .. math::

        (1 - \tfrac{\Delta t}{2}L_u)^{-1},\quad
        L_uu = -M_f^{-1}D^\top\big(\tfrac{\mu}{m\tau}Du\big); \qquad
        (1 - \tfrac{\Delta t}{2}L_s)^{-1},\quad
        (L_s\delta s)_i = \frac{b_{i-1}T_{i-1}\delta s_{i-1} - (b_{i-1} + b_i)T_i\delta s_i
        + b_iT_{i+1}\delta s_{i+1}}{m_iT_ic_v},

    :math:`b_f = \kappa/\Delta x_f` (the linearised conduction, :math:`\delta T = T\delta s/c_v`
    at fixed :math:`\tau`), identity on :math:`\tau`. The acoustic coupling is left to the
    iteration (it contracts with the acoustic Courant number)."""
    m, mf = _masses(params)
    tau = z0["tau"]
    T = temperature(z0, params)
    h = 0.5 * dt
    a = params["mu"] / (m * tau)  # per cell
    lo_u = -h * a[:-1] / mf
    up_u = -h * a[1:] / mf
    d_u = 1.0 - lo_u - up_u
    xu = jax.lax.linalg.tridiagonal_solve(lo_u.at[0].set(0.0), d_u, up_u.at[-1].set(0.0),
                                          v["u_face"][:, None])[:, 0]
    dx = m * tau
    b = params["kappa"] / (0.5 * (dx[:-1] + dx[1:]))  # per interior face
    bl = jnp.pad(b, (1, 0))  # b_{i-1/2} per cell (0 at the left wall)
    br = jnp.pad(b, (0, 1))  # b_{i+1/2} per cell (0 at the right wall)
    c = h / (m * T * _cv(params))
    lo_s = -c * bl * jnp.pad(T[:-1], (1, 0))
    up_s = -c * br * jnp.pad(T[1:], (0, 1))
    d_s = 1.0 + c * (bl + br) * T
    xs = jax.lax.linalg.tridiagonal_solve(lo_s, d_s, up_s, v["s"][:, None])[:, 0]
    return {"tau": v["tau"], "u_face": xu, "s": xs}


def _check_params(gamma: float, mu: float, kappa: float, m: np.ndarray) -> None:
    if not (math.isfinite(gamma) and gamma > 1):
        raise ValueError(f"gamma: expected an adiabatic index > 1; got {gamma!r}")
    for label, value in (("mu", mu), ("kappa", kappa)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{label}: expected a finite number >= 0; got {value!r}")
    if m.ndim != 1 or m.size < 2 or not np.all(np.isfinite(m) & (m > 0)):
        raise ValueError("m: expected two or more positive finite cell masses")


@functools.lru_cache(maxsize=1)
def _operators() -> tuple[Operator, GradientMetric]:
    # one instance each, so that systems built separately share compiled programs
    return Operator(mv=poisson_mv, name="J"), GradientMetric(metric_mv, name="G")


def lagrangian1d_system(m: Any, *, gamma: float = DEFAULTS["gamma"], mu: float = DEFAULTS["mu"],
                        kappa: float = DEFAULTS["kappa"]) -> Any:
    r"""The :class:`~metriplectic.MetriplecticSystem` for cell masses ``m`` (``(N,)``): state
    ``{"tau": (N,), "u_face": (N - 1,), "s": (N,)}``, parameters ``gamma``, ``mu``, ``kappa``,
    ``m``; :math:`H` separable (kinetic + internal), :math:`G` given as :math:`G(z, h)`."""
    from ..system import MetriplecticSystem, SeparableEnergy

    m = np.asarray(m, dtype=float)
    _check_params(float(gamma), float(mu), float(kappa), m)
    n = m.size
    J, G = _operators()
    return MetriplecticSystem(
        J=J, G=G,
        H=SeparableEnergy(kinetic_energy, internal_energy, ("tau", "s")),
        S=entropy,
        fields={"tau": (n,), "u_face": (n - 1,), "s": (n,)},
        dims={"tau": ("x",), "u_face": ("face",), "s": ("x",)},
        params={"gamma": float(gamma), "mu": float(mu), "kappa": float(kappa), "m": m},
        name="lagrangian1d",
        description="1D Lagrangian Navier-Stokes-Fourier (ideal gas) between walls",
    )


def state(tau: Any, u: Any, s: Any) -> dict[str, jax.Array]:
    """A state dict from the three arrays."""
    return {k: jnp.asarray(v, dtype=jnp.float64)
            for k, v in (("tau", tau), ("u_face", u), ("s", s))}


def sod_masses(n: int, rho_left: float = 1.0, rho_right: float = 0.125,
               length: float = 1.0) -> np.ndarray:
    """Cell masses of ``n`` cells (``n`` even) of equal width ``length/n`` at the initial
    densities: the interface at ``length/2`` is the face between cells ``n/2`` and
    ``n/2 + 1``."""
    if n < 2 or n % 2:
        raise ValueError(f"n: expected an even number of cells >= 2; got {n!r}")
    rho = np.where(np.arange(n) < n // 2, rho_left, rho_right)
    return rho * (length / n)


def sod_box(n: int, gamma: float = DEFAULTS["gamma"],
            left: tuple[float, float, float] = (1.0, 0.0, 1.0),
            right: tuple[float, float, float] = (0.125, 0.0, 0.1)
            ) -> tuple[np.ndarray, dict[str, jax.Array]]:
    r"""``(m, z0)``: the Sod data between walls on :math:`[0, 1]`, :math:`(\rho, u, p)` =
    ``left`` for :math:`x < 1/2`, ``right`` for :math:`x > 1/2` (``u`` must be 0 in both, the
    walls hold the gas at rest), on ``n`` equal-width cells: the initial mass, energy and
    entropy are those of the step exactly."""
    if left[1] != 0 or right[1] != 0:
        raise ValueError("left, right: the gas starts at rest between the walls (u = 0)")
    m = sod_masses(n, left[0], right[0])
    half = np.arange(n) < n // 2
    rho = np.where(half, left[0], right[0])
    p = np.where(half, left[2], right[2])
    cv = 1.0 / (gamma - 1.0)
    T = p / rho
    return m, state(1.0 / rho, np.zeros(n - 1), cv * np.log(T) - np.log(rho))


def max_entropy(M: float, V: float, E: float, gamma: float = DEFAULTS["gamma"]
                ) -> tuple[float, float, float]:
    r"""``(tau_inf, T_inf, S_inf)`` of the maximum-entropy state at mass ``M``, volume ``V``,
    energy ``E`` (uniform, at rest)."""
    if not (M > 0 and V > 0 and E > 0):
        raise ValueError(f"M, V, E: expected positive values; got {M}, {V}, {E}")
    cv = 1.0 / (gamma - 1.0)
    tau, T = V / M, E / (M * cv)
    return tau, T, M * (cv * math.log(T) + math.log(tau))


def max_entropy_state(m: Any, V: float, E: float, gamma: float = DEFAULTS["gamma"]
                      ) -> dict[str, jax.Array]:
    """The uniform state at rest of volume ``V`` and energy ``E`` on cells of masses ``m``."""
    m = np.asarray(m, dtype=float)
    tau, T, _ = max_entropy(float(m.sum()), V, E, gamma)
    cv = 1.0 / (gamma - 1.0)
    n = m.size
    return state(np.full(n, tau), np.zeros(n - 1), np.full(n, cv * math.log(T) + math.log(tau)))
