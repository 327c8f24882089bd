r"""The nonlinear solvers of the discrete-gradient step, chosen by the user.

Every step of the scheme solves

.. math::

    R(z_1) = z_1 - z_0 - \Delta t\,\Phi(z_0, z_1) = 0

for :math:`z_1` (:mod:`metriplectic.integrators.discrete_gradient`). Energy is exact only at the
solution, :math:`H(z_1) - H(z_0) = \bar h\cdot R(z_1)`, so every solver iterates to round-off
(relative tolerance :math:`\tau = 8\epsilon` of the state by default) and a step that does not
converge is an error, never a silently inexact step. Three solvers:

* :class:`Newton`: the exact Jacobian :math:`\partial R/\partial z_1` (:func:`jax.jacfwd`, an
  :math:`(n, n)` matrix) and a dense LU solve per iteration; quadratic convergence, memory
  :math:`O(n^2)`. The default for small systems, whose documented numbers it gives.
* :class:`NewtonKrylov`: Jacobian-free Newton-Krylov, each correction by restarted GMRES
  (:class:`lineax.GMRES`) on Jacobian-vector products (:func:`jax.jvp`), with an
  Eisenstat-Walker forcing schedule; memory :math:`O(n)` times the restart length.
* :class:`Picard`: the fixed point of :math:`x \mapsto x - M R(x)` with an optional
  preconditioner :math:`M \approx (\partial R/\partial z_1)^{-1}` (e.g. the linear dissipation
  :math:`(1 - \tfrac{\Delta t}{2}L)^{-1}` inverted in Fourier space) and optional Anderson
  acceleration of memory :math:`m`; one evaluation of :math:`\Phi` per iteration, no Jacobian,
  memory :math:`O(m\,n)`. Converges linearly with the contraction factor of :math:`1 - MR'`.

A solver is given as ``integrate(..., method="discrete-gradient", solver=...)`` (an object or
one of the names ``"newton"``, ``"newton-krylov"``, ``"picard"``, ``"auto"``) or as
``DiscreteGradient(solver=...)``. ``"auto"`` (the default) is :class:`Newton` up to
:data:`~metriplectic.integrators.discrete_gradient.DENSE_MAX` unknowns and
:class:`NewtonKrylov` above. Every solver reports its iterations and residuals in
``Trajectory.stats`` and raises
:class:`~metriplectic.integrators.discrete_gradient.NewtonConvergenceError` (step, time,
residual, advice) when a step does not converge.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from typing import Any

__all__ = ["SOLVERS", "Newton", "NewtonKrylov", "Picard", "as_solver"]


def _tol(value: Any) -> float | None:
    if value is None:
        return None
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok and math.isfinite(float(value)) and float(value) > 0:
        return float(value)
    raise ValueError(f"tol: expected a finite relative tolerance > 0, or None (8 eps); "
                     f"got {value!r}")


def _count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}; got {value!r}")
    return int(value)


@dataclasses.dataclass(frozen=True)
class Newton:
    r"""Newton's method with the exact Jacobian and a dense LU solve (memory :math:`O(n^2)`).

    ``tol``: relative tolerance :math:`\tau` on the last correction,
    :math:`\|\delta\|_\infty \le \tau\max(\|z_0\|_\infty, \|z_1\|_\infty)` (``None``: 8 eps);
    ``max_iter``: iterations per step.
    """

    tol: float | None = None
    max_iter: int = 30

    name = "newton"

    def __post_init__(self) -> None:
        _tol(self.tol)
        _count("max_iter", self.max_iter, 1)


@dataclasses.dataclass(frozen=True)
class NewtonKrylov:
    r"""Jacobian-free Newton-Krylov: GMRES on Jacobian-vector products (memory :math:`O(n)`).

    ``tol``, ``max_iter``: as :class:`Newton`; ``restart``: GMRES restart length (Krylov
    vectors kept); ``max_cycles``: restart cycles per Newton correction. ``linearize``: the
    products from one :func:`jax.linearize` of the residual per correction (its intermediates
    stored, read back by every product) instead of a fresh :func:`jax.jvp` each: the same
    products to round-off and a smaller program to compile (the residual is held once), for a
    small state whose residual is expensive (an entropy on a grid, a pair sum); the default
    ``False`` suits large states, where reading the stored intermediates back costs more than
    recomputing them.
    """

    tol: float | None = None
    max_iter: int = 30
    restart: int = 10
    max_cycles: int = 20
    linearize: bool = False

    name = "newton-krylov"

    def __post_init__(self) -> None:
        _tol(self.tol)
        _count("max_iter", self.max_iter, 1)
        _count("restart", self.restart, 1)
        _count("max_cycles", self.max_cycles, 1)
        if not isinstance(self.linearize, bool):
            raise ValueError(f"linearize: expected True or False; got {self.linearize!r}")


@dataclasses.dataclass(frozen=True)
class Picard:
    r"""Preconditioned fixed-point iteration :math:`x \leftarrow x - M R(x)`, optionally
    Anderson-accelerated (memory :math:`O(m\,n)`).

    ``preconditioner``: ``None`` (:math:`M = 1`, i.e. :math:`x \leftarrow z_0 + \Delta t\,
    \Phi(z_0, x)`) or a function ``M(z0, v, dt, params)`` returning an approximation of
    :math:`(\partial R/\partial z_1)^{-1} v = (1 - \Delta t\,\partial\Phi/\partial z_1)^{-1} v`,
    with ``z0`` and ``v`` in the system's structure (as for an operator's ``mv``), e.g. the
    linear dissipation :math:`(1 - \tfrac{\Delta t}{2}\zeta\nu\Delta)^{-1}` as a division in
    Fourier space. It must be JAX-traceable; ``dt`` is a traced scalar.
    ``anderson``: Anderson memory :math:`m` (0: none). ``tol``: as :class:`Newton`;
    ``max_iter``: iterations per step (linear convergence needs more than Newton's).
    ``state_tol``: ``None`` (the default: the state to ``tol``, as Newton) or a relative
    tolerance :math:`\tau_z` for the state alone, while energy and entropy are held to ``tol``
    through the projections :math:`\bar h\cdot R`, :math:`\bar s\cdot R` of the residual,
    on which their errors depend (``H(z1) - H(z0) = h.R(z1)`` exactly): energy exact and
    entropy monotone to round-off at a state accuracy :math:`\tau_z` (e.g. ``1e-10``), in
    fewer iterations, and on grids whose residual floor lies above ``tol``.
    ``extrapolate``: start each step from the polynomial extrapolation of the last steps
    instead of the explicit Euler step (error :math:`O(\Delta t^2)`, one evaluation of the
    field): ``True`` or 2, the quadratic :math:`3z_0 - 3z_{-1} + z_{-2}` (error
    :math:`O(\Delta t^3)`, no evaluation); an integer :math:`p` from 2 to 4, the degree-:math:`p`
    polynomial through the last :math:`p + 1` states, :math:`z_0 + \sum_{j=1}^p\nabla^jz_0`
    (Newton's backward form at one step ahead; error :math:`O(\Delta t^{p+1})`, e.g. quartic
    :math:`5z_0 - 10z_{-1} + 10z_{-2} - 5z_{-3} + z_{-4}`). The first two steps of a solve use
    Euler, the next ones the highest degree their history allows. Not with ``split``.
    ``least_squares``: how Anderson's small least-squares problem
    :math:`\min_\gamma\|f - \Delta F\gamma\|` is solved: ``"svd"`` (the default, robust) or
    ``"gram"``, the :math:`m\times m` normal equations with a ridge of :math:`10^{-14}` of their
    trace (conditioning squared; ten times cheaper for :math:`n \sim 10^5`, where the SVD of the
    :math:`(n, m)` history can cost as much as the field).
    ``patience``: ``None`` (iterate up to ``max_iter``) or :math:`p`: a step fails as soon as
    :math:`\|R\|_\infty` has not reached a new minimum for :math:`p` sweeps (a step size at
    which the iteration does not contract fails early instead of after ``max_iter`` sweeps).
    """

    tol: float | None = None
    max_iter: int = 200
    preconditioner: Callable[..., Any] | None = None
    anderson: int = 0
    state_tol: float | None = None
    extrapolate: bool | int = False
    least_squares: str = "svd"
    patience: int | None = None

    name = "picard"

    def __post_init__(self) -> None:
        _tol(self.tol)
        _count("max_iter", self.max_iter, 1)
        _count("anderson", self.anderson, 0)
        if self.state_tol is not None:
            try:
                _tol(self.state_tol)
            except ValueError as exc:
                raise ValueError(str(exc).replace("tol:", "state_tol:", 1)) from None
        if self.patience is not None:
            _count("patience", self.patience, 1)
        if not (isinstance(self.extrapolate, bool)
                or (isinstance(self.extrapolate, numbers.Integral)
                    and 2 <= self.extrapolate <= 4)):
            raise ValueError(f"extrapolate: expected True/False or a degree 2, 3 or 4; "
                             f"got {self.extrapolate!r}")
        if self.least_squares not in ("svd", "gram"):
            raise ValueError(f"least_squares: expected 'svd' or 'gram'; "
                             f"got {self.least_squares!r}")
        if self.preconditioner is not None and not callable(self.preconditioner):
            raise ValueError(f"preconditioner: expected a function M(z0, v, dt, params) or "
                             f"None; got {self.preconditioner!r}")


#: Solvers by name (``"auto"``: Newton up to DENSE_MAX unknowns, Newton-Krylov above).
SOLVERS: dict[str, Any] = {"newton": Newton, "newton-krylov": NewtonKrylov, "picard": Picard}

Solver = Newton | NewtonKrylov | Picard


def as_solver(value: Any) -> Solver | None:
    """``None`` or ``"auto"`` (the default choice, ``None``), a solver name, or a solver object;
    anything else is a one-line error listing the valid choices."""
    if value is None or value == "auto":
        return None
    if isinstance(value, (Newton, NewtonKrylov, Picard)):
        return value
    if isinstance(value, str) and value in SOLVERS:
        return SOLVERS[value]()
    raise ValueError(
        f"solver: expected one of 'auto', {', '.join(repr(k) for k in SOLVERS)}, or "
        f"metriplectic.Newton(...) / NewtonKrylov(...) / Picard(...); got {value!r}"
    )
