r"""Exact solution of the Riemann problem of the 1D Euler equations of an ideal gas.

Initial data :math:`(\rho, u, p) = (\rho_L, u_L, p_L)` for :math:`x < x_0`,
:math:`(\rho_R, u_R, p_R)` for :math:`x > x_0`; :math:`c_K = \sqrt{\gamma p_K/\rho_K}`. The
solution is self-similar in :math:`\xi = (x - x_0)/t`: a left wave, a contact at :math:`u^*`
and a right wave, with the pressure :math:`p^*` and velocity :math:`u^*` continuous across the
contact (E. F. Toro, *Riemann Solvers and Numerical Methods for Fluid Dynamics*, 3rd ed.,
Springer 2009, ch. 4, doi:10.1007/b79761).

**Pressure function.** Across a wave into state :math:`K`, the velocity behind it is
:math:`u^* = u_L - f_L(p^*)` (left), :math:`u^* = u_R + f_R(p^*)` (right), with

.. math::

    f_K(p) = \begin{cases}
        (p - p_K)\sqrt{\dfrac{A_K}{p + B_K}}, & p > p_K \text{ (shock)},\\[1ex]
        \dfrac{2c_K}{\gamma - 1}\Big[\Big(\dfrac{p}{p_K}\Big)^{(\gamma-1)/(2\gamma)} - 1\Big],
        & p \le p_K \text{ (rarefaction)},
    \end{cases}
    \qquad A_K = \frac{2}{(\gamma+1)\rho_K},\ B_K = \frac{\gamma-1}{\gamma+1}p_K .

*Derivation.* Shock: in its frame mass, momentum and energy fluxes are continuous
(Rankine–Hugoniot); eliminating the shock speed gives the mass flux
:math:`Q_K^2 = (p + B_K)/A_K` and :math:`|u^* - u_K| = (p - p_K)/Q_K`. Rarefaction: the
flow is isentropic, :math:`p/\rho^\gamma` constant, and the Riemann invariant
:math:`u \pm 2c/(\gamma - 1)` is constant across the fan, so
:math:`|u^* - u_K| = \tfrac{2}{\gamma-1}(c_K - c^*_K)` with
:math:`c^*_K = c_K(p/p_K)^{(\gamma-1)/(2\gamma)}`. :math:`f(p) = f_L(p) + f_R(p) + u_R - u_L`
is increasing and concave, so Newton's iteration converges (after at most one step from
above, monotonically from below); its root is :math:`p^*`, and
:math:`u^* = \tfrac12(u_L + u_R) + \tfrac12(f_R(p^*) - f_L(p^*))`.

**Star densities and wave speeds.** Shock:
:math:`\rho^*_K = \rho_K\,\frac{p^*/p_K + \beta}{\beta p^*/p_K + 1}`,
:math:`\beta = (\gamma-1)/(\gamma+1)`, speed
:math:`S_K = u_K \mp c_K\sqrt{\tfrac{\gamma+1}{2\gamma}\tfrac{p^*}{p_K}
+ \tfrac{\gamma-1}{2\gamma}}` (− for the left wave). Rarefaction:
:math:`\rho^*_K = \rho_K(p^*/p_K)^{1/\gamma}`, head :math:`u_K \mp c_K`, tail
:math:`u^* \mp c^*_K`, and inside the left fan
:math:`u = \tfrac{2}{\gamma+1}\big(c_L + \tfrac{\gamma-1}{2}u_L + \xi\big)`,
:math:`c = \tfrac{2}{\gamma+1}c_L + \tfrac{\gamma-1}{\gamma+1}(u_L - \xi)` (from :math:`u - c = \xi`
and the invariant), :math:`\rho = \rho_L(c/c_L)^{2/(\gamma-1)}`,
:math:`p = p_L(c/c_L)^{2\gamma/(\gamma-1)}`
(mirror images on the right).

The standard Sod problem (:data:`SOD`, :math:`\gamma = 1.4`) has a left rarefaction and a right
shock; Toro's Table 4.2 gives :math:`p^* = 0.30313`, :math:`u^* = 0.92745`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SOD", "RiemannSolution", "compare", "pressure_function", "sample", "solve",
           "sod_exact"]

#: The Sod shock tube: (rho, u, p) left and right of the diaphragm.
SOD: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (1.0, 0.0, 1.0), (0.125, 0.0, 0.1))


@dataclass(frozen=True)
class RiemannSolution:
    """The star state and the waves of one Riemann problem (the ``kind`` of each wave is
    ``"shock"`` or ``"rarefaction"``; speeds are :math:`\\xi = (x - x_0)/t`)."""

    left: tuple[float, float, float]
    right: tuple[float, float, float]
    gamma: float
    p_star: float
    u_star: float
    rho_star_left: float
    rho_star_right: float
    left_wave: str
    right_wave: str
    iterations: int

    def speeds(self) -> dict[str, float]:
        """Wave speeds: ``left_head``/``left_tail`` (equal for a shock), ``contact``,
        ``right_tail``/``right_head``."""
        g = self.gamma
        out: dict[str, float] = {"contact": self.u_star}
        for side, sign, (rho, u, p), wave, rho_s in (
                ("left", -1.0, self.left, self.left_wave, self.rho_star_left),
                ("right", 1.0, self.right, self.right_wave, self.rho_star_right)):
            c = math.sqrt(g * p / rho)
            if wave == "shock":
                s = u + sign * c * math.sqrt((g + 1) / (2 * g) * self.p_star / p
                                             + (g - 1) / (2 * g))
                out[f"{side}_head"] = out[f"{side}_tail"] = s
            else:
                c_star = math.sqrt(g * self.p_star / rho_s)
                out[f"{side}_head"] = u + sign * c
                out[f"{side}_tail"] = self.u_star + sign * c_star
        return out


def _check(state: tuple[float, float, float], label: str, gamma: float) -> None:
    rho, u, p = (float(v) for v in state)
    if not (math.isfinite(rho) and rho > 0 and math.isfinite(p) and p > 0 and math.isfinite(u)):
        raise ValueError(f"{label}: expected rho > 0, finite u, p > 0; got {state!r}")
    if not (math.isfinite(gamma) and gamma > 1):
        raise ValueError(f"gamma: expected an adiabatic index > 1; got {gamma!r}")


def pressure_function(p: float, state: tuple[float, float, float],
                      gamma: float) -> tuple[float, float]:
    r""":math:`(f_K(p), f_K'(p))` for the wave into ``state`` :math:`= (\rho_K, u_K, p_K)`."""
    rho, _, pk = state
    if p > pk:
        A = 2.0 / ((gamma + 1.0) * rho)
        B = (gamma - 1.0) / (gamma + 1.0) * pk
        q = math.sqrt(A / (p + B))
        return (p - pk) * q, q * (1.0 - 0.5 * (p - pk) / (p + B))
    c = math.sqrt(gamma * pk / rho)
    ratio = p / pk
    return (2.0 * c / (gamma - 1.0) * (ratio ** ((gamma - 1.0) / (2.0 * gamma)) - 1.0),
            ratio ** (-(gamma + 1.0) / (2.0 * gamma)) / (rho * c))


def solve(left: tuple[float, float, float] = SOD[0],
          right: tuple[float, float, float] = SOD[1], gamma: float = 1.4, *,
          tol: float = 1e-15, max_iter: int = 100) -> RiemannSolution:
    """The exact star state (Newton on the pressure function to relative ``tol``)."""
    _check(left, "left", gamma)
    _check(right, "right", gamma)
    left = tuple(float(v) for v in left)  # type: ignore[assignment]
    right = tuple(float(v) for v in right)  # type: ignore[assignment]
    rl, ul, pl = left
    rr, ur, pr = right
    cl, cr = math.sqrt(gamma * pl / rl), math.sqrt(gamma * pr / rr)
    du = ur - ul
    if 2.0 * (cl + cr) / (gamma - 1.0) <= du:
        raise ValueError("left, right: the rarefactions open a vacuum (pressure positivity "
                         "condition violated); no star state")
    # start from the two-rarefaction value (the exact root when both waves are rarefactions);
    # f is increasing and concave: a Newton step from above lands below the root, and from
    # below the iterates increase monotonically to it
    z = (gamma - 1.0) / (2.0 * gamma)
    p = ((cl + cr - 0.5 * (gamma - 1.0) * du) / (cl / pl**z + cr / pr**z)) ** (1.0 / z)
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 (the count is reported)
        fl, dl = pressure_function(p, left, gamma)
        fr, dr = pressure_function(p, right, gamma)
        step = (fl + fr + du) / (dl + dr)
        p_new = max(p - step, 1e-300)
        done = abs(p_new - p) <= tol * 0.5 * (p_new + p)
        p = p_new
        if done:
            break
    else:  # pragma: no cover - Newton on a concave increasing function always converges
        raise RuntimeError("Riemann solver: Newton did not converge")
    fl, _ = pressure_function(p, left, gamma)
    fr, _ = pressure_function(p, right, gamma)
    u = 0.5 * (ul + ur) + 0.5 * (fr - fl)
    beta = (gamma - 1.0) / (gamma + 1.0)

    def rho_star(rho: float, pk: float) -> tuple[float, str]:
        if p > pk:
            return rho * (p / pk + beta) / (beta * p / pk + 1.0), "shock"
        return rho * (p / pk) ** (1.0 / gamma), "rarefaction"

    (rsl, wl), (rsr, wr) = rho_star(rl, pl), rho_star(rr, pr)
    return RiemannSolution(left=left, right=right, gamma=gamma,  # type: ignore[arg-type]
                           p_star=p, u_star=u,
                           rho_star_left=rsl, rho_star_right=rsr, left_wave=wl, right_wave=wr,
                           iterations=iterations)


def sample(sol: RiemannSolution, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""``(rho, u, p)`` of the similarity solution at :math:`\xi = (x - x_0)/t`."""
    g = sol.gamma
    xi = np.asarray(xi, dtype=float)
    sp = sol.speeds()
    rho = np.empty_like(xi)
    u = np.empty_like(xi)
    p = np.empty_like(xi)
    for side, sign, (rk, uk, pk), rho_s in (("left", 1.0, sol.left, sol.rho_star_left),
                                            ("right", -1.0, sol.right, sol.rho_star_right)):
        # sign: +1 on the left (fan u - c = xi), -1 on the right (u + c = xi)
        region = xi < sp["contact"] if side == "left" else xi >= sp["contact"]
        head, tail = sp[f"{side}_head"], sp[f"{side}_tail"]
        outside = region & ((xi < head) if side == "left" else (xi > head))
        star = region & ((xi > tail) if side == "left" else (xi < tail))
        fan = region & ~outside & ~star
        rho[outside], u[outside], p[outside] = rk, uk, pk
        rho[star], u[star], p[star] = rho_s, sol.u_star, sol.p_star
        if np.any(fan):
            ck = math.sqrt(g * pk / rk)
            x = xi[fan]
            c = 2.0 / (g + 1.0) * ck + sign * (g - 1.0) / (g + 1.0) * (uk - x)
            u[fan] = 2.0 / (g + 1.0) * (sign * ck + 0.5 * (g - 1.0) * uk + x)
            rho[fan] = rk * (c / ck) ** (2.0 / (g - 1.0))
            p[fan] = pk * (c / ck) ** (2.0 * g / (g - 1.0))
    return rho, u, p


def sod_exact(x: np.ndarray, t: float, *, x0: float = 0.5, gamma: float = 1.4,
              left: tuple[float, float, float] = SOD[0],
              right: tuple[float, float, float] = SOD[1]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rho, u, p)`` of the exact solution at positions ``x`` and time ``t > 0``."""
    if not t > 0:
        raise ValueError(f"t: expected a positive time; got {t!r}")
    return sample(solve(left, right, gamma), (np.asarray(x, dtype=float) - x0) / t)


def _crossing(x: np.ndarray, f: np.ndarray, level: float, lo: int, hi: int,
              from_right: bool) -> float | None:
    """The position where ``f`` first crosses ``level`` between cells ``lo`` and ``hi``
    (searching from the right when ``from_right``), linearly interpolated."""
    above = f[lo:hi + 1] > level
    if above.all() or not above.any():
        return None
    if from_right:
        i = lo + int(np.nonzero(above)[0][-1])  # last cell above, the next one below
        j = i + 1
    else:
        i = lo + int(np.nonzero(~above)[0][0]) - 1  # last cell above before the first below
        j = i + 1
    if i < lo or j > hi:
        return None
    w = (f[i] - level) / (f[i] - f[j])
    return float(x[i] + w * (x[j] - x[i]))


def compare(x: np.ndarray, rho: np.ndarray, u: np.ndarray, p: np.ndarray, t: float, *,
            gamma: float = 1.4, x0: float = 0.5, length: float = 1.0,
            left: tuple[float, float, float] = SOD[0],
            right: tuple[float, float, float] = SOD[1],
            interface: float | None = None) -> dict[str, object]:
    r"""A computed profile (cell positions ``x``, increasing) against the exact solution of a
    left-rarefaction, right-shock problem at time ``t``, measured as a user would:

    * shock: where :math:`p` crosses :math:`(p^* + p_R)/2`, searching from the right;
    * contact: where :math:`\rho` crosses :math:`(\rho^*_L + \rho^*_R)/2` between the exact
      rarefaction tail and the measured shock; ``interface`` (the material face between the
      two gases, tracked exactly by a Lagrangian grid) is reported beside it;
    * plateau :math:`p^*`, :math:`u^*`: the medians of :math:`p`, :math:`u` over the middle
      80 % of the star region (from the exact tail to the measured shock);
    * ``density_l1``: :math:`\int|\rho - \rho_\mathrm{exact}|\,dx` over the cells (trapezoid).

    ``valid`` is false when a wave has reached a wall (``x0 + speed t`` outside
    :math:`(0, L)`), where the unbounded Riemann solution no longer applies."""
    x, rho, u, p = (np.asarray(a, dtype=float) for a in (x, rho, u, p))
    sol = solve(left, right, gamma)
    if sol.left_wave != "rarefaction" or sol.right_wave != "shock":
        raise ValueError("left, right: compare measures a left rarefaction and a right shock")
    pos = {k: x0 + v * t for k, v in sol.speeds().items()}
    exact = {"shock": pos["right_head"], "contact": pos["contact"],
             "rarefaction_head": pos["left_head"], "rarefaction_tail": pos["left_tail"],
             "p_star": sol.p_star, "u_star": sol.u_star}
    if not (pos["left_head"] > 0 and pos["right_head"] < length):
        return {"valid": False, "exact": exact,
                "reason": "a wave has reached a wall by t_end: the Riemann solution of the "
                          "unbounded tube no longer applies"}
    n = x.size
    shock = _crossing(x, p, 0.5 * (sol.p_star + right[2]), 0, n - 1, True)
    tail = int(np.searchsorted(x, pos["left_tail"]))
    hi = int(np.searchsorted(x, shock)) - 1 if shock is not None else n - 1
    contact = _crossing(x, rho, 0.5 * (sol.rho_star_left + sol.rho_star_right), tail,
                        max(hi, tail), False)
    out: dict[str, object] = {"valid": True, "exact": exact}
    measured: dict[str, float | None] = {"shock": shock, "contact": contact}
    if interface is not None:
        measured["interface"] = float(interface)
    if shock is not None:
        a = pos["left_tail"] + 0.1 * (shock - pos["left_tail"])
        b = shock - 0.1 * (shock - pos["left_tail"])
        window = (x > a) & (x < b)
        if window.any():
            measured["p_star"] = float(np.median(p[window]))
            measured["u_star"] = float(np.median(u[window]))
    out["measured"] = measured
    errors: dict[str, float | None] = {}
    for key in ("shock", "contact", "interface"):
        if key in measured:
            ref = exact["contact"] if key == "interface" else exact[key]
            v = measured[key]
            errors[f"{key}_position"] = None if v is None else abs(v - ref)
    for key in ("p_star", "u_star"):
        v = measured.get(key)
        errors[f"{key}_relative"] = None if v is None else abs(v - exact[key]) / abs(exact[key])
    out["errors"] = errors
    re_, _, _ = sample(sol, (x - x0) / t)
    out["density_l1"] = float(np.trapezoid(np.abs(rho - re_), x)) if hasattr(np, "trapezoid") \
        else float(np.trapz(np.abs(rho - re_), x))
    return out
