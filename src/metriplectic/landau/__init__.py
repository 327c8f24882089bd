"""The spatially homogeneous Landau equation as a complete metriplectic particle system.

Modules: :mod:`.kernel` (the metric as a tiled pair reduction, the gamma = 0 moment path,
sharding), :mod:`.entropy` (blob and at-the-particles regularised entropies), :mod:`.step`
(discrete-gradient step with Newton-Krylov, explicit diffrax methods), :mod:`.cases` (BKW 2-D/3-D,
anisotropic Maxwell, Coulomb two Gaussians), :mod:`.driver` (set-up, runs, observables),
:mod:`.system` (the :class:`metriplectic.MetriplecticSystem`), :mod:`.plots`. See docs/landau.md.
"""

from .cases import CASES, Case, get_case
from .driver import METHODS, LandauProblem, LandauResult, setup, simulate
from .system import landau_system

__all__ = ["CASES", "METHODS", "Case", "LandauProblem", "LandauResult", "get_case",
           "landau_system", "setup", "simulate"]
