r"""``metriplectic fluid PROBLEM``: the continuum fluids of :mod:`metriplectic.fluids`.

* ``sound-wave``, ``relax``: 1D compressible Navier-Stokes-Fourier (:mod:`.fluids.nsf1d`),
  state :math:`(\rho, m, \sigma)`; ``sound-wave`` is :math:`\rho = 1 + A\cos kx`, :math:`m = 0`,
  :math:`T = 1`, and reports the fitted damping rate and frequency of the density mode with
  the eigenvalues of the linearised discrete operator restricted to mode :math:`k`.
* ``taylor-green``, ``turbulence``: 2D incompressible Navier-Stokes with a heat bath
  (:mod:`.fluids.ns2d`), state :math:`(\omega, S)`.
* ``sod-box``: 1D Lagrangian Navier-Stokes-Fourier in a closed tube :math:`[0, 1]` with walls
  (:mod:`.fluids.lagrangian1d`), Sod's data on ``--cells`` equal-width cells; reports the profile
  at ``t_end`` against the exact Riemann solution (:mod:`.fluids.riemann`) and the entropy
  against its maximum at the run's mass, volume and energy.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, Any

from ._common import UsageError, did_you_mean, emit_json, finite_float, seed_int
from ._continuum import (
    add_common_options,
    check_common,
    check_diffusion,
    check_heat_capacity,
    positive_option,
)

if TYPE_CHECKING:
    import numpy as np

PROBLEMS = ("sound-wave", "relax", "taylor-green", "turbulence", "sod-box")
#: The default step of sod-box (see cli/_sod.py).
SOD_DT = 2.5e-4
#: The default step of ``sod-box --method rk4``: RK4's stability limits on the negative real
#: axis (2.785) and the imaginary axis (2.828) against the largest eigenvalues of the
#: semi-discrete operator at the default 800 cells, in the mass coordinate (cell mass m):
#: viscosity 4 mu rho / m^2, conduction 4 kappa rho / (c_v m^2), sound 2 rho c / m; largest in
#: the shocked light gas (m = 0.125/800, rho* = 0.266, c = 1.26), where the viscous limit,
#: 2.785 m^2 / (4 mu rho*) = 6.4e-5, is the smallest (conduction 1.6e-4, sound 6.5e-4). A safety
#: factor 0.62 gives 4e-5 (5000 steps to t = 0.2; docs/fluids.md, section 10).
SOD_RK4_DT = 4.0e-5
_1D = ("sound-wave", "relax")
#: The defaults of --amplitude (sound-wave) and --gamma (1D): another value given to a problem
#: that has no such parameter is refused.
_AMPLITUDE, _GAMMA = 1e-6, 1.4


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "fluid",
        help="continuum fluids: 1D Navier-Stokes-Fourier (periodic, or Lagrangian between "
        "walls), 2D Navier-Stokes with a heat bath",
        description="Runs a continuum fluid through the metriplectic engine: the discrete "
        "gradient conserves the total energy to round-off and never lets the entropy fall. "
        "PROBLEM: sound-wave, relax (1D compressible, periodic), sod-box (1D Lagrangian "
        "between walls, Sod's shock tube), taylor-green, turbulence (2D incompressible).",
    )
    p.add_argument("problem", metavar="PROBLEM", help=", ".join(PROBLEMS))
    p.add_argument("--k", type=int, default=1, help="sound-wave / taylor-green wavenumber "
                   "(default 1)")
    p.add_argument("--amplitude", type=finite_float, default=_AMPLITUDE,
                   help="sound-wave density amplitude A (default 1e-6)")
    p.add_argument("--seed", type=seed_int, default=0, help="turbulence: random seed (default 0)")
    p.add_argument("--cells", type=int, default=None,
                   help="sod-box: cells, even and >= 8 (default 800)")
    p.add_argument("--viscosity", type=finite_float, default=None,
                   help="1D: mu (default 0.02; relax 0.1; sod-box 0.001); 2D: nu (default "
                   "0.05; turbulence 0.01)")
    p.add_argument("--conductivity", type=finite_float, default=None,
                   help="1D: kappa (default 0.02; relax 0.1; sod-box 0.001)")
    p.add_argument("--gamma", type=finite_float, default=_GAMMA, help="1D: adiabatic index "
                   "(default 1.4)")
    p.add_argument("--heat-capacity", type=finite_float, default=10.0,
                   help="2D: heat capacity C of the bath (default 10)")
    add_common_options(p, grid_default=64)
    p.set_defaults(func=run)


#: The degree of the 2D discrete gradient's extrapolated start (``Picard(extrapolate=...)``):
#: quartic, 4 Picard iterations per step at 256^2 and dt = 0.005 against 5 for the quadratic
#: (docs/fluids.md, section 6).
NS2D_EXTRAPOLATE = 4

#: The Anderson memory of the 2D discrete gradient's Picard iteration: none. With the
#: Crank-Nicolson preconditioner and the quartic start the plain iteration needs as many
#: evaluations (3.32 per step against 3.25 with memory 3 over the 2000 steps of
#: ``fluid turbulence``, the same E_K(20) = 0.0949372; 3.30 against 3.33 at 256^2 and
#: dt = 0.005) without the least-squares solve over the (3, n) history, 12-17 % of the step
#: (docs/fluids.md, section 6).
NS2D_ANDERSON = 0

#: The 2D discrete gradient's state accuracy (``Picard(state_tol=...)``): its fused residual
#: solves the bath row from the energy balance at every iterate (``ns2d.picard_residual``), so
#: H is exact and S monotone at every iterate and only the vorticity is iterated, to 1e-9
#: relative per step: a thousandth of the step's local error (1.1e-6 relative at 256^2 and
#: dt = 0.005, 7.8e-6 at the default 64^2 and dt = 0.01, one step against two and four half
#: steps). The other continuum commands keep ``STATE_TOL``. 3.0-3.3 evaluations per step at
#: 256^2 and dt = 0.005 instead of 4 (docs/fluids.md, "The fused discrete-gradient residual").
NS2D_STATE_TOL = 1.0e-9

#: Per problem: viscosity, conductivity, dt, t_end, save_every (the documented defaults).
_DEFAULTS: dict[str, dict[str, Any]] = {
    "sound-wave": {"viscosity": 0.02, "conductivity": 0.02, "dt": 0.02, "t_end": 20.0,
                   "save_every": 5},
    "relax": {"viscosity": 0.1, "conductivity": 0.1, "dt": 0.02, "t_end": 150.0,
              "save_every": 50},
    "taylor-green": {"viscosity": 0.05, "dt": 0.01, "t_end": 5.0, "save_every": 10},
    "turbulence": {"viscosity": 0.01, "dt": 0.01, "t_end": 20.0, "save_every": 50},
    "sod-box": {"viscosity": 1e-3, "conductivity": 1e-3, "dt": SOD_DT, "t_end": 0.2,
                "save_every": 100},
}


def _validate(args: argparse.Namespace) -> bool:
    if args.problem not in PROBLEMS:
        raise UsageError(f"PROBLEM: expected one of {', '.join(PROBLEMS)}, got "
                         f"{args.problem!r}{did_you_mean(args.problem, PROBLEMS)}")
    if args.problem == "sod-box":
        _validate_cells(args)
    elif args.cells is not None:
        raise UsageError("--cells: only for sod-box (the other problems take --grid)")
    d = _DEFAULTS[args.problem]
    if args.problem == "sod-box" and args.method == "rk4" and args.dt is None:
        args.dt = SOD_RK4_DT  # explicit: the stability limit, not the accuracy, sets it
    for name in ("viscosity", "conductivity", "dt", "t_end", "save_every"):
        if getattr(args, name) is None:
            setattr(args, name, d.get(name))
    positive_option(args.viscosity, "--viscosity", "viscosity")
    if args.problem in (*_1D, "sod-box"):
        positive_option(args.conductivity, "--conductivity", "conductivity")
        if not args.gamma > 1:
            raise UsageError(f"--gamma: expected an adiabatic index > 1, got {args.gamma}")
    elif args.conductivity is not None:
        raise UsageError(f"--conductivity: only for the 1D problems ({', '.join(_1D)}, "
                         "sod-box)")
    elif args.gamma != _GAMMA:  # the 2D fluid is incompressible: no adiabatic index
        raise UsageError(f"--gamma: only for the 1D problems ({', '.join(_1D)}, sod-box)")
    if args.problem != "sound-wave" and args.amplitude != _AMPLITUDE:
        raise UsageError("--amplitude: only for sound-wave (the other problems' initial "
                         "states have no amplitude option)")
    positive_option(args.heat_capacity, "--heat-capacity", "heat capacity")
    if args.problem not in (*_1D, "sod-box"):
        check_heat_capacity(args.heat_capacity)
    if args.k < 1:
        raise UsageError(f"--k: expected a positive integer wavenumber, got {args.k}")
    finished = check_common(args, "fluid", grid_default=64 if args.problem in _1D else 128,
                            split=args.problem not in (*_1D, "sod-box"))
    check_diffusion([(o, v) for o, v in (("--viscosity", args.viscosity),
                                         ("--conductivity", args.conductivity)) if v is not None],
                    args.dt, (1.0 if args.problem == "sod-box" else 2 * math.pi) / args.grid)
    return finished


def _validate_cells(args: argparse.Namespace) -> None:
    if args.grid is not None:
        raise UsageError("--grid: sod-box takes --cells (cells of the Lagrangian grid)")
    if args.cells is None:
        args.cells = 800
    if args.cells < 8 or args.cells % 2:
        raise UsageError(f"--cells: expected an even number of cells >= 8 (the interface on a "
                         f"face), got {args.cells}")
    args.grid = args.cells


def _setup_1d(args: argparse.Namespace) -> Any:
    import jax.numpy as jnp
    import numpy as np

    from ..fluids import nsf1d
    from ._continuum import Setup

    n, gamma = args.grid, args.gamma
    system = nsf1d.nsf1d_system(n, gamma=gamma, mu=args.viscosity, kappa=args.conductivity)
    params = system.params
    if args.problem == "sound-wave":
        if not 2 * args.k < n:
            raise UsageError(f"--k: expected below grid/2 = {n // 2}, got {args.k}")
        if not 1e-10 <= abs(args.amplitude) < 1:  # below, the wave is lost in the rounding
            raise UsageError(f"--amplitude: expected 1e-10 <= |A| < 1 (a positive density, and "
                             f"a wave above the rounding to fit), got {args.amplitude}")
        z0 = nsf1d.sound_wave(n, A=args.amplitude, k=args.k, gamma=gamma)
    else:
        z0 = nsf1d.relax(n)
    gr = nsf1d.grid(z0)

    def kinetic(z: Any) -> Any:
        return gr.integral(0.5 * z["m"] ** 2 / z["rho"])

    def internal(z: Any) -> Any:
        return gr.integral(nsf1d.internal_energy(z["rho"], z["sigma"], params))

    series = {"kinetic_energy": kinetic, "internal_energy": internal,
              "mass": lambda z: nsf1d.mass(z), "momentum": lambda z: nsf1d.momentum(z)}

    def fields(st: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        rho = st["rho"]
        T = np.asarray(nsf1d.temperature({"rho": jnp.asarray(rho),
                                          "sigma": jnp.asarray(st["sigma"])}, params))
        return {"rho": rho, "u": st["m"] / rho, "T": T}

    extra = None
    if args.problem == "sound-wave":
        def extra(t: np.ndarray, series: Any, st: dict[str, np.ndarray]) -> dict[str, Any]:
            x = gr.x
            amp = 2.0 / n * (st["rho"] - 1.0) @ np.cos(args.k * x)
            eig = nsf1d.linear_mode_eigenvalues(system, nsf1d.uniform_state(n, gamma=gamma),
                                                args.k)
            eig = sorted(eig, key=lambda r: (round(r.imag, 9), r.real))
            return {"fit": _fit_sound(t, amp, args.amplitude, nsf1d.dispersion_roots(
                        args.k, gamma=gamma, mu=args.viscosity, kappa=args.conductivity)),
                    "eigenvalues": [[float(r.real), float(r.imag)] for r in eig],
                    "dispersion_roots": [[float(r.real), float(r.imag)] for r in
                                         nsf1d.dispersion_roots(args.k, gamma=gamma,
                                                                mu=args.viscosity,
                                                                kappa=args.conductivity)]}
    return Setup(system=system, z0=z0, dt=args.dt, t_end=args.t_end,
                 save_every=args.save_every, series=series, fields=fields, dims=("x",),
                 state_fields=("rho", "m", "sigma"), extra=extra,
                 options={"k": args.k, "amplitude": args.amplitude})


def _fit_sound(t: np.ndarray, amp: np.ndarray, A: float, roots: np.ndarray) -> dict[str, Any]:
    r"""Fit :math:`a(t) = c_0e^{\lambda_0t} + e^{\gamma t}(c_1\cos\omega t + c_2\sin\omega t)`
    (the non-oscillating entropy mode and the damped sound pair) to the density-mode amplitude
    by nonlinear least squares; the start values are the rough scales :math:`\gamma = 0`,
    :math:`\omega` from the first zero crossings of the data, :math:`\lambda_0 = 0`."""
    import numpy as np
    import scipy.optimize

    y = amp / A

    def model(tt: np.ndarray, c0: float, l0: float, c1: float, c2: float, g: float,
              w: float) -> np.ndarray:
        return c0 * np.exp(l0 * tt) + np.exp(g * tt) * (c1 * np.cos(w * tt) + c2 * np.sin(w * tt))

    sign = np.signbit(y - np.mean(y))
    crossings = t[1:][sign[1:] != sign[:-1]]
    w0 = np.pi / np.mean(np.diff(crossings)) if crossings.size > 2 else 1.0
    if t.size <= 6:  # six parameters: fewer records leave the fit undetermined
        return {"gamma": None, "omega": None, "window": [float(t[0]), float(t[-1])]}
    import warnings

    try:  # a run too short to fix six parameters: no fit, and no warning text
        with warnings.catch_warnings():
            warnings.simplefilter("error", scipy.optimize.OptimizeWarning)
            p, cov = scipy.optimize.curve_fit(model, t, y, p0=[0.0, 0.0, 1.0, 0.0, 0.0, w0],
                                              maxfev=20000)
        err = np.sqrt(np.abs(np.diag(cov)))
    except (RuntimeError, ValueError, TypeError, scipy.optimize.OptimizeWarning):
        return {"gamma": None, "omega": None, "window": [float(t[0]), float(t[-1])]}
    return {"gamma": float(p[4]), "omega": float(abs(p[5])), "gamma_error": float(err[4]),
            "omega_error": float(err[5]), "entropy_mode_rate": float(p[1]),
            "window": [float(t[0]), float(t[-1])]}


def _setup_2d(args: argparse.Namespace) -> Any:
    import numpy as np

    from ..fluids import ns2d
    from ..integrators.solvers import Picard
    from ._continuum import Setup

    n = args.grid
    system = ns2d.ns2d_system(n, nu=args.viscosity, C=args.heat_capacity)
    if args.problem == "taylor-green":
        if not 3 * args.k < n:
            raise UsageError(f"--k: expected below grid/3 = {n / 3:.4g} (the 2/3 mask), got "
                             f"{args.k}")
        z0 = ns2d.taylor_green(n, args.k)
    else:
        try:
            z0 = ns2d.random_vorticity(n, seed=args.seed)
        except ValueError as exc:
            raise UsageError(f"--grid: {exc}; give --grid 20 or more") from None
    params = system.params
    gr = ns2d.grid(z0)
    series = {"kinetic_energy": lambda z: ns2d.kinetic_energy(z),
              "internal_energy": lambda z: ns2d.bath_energy(z, params),
              "enstrophy": lambda z: ns2d.enstrophy(z)}

    def fields(st: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        phi = -np.fft.irfft2(np.fft.rfft2(st["omega"]) * _inv_k2(gr), s=(n, n))
        kx, ky = (np.asarray(a) for a in gr._odd())
        ph = np.fft.rfft2(phi)
        return {"omega": st["omega"], "u": np.fft.irfft2(1j * ky * ph, s=(n, n)),
                "v": -np.fft.irfft2(1j * kx * ph, s=(n, n))}

    solver = Picard(preconditioner=ns2d.viscous_preconditioner, anderson=NS2D_ANDERSON,
                    state_tol=NS2D_STATE_TOL, extrapolate=NS2D_EXTRAPOLATE) \
        if args.method == "dg" else None
    return Setup(system=system, z0=z0, dt=args.dt, t_end=args.t_end,
                 save_every=args.save_every, series=series, fields=fields, dims=("x", "y"),
                 state_fields=("omega", "S"), solver=solver,
                 options={"k": args.k, "seed": args.seed})


def _inv_k2(gr: Any) -> np.ndarray:
    import numpy as np

    k2 = gr.k2
    return np.where(k2 > 0, -1.0 / np.where(k2 > 0, k2, 1.0), 0.0)


def run(args: argparse.Namespace) -> int:

    finished = _validate(args)
    from ._continuum import continuum_run, report_lines

    if args.problem == "sod-box":
        from ._sod import setup_sod

        setup = setup_sod(args)
    else:
        setup = _setup_1d(args) if args.problem in _1D else _setup_2d(args)
    report = continuum_run(setup, args, "fluid", args.problem)
    if finished:
        sys.stderr.write(f"metriplectic fluid: {args.out} is already complete; nothing to "
                         "resume\n")
    if args.json:
        emit_json(report)
        return 0
    names = ("kinetic_energy", "internal_energy", "entropy") + (
        ("mass", "momentum") if args.problem in (*_1D, "sod-box") else ("enstrophy",))
    sys.stdout.write(report_lines(report, names))
    if "fit" in report and report["fit"]["gamma"] is not None:
        f = report["fit"]
        sys.stdout.write(f"  fit gamma = {f['gamma']:+.6f}  omega = {f['omega']:.6f}\n")
    if args.problem == "sod-box":
        from ._sod import summary_lines

        sys.stdout.write(summary_lines(report))
    for path in (args.out, args.plot):
        if path:
            sys.stdout.write(f"wrote {path}\n")
    return 0
