r"""Coordinate charts with a singular set: a system declares where its coordinates hold.

Some systems are written in coordinates that fail somewhere: the z-x-z Euler angles of the
servo-motor (:mod:`metriplectic.zoo.rigid_body_euler`) have :math:`\det D = \sin\chi_1`, so
the map to the body angular momentum blows up at :math:`\sin\chi_1 = 0`. Such a system declares
a :class:`Chart`, data rather than code in the driver or the command line:

* ``margin(z, ref)``, JAX-traceable, positive inside the chart and negative outside it (its
  zero set is the chart's edge, at the accuracy limit chosen by the system), for one state
  ``(n,)`` or saved states ``(..., n)``; ``ref = reference(z0)`` fixes which part of the chart a
  run started in (for the Euler angles, the interval :math:`(k\pi, (k+1)\pi)` of
  :math:`\chi_1`), so that a step that jumps across the singular set is still outside;
* the words of the error: what reaching the edge means, how to describe a state, and what to do.

:func:`integrate_in_chart` runs :func:`metriplectic.integrate` with the chart's edge as the
stopping event (adaptive methods: the solver stops at the end of the first step outside), or
checks the saved states (the fixed-step discrete-gradient scheme), and raises the chart's
:class:`ChartError` naming the time the edge was reached (interpolated linearly in the margin
between the last saved state inside and the first outside), the detection time, and the last
state inside.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Chart", "ChartError", "integrate_in_chart"]


class ChartError(RuntimeError):
    """A run reached the edge of its coordinate chart.

    Attributes: ``t``, the time the margin reached zero (interpolated between saved states);
    ``state``, the last saved state inside the chart; ``t_detected``, the end of the solver step
    that detected it; ``trajectory``, the saved motion up to there.
    """

    def __init__(self, message: str, t: float, state: np.ndarray, trajectory: Any = None,
                 t_detected: float | None = None) -> None:
        super().__init__(message)
        self.t = t
        self.state = state
        self.trajectory = trajectory
        self.t_detected = t if t_detected is None else t_detected


_LABEL = {"label": True}


def _no_reference(z0: Any) -> None:
    return None


@dataclass(frozen=True)
class Chart:
    """Where a system's coordinates are valid (see the module docstring).

    ``margin(z, ref)`` must be JAX-traceable and work on ``(..., n)``; ``reference(z0)`` returns
    a small hashable value (it is baked into the compiled stopping event, so one value compiles
    once). ``limit`` says what reaching the edge means (the error's first words),
    ``describe(z)`` describes a state in one clause, and ``advice`` ends the message.
    ``error`` is the exception class raised (a :class:`ChartError`).
    """

    # the words are labels, not part of the compiled stopping event (metriplectic._cache)
    name: str = field(metadata=_LABEL)
    margin: Callable[[Any, Hashable], Any]
    limit: str = field(metadata=_LABEL)
    advice: str = field(metadata=_LABEL)
    describe: Callable[[np.ndarray], str] = field(metadata=_LABEL)
    reference: Callable[[Any], Hashable] = _no_reference
    error: type[ChartError] = field(default=ChartError, metadata=_LABEL)

    def outside(self, zs: Any, ref: Hashable) -> np.ndarray:
        """Boolean mask ``(...)`` of saved states ``(..., n)`` outside the chart (or non-finite)."""
        zs = np.asarray(zs, dtype=float)
        with np.errstate(invalid="ignore"):
            m = np.asarray(self.margin(zs, ref), dtype=float)
        return ~(m >= 0) | ~np.all(np.isfinite(zs), axis=-1)

    def event(self, ref: Hashable) -> Callable[[Any, Any, Any], Any]:
        """The stopping event ``(t, z, system) -> bool`` of a run started in part ``ref``."""
        return _event(self, ref)

    def check_start(self, z0: np.ndarray, label: str = "z0") -> Hashable:
        """``reference(z0)``, or a ValueError naming ``label`` when ``z0`` is outside."""
        ref = self.reference(z0)
        if bool(self.outside(z0, ref)):
            raise ValueError(f"{label}: outside the {self.name} chart ({self.limit}): "
                             f"{self.describe(np.asarray(z0, dtype=float))}. {self.advice}")
        return ref

    def stop_error(self, traj: Any, t_stop: float, z_stop: np.ndarray,
                   ref: Hashable) -> ChartError:
        """Locate the edge in the saved rows of ``traj`` (plus the stop state) and describe it."""
        ts = np.asarray(traj.t, dtype=float)
        n = np.shape(z_stop)[-1]
        zs = np.asarray(traj.z, dtype=float).reshape(-1, n)
        if ts.size == 0 or ts[-1] < t_stop:
            ts, zs = np.append(ts, t_stop), np.concatenate([zs, np.asarray(z_stop)[None]])
        bad = self.outside(zs, ref)
        j = int(np.argmax(bad)) if np.any(bad) else len(ts) - 1
        if j == 0:
            t_est, i = float(ts[0]), 0
        else:
            i = j - 1  # the last saved state inside the chart
            m0 = float(self.margin(zs[i], ref))
            m1 = float(self.margin(zs[j], ref)) if np.all(np.isfinite(zs[j])) else math.nan
            frac = m0 / (m0 - m1) if math.isfinite(m1) and m1 != m0 else 1.0
            t_est = float(ts[i] + min(max(frac, 0.0), 1.0) * (ts[j] - ts[i]))
        detected = "" if abs(t_stop - t_est) <= 1e-9 * max(1.0, abs(t_stop)) else (
            f", detected at the end of the solver step at t = {t_stop:.6g}"
        )
        message = (
            f"{self.limit} at t = {t_est:.6g}{detected}; last state inside the chart, at "
            f"t = {ts[i]:.6g}: {self.describe(zs[i])}. {self.advice}"
        )
        return self.error(message, t_est, zs[i].copy(), traj, t_detected=t_stop)


@functools.cache
def _event(chart: Chart, ref: Hashable) -> Callable[[Any, Any, Any], Any]:
    # cached so that one (chart, ref) is one function, hence one compiled solve
    import jax.numpy as jnp

    def event(t: Any, z: Any, system: Any) -> Any:
        return ~(chart.margin(z, ref) >= 0) | ~jnp.all(jnp.isfinite(z))

    return event


def _cut(traj: Any, j: int) -> Any:
    from .trajectory import Trajectory

    return Trajectory(t=traj.t[:j], z=traj.z[:j], energy=traj.energy[:j],
                      entropy=traj.entropy[:j], names=traj.names, layout=traj.layout,
                      method=traj.method, system=traj.system, params=traj.params,
                      stats=traj.stats)


def integrate_in_chart(system: Any, z0: Any, t_end: float, chart: Chart, *,
                       method: Any = "dopri8", **options: Any) -> Any:
    r""":func:`metriplectic.integrate` of one state ``z0`` that stops at the edge of ``chart``.

    ``z0`` outside the chart is a ValueError. The adaptive methods stop at the end of the first
    step outside; the fixed-step discrete-gradient scheme (a name or a configured
    :class:`~metriplectic.DiscreteGradient`) runs to ``t_end`` and its saved states are
    checked. Either way a run that left the chart raises ``chart.error`` (a
    :class:`ChartError`); ``options`` go to :func:`~metriplectic.integrate`.
    """
    from .integrate import integrate
    from .integrators.discrete_gradient import DiscreteGradient
    from .integrators.methods import get_method

    z0 = system.check_state(z0, "z0")
    if z0.shape != (system.dim,):
        raise ValueError(f"z0: expected one state of shape ({system.dim},); got shape "
                         f"{z0.shape}")
    ref = chart.check_start(z0)
    if isinstance(method, DiscreteGradient) or get_method(method).family == "discrete-gradient":
        traj = integrate(system, z0, t_end, method=method, **options)
        outside = chart.outside(traj.z, ref)
        if np.any(outside):  # the fixed-step run is checked on its saved states
            j = int(np.argmax(outside))
            raise chart.stop_error(_cut(traj, j), float(traj.t[j]), traj.z[j], ref)
        return traj
    traj = integrate(system, z0, t_end, method=method, event=chart.event(ref), **options)
    t_final = float(np.asarray(traj.stats["t_final"]))
    z_final = np.asarray(traj.stats["z_final"], dtype=float)
    if t_final < float(t_end) or bool(chart.outside(z_final, ref)):
        raise chart.stop_error(traj, t_final, z_final, ref)
    return traj
