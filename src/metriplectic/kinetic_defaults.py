r"""Every default of the kinetic commands (``metriplectic vlasov``, ``metriplectic landau``), in
one place: the command line and the library functions read their defaults from here.

Units of the Vlasov run: plasma frequency, thermal speed, Debye length. Why each value:

* ``particles = 1e5``, ``t_end = 20``: ``metriplectic vlasov landau-damping`` with no options
  reproduces the collisionless Landau root (measured 1.1 % in :math:`\gamma`, 0.09 % in
  :math:`\omega` at seed 0, 77 s of processor time; over three seeds gamma scatters by 4.5 %,
  which the stated error says). With ``--collisions 0.1`` (``t_end_collisional = 13``: the
  collisions raise the noise floor; the field's peaks are pi/omega = 2.4 apart, near
  t = 2.6, 5.0, 7.4, 9.8, 12.2, 14.6, and the window ends at 12.2 at the latest, so 13 keeps
  every peak that 14 kept and saves 10 of 140 steps) the scheme's mode is 1.9 %
  from the unsmoothed linearised Landau-operator mode, and the PIC run at N = 1e5 (seed 0)
  fits 1.7 % / 0.6 % from it, with stated errors of 26 % / 1.5 %, in 525 s of processor time
  (the three minutes are not met: ``docs/vlasov.md``, the seeds and the convergence study).
* ``mesh_h = 0.5``, ``mesh_h_coarse = 0.8``: the spacings of the two velocity meshes of the
  extrapolated regularised entropy. One mesh of spacing h makes the particle collision
  operator the Landau operator of the density smoothed by the mesh's quadratic B-spline
  (variance :math:`h^2/4`), whose damping rate differs from the Landau one by :math:`O(h^2)`
  (9.6 % at one mesh of 0.6, the old default); the extrapolation of the two meshes' entropies
  leaves :math:`O(h^4)`, 1.9 % at 0.5 / 0.8 (Hermite, degree 40, C = 0.1). Without collisions
  the mesh enters only the entropy diagnostic.
* ``collision_precondition = True``: the collision sweep inverts the particle-diagonal blocks
  of its Jacobian (the entropy's self term, stiff on sparsely filled tail nodes): at N = 4e4,
  one step of the default mesh, 51 -> 33 sweeps, the same state, processor time 3.62 s ->
  3.00 s (at N = 4000 it is slower, 1.37 times: ``docs/vlasov.md``).
* ``collision_state_tol = 1e-10``: the collision step's energy error and entropy deficit are
  the projections of its residual on the discrete gradients and are held to 8 eps whatever
  the state tolerance; the state itself to 1e-10 of max|v| (the particle noise is 1e-3). At
  N = 4e4, eleven in-run steps: 17-22 sweeps against 20-28 at 1e-13, processor time 0.91.
* ``cells``: :math:`M = 32` cells of :math:`2\pi/(kM)`; the charge deposit and the collision
  localisation change the linear rate at :math:`O((k\Delta x)^2)`, 0.2 % at ``k = 0.5``.
* ``dt = 0.1``: :math:`\omega_p\Delta t` well inside the implicit-midpoint contraction
  (:math:`(\omega_p\Delta t)^2/4`); the Strang splitting error is :math:`O(\Delta t^2)`.
* ``seed = 0``: the quiet start itself; ``s > 0`` its Cranley-Patterson rotation.
* ``FIT.seed_calibration*``: the particle noise of the fitted rates is larger than the fit
  residuals say (the thermal noise of the mode is absorbed into the fit); the stated errors
  are the residual errors times the ratio of the seed scatter to them (six seeds at N = 4e4,
  checked on three at N = 1e5).

The ``landau`` command's per-case cell counts and final times are those of the reference cases
of :mod:`metriplectic.landau.cases` (their accuracy is measured in ``docs/landau.md``); the
cases read them from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["FIT", "LANDAU", "RELAXATION", "VLASOV", "FitDefaults", "LandauDefaults",
           "RelaxationDefaults", "VlasovDefaults"]


@dataclass(frozen=True)
class VlasovDefaults:
    """``metriplectic vlasov landau-damping`` and :func:`metriplectic.vlasov.landau_damping`."""

    k: float = 0.5  #: wavenumber of the perturbation
    alpha: float = 0.01  #: its relative amplitude (linear regime)
    particles: int = 100000  #: N
    cells: int = 32  #: M, the grid of the field and of the collision cells
    collisions: float = 0.0  #: C of A(z) = C |z|^gamma (|z|^2 I - z z^T)
    kernel: str = "maxwell"  #: gamma = 0 (moment form); "coulomb": gamma = -3
    dt: float = 0.1  #: time step
    t_end: float = 20.0  #: final time (the fit window ends near t = 14, at the noise floor)
    #: final time with collisions (the noise floor comes sooner: the window ends at the peak
    #: near t = 12.2 at the latest, the next one, near 14.6, lies beyond t = 14 too)
    t_end_collisional: float = 13.0
    mesh_h: float = 0.5  #: velocity-mesh spacing of the regularised entropy
    #: the second, coarser spacing of the extrapolated entropy (0: one mesh, bias O(h^2));
    #: 0.5 / 0.8: the collisional mode 1.9 % from the unsmoothed Landau one (one mesh of 0.6: 9.6 %)
    mesh_h_coarse: float = 0.8
    mesh_margin: float = 1.3  #: the mesh covers margin * max|v| + 3 h
    collision_substeps: int = 1  #: collision steps per time step (refined automatically)
    collision_refinements: int = 3  #: halvings of a collision step that does not converge
    anderson_memory: int = 6  #: Anderson acceleration of the collision fixed point
    collision_maxit: int = 80  #: Picard sweeps of one collision step (at most)
    #: the collision step's state tolerance, relative to max|v| (H and S held to 8 eps
    #: whatever it is, through the residual's projections; 1e-13: 10-20 % more sweeps)
    collision_state_tol: float = 1e-10
    collision_patience: int = 4  #: sweeps without a smaller residual before a retry
    #: the collision sweep preconditioned by the particle-diagonal Jacobian blocks
    collision_precondition: bool = True
    hamiltonian_maxit: int = 60  #: fixed-point sweeps of the implicit PIC step (at most)
    hermite_degree: int = 40  #: m + n of the Hermite basis of the collisional reference
    seed: int = 0  #: Cranley-Patterson rotation of the quiet start (0: none)


@dataclass(frozen=True)
class RelaxationDefaults:
    """:func:`metriplectic.vlasov.relaxation`: homogeneous anisotropic relaxation."""

    particles: int = 4000
    cells: int = 4
    collisions: float = 0.1
    tx: float = 1.5
    ty: float = 0.5
    dt: float = 0.1
    t_end: float = 2.0


@dataclass(frozen=True)
class FitDefaults:
    """:func:`metriplectic.vlasov.fit_damping`: the window's noise-floor test."""

    tolerance: float = 0.05  #: largest departure (in log) of a peak from the earlier peaks' line
    min_peaks: int = 3  #: fewer peaks above the noise: no fit (NaN)
    #: scatter of the fit over seeds / mean residual error, without collisions
    #: (``python benchmarks/bench_vlasov_convergence.py --seeds``; docs/vlasov.md)
    seed_calibration: dict = field(default_factory=lambda: {
        "gamma": 3.1, "omega": 1.7, "seeds": 6,
        "where": "N = 4e4, M = 32, dt = 0.1, t_end = 20, C = 0 (seeds 0-5)"})
    #: the same with collisions (C = 0.1, Maxwell, the default mesh); not measured separately:
    #: the collisionless ratios (docs/vlasov.md, "Seeds")
    seed_calibration_collisional: dict = field(default_factory=lambda: {
        "gamma": 3.1, "omega": 1.7, "seeds": 6,
        "where": "N = 4e4, M = 32, dt = 0.1, t_end = 20, C = 0 (seeds 0-5; applied with "
                 "collisions too)"})


@dataclass(frozen=True)
class LandauDefaults:
    """``metriplectic landau CASE`` and :func:`metriplectic.landau.driver.simulate`."""

    method: str = "discrete-gradient"
    dt: float = 0.01
    n_save: int = 10  #: saved intervals (n_save + 1 times)
    entropy: str = "blob"
    #: cells per velocity direction, by case
    n: dict = field(default_factory=lambda: {"bkw2d": 20, "bkw3d": 10,
                                             "maxwell-anisotropic": 24,
                                             "coulomb-two-gaussians": 20})
    #: final time, by case
    t_end: dict = field(default_factory=lambda: {"bkw2d": 5.0, "bkw3d": 7.5,
                                                 "maxwell-anisotropic": 5.0,
                                                 "coulomb-two-gaussians": 10.0})


VLASOV = VlasovDefaults()
RELAXATION = RelaxationDefaults()
FIT = FitDefaults()
LANDAU = LandauDefaults()
