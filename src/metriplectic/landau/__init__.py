"""The spatially homogeneous Landau equation as a complete metriplectic particle system.

Modules: :mod:`.kernel` (the metric as a tiled pair reduction, the gamma = 0 moment path,
sharding), :mod:`.entropy` (blob and at-the-particles regularised entropies), :mod:`.cases`
(BKW 2-D/3-D, anisotropic Maxwell, Coulomb two Gaussians), :mod:`.system` (particles and the
:class:`metriplectic.MetriplecticSystem` that is integrated, in mass-weighted coordinates),
:mod:`.driver` (a run as one call of :func:`metriplectic.integrate`, and its observables),
:mod:`.plots`. See docs/landau.md.
"""

from .cases import CASES, Case, get_case
from .driver import METHODS, LandauResult, simulate
from .system import LandauProblem, landau_system, setup

__all__ = ["CASES", "METHODS", "Case", "LandauProblem", "LandauResult", "get_case",
           "landau_system", "setup", "simulate"]
