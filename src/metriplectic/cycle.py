r"""The servo-motor's limit cycle in Euler angles (seed paper, eqs. 16-22): exponents and figures.

In canonical variables :math:`z = (\chi, p)` the body spinning about its principal axis
:math:`e_2` at rate :math:`\Omega` is the curve (18)-(19)

.. math::

    \chi^*(t) = (\pi/2,\ \Omega t + \chi_2(0),\ 0), \qquad p^* = (0,\ I_2\Omega,\ 0),

on which the vector field is exactly :math:`(0, \Omega, 0, 0, 0, 0)` (there :math:`D = \mathbf 1`,
:math:`L = p`). Because :math:`\chi_2` is cyclic (neither :math:`D` nor :math:`H`, :math:`S`,
:math:`G` depend on it), the linearisation :math:`\dot{\delta z} = \mathcal J\,\delta z`,
:math:`\mathcal J = \partial f/\partial z\,(z^*)` (by :func:`jax.jacfwd`) is autonomous and its six
eigenvalues are the Floquet exponents of the cycle (defined modulo :math:`i\Omega`; period
:math:`T = 2\pi/|\Omega|`). They are

* :math:`0, 0` (one Jordan block): the phase :math:`\chi_2(0)` and the spin rate
  (:math:`\delta\dot\chi_2 = \delta p_2/I_2`, :math:`\delta\dot p_2 = 0`);
* :math:`\pm i\Omega`, i.e. Floquet multiplier 1: the direction of the spin axis in space
  (a tilt fixed in space is seen as an oscillation of :math:`\chi_1, \chi_3` at the spin
  frequency in this chart);
* the two *deciding* exponents, equal to the two non-zero eigenvalues of the L-space
  linearisation at :math:`L = I_2\Omega e_2` (the third, 0, is the spin rate again):

.. math::

    \lambda^2 - g\Omega^2\Big(\frac{I_1 - I_2}{I_1} + \frac{I_3 - I_2}{I_3}\Big)\lambda
    + \Omega^2(1 + g^2\Omega^2)\frac{(I_1 - I_2)(I_3 - I_2)}{I_1 I_3} = 0,
    \qquad g = 2kC'.

So the cycle family attracts iff :math:`I_2` is extreme *and* the gain has the matching sign
(:math:`g > 0` for the largest, :math:`g < 0` for the smallest inertia); for :math:`I_2`
intermediate it is a saddle for either sign. The attractor is not an isolated cycle: it is the
4-dimensional invariant manifold :math:`\{L = D^{-\top}p \parallel e_2\}` (all spin-axis
directions, rates and phases), normally attracting. See ``docs/euler-angles.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._jax import enable_x64
from .stability import classify
from .zoo import rigid_body_euler as rbe
from .zoo.rigid_body import check_inertia, rigid_body

enable_x64()

__all__ = [
    "NEUTRAL_RTOL",
    "CycleAnalysis",
    "analyse_cycle",
    "corrected_eq22_matrix",
    "cycle_convergence_data",
    "cycle_state",
    "distance_to_family",
    "exponent_table",
    "lspace_jacobian",
    "paper_eq22_matrix",
    "plot_cycle_convergence",
]

#: An exponent is neutral when its real part and its imaginary part modulo :math:`\Omega` are
#: below ``NEUTRAL_RTOL`` times the Frobenius norm of the Jacobian. The zero eigenvalue of the
#: 2x2 Jordan block (phase, spin rate) is computed only to about
#: :math:`\sqrt{\epsilon}\lVert\mathcal J\rVert \approx 1.5\times10^{-8}\lVert\mathcal J\rVert`, so
#: the tolerance sits a factor ~70 above that and far below the deciding exponents'
#: :math:`|g|\Omega^2\,\Delta I/I`.
NEUTRAL_RTOL = 1e-6


@eqx.filter_jit
def _field_and_jacobian(system: Any, z: jax.Array) -> tuple[jax.Array, jax.Array]:
    # compiled once per system type (the parameters are traced): eager evaluation of the
    # jacobian dispatches hundreds of primitives one by one and takes seconds
    return system.vector_field(z), jax.jacfwd(system.vector_field)(z)


@functools.cache
def _lspace_template() -> Any:
    return rigid_body((1.0, 2.0, 3.0), 1.0)


def _check_omega(omega: Any) -> float:
    w = float(omega)
    if not math.isfinite(w) or w == 0:
        raise ValueError(f"omega: expected a finite non-zero spin rate; got {omega!r}")
    return w


def _check_gain(gain: Any) -> float:
    g = float(gain)
    if not math.isfinite(g):
        raise ValueError(f"gain: expected a finite number; got {gain!r}")
    return g


def cycle_state(inertia: Any, omega: float, chi2: float = 0.0) -> np.ndarray:
    r"""The point :math:`z^* = (\pi/2, \chi_2, 0, 0, I_2\Omega, 0)` of the cycle (18)-(19)."""
    inertia = check_inertia(inertia)
    w = _check_omega(omega)
    return np.array([math.pi / 2, float(chi2), 0.0, 0.0, inertia[1] * w, 0.0])


def lspace_jacobian(inertia: Any, gain: float, omega: float) -> np.ndarray:
    r""":math:`\partial\dot L/\partial L` of :func:`~metriplectic.zoo.rigid_body.rigid_body` at
    :math:`L = I_2\Omega e_2`, by :func:`jax.jacfwd`."""
    inertia = check_inertia(inertia)
    # rigid_body() writes the gain into its static description; reuse one instance's static
    # part so that the compiled jacobian serves every gain
    system = _lspace_template().replace(**rigid_body(inertia, _check_gain(gain)).params)
    L = jnp.array([0.0, inertia[1] * _check_omega(omega), 0.0])
    return np.asarray(_field_and_jacobian(system, L)[1])


def paper_eq22_matrix(inertia: Any, gain: float, omega: float) -> np.ndarray:
    r"""The printed eq. (22) as a matrix on :math:`(\delta\chi_1, \delta\chi_3, \delta p_1,
    \delta p_3)`, with :math:`\beta = kC' = g/2`:

    .. math::

        \begin{pmatrix}
        0 & -\frac{(I_1-I_2)\Omega}{I_1} & \frac1{I_1} & 0 \\
        \Omega & 0 & 0 & \frac1{I_3} \\
        I_2\Omega^2 & 2\beta I_2(I_1^2-I_2^2)\Omega^3 & 2\beta(I_1^2-I_2^2)\Omega^2 & \Omega \\
        0 & \frac{I_2(I_1-I_2)\Omega^2}{I_1} & \frac{(I_1-I_2)\Omega}{I_1} &
          2\beta(I_3^2-I_2^2)\Omega^2
        \end{pmatrix}.
    """
    I1, I2, I3 = check_inertia(inertia)
    b = 0.5 * _check_gain(gain)
    W = _check_omega(omega)
    return np.array(
        [
            [0.0, -(I1 - I2) * W / I1, 1.0 / I1, 0.0],
            [W, 0.0, 0.0, 1.0 / I3],
            [I2 * W**2, 2 * b * I2 * (I1**2 - I2**2) * W**3, 2 * b * (I1**2 - I2**2) * W**2, W],
            [0.0, I2 * (I1 - I2) * W**2 / I1, (I1 - I2) * W / I1, 2 * b * (I3**2 - I2**2) * W**2],
        ]
    )


def corrected_eq22_matrix(inertia: Any, gain: float, omega: float) -> np.ndarray:
    r"""Eq. (22) re-derived (it equals the :func:`jax.jacfwd` block; a test checks it):

    .. math::

        \begin{pmatrix}
        0 & -\frac{(I_1-I_2)\Omega}{I_1} & \frac1{I_1} & 0 \\
        \Omega & 0 & 0 & \frac1{I_3} \\
        -I_2\Omega^2 & g I_2\frac{I_1-I_2}{I_1}\Omega^3 & g\frac{I_1-I_2}{I_1}\Omega^2
          & -\Omega \\
        0 & \frac{I_2(I_1-I_2)\Omega^2}{I_1} & \frac{(I_1-I_2)\Omega}{I_1}
          & g\frac{I_3-I_2}{I_3}\Omega^2
        \end{pmatrix}, \qquad g = 2kC' = 2\beta .

    Against the printed matrix: the :math:`\delta p_1` row has :math:`-I_2\Omega^2` and
    :math:`-\Omega` (printed with + signs), and every servo coefficient has
    :math:`(I_a - I_2)/I_a` where the printed one has :math:`I_a^2 - I_2^2` (the two extra
    factors :math:`\sigma` of eq. 20).
    """
    I1, I2, I3 = check_inertia(inertia)
    g = _check_gain(gain)
    W = _check_omega(omega)
    a1, a3 = (I1 - I2) / I1, (I3 - I2) / I3
    return np.array(
        [
            [0.0, -a1 * W, 1.0 / I1, 0.0],
            [W, 0.0, 0.0, 1.0 / I3],
            [-I2 * W**2, g * I2 * a1 * W**3, g * a1 * W**2, -W],
            [0.0, I2 * a1 * W**2, a1 * W, g * a3 * W**2],
        ]
    )


def _sorted(ev: np.ndarray) -> np.ndarray:
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((np.round(ev.imag, 12), np.round(ev.real, 12)))]


def _pairs(ev: np.ndarray) -> list[list[float]]:
    return [[float(e.real), float(e.imag)] for e in ev]


@dataclass(frozen=True)
class CycleAnalysis:
    r"""Linear stability of the cycle (18)-(19) of the Euler-angle servo-motor.

    ``exponents`` are the eigenvalues of the 6x6 Jacobian :math:`\mathcal J` at :math:`z^*`
    (sorted by real part); ``floquet`` the same reduced modulo :math:`i\Omega` into
    :math:`(-\Omega/2, \Omega/2]`; ``neutral`` marks those with Floquet multiplier 1 (see
    :data:`NEUTRAL_RTOL`); ``deciding`` are the others; ``lspace_eigenvalues`` the three of the
    L-space Jacobian at :math:`I_2\Omega e_2`; ``paper_eq22_exponents`` the four of the printed
    eq. (22). ``attracting`` is true when exactly the four expected exponents are neutral and the
    two deciding ones have negative real part.
    """

    inertia: tuple[float, float, float]
    gain: float
    omega: float
    state: np.ndarray
    field_at_cycle: np.ndarray
    cycle_residual: float
    jacobian: np.ndarray
    exponents: np.ndarray
    floquet: np.ndarray
    neutral: np.ndarray
    labels: tuple[str, ...]
    deciding: np.ndarray
    lspace_eigenvalues: np.ndarray
    lspace_deciding: np.ndarray
    lspace_match: float
    paper_eq22: np.ndarray
    paper_eq22_exponents: np.ndarray
    tolerance: float
    attracting: bool
    kind: str
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def n_neutral(self) -> int:
        """Number of neutral exponents (4 for a non-degenerate body)."""
        return int(np.sum(self.neutral))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``exponents`` as ``[[re, im] x 6]``, ``neutral``, ``attracting``, ...."""
        I1, I2, I3 = self.inertia
        p22 = self.paper_eq22_exponents
        return {
            "system": "rigid-body",
            "coordinates": "euler",
            "inertia": list(self.inertia),
            "gain": self.gain,
            "omega": self.omega,
            "cycle_state": self.state.tolist(),
            "field_at_cycle": self.field_at_cycle.tolist(),
            "cycle_residual": self.cycle_residual,
            "exponents": _pairs(self.exponents),
            "floquet_exponents": _pairs(self.floquet),
            "neutral": self.n_neutral,
            "neutral_mask": [bool(b) for b in self.neutral],
            "labels": list(self.labels),
            "deciding": _pairs(self.deciding),
            "lspace_exponents": _pairs(self.lspace_eigenvalues),
            "lspace_deciding": _pairs(self.lspace_deciding),
            "lspace_match": self.lspace_match,
            "attracting": self.attracting,
            "kind": self.kind,
            "tolerance": self.tolerance,
            "jacobian": self.jacobian.tolist(),
            "paper_eq22_matrix": self.paper_eq22.tolist(),
            "paper_eq22_exponents": _pairs(p22),
            "paper_eq22_attracting": bool(np.all(p22.real < -self.tolerance)),
            "paper_claim_attracting": bool((I1 - I2) * (I1 - I3) > 0),
            **self.notes,
        }

    def format_table(self) -> str:
        """Plain-text report: the six exponents with their meaning, the cross-checks, a verdict."""
        I1, I2, I3 = self.inertia
        head = (
            f"cycle chi* = (pi/2, Omega t, 0), p* = (0, I2 Omega, 0) of the Euler-angle servo-motor"
            f"\ninertia ({I1:g}, {I2:g}, {I3:g}), gain 2kC' = {self.gain:g}, Omega = {self.omega:g}"
            f"\nf(z*) = ({', '.join(f'{v:.3g}' for v in self.field_at_cycle)})  "
            f"[relative residual vs (0, Omega, 0, 0, 0, 0): {self.cycle_residual:.1e}]"
        )
        rows = ["  #  Re            Im            meaning"]
        for i, (e, lab) in enumerate(zip(self.exponents, self.labels, strict=True)):
            rows.append(f"  {i + 1}  {e.real:+.6e}  {e.imag:+.6e}  {lab}")
        ls = ", ".join(f"{e.real:+.6f}{e.imag:+.6f}i" for e in self.lspace_deciding)
        p22 = ", ".join(f"{e.real:+.4f}{e.imag:+.4f}i" for e in self.paper_eq22_exponents)
        tail = [
            f"L-space eigenvalues at L = I2 Omega e2 (non-zero): {ls}  "
            f"[max difference to the deciding pair {self.lspace_match:.1e}]",
            f"printed eq. (22) exponents: {p22}",
            f"verdict: {self.kind} (neutral {self.n_neutral}, attracting "
            f"{'yes' if self.attracting else 'no'}; tolerance {self.tolerance:.1e})",
        ]
        return "\n".join([head, *rows, *tail])


def analyse_cycle(inertia: Any = (5.0, 10.0, 1.0), gain: float = 0.1,
                  omega: float = 1.0) -> CycleAnalysis:
    r"""Check that (18)-(19) solves the full system and linearise about it by :func:`jax.jacfwd`.

    Neutral exponents are those with Floquet multiplier :math:`e^{\lambda T} = 1`,
    :math:`T = 2\pi/|\Omega|`: :math:`|\mathrm{Re}\,\lambda| \le \mathrm{tol}` and
    :math:`\mathrm{Im}\,\lambda` within tol of a multiple of :math:`\Omega`, with
    tol = :data:`NEUTRAL_RTOL` :math:`\lVert\mathcal J\rVert_F`.
    """
    inertia = check_inertia(inertia)
    g = _check_gain(gain)
    W = _check_omega(omega)
    system = rbe.rigid_body_euler(inertia, g)
    z = cycle_state(inertia, W)
    f, jac = (np.asarray(a) for a in _field_and_jacobian(system, jnp.asarray(z)))
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(jac))):
        raise ValueError(
            f"omega: the linearisation overflows float64 at omega = {W:g} with inertia "
            f"{inertia.tolist()} and gain {g:g}; choose a smaller |omega| (e.g. below 1e50)"
        )
    expected = np.array([0.0, W, 0.0, 0.0, 0.0, 0.0])
    residual = float(np.max(np.abs(f - expected)) / abs(W))
    ev = _sorted(np.linalg.eigvals(jac))
    tol = NEUTRAL_RTOL * float(np.linalg.norm(jac))
    m = np.round(ev.imag / W)
    floq = ev.real + 1j * (ev.imag - m * W)
    neutral = (np.abs(ev.real) <= tol) & (np.abs(floq.imag) <= tol)
    labels = []
    for e, n, k in zip(ev, neutral, m, strict=True):
        if n and k == 0:
            labels.append("neutral: phase chi2(0) / spin rate Omega (Jordan block)")
        elif n and abs(k) == 1:
            labels.append("neutral: spin-axis direction in space (exponent +-i Omega, "
                          "Floquet multiplier 1)")
        elif n:
            labels.append(f"neutral by resonance (exponent {int(k)} i Omega, multiplier 1)")
        elif e.real < -tol:
            labels.append("deciding: decays (alignment of L with the body 2-axis)")
        elif e.real > tol:
            labels.append("deciding: GROWS (alignment of L with the body 2-axis)")
        else:
            labels.append("deciding: neither grows nor decays (centre; no servo action)")
    deciding = ev[~neutral]
    ljac = lspace_jacobian(inertia, g, W)
    lev = _sorted(np.linalg.eigvals(ljac))
    ltol = NEUTRAL_RTOL * max(float(np.linalg.norm(ljac)), 1e-300)
    lspace_deciding = _sorted(lev[np.abs(lev) > ltol])
    if len(lspace_deciding) == len(deciding) and len(deciding):
        match = float(np.max(np.abs(_sorted(deciding) - lspace_deciding)))
    else:
        match = float("inf")
    p22 = paper_eq22_matrix(inertia, g, W)
    p22_ev = _sorted(np.linalg.eigvals(p22))
    block = jac[np.ix_([0, 2, 3, 5], [0, 2, 3, 5])]  # (dchi1, dchi3, dp1, dp3), as in (22)
    n_neutral = int(np.sum(neutral))
    # the shared classifier on the deciding exponents; a cycle family is attracting or repelling
    # only with exactly the four expected neutral exponents (phase, rate, spin-axis direction)
    base = classify(deciding, float(np.linalg.norm(jac)), NEUTRAL_RTOL)
    four_neutral = n_neutral == 4
    attracting = bool(base == "attracting" and four_neutral and len(deciding) == 2)
    if base == "saddle":
        kind = "saddle"
    elif base == "repelling" or (base == "degenerate" and np.any(deciding.real > tol)):
        kind = "repelling" if base == "repelling" and four_neutral else "unstable"
    elif attracting:
        kind = "attracting"
    elif base == "center":
        kind = "centre (neutrally stable)"
    else:
        kind = f"degenerate ({n_neutral} neutral exponents)"
    I1, I2, I3 = inertia
    role = ("largest" if I2 > max(I1, I3) else "smallest" if I2 < min(I1, I3)
            else "intermediate" if min(I1, I3) < I2 < max(I1, I3) else "degenerate")
    notes = {
        "I2_is": role,
        "jacobian_block_chi1_chi3_p1_p3": block.tolist(),
        "corrected_eq22_difference": float(
            np.max(np.abs(block - corrected_eq22_matrix(inertia, g, W)))
        ),
        "paper_eq22_difference": float(np.max(np.abs(block - p22))),
    }
    return CycleAnalysis(
        inertia=(float(I1), float(I2), float(I3)), gain=g, omega=W, state=z,
        field_at_cycle=f, cycle_residual=residual, jacobian=jac, exponents=ev, floquet=floq,
        neutral=neutral, labels=tuple(labels), deciding=_sorted(deciding),
        lspace_eigenvalues=lev, lspace_deciding=lspace_deciding, lspace_match=match,
        paper_eq22=p22, paper_eq22_exponents=p22_ev, tolerance=tol, attracting=attracting,
        kind=kind, notes=notes,
    )


#: The cases of the docs' exponent table: I2 largest, smallest and intermediate.
TABLE_INERTIAS = ((5.0, 10.0, 1.0), (10.0, 1.0, 5.0), (10.0, 5.0, 1.0))


def exponent_table(inertias: Any = TABLE_INERTIAS, gains: Any = (0.1, -0.1),
                   omega: float = 1.0) -> str:
    """A Markdown table of the deciding exponents (and the paper's eq. 22) for several cases."""
    lines = [
        "| inertia (I1, I2, I3) | I2 is | gain | neutral exponents | deciding exponents "
        "(= L-space) | verdict | paper eq. (22) exponents | paper's criterion |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for inertia in inertias:
        for g in gains:
            a = analyse_cycle(inertia, g, omega)
            neu = ", ".join(_fmt(e) for e in a.exponents[a.neutral])
            dec = ", ".join(_fmt(e) for e in a.deciding)
            p22 = ", ".join(_fmt(e, 3) for e in a.paper_eq22_exponents)
            claim = "attracting" if a.to_dict()["paper_claim_attracting"] else "not attracting"
            lines.append(
                f"| ({', '.join(f'{x:g}' for x in a.inertia)}) | {a.notes['I2_is']} | {g:+g} "
                f"| {neu} | {dec} | {a.kind} | {p22} | {claim} |"
            )
    return "\n".join(lines)


def _fmt(e: complex, digits: int = 4) -> str:
    re = 0.0 if abs(e.real) < 5 * 10 ** -(digits + 2) else e.real
    im = 0.0 if abs(e.imag) < 5 * 10 ** -(digits + 2) else e.imag
    if im == 0:
        return f"{re:.{digits}f}"
    return f"{re:.{digits}f} {'+' if im > 0 else '-'} {abs(im):.{digits}f}i"


# ---------------------------------------------------------------------------- figures


def distance_to_family(L: Any, axis: int = 1) -> np.ndarray:
    r"""Angle (rad) between the body angular momentum :math:`L = D^{-\top}p` and the body axis
    :math:`\pm e_{axis}`: :math:`\arctan(\sqrt{L_\perp^2} / |L_{axis}|)`.

    The cycle family is the invariant set :math:`\{L \parallel e_2\}` of every orientation, spin
    rate and phase, so its distance is a body-frame quantity: zero exactly on the family,
    independent of :math:`\chi` and of the rate, and (near the family) proportional to
    :math:`|(L_1, L_3)|`, the coordinates the deciding exponents act on.
    """
    L = np.asarray(L, dtype=float)
    par = np.abs(L[..., axis])
    others = [i for i in range(3) if i != axis]
    perp = np.hypot(L[..., others[0]], L[..., others[1]])  # no cancellation: tiny angles kept
    return np.arctan2(perp, par)


def cycle_convergence_data(
    inertia: Any = (5.0, 10.0, 1.0),
    gain: float = 0.1,
    L0: Any = (3.0, 8.0, 2.0),
    chi0: Any = (1.2, 0.0, 0.4),
    t_end: float = 60.0,
    n_save: int = 3000,
) -> dict[str, Any]:
    r"""Data for the figure "a trajectory in :math:`(\chi, p)` converging onto the cycle family".

    Integrates the Euler-angle system from :math:`(\chi_0, D(\chi_0)^\top L_0)` (default: I2
    largest, gain > 0, so the family about :math:`e_2` attracts), and returns the times, the
    states, the mapped :math:`L`, the distance :func:`distance_to_family` against time, the
    deciding exponents at the final spin rate :math:`\Omega = \mathrm{sign}(L_2)\sqrt{2H/I_2}`
    (energy is conserved, so this is known in advance), and one period of the cycle the motion
    converges to (the last state projected onto the family at the same energy, integrated for
    :math:`T = 2\pi/|\Omega|`).
    """
    system, z0 = rbe.make_euler(inertia=inertia, gain=gain, L0=L0, chi0=chi0)
    traj = rbe.integrate_euler(system, z0, t_end, n_save=n_save)
    L = traj.extras["L"]
    dist = distance_to_family(L)
    inertia_arr = check_inertia(inertia)
    H0 = float(traj.energy[0])
    W = math.copysign(math.sqrt(2 * H0 / inertia_arr[1]), L[-1, 1])
    analysis = analyse_cycle(inertia_arr, gain, W)
    rate = float(np.max(analysis.deciding.real))
    # the member of the family the motion converges to: same angles, L = I2 Omega e2
    chi_end = traj.z[-1, :3]
    z_cycle0 = np.concatenate([chi_end, rbe.canonical_momentum(chi_end, [0, inertia_arr[1] * W,
                                                                         0])])
    period = 2 * math.pi / abs(W)
    cyc = rbe.integrate_euler(system, z_cycle0, period, n_save=400)
    # a reference line through the distance at the start of the linear regime
    t = np.asarray(traj.t)
    i0 = int(np.argmax(dist < 0.05)) if np.any(dist < 0.05) else 0
    return {
        "inertia": inertia_arr.tolist(),
        "gain": float(gain),
        "t": t,
        "chi": traj.extras["chi"],
        "p": traj.extras["p"],
        "L": L,
        "energy": np.asarray(traj.energy),
        "entropy": np.asarray(traj.entropy),
        "distance": dist,
        "omega": W,
        "deciding": analysis.deciding,
        "rate": rate,
        "reference_t0": float(t[i0]),
        "reference_d0": float(dist[i0]),
        "cycle_chi": cyc.extras["chi"],
        "cycle_p": cyc.extras["p"],
        "period": period,
        "distance_definition": "angle between L = D(chi)^-T p and the body axis e2 (rad)",
    }


def plot_cycle_convergence(data: dict[str, Any], path_without_suffix: str | Path) -> list[Path]:
    r"""Plot :func:`cycle_convergence_data` into PNG and SVG (matplotlib Agg).

    (a) The trajectory projected on :math:`(\chi_3, \chi_1, p_1)` with one period of the cycle
    it converges to (the paper's cycle (18) projects to the point :math:`(0, \pi/2, 0)`; members
    with a tilted spin axis are loops); (b) :math:`\chi_1, \chi_3` and the mapped :math:`L`
    against time; (c) the distance to the family on a log scale with the slope
    :math:`e^{\mathrm{Re}\,\lambda\,t}` of the deciding exponents. Returns the two paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = Path(path_without_suffix)
    base.parent.mkdir(parents=True, exist_ok=True)
    t, p, chi, L, d = (np.asarray(data[k]) for k in ("t", "p", "chi", "L", "distance"))
    fig = plt.figure(figsize=(15.5, 4.8))
    axes = [fig.add_subplot(1, 3, 1, projection="3d"), fig.add_subplot(1, 3, 2),
            fig.add_subplot(1, 3, 3)]
    ax = axes[0]
    ax.computed_zorder = False  # draw in call order: the cycle on top of the trajectory
    cyc_chi, cyc_p = np.asarray(data["cycle_chi"]), np.asarray(data["cycle_p"])
    sc = ax.scatter(chi[:, 2], chi[:, 0], p[:, 0], c=t, s=1.5, cmap="viridis")
    ax.plot(cyc_chi[:, 2], cyc_chi[:, 0], cyc_p[:, 0], "r--", lw=2.5,
            label="cycle reached (one period)")
    ax.plot([0.0], [math.pi / 2], [0.0], "k*", ms=9, label="cycle (18), projected")
    ax.plot([chi[0, 2]], [chi[0, 0]], [p[0, 0]], "ko", ms=4, label="start")
    ax.set_xlabel(r"$\chi_3 = \psi$")
    ax.set_ylabel(r"$\chi_1 = \theta$")
    ax.set_zlabel(r"$p_1 = p_\theta$")
    ax.set_title("(a) trajectory in $(\\chi, p)$, projected", fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    fig.colorbar(sc, ax=ax, label="t", shrink=0.6, pad=0.12)
    ax = axes[1]
    ax.plot(t, chi[:, 0], label=r"$\chi_1 = \theta$")
    ax.plot(t, chi[:, 2], label=r"$\chi_3 = \psi$")
    for i, ls in zip(range(3), ("-", "--", ":"), strict=True):
        ax.plot(t, L[:, i], "k", ls=ls, lw=1, label=f"$L_{i + 1}$ (mapped)")
    ax.set_xlabel("t")
    ax.set_title("(b) angles and body angular momentum")
    ax.legend(loc="best", fontsize=8)
    ax = axes[2]
    ax.semilogy(t, np.maximum(d, 1e-17), label="distance: angle(L, $e_2$)")
    t0, d0, rate = data["reference_t0"], data["reference_d0"], data["rate"]
    tt = t[t >= t0]
    ax.semilogy(tt, d0 * np.exp(rate * (tt - t0)), "r--",
                label=f"$e^{{\\mathrm{{Re}}\\,\\lambda\\,t}}$, Re $\\lambda$ = {rate:.4g}")
    ax.set_ylim(max(1e-16, float(np.nanmin(d[d > 0])) / 10 if np.any(d > 0) else 1e-16), 2)
    ax.set_xlabel("t")
    ax.set_ylabel("rad")
    ax.set_title("(c) distance to the cycle family")
    ax.legend(loc="best", fontsize=8)
    I1, I2, I3 = data["inertia"]
    fig.suptitle(f"Euler-angle servo-motor: inertia ({I1:g}, {I2:g}, {I3:g}), "
                 f"gain {data['gain']:+g}, final $\\Omega$ = {data['omega']:.4g}")
    fig.tight_layout()
    paths = [base.with_suffix(".png"), base.with_suffix(".svg")]
    for path in paths:
        fig.savefig(path, dpi=130)
    plt.close(fig)
    return paths
