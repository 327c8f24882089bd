"""metriplectic: complete metriplectic (GENERIC) systems in JAX.

The public API is listed explicitly below; everything else is private. Importing the package does
no computation and imports nothing heavy: each public name is resolved on first use (PEP 562
module ``__getattr__``), so ``metriplectic --help`` does not pay for importing JAX.

float64 is on before anything can create an array: importing the package sets
``JAX_ENABLE_X64=1`` (read by JAX when it is imported; child processes inherit it), or, when JAX
was imported first, flips the flag at once (see :mod:`metriplectic._jax`). Without this an array
made with ``jnp`` before the first attribute access would be float32.
"""

from __future__ import annotations

import importlib
import os as _os
import sys as _sys
import types
from typing import TYPE_CHECKING, Any

if "jax" in _sys.modules:  # already imported: the flag is flipped (no computation)
    _sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    _os.environ["JAX_ENABLE_X64"] = "1"

if TYPE_CHECKING:  # the eager imports, for type checkers and readers
    from ._ensemble import integrate_ensemble
    from ._load import load
    from .attractors.system import AttractorSystem, check_attractor
    from .brackets import (
        canonical_poisson,
        constant_tensor,
        direct_sum,
        four_bracket_metric,
        kulkarni_nomizu,
        lie_poisson,
        metric_from_energy,
        se3_structure_constants,
        so3_structure_constants,
    )
    from .checks import StructureReport, check_structure
    from .control import ControlResult, simulate_control
    from .fluids.lagrangian1d import lagrangian1d_system
    from .fluids.mhd2d import mhd2d_system
    from .fluids.ns2d import ns2d_system
    from .fluids.nsf1d import nsf1d_system
    from .integrate import IntegrationError, integrate
    from .integrators.discrete_gradient import DiscreteGradient
    from .integrators.methods import METHODS, Method, get_method
    from .integrators.solvers import Newton, NewtonKrylov, Picard
    from .landau.system import landau_system
    from .operators import GradientMetric, Operator
    from .report import write_report
    from .state import StateLayout
    from .system import MetriplecticSystem, Observable, SeparableEnergy
    from .trajectory import Trajectory
    from .vlasov.system import vlasov_system

#: Public name -> the module that defines it (relative to this package).
_EXPORTS: dict[str, str] = {
    "AttractorSystem": ".attractors.system",
    "check_attractor": ".attractors.system",
    "Chart": ".chart",
    "ChartError": ".chart",
    "integrate_in_chart": ".chart",
    "canonical_poisson": ".brackets",
    "constant_tensor": ".brackets",
    "direct_sum": ".brackets",
    "four_bracket_metric": ".brackets",
    "kulkarni_nomizu": ".brackets",
    "lie_poisson": ".brackets",
    "metric_from_energy": ".brackets",
    "se3_structure_constants": ".brackets",
    "so3_structure_constants": ".brackets",
    "StructureReport": ".checks",
    "check_structure": ".checks",
    "ControlResult": ".control",
    "simulate_control": ".control",
    "IntegrationError": ".integrate",
    "integrate": ".integrate",
    "DiscreteGradient": ".integrators.discrete_gradient",
    "METHODS": ".integrators.methods",
    "Method": ".integrators.methods",
    "get_method": ".integrators.methods",
    "Newton": ".integrators.solvers",
    "NewtonKrylov": ".integrators.solvers",
    "Picard": ".integrators.solvers",
    "landau_system": ".landau.system",
    "GradientMetric": ".operators",
    "Operator": ".operators",
    "write_report": ".report",
    "StateLayout": ".state",
    "MetriplecticSystem": ".system",
    "Observable": ".system",
    "SeparableEnergy": ".system",
    "Trajectory": ".trajectory",
    "integrate_ensemble": "._ensemble",
    "load": "._load",
    "lagrangian1d_system": ".fluids.lagrangian1d",
    "mhd2d_system": ".fluids.mhd2d",
    "ns2d_system": ".fluids.ns2d",
    "nsf1d_system": ".fluids.nsf1d",
    "vlasov_system": ".vlasov.system",
}

__all__ = [
    "METHODS",
    "AttractorSystem",
    "Chart",
    "ChartError",
    "ControlResult",
    "DiscreteGradient",
    "GradientMetric",
    "IntegrationError",
    "Method",
    "MetriplecticSystem",
    "Newton",
    "NewtonKrylov",
    "Observable",
    "Operator",
    "Picard",
    "SeparableEnergy",
    "StateLayout",
    "StructureReport",
    "Trajectory",
    "__version__",
    "canonical_poisson",
    "check_attractor",
    "check_structure",
    "constant_tensor",
    "direct_sum",
    "four_bracket_metric",
    "get_method",
    "integrate",
    "integrate_ensemble",
    "integrate_in_chart",
    "kulkarni_nomizu",
    "lagrangian1d_system",
    "landau_system",
    "lie_poisson",
    "load",
    "metric_from_energy",
    "mhd2d_system",
    "ns2d_system",
    "nsf1d_system",
    "se3_structure_constants",
    "simulate_control",
    "so3_structure_constants",
    "vlasov_system",
    "write_report",
]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from ._version import version

        value: Any = version()
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # resolved once; later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """Keeps a public function from being shadowed by the submodule of the same name.

    Importing ``metriplectic.integrate`` makes the import system bind the *module* as the
    package attribute ``integrate``; with eager imports the function re-bound the name
    afterwards. Here that binding is skipped, so ``metriplectic.integrate`` stays the function
    (the module is always in ``sys.modules``).
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if (name in _EXPORTS and isinstance(value, types.ModuleType)
                and value.__name__ == f"{__name__}.{name}"):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
