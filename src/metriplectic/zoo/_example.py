"""The record every built-in example provides, shared by the tests, the docs and the CLI."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..chart import Chart
from ..system import MetriplecticSystem

__all__ = ["Example"]


@dataclass(frozen=True)
class Example:
    """A reference system with cited defaults, an initial state and (where known) its equilibrium.

    ``defaults`` lists every key a user may change (``--set key=value``): physical parameters and
    initial conditions alike. ``make(**values)`` returns ``(system, z0)``; ``equilibrium(system,
    z0)``, when given, returns the analytic final state implied by conservation of energy (and of
    any other invariant).
    """

    name: str
    description: str
    defaults: Mapping[str, Any]
    make: Callable[..., tuple[MetriplecticSystem, np.ndarray]]
    t_end: float
    dt: float
    reference: str = ""
    method: str = "dopri8"
    #: tolerances of the adaptive methods for this example (None: the driver's defaults), chosen
    #: so that the defaults hold the energy to 1e-10 relative or better
    rtol: float | None = None
    atol: float | None = None
    equilibrium: Callable[[MetriplecticSystem, np.ndarray], np.ndarray] | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    #: the coordinate chart of the state, when it is singular somewhere: runs stop at its edge
    #: with the chart's error (see :mod:`metriplectic.chart`)
    chart: Chart | None = None
    #: whether S is a Casimir of J (:math:`J\nabla S = 0`); when not, the discrete-gradient
    #: scheme runs in its Strang-split form (``DiscreteGradient(split=True)``)
    entropy_casimir: bool = True
    #: quantities computed from the saved states ``(..., n)`` and kept in the trajectory's
    #: ``extras`` (hence in its JSON and its files)
    derived: Mapping[str, Callable[[np.ndarray], np.ndarray]] = field(default_factory=dict)
    #: the same body in other coordinates: ``--coordinates`` value -> example name, this
    #: example's own coordinates included (empty: one set of coordinates)
    coordinates: Mapping[str, str] = field(default_factory=dict)
    #: command-line options that set the parameter of the same name (``--inertia 10 5 1``)
    options: tuple[str, ...] = ()
    #: parameters repeated in the JSON output as the user gave them (the system may store
    #: others), and JSON keys that repeat another key (``{"L": "state"}``) when absent
    json_params: tuple[str, ...] = ()
    json_aliases: Mapping[str, str] = field(default_factory=dict)

    def build(self, **overrides: Any) -> tuple[MetriplecticSystem, np.ndarray]:
        """Build with defaults changed by ``overrides``; unknown keys list the valid ones."""
        unknown = sorted(set(overrides) - set(self.defaults))
        if unknown:
            raise KeyError(
                f"unknown parameter(s) {unknown} for example {self.name!r}; "
                f"valid: {sorted(self.defaults)}"
            )
        values = {**self.defaults, **overrides}
        for key, value in values.items():
            arr = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{key}: expected a finite value; got {value!r}")
        return self.make(**values)

    def values(self, **overrides: Any) -> dict[str, Any]:
        """The parameter values a :meth:`build` with ``overrides`` uses."""
        return {**self.defaults, **overrides}

    def configure(self, method: Any) -> Any:
        """The method this example runs for ``method``: the discrete-gradient scheme in its
        Strang-split form when S is not a Casimir (:attr:`entropy_casimir`)."""
        if self.entropy_casimir:
            return method
        from ..integrators.discrete_gradient import DiscreteGradient
        from ..integrators.methods import get_method

        if isinstance(method, DiscreteGradient):
            return DiscreteGradient(**(method.options() | {"split": True}))
        if isinstance(method, str) and get_method(method).family == "discrete-gradient":
            return DiscreteGradient(split=True)
        return method

    def integrate(self, system: MetriplecticSystem, z0: Any, t_end: float, *,
                  method: Any = None, **options: Any) -> Any:
        """Integrate one of this example's systems as the example declares: its default method,
        the split scheme when S is not a Casimir, inside its :attr:`chart` (one state only),
        and its :attr:`derived` quantities in ``extras``. ``options`` go to
        :func:`metriplectic.integrate`."""
        from ..integrate import integrate

        method = self.configure(self.method if method is None else method)
        if self.chart is not None:
            from ..chart import integrate_in_chart

            traj = integrate_in_chart(system, z0, t_end, self.chart, method=method, **options)
        else:
            traj = integrate(system, z0, t_end, method=method, **options)
        for key, fn in self.derived.items():
            traj.extras[key] = np.asarray(fn(np.asarray(traj.z)))
        return traj


def positive(name: str, value: Any) -> float:
    """A strictly positive finite float, or a one-line ValueError naming ``name``."""
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name}: expected a positive finite number; got {value!r}")
    return v
