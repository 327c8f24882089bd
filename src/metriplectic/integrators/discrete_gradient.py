r"""A structure-preserving discrete-gradient integrator for any complete metriplectic system.

The continuous system is :math:`\dot z = J\nabla H + \zeta G\nabla S` with :math:`J^\top = -J`,
:math:`G^\top = G`, :math:`\zeta G \succeq 0` and the degeneracies :math:`J\nabla S = 0`,
:math:`G\nabla H = 0`. One step of size :math:`\Delta t` maps :math:`z_0` to the solution
:math:`z_1` of a discrete-gradient GENERIC step (structure preservation for time-discretised
GENERIC: Oettinger 2018; discrete gradient: Gonzalez 1996; the projections that make the discrete
degeneracies exact, below, are this module's construction)

.. math::

    z_1 = z_0 + \Delta t\,\bigl[\tilde J\,\bar h + \zeta\,\tilde G\,\bar s\bigr],

with :math:`\delta z = z_1 - z_0`, :math:`z_m = (z_0 + z_1)/2` and the following ingredients.

**Discrete gradients** (Gonzalez 1996). For :math:`f \in \{H, S\}`

.. math::

    \bar\nabla f(z_0, z_1) = \nabla f(z_m)
      + \frac{f(z_1) - f(z_0) - \nabla f(z_m)\cdot\delta z}{|\delta z|^2}\,\delta z,
    \qquad\text{so that}\qquad \bar\nabla f\cdot\delta z = f(z_1) - f(z_0)

exactly, for any pair of points. Write :math:`\bar h = \bar\nabla H`, :math:`\bar s = \bar\nabla S`.
The numerator of the correction is :math:`O(|\delta z|^3)`, so the correction is
:math:`O(|\delta z|^2)` and :math:`\bar\nabla f` is symmetric in :math:`(z_0, z_1)` and a
second-order approximation of :math:`\nabla f(z_m)`.

**Discrete degeneracies.** :math:`J(z_m)\bar s` and :math:`G(z_m)\bar h` are only
:math:`O(\Delta t^2)`, not zero: the continuous degeneracies hold for the *exact* gradients at one
point, not for discrete gradients. Hence (with :math:`\hat s = \bar s/\max_i|\bar s_i|`,
:math:`\hat h = \bar h/\max_i|\bar h_i|`, the scaling only avoiding overflow)

.. math::

    \tilde J = J(z_m) - \frac{(J\hat s)\hat s^\top - \hat s (J\hat s)^\top}{|\hat s|^2},
    \qquad
    \tilde G = P\,G(z_m)\,P,\quad P = \mathbf 1 - \frac{\hat h\hat h^\top}{|\hat h|^2}.

:math:`\tilde J` is antisymmetric and :math:`\tilde J\bar s = J\bar s - J\bar s
+ \bar s\,(\hat s^\top J\hat s)/|\hat s|^2 = 0` because :math:`\hat s^\top J\hat s = 0`;
:math:`\tilde G` is symmetric, :math:`\zeta\tilde G = P(\zeta G)P \succeq 0`, and
:math:`\tilde G\bar h = PG(P\bar h) = 0`. Both modifications are :math:`O(\Delta t^2)` (they act
through :math:`J\bar s` and :math:`G\bar h`), so they do not lower the order.

**The discrete laws follow by algebra.** Dotting the step with :math:`\bar h` and with
:math:`\bar s`:

.. math::

    H(z_1) - H(z_0) = \bar h\cdot\delta z
      = \Delta t\,[\underbrace{\bar h^\top\tilde J\bar h}_{0}
      + \zeta\underbrace{\bar h^\top\tilde G}_{(\tilde G\bar h)^\top = 0}\bar s] = 0,

.. math::

    S(z_1) - S(z_0) = \bar s\cdot\delta z
      = \Delta t\,[\underbrace{\bar s^\top\tilde J\bar h}_{-(\tilde J\bar s)^\top\bar h = 0}
      + \zeta\,\bar s^\top\tilde G\bar s]
      = \Delta t\,\zeta\,(P\bar s)^\top G\,(P\bar s) \;\ge\; 0.

A discrete gradient of :math:`H` alone conserves nothing by itself: without
:math:`\tilde G\bar h = 0` the energy changes by :math:`\Delta t\,\zeta\,\bar h^\top G(z_m)\bar s`
per step, an :math:`O(\Delta t^3)` local error that accumulates; without :math:`\tilde J\bar s = 0`
the entropy picks up the sign-indefinite term :math:`\Delta t\,\bar s^\top J\bar h`. (For a
quadratic :math:`H` and a metric built from :math:`\nabla H(z_m)`, such as the servo rigid body,
:math:`\bar h = \nabla H(z_m)` and the plain midpoint tensors happen to be degenerate already; for
a non-quadratic energy they are not.)

**Order and symmetry.** Every ingredient is invariant under
:math:`(z_0, z_1, \Delta t) \to (z_1, z_0, -\Delta t)`, so the method is symmetric; a symmetric
consistent one-step method has even order, here 2.

**Round-off.** All divisions are guarded with the double-``where`` idiom, so values and Newton
Jacobians stay finite at :math:`\delta z = 0` (equilibria), :math:`\bar s = 0` and
:math:`\bar h = 0`; no square of a small number is formed (the corrections use vectors scaled by
their largest component), and vectors whose largest component is below ``_FLOOR`` = 1e-150 are
treated as zero, since squares of such numbers underflow inside the Jacobian's chain rule and
would give ``inf * 0 = NaN``. The correction's numerator
:math:`\nu = f(z_1) - f(z_0) - \nabla f(z_m)\cdot\delta z` is a difference of nearly equal
numbers: computed from function values it carries an absolute error
:math:`\sim\epsilon|f|`, which the division by :math:`|\delta z|^2` turns into an error
:math:`\epsilon|f|/|\delta z|` in :math:`\bar\nabla f` that grows without bound near an
equilibrium (Newton then stalls on noise). Dropping :math:`\nu` when it is below that noise
instead biases the energy by up to the threshold on every such step, a drift of hundreds of
:math:`\epsilon` over a relaxation. So :math:`\nu` is also computed without cancellation, by
3-point Gauss-Legendre quadrature of the gradient differences,

.. math::

    \nu_Q = \tfrac{5}{18}\,\bigl[\nabla f(z_m + a\,\delta z) + \nabla f(z_m - a\,\delta z)
      - 2\nabla f(z_m)\bigr]\cdot\delta z,\qquad a = \tfrac12\sqrt{3/5},

which is exact for polynomials :math:`f` of degree :math:`\le 6` and has only an
:math:`O(\epsilon|\nabla f||\delta z|)` rounding error. Where the two values agree to within
:math:`16\epsilon\,(|f(z_0)| + |f(z_1)| + \sum_i|\partial_i f\,\delta z_i|)` (always, for short
steps) :math:`\nu_Q` is used: it is the accurate one, and it conserves the exact energy, so the
measured :math:`H` only shows its own evaluation round-off. Where they disagree, the quadrature's
truncation error is significant, so :math:`\delta z` is large, the value-based :math:`\nu` is
well conditioned, and it is used: the identity then holds exactly in the computed values.

**Newton.** The step is solved for :math:`z_1` by Newton's method on
:math:`R(z_1) = z_1 - z_0 - \Delta t\,\Phi(z_0, z_1)` with the exact Jacobian
(:func:`jax.jacfwd`), starting from an explicit Euler predictor. Energy conservation is exact
only at the solution: :math:`H(z_1) - H(z_0) = \bar h\cdot R(z_1)`, so a loose tolerance shows up
directly as energy drift. The iteration stops when the last correction satisfies
:math:`\|\delta\|_\infty \le \tau\,\max(\|z_0\|_\infty, \|z_1\|_\infty)` with
:math:`\tau = 8\epsilon` by default; as the correction has already been applied and Newton
converges quadratically, the accepted :math:`z_1` is then accurate to round-off (norm-wise:
components far below :math:`\tau\|z\|_\infty` are resolved only to that absolute level). If the
corrections stop shrinking (:math:`\|\delta_k\| > \tfrac12\|\delta_{k-1}\|`) while already below
:math:`10^3\tau` times the scale, the round-off floor has been reached and the step is accepted
(counted in ``stats["newton_stagnated_steps"]``). Non-finite iterates, or no convergence within
``max_newton`` iterations, raise :class:`NewtonConvergenceError`.

References: H. C. Oettinger, "GENERIC integrators: structure preserving time integration for
thermodynamic systems", J. Non-Equilib. Thermodyn. 43, 89 (2018), doi:10.1515/jnet-2017-0034;
O. Gonzalez, "Time integration and discrete Hamiltonian systems", J. Nonlinear Sci. 6, 449 (1996),
doi:10.1007/BF02440162.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from ..system import MetriplecticSystem
from ..validation import positive_int

enable_x64()

__all__ = [
    "DEFAULT_NEWTON_TOL",
    "DENSE_MAX",
    "DGResult",
    "DiscreteGradient",
    "LINEAR_SOLVERS",
    "NewtonConvergenceError",
    "solve",
]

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


class NewtonConvergenceError(RuntimeError):
    r"""The implicit step equation could not be solved to round-off on some step.

    Attributes ``step`` (0-based index of the failing step), ``t`` (its start time) and
    ``residual`` (:math:`\|R\|_\infty` at the last iterate) are set by :func:`solve`.
    """

    def __init__(self, message: str, *, step: int = -1, t: float = math.nan,
                 residual: float = math.nan) -> None:
        super().__init__(message)
        self.step = step
        self.t = t
        self.residual = residual


class DGResult(NamedTuple):
    """Output of :func:`solve`.

    ``ts``: saved times, shape ``(n_steps // save_every + 1,)``; ``zs``: saved states, shape
    ``(T, n)`` or ``(B, T, n)``, both NumPy float64; ``stats``: counters (see :func:`solve`).
    """

    ts: np.ndarray
    zs: np.ndarray
    stats: dict[str, Any]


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


def _discrete_gradient(fn: Any, grad_fn: Any, z0: jax.Array, z1: jax.Array) -> jax.Array:
    r"""Gonzalez's midpoint discrete gradient :math:`\bar\nabla f(z_0, z_1)`.

    :math:`\bar\nabla f = \nabla f(z_m) + (\nu/|\delta z|^2)\,\delta z`, where the numerator
    :math:`\nu = f(z_1) - f(z_0) - \nabla f(z_m)\cdot\delta z` is taken from the function values
    or, when the two agree to round-off, from the 3-point Gauss-Legendre value
    :math:`\nu_Q` that has no cancellation (see the module docstring). The correction is
    evaluated with :math:`\hat d = \delta z/\max_i|\delta z_i|` as
    :math:`(\nu/\max_i|\delta z_i|)\,\hat d/|\hat d|^2`, so that no square of a small number
    (which would underflow in the Jacobian) is formed; it is 0 when
    :math:`\max_i|\delta z_i| \le` :data:`_FLOOR`, where it is :math:`O(|\delta z|^2)`.
    """
    dz = z1 - z0
    zm = 0.5 * (z0 + z1)
    g = grad_fn(zm)
    f0 = fn(z0)
    f1 = fn(z1)
    gdz = g * dz
    nu_values = (f1 - f0) - jnp.sum(gdz)
    # nu_Q = sum_i w_i [grad f(zm + tau_i dz) - grad f(zm)] . dz, Gauss-Legendre on [-1/2, 1/2]
    # (nodes 0, +-a with a = sqrt(3/5)/2, weights 8/18, 5/18, 5/18; the centre term vanishes)
    second_difference = (grad_fn(zm + _GL_NODE * dz) - g) + (grad_fn(zm - _GL_NODE * dz) - g)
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
    return g + _safe_ratio(scaled_nu, d2, ok) * d_hat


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
) -> tuple[jax.Array, jax.Array]:
    r""":math:`\Phi` and the size its terms would have without cancellation.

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
    """
    h = _discrete_gradient(system.H, system.grad_H, z0, z1)
    s = _discrete_gradient(system.S, system.grad_S, z0, z1)
    zm = 0.5 * (z0 + z1)
    zeta = system.zeta
    if dense_size:
        # small n: the matrices are formed for the size anyway, and products with them keep
        # the dense path's numbers bit for bit
        J, G = system.J(zm), system.G(zm)
        size = jnp.max(jnp.abs(J) @ jnp.abs(h) + jnp.abs(zeta) * (jnp.abs(G) @ jnp.abs(s)))

        def apply_J(v: jax.Array) -> jax.Array:
            return J @ v

        def apply_G(v: jax.Array) -> jax.Array:
            return G @ v
    else:
        def apply_J(v: jax.Array) -> jax.Array:
            return system.apply_J(zm, v)

        def apply_G(v: jax.Array) -> jax.Array:
            return system.apply_G(zm, v)

    if part == "hamiltonian":
        Jh = apply_J(h)
        if not dense_size:
            size = jnp.max(jnp.abs(Jh))
        else:
            size = jnp.max(jnp.abs(J) @ jnp.abs(h))
        return Jh, size
    if part == "metric":
        hn, hn2 = _normalised(h)
        inv_h2 = _safe_ratio(1.0, hn2, hn2 > 0)
        p = s - hn * (jnp.dot(hn, s) * inv_h2) if enforce else s
        q = apply_G(p)
        gt_s = q - hn * (jnp.dot(hn, q) * inv_h2) if enforce else q
        if not dense_size:
            size = jnp.abs(zeta) * jnp.max(jnp.abs(q))
        else:
            size = jnp.abs(zeta) * jnp.max(jnp.abs(G) @ jnp.abs(s))
        return zeta * gt_s, size
    Jh = apply_J(h)
    if not enforce:
        Gs = apply_G(s)
        if not dense_size:
            size = jnp.max(jnp.abs(Jh)) + jnp.abs(zeta) * jnp.max(jnp.abs(Gs))
        return Jh + zeta * Gs, size
    # J~ h = J h - [(J s^) (s^.h) - s^ ((J s^).h)] / |s^|^2        (J~ s = 0)
    sn, sn2 = _normalised(s)
    Js = apply_J(sn)
    jt_h = Jh - _safe_ratio(1.0, sn2, sn2 > 0) * (Js * jnp.dot(sn, h) - sn * jnp.dot(Js, h))
    # G~ s = P G P s,  P = 1 - h^ h^T / |h^|^2                        (G~ h = 0)
    hn, hn2 = _normalised(h)
    inv_h2 = _safe_ratio(1.0, hn2, hn2 > 0)
    p = s - hn * (jnp.dot(hn, s) * inv_h2)
    q = apply_G(p)
    gt_s = q - hn * (jnp.dot(hn, q) * inv_h2)
    if not dense_size:
        size = jnp.max(jnp.abs(Jh)) + jnp.abs(zeta) * jnp.max(jnp.abs(q))
    return jt_h + zeta * gt_s, size


class _StepInfo(NamedTuple):
    iterations: jax.Array
    status: jax.Array
    residual: jax.Array
    correction: jax.Array
    krylov: jax.Array


class _Linear(NamedTuple):
    """How the Newton systems are solved, and whether the step is split (static)."""

    kind: str  # "lu" or "gmres"
    restart: int = 10
    max_cycles: int = 20
    dense_size: bool = True
    split: bool = False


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

    def residual(z1: jax.Array) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
        phi, size = _discrete_field_and_size(system, z0, z1, enforce, linear.dense_size, part)
        r = z1 - z0 - dt * phi
        return r, (r, size)

    def residual_only(z1: jax.Array) -> tuple[jax.Array, jax.Array]:
        phi, size = _discrete_field_and_size(system, z0, z1, enforce, linear.dense_size, part)
        return z1 - z0 - dt * phi, size

    jac_and_residual = jax.jacfwd(residual, has_aux=True)
    z0_scale = jnp.max(jnp.abs(z0))

    def floor_scale(z1: jax.Array, size: jax.Array) -> jax.Array:
        # the rounding floor of a correction: the states and the step's terms, whichever is
        # larger (a state near 0 with an O(1) field, e.g. entropies near 0, needs the latter)
        scale = jnp.maximum(jnp.maximum(z0_scale, jnp.max(jnp.abs(z1))), _TINY)
        return jnp.maximum(scale, jnp.abs(dt) * size)

    def correction(k: jax.Array, z1: jax.Array, eta_prev: jax.Array, rnorm_prev: jax.Array
                   ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
        """(delta, size, eta, |R|, Krylov steps) at the iterate z1."""
        if linear.kind == "lu":
            jac, (r, size) = jac_and_residual(z1)
            sol = lx.linear_solve(lx.MatrixLinearOperator(jac), r, lx.LU(), throw=False)
            zero = jnp.asarray(0)
            return sol.value, size, eta_prev, jnp.max(jnp.abs(r)), zero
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
            # a fresh forward-mode product each time, not jax.linearize: XLA fuses the
            # elementwise tangent into a few passes over memory, while a linearisation stores
            # dozens of O(n) residuals that every product must read back (at n = 1e5 that
            # traffic, not the arithmetic, set the cost: 4x slower per product)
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

        delta, steps = jax.lax.cond(rnorm > 0, krylov, exact, r)
        return delta, size, eta, rnorm, steps

    def cond(carry: tuple) -> jax.Array:
        k, _, _, _, status, _, _, _ = carry
        return (status == _RUNNING) & (k < max_newton)

    def body(carry: tuple) -> tuple:
        k, z1, _, prev, _, eta_prev, rnorm_prev, kry = carry
        delta, size, eta, rnorm, steps = correction(k, z1, eta_prev, rnorm_prev)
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

    predictor = {"full": system.vector_field, "hamiltonian": system.hamiltonian_field,
                 "metric": system.dissipative_field}[part]
    guess = z0 + dt * predictor(z0)
    inf = jnp.asarray(jnp.inf)
    init = (jnp.asarray(0), guess, inf, inf, jnp.asarray(0), jnp.asarray(_ETA_MAX), inf,
            jnp.asarray(0))
    k, z1, dn, _, status, _, _, kry = jax.lax.while_loop(cond, body, init)
    r, _ = residual_only(z1)
    info = _StepInfo(
        iterations=k, status=status, residual=jnp.max(jnp.abs(r)), correction=dn, krylov=kry
    )
    return z1, info


def _step(
    system: MetriplecticSystem,
    z0: jax.Array,
    dt: jax.Array,
    tol: jax.Array,
    max_newton: jax.Array,
    enforce: bool,
    linear: _Linear,
) -> tuple[jax.Array, _StepInfo]:
    r"""One step: the discrete-gradient step, or with ``linear.split`` its Strang splitting

    .. math::

        \Psi_{\Delta t} = \Psi^G_{\Delta t/2}\circ\Psi^H_{\Delta t}\circ\Psi^G_{\Delta t/2},

    :math:`\Psi^H`: :math:`z_1 = z_0 + \Delta t\,J(z_m)\bar h` (energy exact by antisymmetry),
    :math:`\Psi^G`: :math:`z_1 = z_0 + \Delta t\,\zeta\tilde G\bar s` (energy exact, entropy
    non-decreasing). Both are symmetric and of order 2, so is their symmetric composition.
    """
    if not linear.split:
        return _newton_step(system, z0, dt, tol, max_newton, enforce, linear)
    z, infos = z0, []
    for part, h in (("metric", 0.5 * dt), ("hamiltonian", dt), ("metric", 0.5 * dt)):
        z, info = _newton_step(system, z, h, tol, max_newton, enforce, linear, part)
        infos.append(info)
    oks = [(i.status == _CONVERGED) | (i.status == _STAGNATED) for i in infos]
    # the first failing sub-step's status, else stagnated if any sub-step stagnated
    status = jnp.where(
        oks[0] & oks[1] & oks[2],
        jnp.where(
            (infos[0].status == _STAGNATED) | (infos[1].status == _STAGNATED)
            | (infos[2].status == _STAGNATED), _STAGNATED, _CONVERGED),
        jnp.where(~oks[0], infos[0].status,
                  jnp.where(~oks[1], infos[1].status, infos[2].status)),
    )
    return z, _StepInfo(
        iterations=sum(i.iterations for i in infos),
        status=status,
        residual=jnp.maximum(jnp.maximum(infos[0].residual, infos[1].residual),
                             infos[2].residual),
        correction=jnp.maximum(jnp.maximum(infos[0].correction, infos[1].correction),
                               infos[2].correction),
        krylov=sum(i.krylov for i in infos),
    )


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


# ----------------------------------------------------------------------------- validation
_positive_int = positive_int  # one validation module (metriplectic.validation)


def _finite_real(name: str, value: Any, *, positive: bool, what: str) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok:
        value_f = float(value)
        ok = math.isfinite(value_f) and (value_f > 0 or not positive)
    if not ok:
        raise ValueError(f"{name}: expected {what}; got {value!r}")
    return value_f


def _divisors(n: int, limit: int = 12) -> str:
    small = [d for d in range(1, math.isqrt(n) + 1) if n % d == 0]
    divs = sorted(set(small + [n // d for d in small]))
    if len(divs) > limit:
        return ", ".join(map(str, divs[: limit - 1])) + f", ..., {divs[-1]}"
    return ", ".join(map(str, divs))


def _raise_newton_failure(
    st: dict[str, np.ndarray], t0: float, dt: float, tol: float, *, batched: bool
) -> None:
    """Raise :class:`NewtonConvergenceError` for the earliest failing step of any trajectory."""
    failed = st["fail_step"] >= 0
    b = int(np.argmin(np.where(failed, st["fail_step"], np.iinfo(np.int64).max)))
    step = int(st["fail_step"][b])
    why = (
        "a non-finite iterate"
        if int(st["fail_status"][b]) == _NONFINITE
        else f"no convergence in {int(st['fail_iterations'][b])} iterations"
    )
    where_ = f" (trajectory {b})" if batched else ""
    t_fail = t0 + step * dt
    residual = float(st["fail_residual"][b])
    raise NewtonConvergenceError(
        f"discrete-gradient Newton failed at step {step}{where_}, t = {t_fail:.6g}: {why}, "
        f"residual {residual:.3e}, last correction {float(st['fail_correction'][b]):.3e} "
        f"(tolerance {tol:.3g} x |z|); reduce dt (--dt), currently {dt:g}",
        step=step,
        t=t_fail,
        residual=residual,
    )


# ----------------------------------------------------------------------------- public API
@dataclasses.dataclass(frozen=True)
class DiscreteGradient:
    """A configured discrete-gradient scheme, accepted by :func:`metriplectic.integrate` as
    ``method``: the options of :func:`solve` (``newton_tol``, ``max_newton``, ``linear_solver``,
    ``krylov_restart``, ``split``), validated when the run starts.

    ``integrate(system, z0, t_end, method=DiscreteGradient(linear_solver="gmres"), dt=0.1)``
    """

    newton_tol: float | None = None
    max_newton: int = 30
    linear_solver: str = "auto"
    krylov_restart: int = DEFAULT_RESTART
    split: bool = False

    @property
    def name(self) -> str:
        """The method's label in results: ``"discrete-gradient"``, or with the split form
        ``"discrete-gradient (Strang split)"``."""
        return "discrete-gradient (Strang split)" if self.split else "discrete-gradient"

    def options(self) -> dict[str, Any]:
        """Keyword arguments for :func:`solve`."""
        return dataclasses.asdict(self)


#: Largest normalised :math:`|J\nabla S| / (|J|\,|\nabla S|)` the scheme accepts at the start.
CASIMIR_RTOL = 1e-8


def _require_casimir(system: MetriplecticSystem, z: np.ndarray) -> None:
    r"""Refuse systems whose entropy is not a Casimir at the initial state(s).

    The scheme enforces :math:`\tilde J \bar s = 0` by projecting J; when S is a Casimir that
    changes J by :math:`O(\Delta t^2)`, but otherwise it changes the dynamics at O(1) (in
    canonical Euler-angle variables, for instance, S is only an integral of H). Such systems are
    an error, not a silently different motion.
    """
    if not system.has_poisson:
        return
    zs = jnp.asarray(z.reshape(-1, system.dim))
    gS = system.grad_S(zs)
    if system.has_dense and system.dim <= DENSE_MAX:
        J = system.J(zs)
        num = jnp.linalg.norm(jnp.einsum("bij,bj->bi", J, gS), axis=1)
        den = jnp.linalg.norm(jnp.einsum("bij,bj->bi", jnp.abs(J), jnp.abs(gS)), axis=1)
    else:
        # matrix-free: |J grad S| / (|grad S| |J|_est), |J|_est the largest gain |J u|/|u| over
        # the probes u = grad S, grad H and the all-ones vector (a lower bound of |J|_2)
        num = jnp.linalg.norm(system.apply_J(zs, gS), axis=1)
        gain = jnp.zeros_like(num)
        for u in (gS, system.grad_H(zs), jnp.ones_like(gS)):
            un = jnp.linalg.norm(u, axis=1)
            ju = jnp.linalg.norm(system.apply_J(zs, u), axis=1)
            gain = jnp.maximum(gain, jnp.where(un > 0, ju / jnp.where(un > 0, un, 1.0), 0.0))
        den = gain * jnp.linalg.norm(gS, axis=1)
    ratio = np.asarray(jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0))
    if np.any(ratio > CASIMIR_RTOL):
        raise ValueError(
            f"method: the discrete-gradient scheme needs S to be a Casimir of J (J grad S = 0); "
            f"|J grad S| / (|J| |grad S|) = {float(ratio.max()):.2e} at z0 for {system.name}: "
            "use an adaptive method (dopri8), or the Strang-split form (split=True; "
            "metriplectic.DiscreteGradient(split=True) in integrate)"
        )


def solve(
    system: MetriplecticSystem,
    z0: Any,
    *,
    t0: float,
    dt: float,
    n_steps: int,
    save_every: int = 1,
    newton_tol: float | None = None,
    max_newton: int = 30,
    linear_solver: str = "auto",
    krylov_restart: int = DEFAULT_RESTART,
    split: bool = False,
    _enforce_degeneracy: bool = True,
) -> DGResult:
    r"""Integrate ``system`` from ``z0`` with the discrete-gradient scheme (fixed step ``dt``).

    Parameters
    ----------
    system:
        A :class:`~metriplectic.MetriplecticSystem`; it is passed to the compiled solve as an
        argument, so one compilation serves every parameter value, ``t0``, ``dt`` and Newton
        tolerance and iteration limit (it is keyed on the system's functions, the state shape,
        the batch size, ``n_steps`` and ``save_every``, which size the saved rows).
    z0:
        Initial state ``(n,)`` or a batch ``(B, n)`` (integrated in one vmapped call).
    t0, dt, n_steps, save_every:
        Start time, step size (finite, > 0), number of steps (>= 1) and the saving stride, which
        must divide ``n_steps``. The steps are made by :class:`DiscreteGradientSolver`
        under :func:`diffrax.diffeqsolve` (a :class:`diffrax.ConstantStepSize` controller),
        saving every ``save_every``-th step; only the saved states are kept.
    newton_tol:
        Relative Newton tolerance :math:`\tau`: a step is accepted when the last Newton correction
        is :math:`\le \tau\max(\|z_0\|_\infty, \|z_1\|_\infty)`. Default ``8 eps``
        (:data:`DEFAULT_NEWTON_TOL`); energy is conserved only to about this level per step.
    max_newton:
        Newton iterations allowed per step.
    linear_solver:
        How each Newton correction is solved: ``"lu"``, the exact (n, n) Jacobian and a dense LU
        factorisation (:class:`lineax.LU`); ``"gmres"``, Jacobian-free Newton-Krylov
        (:class:`lineax.GMRES` on Jacobian-vector products, memory O(n), an Eisenstat-Walker
        forcing schedule that tightens to the Newton tolerance); ``"auto"`` (default), LU up to
        :data:`DENSE_MAX` components, GMRES above.
    krylov_restart:
        GMRES restart length (Krylov vectors kept), with ``"gmres"``.
    split:
        ``True``: the Strang splitting of :func:`_step` (metric half-step, Hamiltonian step,
        metric half-step), for systems whose entropy is not a Casimir of J (the unsplit scheme
        refuses them). Energy stays exact; S is non-decreasing in the metric sub-steps, while the
        Hamiltonian sub-step changes it by its local error (see ``docs/integrators.md``).

    Returns
    -------
    DGResult
        ``ts`` ``(n_steps // save_every + 1,)``, ``zs`` ``(T, n)`` or ``(B, T, n)`` and ``stats``:
        ``steps`` (per trajectory), ``trajectories``, ``newton_iterations`` (total over all steps
        and trajectories, = Jacobian evaluations), ``newton_iterations_max`` (largest count on one
        step), ``newton_iterations_mean`` (per step), ``newton_residual_max`` (largest
        :math:`\|R(z_1)\|_\infty` of an accepted step, in the units of the state),
        ``newton_stagnated_steps``, ``newton_tol``, ``jacobian_evaluations`` and
        ``rhs_evaluations`` (evaluations of the discrete field :math:`\Phi` outside the
        Jacobians: one per Newton iteration, one final residual and one Euler predictor per step),
        ``linear_solver`` (the one used), and with GMRES ``krylov_iterations`` (Arnoldi steps,
        i.e. Jacobian-vector products, counted per restart cycle: an upper bound when a cycle
        ends early on breakdown), ``krylov_iterations_max`` (on one step) and ``krylov_restart``.

    Raises
    ------
    ValueError
        For invalid arguments (one line naming the parameter and what is valid).
    NewtonConvergenceError
        If Newton fails on some step (message: step index, time, residual, advice); the solve
        stops at that step.
    """
    t0_f = _finite_real("t0", t0, positive=False, what="a finite start time")
    dt_f = _finite_real("dt", dt, positive=True, what="a finite step size > 0")
    n_steps_i = _positive_int("n_steps", n_steps)
    save_every_i = _positive_int("save_every", save_every)
    if n_steps_i % save_every_i:
        raise ValueError(
            f"save_every: must divide n_steps={n_steps_i}; got {save_every_i} "
            f"(valid: {_divisors(n_steps_i)})"
        )
    config = _Config.make(newton_tol, max_newton, linear_solver, krylov_restart, split,
                          _enforce_degeneracy)
    z = system.check_state(z0, "z0")
    if z.ndim > 2:
        raise ValueError(
            f"z0: expected one state ({system.dim},) or a batch (B, {system.dim}); "
            f"got shape {z.shape}"
        )
    run = run_scheme(system, z, t0_f, dt_f, n_steps_i, save_every_i, config)
    n_saves = n_steps_i // save_every_i
    ts = t0_f + dt_f * save_every_i * np.arange(n_saves + 1, dtype=np.float64)
    return DGResult(ts=ts, zs=run.z, stats=run.stats)


class _Config(NamedTuple):
    """Validated options of the scheme (the linear solver chosen once the size is known)."""

    tol: float
    max_newton: int
    linear_solver: str
    restart: int
    split: bool
    enforce: bool

    @classmethod
    def make(cls, newton_tol: Any, max_newton: Any, linear_solver: Any, krylov_restart: Any,
             split: Any, enforce: Any = True) -> _Config:
        if newton_tol is None:
            tol_f = DEFAULT_NEWTON_TOL
        else:
            tol_f = _finite_real(
                "newton_tol", newton_tol, positive=True,
                what=f"a finite relative tolerance > 0, or None (default {DEFAULT_NEWTON_TOL:.3g})",
            )
        max_newton_i = _positive_int("max_newton", max_newton)
        if linear_solver not in LINEAR_SOLVERS:
            raise ValueError(
                f"linear_solver: expected one of {', '.join(LINEAR_SOLVERS)}; "
                f"got {linear_solver!r}"
            )
        restart_i = _positive_int("krylov_restart", krylov_restart)
        return cls(tol_f, max_newton_i, linear_solver, restart_i, bool(split), bool(enforce))

    def linear(self, system: MetriplecticSystem) -> _Linear:
        kind = self.linear_solver
        if kind == "auto":
            kind = "lu" if system.dim <= DENSE_MAX else "gmres"
        return _Linear(kind, restart=self.restart, max_cycles=DEFAULT_MAX_CYCLES,
                       dense_size=kind == "lu" and system.has_dense, split=self.split)


class SchemeRun(NamedTuple):
    """What :func:`run_scheme` returns: the saved rows and the run's statistics."""

    z: np.ndarray | None
    stats: dict[str, Any]
    solved: Any  # metriplectic.integrate._Solved: every saved row, as the solve returned it
    ts: np.ndarray  # the save times: every ``save_every``-th step end, from t0 to the last


def run_scheme(
    system: MetriplecticSystem,
    z: np.ndarray,
    t0: float,
    dt: float,
    n_steps: int,
    save_every: int,
    config: _Config,
    *,
    event: Any = None,
    observables: Any = (),
    save_states: bool = True,
    progress: bool = False,
) -> SchemeRun:
    """The scheme through the one :func:`diffrax.diffeqsolve` driver of
    :mod:`metriplectic.integrate` (validated inputs; raises :class:`NewtonConvergenceError`)."""
    from ..integrate import _Plan, _solve

    if not config.split:
        _require_casimir(system, z)
    linear = config.linear(system)
    if n_steps > _MAX_STEPS:
        raise ValueError(f"dt: {n_steps} steps of the fixed-step scheme, more than the "
                         f"{_MAX_STEPS} one run can make; use a larger dt")
    plan = _Plan(kind="discrete-gradient", method="discrete-gradient", max_steps=_MAX_STEPS,
                 linear=linear, enforce=config.enforce, event=event,
                 observables=tuple(observables), save_states=save_states, progress=progress)
    t_end = t0 + dt * n_steps
    # the step count and saving stride are run inputs (the grid and dt), not part of the
    # compiled program: one program serves every dt of a convergence study
    ts = t0 + dt * save_every * np.arange(n_steps // save_every + 1, dtype=np.float64)
    ts[-1] = t_end
    out = _solve(system, z, ts, plan,
                 dyn=(np.float64(dt), np.float64(config.tol), np.int64(config.max_newton)))
    host = {k: np.atleast_1d(v) for k, v in out.dg.items()}
    batch = int(z.shape[0]) if z.ndim == 2 else None
    if np.any(host["fail_step"] >= 0):
        _raise_newton_failure(host, t0, dt, config.tol, batched=batch is not None)
    n_traj = batch or 1
    iters = int(host["iterations"].sum())
    stats: dict[str, Any] = {
        "steps": n_steps,
        "trajectories": n_traj,
        "newton_iterations": iters,
        "newton_iterations_max": int(host["iterations_max"].max()),
        "newton_iterations_mean": iters / (n_steps * n_traj),
        "newton_residual_max": float(host["residual_max"].max()),
        "newton_stagnated_steps": int(host["stagnated"].sum()),
        "newton_tol": config.tol,
        "jacobian_evaluations": iters,
        "rhs_evaluations": iters + 2 * n_steps * n_traj,
        "linear_solver": linear.kind,
        "split": config.split,
    }
    if linear.kind == "gmres":
        stats["jacobian_evaluations"] = 0  # linearisations only, no Jacobian is formed
        stats["krylov_iterations"] = int(host["krylov"].sum())
        stats["krylov_iterations_max"] = int(host["krylov_max"].max())
        stats["krylov_restart"] = config.restart
    if event is not None:
        # a stopped run took fewer steps: count those actually made
        made = np.atleast_1d(out.steps)
        stats["steps"] = made.tolist() if batch is not None else int(made[0])
        stats["newton_iterations_mean"] = iters / max(int(made.sum()), 1)
        stats["rhs_evaluations"] = iters + 2 * int(made.sum())
    # the saved rows on the grid (the solve's extra last row repeats the state at t_end)
    z_rows = None if out.z is None else out.z[..., :-1, :]
    return SchemeRun(z=z_rows, stats=stats, solved=out, ts=ts)
