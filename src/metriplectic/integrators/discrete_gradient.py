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
from .dg_scheme import (  # noqa: F401 - the scheme's names, re-exported for its users
    _CONVERGED,
    _EPS,
    _FLOOR,
    _MAX_STEPS,
    _NONFINITE,
    _RUNNING,
    _STAGNATED,
    _TINY,
    DEFAULT_MAX_CYCLES,
    DEFAULT_NEWTON_TOL,
    DEFAULT_RESTART,
    DENSE_MAX,
    LINEAR_SOLVERS,
    SPLIT_ORDERS,
    SPLITTINGS,
    _discrete_field,
    _discrete_field_and_size,
    _discrete_gradient,
    _forcing,
    _initial_stats,
    _Linear,
    _newton_step,
    _normalised,
    _safe_ratio,
    _step,
    _StepInfo,
    split_name,
)
from .solvers import Newton, NewtonKrylov, Picard, as_solver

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


#: How a failing solver is named in the error, by ``_Linear.kind``.
_SOLVER_LABELS = {"lu": "Newton", "gmres": "Newton-Krylov", "picard": "Picard"}
#: The ``stats["solver"]`` of each kind (the names of ``solver=``).
_SOLVER_NAMES = {"lu": "newton", "gmres": "newton-krylov", "picard": "picard"}


def _raise_newton_failure(
    st: dict[str, np.ndarray], t0: float, dt: float, tol: float, *, batched: bool,
    solver: str = "Newton",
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
        f"discrete-gradient {solver} failed at step {step}{where_}, t = {t_fail:.6g}: {why}, "
        f"residual {residual:.3e}, last correction {float(st['fail_correction'][b]):.3e} "
        f"(tolerance {tol:.3g} x |z|); reduce dt (--dt), currently {dt:g}",
        step=step,
        t=t_fail,
        residual=residual,
    )


# ----------------------------------------------------------------------------- public API

def _degree(extrapolate: bool | int) -> int:
    """``Picard.extrapolate`` as the degree of the extrapolation (0: none; ``True``: 2)."""
    if isinstance(extrapolate, bool):
        return 2 if extrapolate else 0
    return int(extrapolate)


@dataclasses.dataclass(frozen=True)
class DiscreteGradient:
    """A configured discrete-gradient scheme, accepted by :func:`metriplectic.integrate` as
    ``method``: the options of :func:`solve` (``newton_tol``, ``max_newton``, ``linear_solver``,
    ``krylov_restart``, ``split``, ``solver``), validated when the run starts.

    ``integrate(system, z0, t_end, method=DiscreteGradient(solver=Picard(anderson=5)), dt=0.1)``

    ``split``: ``False`` (one discrete-gradient step), ``True`` or ``"strang"`` (metric
    half-steps around the Hamiltonian step), ``"strang-hamiltonian"`` (Hamiltonian half-steps
    around the metric step) or ``"lie"`` (Hamiltonian step, then metric step); see
    :data:`~metriplectic.integrators.dg_scheme.SPLITTINGS`. With a split,
    ``hamiltonian_flow`` and ``metric_flow`` (functions ``(system, z, dt)`` of the flat state,
    JAX-traceable, returning the new state, or it and the sub-step's
    :class:`~metriplectic.integrators.dg_scheme._StepInfo`) replace the engine's own
    sub-steps: e.g. the exact flow of the Hamiltonian part, or a system's own collision step.

    ``solver`` (a :mod:`~metriplectic.integrators.solvers` object or name) replaces the four
    Newton options, which then stay at their defaults.
    """

    newton_tol: float | None = None
    max_newton: int = 30
    linear_solver: str = "auto"
    krylov_restart: int = DEFAULT_RESTART
    split: bool | str = False
    solver: Any = None
    hamiltonian_flow: Any = None
    metric_flow: Any = None

    @property
    def name(self) -> str:
        """The method's label in results: ``"discrete-gradient"``, or with a split form
        ``"discrete-gradient (Strang split)"``, ``"... (Strang split, Hamiltonian outer)"``,
        ``"... (Lie split)"``."""
        return {False: "discrete-gradient", "strang": "discrete-gradient (Strang split)",
                "strang-hamiltonian": "discrete-gradient (Strang split, Hamiltonian outer)",
                "lie": "discrete-gradient (Lie split)"}[split_name(self.split)]

    @property
    def order(self) -> int:
        """The declared order: 2 for the unsplit scheme and the Strang splittings, 1 for Lie's
        (:data:`~metriplectic.integrators.dg_scheme.SPLIT_ORDERS`)."""
        name = split_name(self.split)
        return 2 if name is False else SPLIT_ORDERS[name]

    def options(self) -> dict[str, Any]:
        """Keyword arguments for :func:`solve` (the solver object kept as it is)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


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


#: Largest relative defect of the quadratic identity a SeparableEnergy's quadratic part may have.
SEPARABLE_RTOL = 1e-10


def _require_separable(system: MetriplecticSystem, z: np.ndarray) -> None:
    r"""Refuse a :class:`~metriplectic.system.SeparableEnergy` that is not what it declares.

    At the initial state :math:`z` and a fixed pseudo-random displacement :math:`d` of the
    state's size: the quadratic part must satisfy the midpoint identity
    :math:`H_q(z + d) - H_q(z) = \nabla H_q(z + d/2)\cdot d` (exact for a polynomial of degree
    at most 2, :math:`O(|d|^3)` otherwise), and the scalar part must not change when only the
    other components move. Either failure would make the step's energy inexact.
    """
    sep = system.separable_energy
    zj = jnp.asarray(z)
    rng = np.random.default_rng(12345)
    d = jnp.asarray(rng.standard_normal(z.shape) * (0.1 + 0.5 * np.abs(z)))

    def quadratic(x: jax.Array) -> jax.Array:
        return system._scalar(sep.quadratic, "H", x)

    def scalar(x: jax.Array) -> jax.Array:
        return system._scalar(sep.scalar, "H", x)

    q0, q1 = float(quadratic(zj)), float(quadratic(zj + d))
    g = np.asarray(jax.grad(quadratic)(zj + 0.5 * d))
    defect = abs(q1 - q0 - float(g @ np.asarray(d)))
    size = abs(q0) + abs(q1) + float(np.abs(g * np.asarray(d)).sum())
    if not np.isfinite(defect) or defect > SEPARABLE_RTOL * max(size, _TINY):
        raise ValueError(
            f"H: the quadratic part of the SeparableEnergy of {system.name} is not quadratic "
            f"(midpoint-rule defect {defect / max(size, _TINY):.1e} of its size at z0); move "
            "the non-quadratic terms into the scalar part, or give H as a plain function"
        )
    mask = np.ones(z.shape, dtype=bool)
    mask[list(system.energy_scalars)] = False
    e0, e1 = float(scalar(zj)), float(scalar(zj + jnp.where(jnp.asarray(mask), d, 0.0)))
    if e1 != e0 and abs(e1 - e0) > 4 * _EPS * max(abs(e0), abs(e1)):
        raise ValueError(
            f"H: the scalar part of the SeparableEnergy of {system.name} changes when "
            f"components other than {list(sep.scalars)} move; it may depend on those only"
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
    solver: Any = None,
    _enforce_degeneracy: bool = True,
) -> DGResult:
    r"""Integrate ``system`` from ``z0`` with the discrete-gradient scheme (fixed step ``dt``).

    Parameters
    ----------
    system:
        A :class:`~metriplectic.MetriplecticSystem`; it is passed to the compiled solve as an
        argument, so one compilation serves every parameter value, ``t0``, ``dt`` and Newton
        tolerance and iteration limit (it is keyed on the system's functions, the state shape,
        the batch size and the number of saved rows rounded up to a power of two).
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
    solver:
        The nonlinear solver of each step (:mod:`metriplectic.integrators.solvers`):
        ``None``/``"auto"`` (``linear_solver`` decides, as above), ``"newton"``,
        ``"newton-krylov"``, ``"picard"``, or a configured :class:`~.solvers.Newton`,
        :class:`~.solvers.NewtonKrylov` or :class:`~.solvers.Picard` (which then carries the
        tolerance and iteration limit: ``newton_tol`` etc. must stay unset).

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
                          _enforce_degeneracy, solver)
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
    split: bool | str  # False or a key of SPLITTINGS
    enforce: bool
    solver: Any = None  # a solver object of metriplectic.integrators.solvers, None for "auto"
    hamiltonian_flow: Any = None  # split: the caller's Hamiltonian sub-step
    metric_flow: Any = None  # split: the caller's metric sub-step

    @classmethod
    def make(cls, newton_tol: Any, max_newton: Any, linear_solver: Any, krylov_restart: Any,
             split: Any, enforce: Any = True, solver: Any = None,
             hamiltonian_flow: Any = None, metric_flow: Any = None) -> _Config:
        solver = as_solver(solver)
        split = split_name(split)
        flows = (hamiltonian_flow, metric_flow)
        for label, flow in zip(("hamiltonian_flow", "metric_flow"), flows):
            if flow is not None and not callable(flow):
                raise ValueError(f"{label}: expected a function (system, z, dt) -> z'; "
                                 f"got {flow!r}")
            if flow is not None and split is False:
                raise ValueError(f"{label}: replaces a sub-step of a split step; give split="
                                 f"'strang', 'strang-hamiltonian' or 'lie' as well")
        if solver is not None:
            given = [name for name, value, default in (
                ("newton_tol", newton_tol, None), ("max_newton", max_newton, 30),
                ("linear_solver", linear_solver, "auto"),
                ("krylov_restart", krylov_restart, DEFAULT_RESTART)) if value != default]
            if given:
                raise ValueError(
                    f"{given[0]}: with solver= the tolerance and iteration limit are the "
                    f"solver's (e.g. Newton(tol=1e-14, max_iter=50)); leave {given[0]} unset"
                )
            tol_f = DEFAULT_NEWTON_TOL if solver.tol is None else float(solver.tol)
            restart = getattr(solver, "restart", DEFAULT_RESTART)
            return cls(tol_f, int(solver.max_iter), "auto", int(restart), split,
                       bool(enforce), solver, *flows)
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
        return cls(tol_f, max_newton_i, linear_solver, restart_i, split, bool(enforce), None,
                   *flows)

    def linear(self, system: MetriplecticSystem) -> _Linear:
        linear = self._linear(system)
        return linear._replace(hamiltonian_flow=self.hamiltonian_flow,
                               metric_flow=self.metric_flow)

    def _linear(self, system: MetriplecticSystem) -> _Linear:
        solver = self.solver
        if isinstance(solver, Picard):
            return _Linear("picard", dense_size=False, split=self.split,
                           anderson=solver.anderson, preconditioner=solver.preconditioner,
                           state_tol=solver.state_tol, extrapolate=_degree(solver.extrapolate),
                           least_squares=solver.least_squares, patience=solver.patience)
        if isinstance(solver, NewtonKrylov):
            return _Linear("gmres", restart=solver.restart, max_cycles=solver.max_cycles,
                           dense_size=False, split=self.split, linearize=solver.linearize)
        if isinstance(solver, Newton):
            return _Linear("lu", restart=self.restart, max_cycles=DEFAULT_MAX_CYCLES,
                           dense_size=system.has_dense, split=self.split)
        kind = self.linear_solver
        if kind == "auto":
            kind = "lu" if system.dim <= DENSE_MAX else "gmres"
        return _Linear(kind, restart=self.restart, max_cycles=DEFAULT_MAX_CYCLES,
                       dense_size=kind == "lu" and system.has_dense, split=self.split)


class SchemeRun(NamedTuple):
    """What :func:`run_scheme` returns: the saved rows and the run's statistics."""

    z: np.ndarray | None
    stats: dict[str, Any]
    solved: Any  # integrators._driver._Solved: every saved row, as the solve returned it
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
    check_start: Any = None,
) -> SchemeRun:
    """The scheme through the one :func:`diffrax.diffeqsolve` driver of
    :mod:`metriplectic.integrate` (validated inputs; raises :class:`NewtonConvergenceError`).
    ``check_start(H, S)``: called with the run's energy and entropy rows before any step
    failure is raised (the start's check of a run that never evaluates the field)."""
    from ._driver import _Plan, _solve

    if not config.split:
        _require_casimir(system, z)
    if system.separable_energy is not None:
        _require_separable(system, z.reshape(-1, system.dim)[0])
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
    if check_start is not None:
        check_start(out.H, out.S)
    host = {k: np.atleast_1d(v) for k, v in out.dg.items()}
    batch = int(z.shape[0]) if z.ndim == 2 else None
    label = _SOLVER_LABELS[linear.kind]
    if np.any(host["fail_step"] >= 0):
        _raise_newton_failure(host, t0, dt, config.tol, batched=batch is not None,
                              solver=label)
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
        "split": config.split is not False,
    }
    # the same counters under solver-neutral names, for every solver
    stats.update(solver=_SOLVER_NAMES[linear.kind], iterations=iters,
                 iterations_max=stats["newton_iterations_max"],
                 iterations_mean=stats["newton_iterations_mean"],
                 residual_max=stats["newton_residual_max"],
                 stagnated_steps=stats["newton_stagnated_steps"], tol=config.tol)
    if config.split is not False:
        stats["splitting"] = config.split
    if linear.kind == "picard":
        # a fixed-point iteration: no Newton counters, no Jacobian, one field per iteration
        for key in ("newton_iterations", "newton_iterations_max", "newton_iterations_mean",
                    "newton_residual_max", "newton_stagnated_steps", "newton_tol"):
            del stats[key]
        del stats["linear_solver"]
        stats["jacobian_evaluations"] = 0
        stats["anderson"] = linear.anderson
        stats["preconditioned"] = linear.preconditioner is not None
    if linear.kind == "gmres":
        stats["jacobian_evaluations"] = 0  # linearisations only, no Jacobian is formed
        stats["krylov_iterations"] = int(host["krylov"].sum())
        stats["krylov_iterations_max"] = int(host["krylov_max"].max())
        stats["krylov_restart"] = config.restart
    if event is not None:
        # a stopped run took fewer steps: count those actually made
        made = np.atleast_1d(out.steps)
        stats["steps"] = made.tolist() if batch is not None else int(made[0])
        stats["iterations_mean"] = iters / max(int(made.sum()), 1)
        if "newton_iterations_mean" in stats:
            stats["newton_iterations_mean"] = stats["iterations_mean"]
        stats["rhs_evaluations"] = iters + 2 * int(made.sum())
    # the saved rows on the grid (the solve's extra last row repeats the state at t_end)
    z_rows = None if out.z is None else out.z[..., :-1, :]
    return SchemeRun(z=z_rows, stats=stats, solved=out, ts=ts)
