"""metriplectic: complete metriplectic (GENERIC) systems in JAX.

The public API is listed explicitly below; everything else is private. Importing the package does
no computation (it only switches JAX to float64, see :mod:`metriplectic._jax`).
"""

from importlib.metadata import PackageNotFoundError, version

from .brackets import (
    canonical_poisson,
    constant_tensor,
    direct_sum,
    lie_poisson,
    metric_from_energy,
    se3_structure_constants,
    so3_structure_constants,
)
from .checks import StructureReport, check_structure
from .integrate import IntegrationError, integrate
from .integrators.discrete_gradient import DiscreteGradient
from .integrators.methods import METHODS, Method, get_method
from .operators import Operator
from .state import StateLayout
from .system import MetriplecticSystem, Observable
from .trajectory import Trajectory

try:
    __version__ = version("metriplectic")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0"

__all__ = [
    "METHODS",
    "DiscreteGradient",
    "IntegrationError",
    "Method",
    "MetriplecticSystem",
    "Observable",
    "Operator",
    "StateLayout",
    "StructureReport",
    "Trajectory",
    "__version__",
    "canonical_poisson",
    "check_structure",
    "constant_tensor",
    "direct_sum",
    "get_method",
    "integrate",
    "lie_poisson",
    "metric_from_energy",
    "se3_structure_constants",
    "so3_structure_constants",
]
