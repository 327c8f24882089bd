r"""The discrete-gradient step itself: discrete gradients, the discrete field and its solvers.

One step maps :math:`z_0` to the solution :math:`z_1` of

.. math::

    R(z_1) = z_1 - z_0 - \Delta t\,\Phi(z_0, z_1) = 0, \qquad
    \Phi = \tilde J\,\bar h + \zeta\,\tilde G\,\bar s,

with Gonzalez's discrete gradients :math:`\bar h, \bar s` and the projected tensors
:math:`\tilde J, \tilde G` derived in :mod:`metriplectic.integrators.discrete_gradient`. This
module holds only the traced mathematics (no driver, no validation, no diffrax), so that the
diffrax solver (:mod:`~metriplectic.integrators.dg_solver`) and the driver
(:mod:`~metriplectic.integrators._driver`) sit above it and the public module above them: the
import graph has no circle.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..system import MetriplecticSystem

enable_x64()

__all__: list[str] = []  # private: the public names live in discrete_gradient

_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).tiny)
#: Vectors (the step, the discrete gradients) whose largest component is at most this are treated
#: as zero by the corrections: their squares would underflow inside the Newton Jacobian.
_FLOOR = 1.0e-150

#: Default Newton tolerance, relative to :math:`\max(\|z_0\|_\infty, \|z_1\|_\infty)`.
DEFAULT_NEWTON_TOL = 8.0 * _EPS

#: The most steps one run makes: the bound of the compiled step loop, the same for every run
#: (the actual count is ``(t_end - t0)/dt``, an input of the program).
_MAX_STEPS = 2**30
#: The quadrature numerator is used when it agrees with the value one to this many eps.
_SIGNIFICANCE = 16.0
#: 3-point Gauss-Legendre on [-1/2, 1/2]: the off-centre node and its weight.
_GL_NODE = math.sqrt(0.15)
_GL_WEIGHT = 5.0 / 18.0
#: Stagnating corrections are accepted only below this multiple of the tolerance.
_STAGNATION_FACTOR = 1.0e3
#: Picard: the largest contraction factor used in the error estimate of an increment.
_PICARD_RHO_MAX = 0.99
#: Picard: non-shrinking increments below this multiple of the tolerance are the floor.
_PICARD_STAGNATION = 16.0
#: Picard, Anderson by the normal equations: the ridge, relative to the Gram matrix's trace.
_GRAM_RIDGE = 1.0e-14
#: Eisenstat-Walker forcing (choice 2): gamma and the largest forcing term.
_EW_GAMMA = 0.9
_ETA_MAX = 0.1
#: Floors of the forcing term: relative (GMRES resolves a residual only to round-off of its own
#: right-hand side) and absolute, as a fraction of the Newton tolerance times the scale. A
#: fraction of 1/2 (Kelley's choice) leaves the accepted step's residual at half the tolerance,
#: which showed up as energy errors of ~50 eps over 2000 steps (heat-bath oscillator); 1e-3
#: brings it back to the level of the dense LU solve.
_ETA_MIN = 1.0e-10
_OVERSOLVE = 1.0e-3
#: Largest state solved with dense LU when ``linear_solver="auto"``.
DENSE_MAX = 256
#: GMRES restart length and the most restart cycles per Newton correction.
DEFAULT_RESTART = 10
DEFAULT_MAX_CYCLES = 20
LINEAR_SOLVERS = ("auto", "lu", "gmres")

# Newton status codes
_RUNNING, _CONVERGED, _STAGNATED, _NONFINITE = 0, 1, 2, 3



# ----------------------------------------------------------------------------- the scheme
def _safe_ratio(num: jax.Array, den: jax.Array, ok: jax.Array) -> jax.Array:
    """``num / den`` where ``ok``, else 0, with finite values *and* derivatives everywhere."""
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def _normalised(v: jax.Array) -> tuple[jax.Array, jax.Array]:
    r""":math:`\hat v = v / \max_i |v_i|` and :math:`|\hat v|^2`; both 0 when :math:`\max_i|v_i|`
    is below :data:`_FLOOR` (so that neither the value nor its derivative can overflow)."""
    vmax = jnp.max(jnp.abs(v))
    ok = vmax > _FLOOR
    vn = jnp.where(ok, v / jnp.where(ok, vmax, 1.0), 0.0)
    return vn, jnp.dot(vn, vn)


def _each(fn: Any, *points: jax.Array) -> tuple[jax.Array, ...]:
    """``fn`` at each of ``points`` (arrays of one shape) from one call site, a
    :func:`jax.lax.scan` over them: a traced function compiled once, not once per point (an
    entropy on a grid and its derivatives are most of a Newton-Krylov step's program)."""
    _, out = jax.lax.scan(lambda carry, z: (carry, fn(z)), None, jnp.stack(points))
    return tuple(out[i] for i in range(len(points)))


def _discrete_gradient(fn: Any, grad_fn: Any, z0: jax.Array, z1: jax.Array,
                       weight: jax.Array | None = None, one_copy: bool = False) -> jax.Array:
    r"""Gonzalez's midpoint discrete gradient :math:`\bar\nabla f(z_0, z_1)`.

    :math:`\bar\nabla f = \nabla f(z_m) + (\nu/|\delta z|^2)\,\delta z`, where the numerator
    :math:`\nu = f(z_1) - f(z_0) - \nabla f(z_m)\cdot\delta z` is taken from the function values
    or, when the two agree to round-off, from the 3-point Gauss-Legendre value
    :math:`\nu_Q` that has no cancellation (see the module docstring). The correction is
    evaluated with :math:`\hat d = \delta z/\max_i|\delta z_i|` as
    :math:`(\nu/\max_i|\delta z_i|)\,\hat d/|\hat d|^2`, so that no square of a small number
    (which would underflow in the Jacobian) is formed; it is 0 when
    :math:`\max_i|\delta z_i| \le` :data:`_FLOOR`, where it is :math:`O(|\delta z|^2)`.

    ``one_copy``: the two values and the three gradients are evaluated by :func:`_each`, the
    same numbers from a program that holds ``fn`` and ``grad_fn`` once each (the matrix-free
    Newton-Krylov step, whose Jacobian-vector product differentiates all five).
    """
    dz = z1 - z0
    zm = 0.5 * (z0 + z1)
    if one_copy:
        # one call site each of f and of its gradient, looped over their points: the same
        # arithmetic per point, compiled once instead of two and three times
        g, g_plus, g_minus = _each(grad_fn, zm, zm + _GL_NODE * dz, zm - _GL_NODE * dz)
        f0, f1 = _each(fn, z0, z1)
    else:
        g = grad_fn(zm)
        g_plus, g_minus = grad_fn(zm + _GL_NODE * dz), grad_fn(zm - _GL_NODE * dz)
        f0 = fn(z0)
        f1 = fn(z1)
    gdz = g * dz
    nu_values = (f1 - f0) - jnp.sum(gdz)
    # nu_Q = sum_i w_i [grad f(zm + tau_i dz) - grad f(zm)] . dz, Gauss-Legendre on [-1/2, 1/2]
    # (nodes 0, +-a with a = sqrt(3/5)/2, weights 8/18, 5/18, 5/18; the centre term vanishes)
    second_difference = (g_plus - g) + (g_minus - g)
    nu_quad = _GL_WEIGHT * jnp.dot(second_difference, dz)
    noise = _SIGNIFICANCE * _EPS * (jnp.abs(f0) + jnp.abs(f1) + jnp.sum(jnp.abs(gdz)))
    use_quad = jnp.abs(nu_values - nu_quad) <= noise
    d_hat, d2 = _normalised(dz)
    ok = d2 > 0
    dz_max = jnp.where(ok, jnp.max(jnp.abs(dz)), 1.0)
    # nu / max|dz|: the quadrature form needs no division at all
    scaled_nu = jnp.where(
        use_quad, _GL_WEIGHT * jnp.dot(second_difference, d_hat), nu_values / dz_max
    )
    if weight is None:
        return g + _safe_ratio(scaled_nu, d2, ok) * d_hat
    # the pairing W = diag(weight): correction (nu / dz.W dz) W dz, so that still
    # grad_bar f . dz = f(z1) - f(z0) exactly (see _pairing)
    wd = weight * d_hat
    wd2 = jnp.dot(d_hat, wd)
    return g + _safe_ratio(scaled_nu, wd2, wd2 > 0) * wd


#: The key of ``system.params`` that declares the pairing of :func:`_pairing`.
PAIRING = "dg_weight"


def _pairing(system: MetriplecticSystem) -> jax.Array | None:
    r"""The system's optional pairing :math:`W = \operatorname{diag}(w)`, ``None`` by default.

    A system whose ``params`` hold :data:`PAIRING` (positive weights of the state's shape) gets
    Gonzalez's discrete gradients in the metric :math:`W`,

    .. math::

        \bar\nabla f = \nabla f(z_m)
          + \frac{f(z_1) - f(z_0) - \nabla f(z_m)\cdot\delta z}{\delta z\cdot W\delta z}
            \,W\delta z,

    which keeps the defining property :math:`\bar\nabla f\cdot\delta z = f(z_1) - f(z_0)`
    (multiply out: the correction contributes exactly the numerator), hence energy
    conservation and the entropy inequality, for any :math:`W > 0`. It matters where the metric
    divides component :math:`i` by a weight :math:`w_i` spanning many decades (the Landau
    particles: :math:`(\mathsf G u)_i \ni u_i/w_i`, tail weights :math:`10^{-40}`): the
    Euclidean correction would put the rounding of the scalar coefficient, divided by
    :math:`w_i`, into every component. Without the key (every other system) the discrete
    gradient is the Euclidean one, bit for bit.
    """
    weight = system.params.get(PAIRING)
    if weight is None:
        return None
    return jnp.reshape(jnp.asarray(weight, dtype=jnp.float64), (-1,))


def _energy_gradient(system: MetriplecticSystem, z0: jax.Array, z1: jax.Array) -> jax.Array:
    r""":math:`\bar h`: Gonzalez's discrete gradient of H, or, for a
    :class:`~metriplectic.system.SeparableEnergy` :math:`H = H_q + E(s)`, the separable one

    .. math::

        \bar h = \nabla H_q(z_m) + \bar\nabla E(s_0, s_1),

    :math:`\bar\nabla E` Gonzalez's discrete gradient in the scalar components alone (the
    difference quotient :math:`\Delta E/\Delta s` for one scalar, through the same
    cancellation-free numerator). :math:`\nabla H_q(z_m)\cdot\delta z = \Delta H_q` exactly for
    a quadratic, so :math:`\bar h\cdot\delta z = \Delta H`, and the non-scalar rows are the
    midpoint gradient: no :math:`\delta z`-correction reaches them.
    """
    sep = system.separable_energy
    if sep is None:
        return _discrete_gradient(system.H, system.grad_H, z0, z1, _pairing(system))
    zm = 0.5 * (z0 + z1)
    idx = np.asarray(system.energy_scalars)

    def quadratic(z: jax.Array) -> jax.Array:
        return system._scalar(sep.quadratic, "H", z)

    def scalar(sv: jax.Array) -> jax.Array:
        return system._scalar(sep.scalar, "H", zm.at[idx].set(sv))

    e_bar = _discrete_gradient(scalar, jax.grad(scalar), z0[idx], z1[idx])
    return jax.grad(quadratic)(zm).at[idx].add(e_bar)


def _discrete_field(
    system: MetriplecticSystem, z0: jax.Array, z1: jax.Array, enforce: bool = True
) -> jax.Array:
    r"""The discrete vector field :math:`\Phi = \tilde J\bar h + \zeta\tilde G\bar s`.

    With ``enforce=False`` the plain midpoint tensors are used,
    :math:`\Phi = J(z_m)\bar h + \zeta G(z_m)\bar s` (a negative control only).
    """
    return _discrete_field_and_size(system, z0, z1, enforce, system.has_dense)[0]


def _discrete_field_and_size(
    system: MetriplecticSystem,
    z0: jax.Array,
    z1: jax.Array,
    enforce: bool = True,
    dense_size: bool = False,
    part: str = "full",
    one_copy: bool = False,
) -> tuple[jax.Array, jax.Array]:
    r""":math:`\Phi` and the size of its terms (:func:`_discrete_field_terms` without the
    discrete gradients)."""
    return _discrete_field_terms(system, z0, z1, enforce, dense_size, part, one_copy)[:2]


def _discrete_field_terms(
    system: MetriplecticSystem,
    z0: jax.Array,
    z1: jax.Array,
    enforce: bool = True,
    dense_size: bool = False,
    part: str = "full",
    one_copy: bool = False,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    r""":math:`(\Phi, \text{size}, \bar h, \bar s)`: :math:`\Phi` and the size its terms would
    have without cancellation, and the discrete gradients it was built from.

    ``part`` selects a sub-step of the Strang splitting: ``"hamiltonian"``,
    :math:`\Phi_H = J(z_m)\bar h` (no projection: :math:`\bar h\cdot\Phi_H = 0` by
    antisymmetry alone); ``"metric"``, :math:`\Phi_G = \zeta\tilde G\bar s`; ``"full"``,
    their sum with :math:`\tilde J`.

    Only products :math:`J(z_m)v` and :math:`G(z_m)v` are formed (three of them:
    :math:`J\bar h`, :math:`J\hat s`, :math:`GP\bar s`), through ``system.apply_J`` and
    ``system.apply_G``; the projections are the rank-one and rank-two updates of the module
    docstring, applied to vectors.

    The size is the scale of the rounding error of :math:`\Phi`: with ``dense_size`` (small
    systems with dense forms, whose Newton Jacobian is dense anyway; the products are then taken
    with the formed matrices, as before the operator form existed)
    :math:`\max_i (|J||\bar h| + |\zeta||G||\bar s|)_i`; matrix-free,
    :math:`\max_i|J\bar h|_i + |\zeta|\max_i|G P\bar s|_i`, which is smaller where the
    products cancel (the Newton stagnation test then covers the difference).

    ``one_copy``: the entropy's discrete gradient from one call site of S and of its gradient
    (:func:`_discrete_gradient`), the same numbers.
    """
    h = _energy_gradient(system, z0, z1)
    s = _discrete_gradient(system.S, system.grad_S, z0, z1, _pairing(system), one_copy)
    zm = 0.5 * (z0 + z1)
    zeta = system.zeta
    # a metric G(z, h) evaluated at the discrete gradient is degenerate by construction:
    # G(z_m, h) h = 0 exactly, so the projection P G P is not needed (and not applied)
    hook = system.has_metric_hook and enforce
    if dense_size:
        # small n: the matrices are formed for the size anyway, and products with them keep
        # the dense path's numbers bit for bit
        J = system.J(zm)
        G = system.metric_at(zm, h) if hook else system.G(zm)
        size = jnp.max(jnp.abs(J) @ jnp.abs(h) + jnp.abs(zeta) * (jnp.abs(G) @ jnp.abs(s)))

        def apply_J(v: jax.Array) -> jax.Array:
            return J @ v

        def apply_G(v: jax.Array) -> jax.Array:
            return G @ v
    else:
        def apply_J(v: jax.Array) -> jax.Array:
            return system.apply_J(zm, v)

        def apply_G(v: jax.Array) -> jax.Array:
            if hook:
                return system._metric_product(zm, h, v)
            return system.apply_G(zm, v)

    if part == "hamiltonian":
        Jh = apply_J(h)
        if not dense_size:
            size = jnp.max(jnp.abs(Jh))
        else:
            size = jnp.max(jnp.abs(J) @ jnp.abs(h))
        return Jh, size, h, s
    if part == "metric":
        hn, hn2 = _normalised(h)
        inv_h2 = _safe_ratio(1.0, hn2, hn2 > 0)
        project = enforce and not hook
        p = s - hn * (jnp.dot(hn, s) * inv_h2) if project else s
        q = apply_G(p)
        gt_s = q - hn * (jnp.dot(hn, q) * inv_h2) if project else q
        if not dense_size:
            size = jnp.abs(zeta) * jnp.max(jnp.abs(q))
        else:
            size = jnp.abs(zeta) * jnp.max(jnp.abs(G) @ jnp.abs(s))
        return zeta * gt_s, size, h, s
    Jh = apply_J(h)
    if not enforce:
        Gs = apply_G(s)
        if not dense_size:
            size = jnp.max(jnp.abs(Jh)) + jnp.abs(zeta) * jnp.max(jnp.abs(Gs))
        return Jh + zeta * Gs, size, h, s
    # J~ h = J h - [(J s^) (s^.h) - s^ ((J s^).h)] / |s^|^2        (J~ s = 0)
    sn, sn2 = _normalised(s)
    Js = apply_J(sn)
    jt_h = Jh - _safe_ratio(1.0, sn2, sn2 > 0) * (Js * jnp.dot(sn, h) - sn * jnp.dot(Js, h))
    if hook:
        # G~ = G(z_m, h): G~ h = 0 by the hook's contract, no projection
        q = apply_G(s)
        gt_s = q
    else:
        # G~ s = P G P s,  P = 1 - h^ h^T / |h^|^2                    (G~ h = 0)
        hn, hn2 = _normalised(h)
        inv_h2 = _safe_ratio(1.0, hn2, hn2 > 0)
        p = s - hn * (jnp.dot(hn, s) * inv_h2)
        q = apply_G(p)
        gt_s = q - hn * (jnp.dot(hn, q) * inv_h2)
    if not dense_size:
        size = jnp.max(jnp.abs(Jh)) + jnp.abs(zeta) * jnp.max(jnp.abs(q))
    return jt_h + zeta * gt_s, size, h, s


class _StepInfo(NamedTuple):
    iterations: jax.Array
    status: jax.Array
    residual: jax.Array
    correction: jax.Array
    krylov: jax.Array


class PicardTerms(NamedTuple):
    r"""What a system's fused residual (the hook ``system.picard_terms(z0, dt, M)``, see
    :func:`_picard_step`) returns for an iterate :math:`x`: the iterate it evaluated,
    :math:`x' = x` or :math:`x` with some rows replaced by their exact solution given the
    others; :math:`R(x')`, the size of :math:`\Phi`, the discrete gradients :math:`\bar h`,
    :math:`\bar s` at :math:`(z_0, x')` (all flat), and :math:`MR(x')` (``None``: the engine
    applies the solver's preconditioner), and ``exact``: ``None`` (the engine tests energy and
    entropy through :math:`\bar h\cdot R`, :math:`\bar s\cdot R`) or a boolean scalar, true when
    the iterate :math:`x'` conserves :math:`H` to round-off *by construction* and does not
    lower :math:`\mathcal S` (e.g. a bath row solved from the energy balance
    :math:`E(S_1) = E(S_0) - (H_\mathrm{mech}(x') - H_\mathrm{mech}(z_0))` at every iterate,
    whose fixed point is the discrete gradient's): then only the state is iterated to
    ``state_tol``."""

    x: jax.Array
    r: jax.Array
    size: jax.Array
    h: jax.Array
    s: jax.Array
    mr: jax.Array | None = None
    exact: jax.Array | None = None


class _Linear(NamedTuple):
    """How the step equation is solved, and whether the step is split (static)."""

    kind: str  # "lu" or "gmres" (Newton), or "picard" (fixed-point iteration)
    restart: int = 10
    max_cycles: int = 20
    dense_size: bool = True
    split: bool | str = False  # False, or a name of SPLITTINGS (True: "strang")
    anderson: int = 0  # Picard: Anderson memory (0: plain preconditioned iteration)
    preconditioner: Any = None  # Picard: M(z0, v, dt, params) ~ (dR/dz1)^-1 v, structured
    state_tol: float | None = None  # Picard: the state's tolerance when H and S are tested
    extrapolate: int = 0  # Picard: the degree of _extrapolated_guess (0: Euler start)
    least_squares: str = "svd"  # Picard: Anderson: "svd" (QR + small SVD) or "gram"
    patience: int | None = None  # Picard: fail after this many sweeps without a new best |R|
    hamiltonian_flow: Any = None  # split: (system, z, dt) -> z' or (z', _StepInfo)
    metric_flow: Any = None  # split: the same for the metric sub-step
    linearize: bool = False  # Newton-Krylov: products of jax.linearize, not fresh jax.jvp


def _forcing(k: jax.Array, rnorm: jax.Array, rnorm_prev: jax.Array, eta_prev: jax.Array,
             floor: jax.Array) -> jax.Array:
    r"""Eisenstat-Walker forcing term :math:`\eta_k` (their choice 2, with safeguards).

    :math:`\eta_k = \gamma(\|R_k\|/\|R_{k-1}\|)^2`, :math:`\gamma = 0.9`, kept above
    :math:`\gamma\eta_{k-1}^2` when that is above 0.1 (no sudden over-solving) and below
    :math:`\eta_{\max} = 0.1`; :math:`\eta_0 = \eta_{\max}`. It is also kept above
    ``floor`` :math:`= \max(10^{-10}, 10^{-3}\tau\,\mathrm{scale}/\|R_k\|)` (after
    Kelley 1995, who uses :math:`\tfrac12`): a linear residual far below the Newton tolerance
    buys nothing, and below the round-off of its right-hand side GMRES stagnates. As
    :math:`\|R_k\|` falls the ratio falls quadratically, so the last correction is solved to a
    thousandth of the tolerance and the accepted step's residual is at round-off, where energy
    conservation needs it (:math:`H(z_1) - H(z_0) = \bar h\cdot R(z_1)`).
    """
    ew = _EW_GAMMA * _safe_ratio(rnorm, rnorm_prev, rnorm_prev > 0) ** 2
    guard = _EW_GAMMA * eta_prev**2
    eta = jnp.where(guard > 0.1, jnp.maximum(ew, guard), ew)
    eta = jnp.where(k == 0, _ETA_MAX, jnp.minimum(eta, _ETA_MAX))
    return jnp.maximum(eta, floor)


def _newton_step(
    system: MetriplecticSystem,
    z0: jax.Array,
    dt: jax.Array,
    tol: jax.Array,
    max_newton: jax.Array,
    enforce: bool,
    linear: _Linear | None = None,
    part: str = "full",
) -> tuple[jax.Array, _StepInfo]:
    """Solve one implicit step (or sub-step ``part``) by Newton's method.

    ``linear.kind == "lu"``: the exact Jacobian (:func:`jax.jacfwd`, an (n, n) matrix) and a
    dense LU solve (:class:`lineax.LU`). ``"gmres"``: Jacobian-free Newton-Krylov, each
    correction from :class:`lineax.GMRES` on Jacobian-vector products of the residual
    (:func:`jax.jvp`, memory O(n)), to the relative accuracy of :func:`_forcing`.
    """
    import lineax as lx

    linear = _Linear("lu", dense_size=system.has_dense) if linear is None else linear

    # matrix-free: S and its gradient once each in the program (see _discrete_gradient)
    one_copy = linear.kind == "gmres"

    def residual(z1: jax.Array) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
        phi, size = _discrete_field_and_size(system, z0, z1, enforce, linear.dense_size, part)
        r = z1 - z0 - dt * phi
        return r, (r, size)

    def residual_only(z1: jax.Array) -> tuple[jax.Array, jax.Array]:
        phi, size = _discrete_field_and_size(system, z0, z1, enforce, linear.dense_size, part,
                                             one_copy)
        return z1 - z0 - dt * phi, size

    jac_and_residual = jax.jacfwd(residual, has_aux=True)
    z0_scale = jnp.max(jnp.abs(z0))

    def floor_scale(z1: jax.Array, size: jax.Array) -> jax.Array:
        # the rounding floor of a correction: the states and the step's terms, whichever is
        # larger (a state near 0 with an O(1) field, e.g. entropies near 0, needs the latter)
        scale = jnp.maximum(jnp.maximum(z0_scale, jnp.max(jnp.abs(z1))), _TINY)
        return jnp.maximum(scale, jnp.abs(dt) * size)

    def correction(k: jax.Array, z1: jax.Array, eta_prev: jax.Array, rnorm_prev: jax.Array,
                   go: Any = True) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
        """(delta, size, eta, |R|, Krylov steps) at the iterate z1 (GMRES only where ``go``:
        otherwise the residual alone is evaluated)."""
        if linear.kind == "lu":
            jac, (r, size) = jac_and_residual(z1)
            sol = lx.linear_solve(lx.MatrixLinearOperator(jac), r, lx.LU(), throw=False)
            zero = jnp.asarray(0)
            return sol.value, size, eta_prev, jnp.max(jnp.abs(r)), zero
        if linear.linearize:
            # the residual and its linearisation in one pass: the products below reuse its
            # stored intermediates instead of re-evaluating the residual in each of them
            (r, size), lin = jax.linearize(residual_only, z1)
        else:
            r, size = residual_only(z1)
        rnorm = jnp.max(jnp.abs(r))
        floor = jnp.maximum(
            _ETA_MIN,
            _OVERSOLVE * tol * floor_scale(z1, size) / jnp.where(rnorm > 0, rnorm, 1.0),
        )
        eta = _forcing(k, rnorm, rnorm_prev, eta_prev, floor)
        # lineax stops when both the residual and the last cycle's update are below atol; the
        # update test alone would force a second full cycle after every converged one, so the
        # unknown is scaled, y = w x with w = 1/eta^2, which leaves the residual test (the
        # forcing condition |R + R' delta| <= eta |R|) as the one that decides
        w = 1.0 / (eta * eta)

        def jvp(x: jax.Array) -> jax.Array:
            # by default a fresh forward-mode product each time, not jax.linearize: XLA fuses
            # the elementwise tangent into a few passes over memory, while a linearisation
            # stores dozens of O(n) residuals that every product must read back (at n = 1e5
            # that traffic, not the arithmetic, set the cost: 4x slower per product); with
            # ``linear.linearize`` (a small state with an expensive residual) the program holds
            # the residual once, not once more inside the product
            if linear.linearize:
                return lin(w * x)[0]
            return jax.jvp(lambda z: residual_only(z)[0], (z1,), (w * x,))[1]

        operator = lx.FunctionLinearOperator(jvp, jax.eval_shape(lambda: z1))
        solver = lx.GMRES(rtol=0.0, atol=eta, restart=linear.restart,
                          max_steps=linear.max_cycles)

        def krylov(r: jax.Array) -> tuple[jax.Array, jax.Array]:
            # solved for r / |r|: lineax treats a residual of 2-norm below eps as zero (an
            # absolute test), which would skip the last, round-off-sized corrections
            sol = lx.linear_solve(operator, r / rnorm, solver, throw=False)
            # lineax counts restart cycles, the first one a dummy that forms no vector
            restart = min(linear.restart, z1.size)
            return w * sol.value * rnorm, (sol.stats["num_steps"] - 1) * restart

        def exact(r: jax.Array) -> tuple[jax.Array, jax.Array]:
            return jnp.zeros_like(r), jnp.asarray(0)

        delta, steps = jax.lax.cond((rnorm > 0) & go, krylov, exact, r)
        return delta, size, eta, rnorm, steps

    def cond(carry: tuple) -> jax.Array:
        k, _, _, _, status, _, _, _ = carry
        return (status == _RUNNING) & (k < max_newton)

    def update(k: jax.Array, z1: jax.Array, prev: jax.Array, eta_prev: jax.Array,
               rnorm_prev: jax.Array, kry: jax.Array, delta: jax.Array, size: jax.Array,
               eta: jax.Array, rnorm: jax.Array, steps: jax.Array) -> tuple:
        """The carry after the correction ``delta`` of the iterate ``z1``."""
        z1_new = z1 - delta
        dn = jnp.max(jnp.abs(delta))
        scale = floor_scale(z1_new, size)
        finite = jnp.all(jnp.isfinite(z1_new)) & jnp.isfinite(dn)
        converged = dn <= tol * scale
        stagnated = (k >= 1) & (dn > 0.5 * prev) & (dn <= _STAGNATION_FACTOR * tol * scale)
        status = jnp.where(
            ~finite,
            _NONFINITE,
            jnp.where(converged, _CONVERGED, jnp.where(stagnated, _STAGNATED, _RUNNING)),
        )
        return k + 1, z1_new, dn, dn, status, eta, rnorm, kry + steps

    def body(carry: tuple) -> tuple:
        k, z1, _, prev, _, eta_prev, rnorm_prev, kry = carry
        delta, size, eta, rnorm, steps = correction(k, z1, eta_prev, rnorm_prev)
        return update(k, z1, prev, eta_prev, rnorm_prev, kry, delta, size, eta, rnorm, steps)

    predictor = {"full": system.vector_field, "hamiltonian": system.hamiltonian_field,
                 "metric": system.dissipative_field}[part]
    guess = z0 + dt * predictor(z0)
    inf = jnp.asarray(jnp.inf)
    init = (jnp.asarray(0), guess, inf, inf, jnp.asarray(0), jnp.asarray(_ETA_MAX), inf,
            jnp.asarray(0))
    if linear.kind == "lu":
        k, z1, dn, _, status, _, _, kry = jax.lax.while_loop(cond, body, init)
        residual = jnp.max(jnp.abs(residual_only(z1)[0]))
    else:
        # Newton-Krylov: the residual of the accepted iterate comes from the loop's own call
        # of the residual (one more pass, which only measures it), so the compiled program
        # holds the residual once beside its Jacobian-vector product, not a second copy after
        # the loop (the same numbers: the same function of the same iterate)
        def krylov_cond(carry: tuple) -> jax.Array:
            return ~carry[-1]

        def krylov_body(carry: tuple) -> tuple:
            state, _, _ = carry
            k, z1, _, prev, status, eta_prev, rnorm_prev, kry = state
            stop = (status != _RUNNING) | (k >= max_newton)
            delta, size, eta, rnorm, steps = correction(k, z1, eta_prev, rnorm_prev, ~stop)
            new = update(k, z1, prev, eta_prev, rnorm_prev, kry, delta, size, eta, rnorm,
                         steps)
            state = jax.tree_util.tree_map(lambda a, b: jnp.where(stop, a, b), state, new)
            return state, rnorm, stop

        state, residual, _ = jax.lax.while_loop(krylov_cond, krylov_body,
                                                (init, inf, jnp.asarray(False)))
        k, z1, dn, _, status, _, _, kry = state
    info = _StepInfo(
        iterations=k, status=status, residual=residual, correction=dn, krylov=kry
    )
    return z1, info


def _min_norm_lstsq(A: jax.Array, b: jax.Array) -> jax.Array:
    r"""The minimum-norm least-squares solution of :math:`Ax = b` for a tall ``(n, m)`` matrix,
    :math:`m \ll n`: :math:`A = QR` (Householder, reduced), :math:`R = U\Sigma V^\top`, so
    :math:`x = V\Sigma^+U^\top Q^\top b`, singular values below
    :math:`\varepsilon\max(n, m)\,\sigma_1` dropped (:func:`jax.numpy.linalg.lstsq`'s cut).
    The same solution as ``lstsq`` to round-off, in a quarter of its time (its SVD of the tall
    matrix cost about as much as the whole residual of a 256^2 Navier-Stokes grid)."""
    q, r = jnp.linalg.qr(A)
    u, sv, vt = jnp.linalg.svd(r)
    cut = _EPS * max(A.shape) * sv[0]
    keep = sv > cut
    inv = jnp.where(keep, 1.0 / jnp.where(keep, sv, 1.0), 0.0)
    return vt.T @ (inv * (u.T @ (q.T @ b)))


def _picard_step(
    system: MetriplecticSystem,
    z0: jax.Array,
    dt: jax.Array,
    tol: jax.Array,
    max_iter: jax.Array,
    enforce: bool,
    linear: _Linear,
    part: str = "full",
    guess: jax.Array | None = None,
    residual_terms: Any = None,
    invariants: tuple[jax.Array, jax.Array] | None = None,
) -> tuple[jax.Array, _StepInfo]:
    r"""Solve one implicit step by preconditioned fixed-point (Picard) iteration.

    ``residual_terms``: ``None`` (the step equation of ``system``'s discrete field), or a
    system's own discrete field given as ``x -> (R(x), size, h, s)`` (residual, the scale of
    :math:`\Phi`, the discrete gradients of H and S at ``(z0, x)``, all flat), e.g. a
    discrete gradient taken cell by cell; then ``guess`` is required and ``invariants`` gives
    :math:`(|H(z_0)|, |\mathcal S(z_0)|)` for the energy mode (``linear.state_tol``).

    A system with the hook ``picard_terms(z0, dt, M)`` (a function of the step start, the step
    and the solver's preconditioner returning ``x -> PicardTerms``) supplies its own fused
    evaluation of this residual for the full, enforced step (``residual_terms`` not given): the
    same equation, fewer passes over the state, optionally :math:`MR` with it and some rows
    solved exactly at every iterate (:class:`PicardTerms`; e.g.
    :func:`metriplectic.fluids.ns2d.picard_residual`).

    The iteration starts from ``guess`` when given (:func:`_extrapolated_guess`), else from the
    explicit Euler step :math:`z_0 + \Delta t\,f(z_0)`.

    The step equation :math:`R(z_1) = z_1 - z_0 - \Delta t\,\Phi(z_0, z_1) = 0` is the fixed
    point of :math:`g(x) = x - M\,R(x)`, with :math:`M \approx (\partial R/\partial z_1)^{-1}`
    the user's preconditioner (identity without one: :math:`g(x) = z_0 + \Delta t\,\Phi(z_0, x)`).
    For :math:`\Phi = L z_m + N(z_m)` and :math:`M = (1 - \tfrac{\Delta t}{2}L)^{-1}`,
    :math:`g` is :math:`(1 - \tfrac{\Delta t}{2}L)\,x^{k+1} = (1 + \tfrac{\Delta t}{2}L)z_0 +
    \Delta t\,N(z_m^{(k)})`: the linear part is solved exactly and the iteration contracts
    with the nonlinear part only. Each iteration costs one evaluation of :math:`\Phi` and one
    application of :math:`M`; no Jacobian or Jacobian-vector product is formed.

    With ``linear.anderson`` :math:`= m > 0`, Anderson acceleration (type II, Walker & Ni
    2011): with :math:`f_k = g(x_k) - x_k` and the last :math:`m` differences
    :math:`\Delta F = [f_{i+1} - f_i]`, :math:`\Delta G = [g_{i+1} - g_i]`,
    :math:`x_{k+1} = g(x_k) - \Delta G\,\gamma`,
    :math:`\gamma = \arg\min\|f_k - \Delta F\gamma\|_2` (memory :math:`O(m\,n)`), by an SVD
    of :math:`\Delta F` or, with ``linear.least_squares == "gram"``, by the normal equations
    :math:`(\Delta F^T\Delta F + \epsilon_r\,\mathrm{tr}(\Delta F^T\Delta F))\gamma =
    \Delta F^T f_k`, :math:`\epsilon_r = 10^{-14}` (squared conditioning, ten times cheaper).

    Stopping: a linearly converging iteration leaves an error :math:`\rho/(1-\rho)` times the
    last increment, :math:`\rho` the contraction factor, estimated as the ratio of the last two
    increments; a step is accepted when the increment is below Newton's criterion,
    :math:`\|x_{k+1} - x_k\|_\infty \le \tau\,\mathrm{scale}`, *and* that error estimate is
    below :math:`\tau\,\mathrm{scale}/8` (the increment test alone left energy errors of
    15 eps on the heat-bath oscillator at :math:`\rho \approx 0.3`). Increments that stop
    shrinking while below :math:`16\tau` times the scale are the round-off floor (stagnated,
    accepted); Newton's window, :math:`10^3\tau`, would accept an Anderson iterate whose
    increments merely fluctuate.

    With ``linear.state_tol`` set (energy mode) the test is on what the exactness depends on.
    For every iterate :math:`x`, by the discrete-gradient property,
    :math:`H(x) - H(z_0) = \bar h\cdot(x - z_0) = \bar h\cdot R(x)` (as
    :math:`\bar h\cdot\Phi = 0`) and :math:`\mathcal S(x) - \mathcal S(z_0) =
    \Delta t\,\zeta\,\bar s\cdot\tilde G\bar s + \bar s\cdot R(x)` with the first term
    :math:`\ge 0`: energy error and entropy deficit are the projections of the residual on the
    discrete gradients, not its size. An iterate whose residual has been evaluated is accepted,
    as it is (not the next iterate, whose residual is unknown), when
    :math:`|\bar h\cdot R| \le \tau\max(|H(z_0)|, |\bar h|\cdot|x - z_0|)`,
    :math:`|\bar s\cdot R| \le \tau\max(1, |\mathcal S(z_0)|, |\bar s|\cdot|x - z_0|)` and
    its correction :math:`\|MR\|_\infty \le \tau_z\,\mathrm{scale}`, :math:`\tau_z` =
    ``state_tol``, the accuracy wanted of the state itself (far below the scheme's truncation
    error, far above the round-off floor of large grids, where :math:`\|MR\|` stalls at
    :math:`10^{-13}`-:math:`10^{-12}` relative while :math:`\bar h\cdot R` is at
    :math:`10^{-19}`). A fused residual whose iterates are energy-exact and entropy-monotone
    by construction says so (``PicardTerms.exact``), which replaces the first two tests. No
    stagnation rule: a step that never passes fails.

    With ``linear.patience`` :math:`= p`, a step fails as soon as :math:`\|R\|_\infty` has not
    fallen below its smallest value for :math:`p` sweeps (an iteration that does not contract
    at this step size, e.g. before a retry with smaller steps, :func:`_substepped`); Anderson
    residuals are not monotone, so one rise is no reason to stop.
    """
    m = int(linear.anderson)
    precond = linear.preconditioner
    n = z0.shape[0]
    # energy mode: the state to ``state_tol``, H and S to ``tol`` (see the docstring)
    energy_mode = linear.state_tol is not None

    own_terms = residual_terms
    fused = None
    if own_terms is None and part == "full" and enforce:
        hook = getattr(system, "picard_terms", None)
        fused = hook(z0, dt, precond) if hook is not None else None

    def evaluate(x: jax.Array) -> PicardTerms:
        if fused is not None:
            return fused(x)
        return PicardTerms(x, *residual_terms(x))

    def residual_terms(z1: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        if own_terms is not None:
            return own_terms(z1)
        if fused is not None:
            t = fused(z1)
            return t.r, t.size, t.h, t.s
        phi, size, h, s = _discrete_field_terms(system, z0, z1, enforce, linear.dense_size,
                                                part)
        return z1 - z0 - dt * phi, size, h, s

    def apply_M(r: jax.Array) -> jax.Array:
        if precond is None:
            return r
        st = system._structured
        out = precond(st(z0), st(r), dt, system.params)
        out = out if system.layout.kind == "names" else system.layout.ravel(out)
        return jnp.asarray(out, dtype=jnp.float64).reshape(r.shape)

    z0_scale = jnp.max(jnp.abs(z0))
    if energy_mode:
        if invariants is not None:
            H0, S0 = (jnp.abs(jnp.asarray(a)) for a in invariants)
        else:
            H0 = jnp.abs(system.H(z0))
            S0 = jnp.abs(system.S(z0))
        state_tol = jnp.asarray(linear.state_tol, dtype=jnp.float64)

    def floor_scale(z1: jax.Array, size: jax.Array) -> jax.Array:
        scale = jnp.maximum(jnp.maximum(z0_scale, jnp.max(jnp.abs(z1))), _TINY)
        return jnp.maximum(scale, jnp.abs(dt) * size)

    def cond(carry: tuple) -> jax.Array:
        go = (carry[4] == _RUNNING) & (carry[0] < max_iter)
        if linear.patience is not None:
            # the residual has not fallen below its best for `patience` sweeps: the iteration
            # does not contract at this step (a failure, reported as the iteration limit)
            go = go & (carry[11] < linear.patience)
        return go

    def body(carry: tuple) -> tuple:
        k, x, _, prev, _, dF, dG, f_old, g_old, _, best, since = carry
        x, r, size, h, s, mr, by_construction = evaluate(x)
        f = -(apply_M(r) if mr is None else mr)
        g = x + f
        if m > 0:
            col = jnp.mod(k - 1, m)
            fresh = k >= 1
            dF = jnp.where(fresh, dF.at[col].set(f - f_old), dF)
            dG = jnp.where(fresh, dG.at[col].set(g - g_old), dG)
            if linear.least_squares == "gram":
                # the m x m normal equations, Tikhonov-guarded (unfilled zero rows get zero
                # weight): O(m^2 n) flops, an SVD of the (n, m) history costs ten times more
                A = dF @ dF.T
                A = A + (_GRAM_RIDGE * jnp.trace(A) + 1e-300) * jnp.eye(m)
                gamma = jnp.linalg.solve(A, dF @ f)
            else:
                # min |f - dF^T gamma|; unfilled (zero) columns get zero weight from the
                # minimum-norm least-squares solution
                gamma = _min_norm_lstsq(dF.T, f)
            x_new = g - dG.T @ gamma
            x_new = jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, g)
        else:
            x_new = g
        rnorm = jnp.max(jnp.abs(r))
        since = jnp.where(rnorm < best, 0, since + 1)
        best = jnp.minimum(best, rnorm)
        if energy_mode:
            # the iterate x itself is tested, through its residual: H(x) - H(z0) = h.R(x) and
            # S(x) - S(z0) = dt s.Phi + s.R(x) with s.Phi >= 0, so x is energy-exact and
            # entropy-monotone to tol when |h.R|, |s.R| are; the state is x to state_tol
            dn = jnp.max(jnp.abs(f))
            scale = floor_scale(x, size)
            dz = jnp.abs(x - z0)
            scale_h = jnp.maximum(H0, jnp.dot(jnp.abs(h), dz))
            scale_s = jnp.maximum(jnp.maximum(S0, jnp.dot(jnp.abs(s), dz)), 1.0)
            exact = ((jnp.abs(jnp.dot(h, r)) <= tol * scale_h)
                     & (jnp.abs(jnp.dot(s, r)) <= tol * scale_s)
                     if by_construction is None else by_construction)
            # the first iterate (an extrapolated start can already be within state_tol) is
            # always corrected once: a linear step is then solved exactly, not to state_tol
            converged = (k >= 1) & exact & (dn <= state_tol * scale)
            finite = jnp.all(jnp.isfinite(r)) & jnp.all(jnp.isfinite(x_new))
            status = jnp.where(~finite, _NONFINITE,
                               jnp.where(converged, _CONVERGED, _RUNNING))
            x_next = jnp.where(converged, x, x_new)
            return k + 1, x_next, dn, dn, status, dF, dG, f, g, rnorm, best, since
        dn = jnp.max(jnp.abs(x_new - x))
        scale = floor_scale(x_new, size)
        finite = jnp.all(jnp.isfinite(x_new)) & jnp.isfinite(dn)
        # linear convergence leaves an error rho/(1 - rho) times the last increment, rho the
        # observed contraction: accept when that estimate, not only the increment, is within
        # an eighth of the tolerance (Newton's error after its last correction is quadratic)
        rho = jnp.minimum(_safe_ratio(dn, prev, (k >= 1) & (prev > 0)), _PICARD_RHO_MAX)
        error = dn * rho / (1.0 - rho)
        converged = (k >= 1) & (dn <= tol * scale) & (error <= 0.125 * tol * scale)
        stagnated = (k >= 1) & (dn >= prev) & (dn <= _PICARD_STAGNATION * tol * scale)
        status = jnp.where(
            ~finite,
            _NONFINITE,
            jnp.where(converged, _CONVERGED, jnp.where(stagnated, _STAGNATED, _RUNNING)),
        )
        return k + 1, x_new, dn, dn, status, dF, dG, f, g, rnorm, best, since

    if guess is None:
        predictor = {"full": system.vector_field, "hamiltonian": system.hamiltonian_field,
                     "metric": system.dissipative_field}[part]
        guess = z0 + dt * predictor(z0)
    inf = jnp.asarray(jnp.inf)
    hist = jnp.zeros((max(m, 1), n)) if m > 0 else jnp.zeros((0, n))
    init = (jnp.asarray(0), guess, inf, inf, jnp.asarray(0), hist, hist, jnp.zeros(n),
            jnp.zeros(n), inf, inf, jnp.asarray(0))
    k, z1, dn, _, status, _, _, _, _, rnorm, _, _ = jax.lax.while_loop(cond, body, init)
    if energy_mode:
        # the accepted iterate's residual was measured: no further evaluation
        residual = rnorm
    else:
        residual = jnp.max(jnp.abs(residual_terms(z1)[0]))
    info = _StepInfo(iterations=k, status=status, residual=residual, correction=dn,
                     krylov=jnp.asarray(0))
    return z1, info


def _step(
    system: MetriplecticSystem,
    z0: jax.Array,
    dt: jax.Array,
    tol: jax.Array,
    max_newton: jax.Array,
    enforce: bool,
    linear: _Linear,
    guess: jax.Array | None = None,
) -> tuple[jax.Array, _StepInfo]:
    r"""One step: the discrete-gradient step, or with ``linear.split`` a splitting of
    :data:`SPLITTINGS`, by default Strang's

    .. math::

        \Psi_{\Delta t} = \Psi^G_{\Delta t/2}\circ\Psi^H_{\Delta t}\circ\Psi^G_{\Delta t/2},

    :math:`\Psi^H`: :math:`z_1 = z_0 + \Delta t\,J(z_m)\bar h` (energy exact by antisymmetry),
    :math:`\Psi^G`: :math:`z_1 = z_0 + \Delta t\,\zeta\tilde G\bar s` (energy exact, entropy
    non-decreasing). Both are symmetric and of order 2, so is their symmetric composition.
    ``linear.hamiltonian_flow`` / ``linear.metric_flow`` (``(system, z, dt)`` to the new
    state, or to it and a :class:`_StepInfo`) replace :math:`\Psi^H` / :math:`\Psi^G` by the
    caller's own sub-step (an exact flow, a particle push, a collision step); the
    composition, its order and the statistics stay the engine's.
    """
    solve = _picard_step if linear.kind == "picard" else _newton_step
    if not linear.split:
        if guess is not None:
            return _picard_step(system, z0, dt, tol, max_newton, enforce, linear, guess=guess)
        return solve(system, z0, dt, tol, max_newton, enforce, linear)
    z, infos = z0, []
    for part, fraction in _substeps(system, linear.split):
        h = dt if fraction == 1 else fraction * dt
        flow = linear.hamiltonian_flow if part == "hamiltonian" else linear.metric_flow
        if flow is None:
            z, info = solve(system, z, h, tol, max_newton, enforce, linear, part)
        else:
            z, info = _flow_step(flow, system, z, h)
        infos.append(info)
    return z, _combined(infos)


#: The compositions of a Hamiltonian and a metric sub-step, as ``(part, fraction of the step)``
#: in the order they are applied, and their orders (the composition of order-2 symmetric
#: sub-steps, or of exact flows): ``"strang"``
#: :math:`\Psi^G_{\Delta t/2}\circ\Psi^H_{\Delta t}\circ\Psi^G_{\Delta t/2}`,
#: ``"strang-hamiltonian"`` :math:`\Psi^H_{\Delta t/2}\circ\Psi^G_{\Delta t}\circ
#: \Psi^H_{\Delta t/2}` (both symmetric: order 2), ``"lie"``
#: :math:`\Psi^G_{\Delta t}\circ\Psi^H_{\Delta t}` (Hamiltonian first: order 1).
SPLITTINGS: dict[str, tuple[tuple[str, float], ...]] = {
    "strang": (("metric", 0.5), ("hamiltonian", 1.0), ("metric", 0.5)),
    "strang-hamiltonian": (("hamiltonian", 0.5), ("metric", 1.0), ("hamiltonian", 0.5)),
    "lie": (("hamiltonian", 1.0), ("metric", 1.0)),
}
SPLIT_ORDERS = {"strang": 2, "strang-hamiltonian": 2, "lie": 1}


def split_name(split: Any) -> bool | str:
    """``split`` as ``False`` or a key of :data:`SPLITTINGS` (``True`` is ``"strang"``)."""
    if split is False or split is None:
        return False
    if split is True:
        return "strang"
    if isinstance(split, str) and split in SPLITTINGS:
        return split
    raise ValueError(f"split: expected False, True or one of {', '.join(SPLITTINGS)}; "
                     f"got {split!r}")


def _substeps(system: MetriplecticSystem, split: Any) -> tuple[tuple[str, float], ...]:
    r"""The sub-steps of the composition ``split`` for ``system``: a system without a metric
    (``G=None``) makes one Hamiltonian step of the whole :math:`\Delta t`, one without a
    Poisson part one metric step (the composition with an identity flow)."""
    name = split_name(split)
    if not system.has_metric:
        return (("hamiltonian", 1.0),)
    if not system.has_poisson:
        return (("metric", 1.0),)
    return SPLITTINGS[name]


def _flow_step(flow: Any, system: MetriplecticSystem, z: jax.Array, dt: jax.Array
               ) -> tuple[jax.Array, _StepInfo]:
    """A sub-step by the caller's flow ``flow(system, z, dt)``, which returns the new state,
    or the new state and a :class:`_StepInfo` (an exact flow: converged in no iterations)."""
    out = flow(system, z, dt)
    if isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], _StepInfo):
        return out
    zero = jnp.zeros((), z.dtype)
    return jnp.asarray(out, z.dtype), _StepInfo(iterations=jnp.asarray(0),
                                                status=jnp.asarray(_CONVERGED),
                                                residual=zero, correction=zero,
                                                krylov=jnp.asarray(0))


def _combined(infos: list[_StepInfo]) -> _StepInfo:
    """One :class:`_StepInfo` of consecutive sub-steps: iterations summed, the largest
    residual and correction, the first failing sub-step's status, else stagnated if any
    sub-step stagnated."""
    if len(infos) == 1:
        return infos[0]
    oks = [(i.status == _CONVERGED) | (i.status == _STAGNATED) for i in infos]
    stagnated = functools.reduce(jnp.logical_or, [i.status == _STAGNATED for i in infos])
    failed = infos[-1].status
    for ok, info in zip(oks[-2::-1], infos[-2::-1]):
        failed = jnp.where(~ok, info.status, failed)
    status = jnp.where(functools.reduce(jnp.logical_and, oks),
                       jnp.where(stagnated, _STAGNATED, _CONVERGED), failed)
    return _StepInfo(
        iterations=sum(i.iterations for i in infos),
        status=status,
        residual=functools.reduce(jnp.maximum, [i.residual for i in infos]),
        correction=functools.reduce(jnp.maximum, [i.correction for i in infos]),
        krylov=sum(i.krylov for i in infos),
    )


def _substepped(solve: Any, z0: jax.Array, dt: jax.Array, substeps: int, refinements: int
                ) -> tuple[jax.Array, _StepInfo, jax.Array]:
    r"""A step of length :math:`\Delta t` as :math:`n` steps of :math:`\Delta t/n`,
    :math:`n = n_0 2^k`, retried from :math:`z_0` with :math:`k = 1, 2, \dots,` ``refinements``
    while a piece does not converge (a contraction factor that degrades with the step, e.g.
    :math:`\Delta t\,\|\partial\Phi/\partial z_1\|`, comes back below one at some
    :math:`k`; an unconverged piece would break the exact energy balance).

    ``solve(z, h) -> (z', _StepInfo)``: one step; ``substeps``: :math:`n_0`. :math:`n` is
    traced, so one compiled step serves every level. Returns the state, a :class:`_StepInfo`
    (iterations summed over every attempt; status, residual and correction of the last
    attempt, its first failing piece if any) and the :math:`n` used.
    """
    ok_codes = (_CONVERGED, _STAGNATED)

    def attempt(n: jax.Array) -> tuple:
        def cond(c: tuple) -> jax.Array:
            i, _, _, _, _, status = c
            return (i < n) & ((status == ok_codes[0]) | (status == ok_codes[1]))

        def body(c: tuple) -> tuple:
            i, z, it, res, corr, status = c
            z1, info = solve(z, dt / n)
            ok = (info.status == _CONVERGED) | (info.status == _STAGNATED)
            status = jnp.where(ok, jnp.where((status == _STAGNATED)
                                             | (info.status == _STAGNATED), _STAGNATED,
                                             _CONVERGED), info.status)
            return (i + 1, z1, it + info.iterations, jnp.maximum(res, info.residual),
                    jnp.maximum(corr, info.correction), status)

        zero = jnp.zeros((), z0.dtype)
        init = (jnp.asarray(0), z0, jnp.asarray(0), zero, zero, jnp.asarray(_CONVERGED))
        _, z, it, res, corr, status = jax.lax.while_loop(cond, body, init)
        return z, it, res, corr, status

    def cond(c: tuple) -> jax.Array:
        level, _, _, _, _, status, _ = c
        return (level <= refinements) & (status != _CONVERGED) & (status != _STAGNATED)

    def body(c: tuple) -> tuple:
        level, _, _, _, _, _, total = c
        z, it, res, corr, status = attempt(substeps * 2**level)
        return level + 1, z, it, res, corr, status, total + it

    # one attempt in the compiled program: the loop starts from a failed status
    zero = jnp.zeros((), z0.dtype)
    init = (jnp.asarray(0), z0, jnp.asarray(0), zero, zero, jnp.asarray(_RUNNING),
            jnp.asarray(0))
    level, z, _, res, corr, status, total = jax.lax.while_loop(cond, body, init)
    info = _StepInfo(iterations=total, status=status, residual=res, correction=corr,
                     krylov=jnp.asarray(0))
    return z, info, substeps * 2 ** (level - 1)


def _extrapolated_guess(system: MetriplecticSystem, z0: jax.Array, dt: jax.Array,
                        ds: tuple[jax.Array, ...], step: jax.Array,
                        ready: jax.Array) -> jax.Array:
    r"""The starting iterate of a step from the last increments :math:`d_j = z_{1-j} - z_{-j}`
    (``ds`` :math:`= (d_1, \dots, d_p)`, of equal steps): the degree-:math:`q` polynomial
    through the last :math:`q + 1` states evaluated one step ahead, Newton's backward form
    :math:`z_0 + \sum_{j=1}^q\nabla^jz_0` with :math:`\nabla^jz_0 =
    \sum_{i=1}^{j}(-1)^{i-1}\binom{j-1}{i-1}d_i`, i.e. :math:`z_0 + 2d_1 - d_2 = 3z_0 - 3z_{-1}
    + z_{-2}` for :math:`q = 2` and :math:`z_0 + 4d_1 - 6d_2 + 4d_3 - d_4` for :math:`q = 4`;
    error :math:`O(\Delta t^{q+1})` (the explicit Euler step's is :math:`O(\Delta t^2)`, and
    costs an evaluation of the field). :math:`q = \min(p, \text{step})`: the Euler step where
    ``ready`` is false (the first two steps, or after a step of another size), then the highest
    degree the history allows."""
    p = len(ds)
    guesses = []
    for q in range(2, p + 1):
        out = z0
        for i in range(1, q + 1):  # sum_j nabla^j = sum_i (-1)^(i-1) C(q, i) d_i
            out = out + ((-1) ** (i - 1) * math.comb(q, i)) * ds[i - 1]
        guesses.append(out)

    def poly() -> jax.Array:
        guess = guesses[0]
        for q in range(3, p + 1):
            guess = jnp.where(step >= q, guesses[q - 2], guess)
        return guess

    return jax.lax.cond(ready, poly, lambda: z0 + dt * system.vector_field(z0))


def _initial_stats() -> dict[str, jax.Array]:
    """Counters carried from step to step of one trajectory."""
    i0 = jnp.asarray(0)
    return {
        "step": i0,
        "iterations": i0,
        "iterations_max": i0,
        "krylov": i0,
        "krylov_max": i0,
        "residual_max": jnp.asarray(0.0),
        "stagnated": i0,
        "fail_step": jnp.asarray(-1),
        "fail_status": i0,
        "fail_residual": jnp.asarray(0.0),
        "fail_correction": jnp.asarray(0.0),
        "fail_iterations": i0,
    }
