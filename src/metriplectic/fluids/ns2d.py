r"""2D incompressible Navier–Stokes on the torus :math:`[0, 2\pi)^2` with a heat bath.

State :math:`z = (\omega, S)`: the vorticity field and the bath entropy (a scalar). Stream
function :math:`\varphi = -\Delta^{-1}\omega`, velocity :math:`u = (\partial_y\varphi,
-\partial_x\varphi)`. Energies are box averages, :math:`\langle a, b\rangle = |\Omega|^{-1}\int ab`
for fields and the plain product for :math:`S`:

.. math::

    H = \tfrac12\langle\varphi, \omega\rangle + C e^{S/C}
      = \tfrac12\langle |u|^2\rangle + C e^{S/C}, \qquad \mathcal S = S, \qquad
    H_\omega = \varphi,\quad H_S = T = e^{S/C}, \qquad \nabla\mathcal S = (0, 1).

A bath of constant heat capacity :math:`C` has internal energy :math:`Ce^{S/C}` (:math:`T = 1`
at :math:`S = 0`).

**Poisson bracket** (Lie–Poisson, vorticity form): :math:`\{F, K\} = \int\omega\,[F_\omega,
K_\omega]`, :math:`[a, b] = a_xb_y - a_yb_x`, i.e. :math:`J g = (P(\omega)g_\omega, 0)` with
:math:`P(f)b = -\partial_x(f\partial_y b) + \partial_y(f\partial_x b) = [b, f]`. With
:math:`g = \nabla H`: :math:`\omega_t = [\varphi, \omega] = -u\cdot\nabla\omega`. :math:`S` is a
Casimir (no row of :math:`J` reads or writes it).

**Metric** :math:`G(z, h) = B(h)^\top W B(h)` with :math:`\varphi = h_\omega`, :math:`T = h_S`:

.. math::

    B(h)g = T\Delta g_\omega - g_S\,\Delta\varphi,\quad W = \nu/T,\quad
    B^\top w = (\Delta(Tw),\ -\langle\Delta\varphi, w\rangle), \qquad B(h)h = 0\ \forall h,

so :math:`G(z, \nabla H)\nabla\mathcal S = (\nu\Delta\omega,\ (\nu/T)\langle\omega, \omega\rangle)`:
:math:`\omega_t = -u\cdot\nabla\omega + \nu\Delta\omega` (T cancels) and
:math:`T\,\dot S = \nu\langle\omega^2\rangle = -\dot E_K`. :math:`G` is positive semi-definite
for :math:`h_S > 0`.

**Closed forms.** Taylor–Green, :math:`\varphi = \sin kx\sin ky`: the advection vanishes
identically and :math:`E_K(t) = E_K(0)e^{-4\nu k^2t}` (:math:`E_K(0) = k^2/4`). With :math:`H`
conserved, :math:`Ce^{S/C} = C + E_K(0) - E_K(t)`, i.e.
:math:`S(t) = C\ln\big(1 + (E_K(0) - E_K(t))/C\big)` from :math:`S(0) = 0`.

**Discretisation** (docs/fluids.md): Fourier collocation on ``n × n`` points, 2/3 dealiasing
(:math:`\Pi P(\omega)\Pi` is antisymmetric; the semi-discrete ideal flow conserves energy and
enstrophy exactly for truncated states).

The operator products follow the library's coordinates: ``v`` and ``h`` are *coordinate*
gradients (``jax.grad`` with respect to the state dict, i.e. :math:`\Delta\mu` times the
variational gradient for fields); they are turned into variational gradients first, so the flat
:math:`J` and :math:`G` are exactly antisymmetric and symmetric in the Euclidean product.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..fields.forms import linear_skip_zero, poisson_2d, poisson_2d_rows_hat
from ..fields.grid import Grid2D
from ..operators import GradientMetric, Operator

enable_x64()

_TINY = float(np.finfo(np.float64).tiny)
_EPS = float(np.finfo(np.float64).eps)

__all__ = [
    "DEFAULTS", "PROBLEMS", "bath_energy", "bath_entropy_closed_form", "energy", "enstrophy",
    "entropy", "fused_field", "grid", "kinetic_energy", "mechanical_energy", "metric_apply",
    "metric_mv", "ns2d_system", "picard_residual", "poisson_apply", "poisson_mv",
    "random_vorticity", "spectral_terms", "state",
    "stream_energy", "taylor_green", "taylor_green_energy", "temperature", "velocity",
    "viscous_preconditioner",
]

#: Parameter defaults: kinematic viscosity and the bath's heat capacity.
DEFAULTS: dict[str, float] = {"nu": 0.05, "C": 10.0}

#: Initial-condition problems as data: grid size, parameters, end time and the initial data's
#: own arguments (what a command line reads). ``random`` at t = 20: E_K = 0.0949386 at n = 128,
#: 0.0949401 at n = 96, 0.0950594 at n = 64 (tsit5, rtol 1e-9).
PROBLEMS: dict[str, dict[str, Any]] = {
    "taylor-green": {"n": 32, "nu": 0.05, "C": 10.0, "t_end": 5.0, "init": {"k": 1}},
    "random": {"n": 128, "nu": 0.01, "C": 10.0, "t_end": 20.0,
               "init": {"seed": 0, "k_min": 2.0, "k_max": 6.0, "energy": 0.5}},
}


def grid(z: Any) -> Grid2D:
    """The box-averaged grid of a state (from the shape of its vorticity; static)."""
    nx, ny = jnp.shape(z["omega"])[-2:]
    return Grid2D(int(nx), int(ny), average=True)


def _stream(g: Grid2D, omega: jax.Array) -> jax.Array:
    return -g.inv_laplacian(omega)


def kinetic_energy(z: Any, params: Any = None) -> jax.Array:
    r""":math:`E_K = \tfrac12\langle\varphi, \omega\rangle` (box average). Its derivative is
    :math:`dE_K = \langle\varphi, d\omega\rangle` (:math:`\Delta^{-1}` is symmetric), given as
    the rule of :func:`stream_energy`, so that a gradient costs the two transforms of
    :math:`\varphi` and not the four of differentiating through them."""
    return stream_energy(z["omega"])


@jax.custom_jvp
def stream_energy(omega: jax.Array) -> jax.Array:
    r""":math:`\tfrac12\langle -\Delta^{-1}\omega, \omega\rangle` of a box-averaged field (or a
    batch of them), with the derivative :math:`\langle\varphi, d\omega\rangle`."""
    g = Grid2D(*jnp.shape(omega)[-2:], average=True)
    return 0.5 * g.pairing(_stream(g, omega), omega)


@stream_energy.defjvp
def _stream_energy_jvp(primals: Any, tangents: Any) -> tuple[jax.Array, jax.Array]:
    (omega,), (d_omega,) = primals, tangents
    g = Grid2D(*jnp.shape(omega)[-2:], average=True)
    phi = _stream(g, omega)
    return 0.5 * g.pairing(phi, omega), g.pairing(phi, d_omega)


def enstrophy(z: Any, params: Any = None) -> jax.Array:
    r""":math:`\tfrac12\langle\omega^2\rangle` (box average)."""
    return 0.5 * grid(z).pairing(z["omega"], z["omega"])


def bath_energy(z: Any, params: Any) -> jax.Array:
    r""":math:`E(S) = Ce^{S/C}` (the bath's internal energy)."""
    C = params["C"]
    return C * jnp.exp(z["S"][0] / C)


def mechanical_energy(z: Any, params: Any = None) -> jax.Array:
    r""":math:`H_\mathrm{mech} = E_K`, quadratic: :math:`H = H_\mathrm{mech}(\omega) + E(S)` is
    separable, so the midpoint gradient of :math:`H_\mathrm{mech}` is exact."""
    return kinetic_energy(z)


def energy(z: Any, params: Any) -> jax.Array:
    r""":math:`H = E_K + Ce^{S/C}`."""
    return kinetic_energy(z) + bath_energy(z, params)


def entropy(z: Any, params: Any) -> jax.Array:
    r""":math:`\mathcal S = S` (the bath's entropy)."""
    return z["S"][0]


def temperature(z: Any, params: Any) -> jax.Array:
    r""":math:`T = e^{S/C}`."""
    return jnp.exp(z["S"][0] / params["C"])


def velocity(z: Any) -> tuple[jax.Array, jax.Array]:
    r""":math:`u = (\partial_y\varphi, -\partial_x\varphi)`."""
    g = grid(z)
    px, py = g.grad(_stream(g, z["omega"]))
    return py, -px


def poisson_apply(z: Any, g_var: Any) -> dict[str, jax.Array]:
    r""":math:`J g = (\Pi P(\omega)\Pi g_\omega, 0)` on a *variational* gradient ``g_var`` (six
    real FFTs; none when :math:`g = 0` in the field, e.g. for the bath entropy's gradient,
    whose image is the exact zero that is returned)."""
    return {"omega": _poisson_skip(z, g_var["omega"]), "S": jnp.zeros_like(g_var["S"])}


def _poisson_full(z: Any, g_omega: jax.Array) -> jax.Array:
    return poisson_2d(grid(z), z["omega"], g_omega)


_poisson_skip = linear_skip_zero(_poisson_full)


def metric_apply(z: Any, h_var: Any, g_var: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`G(z, h)g = (\nu\Delta a,\ -(\nu/T)\langle\Delta\varphi, a\rangle)`,
    :math:`a = T\Delta g_\omega - g_S\Delta\varphi`, with :math:`\varphi = h_\omega`,
    :math:`T = h_S` (variational ``h_var`` and ``g_var``).

    In Fourier space, three real transforms: :math:`a = \Delta c` with
    :math:`c = Tg_\omega - g_S\varphi`, so :math:`\nu\Delta a = \mathcal F^{-1}(\nu|k|^4\hat c)`
    and the scalar row is the Parseval sum :math:`-(\nu/T)\langle\Delta\varphi, \Delta c\rangle`
    (:meth:`~metriplectic.fields.grid.Grid2D.spectral_pairing`). For :math:`g = h`,
    :math:`\hat c = 0` exactly (:math:`G(z, h)h = 0` in floating point); for
    :math:`g = \nabla\mathcal S = (0, 1)`, :math:`\hat c = -\hat\varphi` and the entropy row
    :math:`(\nu/T)\sum w_k|k|^4|\hat\varphi_k|^2` is a sum of non-negative terms."""
    gr = grid(z)
    nu = params["nu"]
    T, g_S = h_var["S"][0], g_var["S"][0]
    k2 = gr.multipliers()["k2"]
    k4 = k2 * k2
    phi_h, g_h = gr.fft(jnp.stack([h_var["omega"], g_var["omega"]]))
    c_h = T * g_h - g_S * phi_h  # B(h) g = Delta c
    return {"omega": gr.ifft(nu * k4 * c_h),  # B^T W B g = Delta (T (nu/T) Delta c)
            "S": jnp.reshape(-(nu / T) * gr.spectral_pairing(phi_h, k4 * c_h), (1,))}


def poisson_mv(z: Any, v: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`J` on a coordinate vector ``v`` (the flat system's product)."""
    return poisson_apply(z, grid(z).to_variational(v))


def metric_mv(z: Any, h: Any, v: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`G(z, h)v` on coordinate vectors ``h`` and ``v`` (the metric hook's product);
    :math:`G(z, h)h = 0` for every ``h``."""
    gr = grid(z)
    return metric_apply(z, gr.to_variational(h), gr.to_variational(v), params)


@functools.lru_cache(maxsize=1)
def _separable_energy() -> Any:
    # H = H_mech(fields) + E(S): the discrete gradient keeps the mechanical rows at the
    # midpoint, so the linear dissipation steps exactly as Crank-Nicolson
    from ..system import SeparableEnergy

    return SeparableEnergy(mechanical_energy, bath_energy, "S")


@functools.lru_cache(maxsize=1)
def _operators() -> tuple[Operator, GradientMetric]:
    # one instance each, so that systems built separately share compiled programs
    return Operator(mv=poisson_mv, name="J"), GradientMetric(metric_mv, name="G")


def fused_field(z: Any, params: Any, zeta: Any = 1.0) -> dict[str, jax.Array]:
    r""":math:`\dot z = J\nabla H + \zeta G(z, \nabla H)\nabla\mathcal S` in one pass of six real
    transforms (the products :func:`poisson_apply` and :func:`metric_apply` with
    :math:`\nabla H` formed separately take eleven): :math:`\hat\omega`, then
    :math:`\hat\varphi = \hat\omega/|k|^2`, the bracket :math:`\Pi P(\omega)\Pi\varphi` from
    :math:`\hat\varphi` (:func:`~metriplectic.fields.forms.poisson_2d_rows_hat`, two inverse and
    two forward), the viscous term :math:`-\nu|k|^4\hat\varphi` added in Fourier space and one
    inverse transform; :math:`\dot S = \zeta(\nu/T)\langle\Delta\varphi, \Delta\varphi\rangle`
    by Parseval. The same operator as the composed products, to round-off (tested)."""
    gr = grid(z)
    nu = params["nu"]
    T = temperature(z, params)
    m = gr.multipliers()
    k2 = m["k2"]
    phi_h = gr.fft(z["omega"]) * m["inv_k2"]
    (bracket,) = poisson_2d_rows_hat(gr, phi_h[None], (((z["omega"], 0),),))
    k4 = k2 * k2
    omega_dot = gr.ifft(bracket - zeta * nu * k4 * phi_h)
    S_dot = zeta * (nu / T) * gr.spectral_pairing(phi_h, k4 * phi_h)
    return {"omega": omega_dot, "S": jnp.reshape(S_dot, (1,))}


@functools.lru_cache(maxsize=1)
def _system_class() -> type:
    # a MetriplecticSystem whose vector field is the fused evaluation (one class, so that
    # systems built separately share compiled programs)
    from ..system import MetriplecticSystem, _batched

    class NS2DSystem(MetriplecticSystem):
        """:class:`~metriplectic.MetriplecticSystem` with :func:`fused_field` as its field."""

        @_batched
        def vector_field(self, z: jax.Array) -> jax.Array:
            return self.layout.ravel(fused_field(self._structured(z), self.params, self.zeta))

        def spectral_terms(self) -> Any:
            """The field in dealiased Fourier variables (:func:`spectral_terms`), for the
            transformed classical RK4 of ``--method rk4``."""
            return spectral_terms(self)

        def picard_terms(self, z0: jax.Array, dt: Any, preconditioner: Any) -> Any:
            """The discrete-gradient residual fused in Fourier space
            (:func:`picard_residual`), for :class:`metriplectic.Picard`."""
            return picard_residual(self, z0, dt, preconditioner)

    return NS2DSystem


def spectral_terms(system: Any) -> tuple[Any, Any, Any]:
    r"""The vector field in the variables :math:`\hat z = (\Pi\hat\omega, S)` (the rfft2
    spectrum inside the 2/3 mask, and the bath entropy): ``(forward, field, inverse)``, with
    ``field`` :math:`= \mathcal F\circ f\circ\mathcal F^{-1}` in four real transforms
    instead of :func:`fused_field`'s six.

    A Runge-Kutta method commutes with a fixed linear change of variables, so classical RK4
    stepped in :math:`\hat z` (``forward`` once per step, four ``field`` evaluations,
    ``inverse`` once) is the RK4 of :func:`fused_field` to round-off for states inside the
    mask, which the field preserves (its bracket is projected, its viscous term diagonal) and
    every initial state of the commands lies in: 18 transforms per step against 24 (and the
    20 of a spectral-state NumPy code). ``forward`` drops the modes outside the mask (the
    usual projection of a dealiased pseudo-spectral code).

    The bracket in Basdevant's form (J. Comput. Phys. 1983), derived: with
    :math:`u = \partial_y\varphi`, :math:`v = -\partial_x\varphi` (so
    :math:`\partial_xu + \partial_yv = 0`, :math:`\omega = \partial_xv - \partial_yu`),
    expanding both sides with the divergence condition gives

    .. math::

        u\cdot\nabla\omega = (\partial_x^2 - \partial_y^2)(uv)
            + \partial_x\partial_y(v^2 - u^2),

    so :math:`\dot{\hat\omega} = \Pi\big[(k_x^2 - k_y^2)\widehat{uv}
    + k_xk_y\widehat{v^2 - u^2}\big] - \zeta\nu|k|^2\hat\omega`: two inverse transforms
    (:math:`u, v`) and two forward (:math:`uv`, :math:`v^2 - u^2`); for dealiased factors the
    products are exact on the retained modes, so this is the projected bracket
    :math:`\Pi P(\omega)\Pi\varphi` of :func:`fused_field` (tested to round-off).
    :math:`\dot S = \zeta(\nu/T)\langle\Delta\varphi, \Delta\varphi\rangle` by Parseval."""
    params, zeta = system.params, system.zeta
    nu, C = params["nu"], params["C"]

    def forward(y: jax.Array) -> tuple[jax.Array, jax.Array]:
        zs = system._structured(y)
        gr = grid(zs)
        return gr.fft(zs["omega"]) * gr.multipliers()["mask"], zs["S"]

    def field(zh: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        w_h, S = zh
        gr = Grid2D(*dict(system.layout.fields)["omega"], average=True)
        m = gr.multipliers()
        ikx, iky, k2 = m["ikx"], m["iky"], m["k2"]
        phi_h = w_h * m["inv_k2"]
        u, v = gr.ifft(jnp.stack([iky * phi_h, -ikx * phi_h]))
        q = gr.fft(jnp.stack([u * v, v * v - u * u]))
        adv = (iky * iky - ikx * ikx) * q[0] - ikx * iky * q[1]
        T = jnp.exp(S[0] / C)
        lap_phi = k2 * phi_h
        S_dot = zeta * (nu / T) * gr.spectral_pairing(lap_phi, lap_phi)
        return m["mask"] * adv - zeta * nu * k2 * w_h, jnp.reshape(S_dot, (1,))

    def inverse(zh: tuple[jax.Array, jax.Array]) -> jax.Array:
        w_h, S = zh
        gr = Grid2D(*dict(system.layout.fields)["omega"], average=True)
        return system.layout.ravel({"omega": gr.ifft(w_h), "S": S})

    return forward, field, inverse


def picard_residual(system: Any, z0: jax.Array, dt: Any, preconditioner: Any) -> Any:
    r"""The residual of the discrete-gradient step, :math:`x \mapsto` ``PicardTerms``, fused in
    Fourier space, for the engine's Picard iteration (the system hook ``picard_terms``).

    The scheme's own equations, derived: :math:`\bar h = (\varphi_m, \bar T)` with
    :math:`\varphi_m = -\Delta^{-1}\omega_m` (the midpoint gradient of the quadratic
    :math:`E_K`) and :math:`\bar T = (E(S_1) - E(S_0))/(S_1 - S_0)`; :math:`\bar s = (0, 1)`,
    :math:`J\bar s = 0` (so :math:`\tilde J\bar h = J\bar h`) and
    :math:`G(z_m, \bar h)\bar s = (\nu\Delta\omega_m, (\nu/\bar T)D)`,
    :math:`D = \langle\Delta\varphi_m, \Delta\varphi_m\rangle`, in which :math:`\bar T`
    cancels from the vorticity row. Hence

    .. math::

        R_\omega = \omega_1 - \omega_0 - \Delta t\,\big(\Pi P(\omega_m)\Pi\varphi_m
            + \zeta\nu\Delta\omega_m\big), \qquad
        R_S = \Delta S - \Delta t\,\zeta\nu D/\bar T,

    and :math:`R_S = 0` has the closed-form solution
    :math:`E(S_1) = E(S_0) + \Delta t\,\zeta\nu D`, i.e.
    :math:`S_1 = S_0 + C\ln\big(1 + \Delta t\,\zeta\nu D/(Ce^{S_0/C})\big)`.

    Each iterate's bath (the returned iterate) is set instead from the energy balance
    :math:`E(S_1) = E(S_0) + E_K(\omega_0) - E_K(\omega_1)`, i.e.
    :math:`S_1 = S_0 + C\ln\big(1 + (E_K(\omega_0) - E_K(\omega_1))/(Ce^{S_0/C})\big)`, with
    :math:`E_K(\omega_1) = \tfrac12\langle\varphi_1, \omega_1\rangle` by Parseval from
    :math:`\hat\omega_1`. By the discrete-gradient identity :math:`E_K(\omega_1) - E_K(\omega_0)
    = \langle\varphi_m, R_\omega\rangle - \Delta t\,\zeta\nu D`, the two agree when
    :math:`R_\omega = 0` (the fixed point is the discrete gradient's), and every iterate
    conserves :math:`H` to round-off by construction, whatever its :math:`R_\omega`. Its
    entropy increment is :math:`\Delta S` itself, non-negative whenever the iterate's kinetic
    energy has not grown (:math:`\Delta t\,\zeta\nu D` exceeds the residual's share by many
    orders at any useful tolerance); ``PicardTerms.exact`` reports :math:`\Delta S \ge
    -16\epsilon\max(1, |S_0|)`, so the engine iterates the vorticity to ``state_tol`` only
    instead of until :math:`\langle\varphi_m, R_\omega\rangle` is at round-off (one Picard
    evaluation fewer per step at 256² and :math:`\Delta t = 0.005`, docs/fluids.md). The
    reported :math:`R_S` is the discrete-gradient row's, :math:`\Delta S - \Delta t\,\zeta\nu
    D/\bar T`.

    Transforms per evaluation: one forward (:math:`\hat\omega_1`; :math:`\hat\omega_0` once
    per step), the bracket's two inverse and two forward, two inverse, batched
    (:math:`R_\omega` and the preconditioned :math:`MR_\omega`), and :math:`\varphi_m` for
    :math:`\bar h`, which the engine does not read when ``exact`` is given (so it is not
    computed): seven, against thirteen for the composed products and the separate
    preconditioner. The preconditioned residual is formed here only for
    :func:`viscous_preconditioner` (a division per mode); any other preconditioner is applied
    by the engine. ``size`` (the scale of :math:`\Phi` in the engine's floor) is
    :math:`\max|\Phi|`, recovered from the residual.
    """
    from ..integrators.dg_scheme import PicardTerms

    z0s = system._structured(z0)
    gr = grid(z0s)
    params, zeta = system.params, system.zeta
    nu, C = params["nu"], params["C"]
    m = gr.multipliers()
    k2, inv_k2 = m["k2"], m["inv_k2"]
    w0 = z0s["omega"]
    w0_h = gr.fft(w0)  # once per step, outside the iteration
    S0 = z0s["S"][0]
    E0 = C * jnp.exp(S0 / C)
    EK0 = 0.5 * gr.spectral_pairing(w0_h * inv_k2, w0_h)
    monotone_floor = -16.0 * _EPS * jnp.maximum(1.0, jnp.abs(S0))
    spectral_m = preconditioner is viscous_preconditioner
    cn = 1.0 / (1.0 + 0.5 * dt * nu * k2)

    def terms(x: jax.Array) -> Any:
        xs = system._structured(x)
        w1 = xs["omega"]
        w1_h = gr.fft(w1)
        wm = 0.5 * (w0 + w1)
        phi_h = 0.5 * (w0_h + w1_h) * inv_k2
        D = gr.spectral_pairing(k2 * phi_h, k2 * phi_h)
        EK1 = 0.5 * gr.spectral_pairing(w1_h * inv_k2, w1_h)
        dS = C * jnp.log1p((EK0 - EK1) / E0)  # the energy balance (see the docstring)
        ratio = jnp.where(dS == 0, 1.0, jnp.expm1(dS / C) / jnp.where(dS == 0, 1.0, dS / C))
        T_bar = (E0 / C) * ratio  # (E(S1) - E(S0)) / (S1 - S0)
        (bracket,) = poisson_2d_rows_hat(gr, phi_h[None], (((wm, 0),),))
        r_h = w1_h - w0_h - dt * (bracket - zeta * nu * k2 * k2 * phi_h)
        r_S = dS - dt * zeta * nu * D / T_bar
        # phi_m on its own: it is h's field, which the engine reads only when it tests the
        # energy through h.R, i.e. never with ``exact`` (then the transform is not computed)
        back = gr.ifft(jnp.stack([r_h, r_h * cn] if spectral_m else [r_h]))
        phi_m = gr.ifft(phi_h)
        S1 = jnp.reshape(S0 + dS, (1,))
        x_new = system.layout.ravel({"omega": w1, "S": S1})
        r = system.layout.ravel({"omega": back[0], "S": jnp.reshape(r_S, (1,))})
        h = system.layout.ravel(gr.to_coordinates({"omega": phi_m,
                                                   "S": jnp.reshape(T_bar, (1,))}))
        s = system.layout.ravel({"omega": jnp.zeros_like(w1), "S": jnp.ones((1,))})
        size = jnp.max(jnp.abs(x_new - z0 - r)) / jnp.maximum(jnp.abs(dt), _TINY)
        mr = (system.layout.ravel({"omega": back[1], "S": jnp.reshape(r_S, (1,))})
              if spectral_m else None)
        return PicardTerms(x_new, r, size, h, s, mr, exact=dS >= monotone_floor)

    return terms


def viscous_preconditioner(z0: Any, v: Any, dt: Any, params: Any) -> dict[str, jax.Array]:
    r""":math:`M v = \big((1 - \tfrac{\Delta t}{2}\nu\Delta)^{-1}v_\omega,\ v_S\big)`, one division
    per Fourier mode: the inverse of the discrete-gradient residual's Jacobian for the linear
    viscous part (the Crank-Nicolson matrix), for :class:`metriplectic.Picard`. Picard then
    contracts with the advection only, at the rate :math:`\approx\Delta t\,\max|u|\,k_\max`."""
    gr = grid(z0)
    inv = 1.0 / (1.0 + 0.5 * dt * params["nu"] * gr.multipliers()["k2"])
    return {"omega": gr.ifft(gr.fft(v["omega"]) * inv), "S": v["S"]}


def ns2d_system(n: int = 32, *, nu: float = DEFAULTS["nu"], C: float = DEFAULTS["C"]) -> Any:
    r"""The :class:`~metriplectic.MetriplecticSystem` on an ``n × n`` grid (state
    ``{"omega": (n, n), "S": (1,)}``, parameters ``nu`` and ``C``), with
    :math:`G(z) = G(z, \nabla H(z))`."""
    Grid2D(n, n)  # validates n
    if not (math.isfinite(float(nu)) and float(nu) >= 0):
        raise ValueError(f"nu: expected a finite number >= 0; got {nu!r}")
    if not (math.isfinite(float(C)) and float(C) > 0):
        raise ValueError(f"C: expected a positive finite heat capacity; got {C!r}")
    return _system_class()(
        J=_operators()[0],
        G=_operators()[1],
        H=_separable_energy(), S=entropy,
        fields={"omega": (n, n), "S": (1,)},
        dims={"omega": ("x", "y"), "S": ("bath",)},
        params={"nu": float(nu), "C": float(C)},
        name="ns2d",
        description="2D incompressible Navier-Stokes on the torus with a heat bath",
    )


def state(omega: Any, S: float = 0.0) -> dict[str, jax.Array]:
    """A state dict from a vorticity field and the bath entropy."""
    return {"omega": jnp.asarray(omega, dtype=jnp.float64),
            "S": jnp.reshape(jnp.asarray(S, dtype=jnp.float64), (1,))}


def taylor_green(n: int, k: int = 1) -> dict[str, jax.Array]:
    r"""Taylor–Green: :math:`\varphi = \sin kx\,\sin ky`, :math:`\omega = 2k^2\varphi`,
    :math:`S = 0`."""
    X, Y = Grid2D(n, n).xy
    return state(2.0 * k**2 * np.sin(k * X) * np.sin(k * Y))


def taylor_green_energy(t: Any, nu: float, k: int = 1) -> np.ndarray:
    r""":math:`E_K(t) = \tfrac{k^2}{4}e^{-4\nu k^2 t}` (box average)."""
    return 0.25 * k**2 * np.exp(-4.0 * nu * k**2 * np.asarray(t, dtype=float))


def bath_entropy_closed_form(E0: Any, E: Any, C: float) -> np.ndarray:
    r""":math:`S = C\ln\big(1 + (E_K(0) - E_K)/C\big)` (energy conservation, :math:`S(0) = 0`)."""
    return C * np.log1p((np.asarray(E0, dtype=float) - np.asarray(E, dtype=float)) / C)


def random_vorticity(n: int, *, seed: int = 0, k_min: float = 2.0, k_max: float = 6.0,
                     energy: float = 0.5) -> dict[str, jax.Array]:
    r"""Band-limited random vorticity, the same function of :math:`(x, y)` on every grid that
    resolves it: :math:`\omega = \sum_k a_k\cos(k\cdot x) + b_k\sin(k\cdot x)` over the integer
    wavevectors of a half-plane with :math:`k_\min \le |k| \le k_\max`, :math:`a_k, b_k` standard
    normal from ``seed`` (drawn in an order independent of ``n``), scaled to kinetic energy
    ``energy`` (:math:`E_K = \sum_k (a_k^2 + b_k^2)/(4|k|^2)`); :math:`S = 0`. Needs
    :math:`3k_\max < n` (inside the 2/3 mask)."""
    if not 0 < k_min <= k_max:
        raise ValueError(f"k_min, k_max: expected 0 < k_min <= k_max; got {k_min}, {k_max}")
    if not 3 * math.floor(k_max) < n:
        raise ValueError(f"k_max: expected below n/3 = {n / 3:.4g} (the 2/3 mask of an {n} x {n} "
                         f"grid); got {k_max}")
    K = int(math.floor(k_max))
    m = np.arange(-K, K + 1)
    kx, ky = (a.ravel() for a in np.meshgrid(m, m, indexing="ij"))
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal((2, kx.size))
    k2 = kx**2 + ky**2
    keep = ((ky > 0) | ((ky == 0) & (kx > 0))) & (k2 >= k_min**2) & (k2 <= k_max**2)
    if not keep.any():
        raise ValueError(f"k_min, k_max: no integer wavevector with {k_min} <= |k| <= {k_max}")
    kx, ky, a, b, k2 = kx[keep], ky[keep], a[keep], b[keep], k2[keep]
    scale = math.sqrt(energy / float(np.sum((a**2 + b**2) / (4 * k2))))
    X, Y = Grid2D(n, n).xy
    omega = np.zeros((n, n))
    for kxi, kyi, ai, bi in zip(kx, ky, a, b, strict=True):  # one mode at a time: O(n^2) memory
        phase = kxi * X + kyi * Y
        omega += ai * np.cos(phase) + bi * np.sin(phase)
    return state(scale * omega)
