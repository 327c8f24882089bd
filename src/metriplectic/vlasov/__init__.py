"""Collisional Vlasov-Poisson in 1D2V: energy-conserving particle-in-cell electrons with
cell-local Landau collisions of Maxwell molecules, Strang-split (see docs/vlasov.md).

Modules: :mod:`.pic` (grid, deposition, the energy-conserving Hamiltonian step),
:mod:`.collisions` (metric bracket, moment form, discrete-gradient collision step),
:mod:`.loading` (quiet start), :mod:`.dispersion` (Landau root, Hermite collisional mode),
:mod:`.fit` (windowed damping fit), :mod:`.simulation` (the split run), :mod:`.system` (the
plasma as a :class:`metriplectic.MetriplecticSystem`), :mod:`.report` (JSON, NetCDF, figures).
"""

from .dispersion import collisional_root, landau_root
from .fit import fit_damping
from .loading import load_anisotropic, load_landau
from .simulation import landau_damping, relaxation, run, structure_diagnostics
from .system import structure_report, vlasov_system

__all__ = ["collisional_root", "fit_damping", "landau_damping", "landau_root",
           "load_anisotropic", "load_landau", "relaxation", "run", "structure_diagnostics",
           "structure_report", "vlasov_system"]
