r"""Detecting and measuring the convergence of a motion onto the cycle family.

:func:`distance_to_family` is the body-frame angle between :math:`L` and the family's axis;
:func:`cycle_convergence_data` integrates the Euler-angle system (inside its chart), measures that
distance against time and sets it beside the decay rate the deciding exponents predict
(:func:`metriplectic.cycle.analyse_cycle`). See :mod:`metriplectic.cycle`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..zoo import rigid_body_euler as rbe
from ..zoo.rigid_body import check_inertia
from .exponents import analyse_cycle

__all__ = ["cycle_convergence_data", "distance_to_family"]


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
    # as many rows as the trajectory: the same compiled solve serves both
    cyc = rbe.integrate_euler(system, z_cycle0, period, n_save=n_save)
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
