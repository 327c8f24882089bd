r"""What ``metriplectic fluid`` and ``metriplectic mhd`` share: the options, their validation, the
segmented and checkpointed run through :func:`metriplectic.integrate`, the JSON report, the
NetCDF file and the plots.

A run steps :math:`N = t_\mathrm{end}/\Delta t` fixed steps and saves every ``--save-every``
:math:`K` steps, :math:`N/K + 1` records. ``--method dg`` is the discrete-gradient scheme
(energy exact, entropy non-decreasing at every step; the metric through
:class:`~metriplectic.GradientMetric`, the energy separable where the system declares it), with
Picard iteration preconditioned by the Crank-Nicolson inverse of the linear dissipation where
the module offers one (:func:`metriplectic.fluids.ns2d.viscous_preconditioner`), Anderson
memory 3 (none for the 2D fluid, :data:`metriplectic.cli.fluid.NS2D_ANDERSON`), each step
started from the quadratic extrapolation of the last two and accepted when energy and
entropy are exact to round-off and the state to :data:`STATE_TOL`, else the engine's default
solver; ``--method rk4`` is classical RK4 (:func:`classical_rk4`) at the same fixed step. The
records are integrated in equal segments (one compiled program for all of them), and after
each segment ``--out`` is rewritten atomically as a checkpoint (``complete = 0``), so that
``--resume`` continues a killed run from its last record, bit for bit for either method.
``wall_time_s`` counts the stepping only: the program is compiled first by a run of one step
per record.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ._common import (
    UsageError,
    check_existing_out,
    check_fixed_steps,
    check_out_dir,
    check_out_file,
)

if TYPE_CHECKING:
    import numpy as np

__all__ = ["STATE_TOL", "Setup", "add_common_options", "check_common", "continuum_run",
           "positive_option",
           "report_lines"]

#: Checkpoints per run (the records are split into about this many equal segments).
_SEGMENTS = 8
#: The state accuracy of a discrete-gradient step (Picard's ``state_tol``): energy and entropy
#: are held to round-off through the residual's projections on the discrete gradients, the
#: state to 1e-10 relative per step, a thousandth of the step's truncation error at the
#: default steps and a hundred times the residual floor of a 256^2 grid (1e-12).
STATE_TOL = 1.0e-10


def add_common_options(p: argparse.ArgumentParser, *, grid_default: int) -> None:
    """The options every continuum command has (after its own physical parameters)."""
    from ._common import finite_float, positive_int

    p.add_argument("--grid", type=int, default=None,
                   help=f"grid points per direction, even and >= 8 (default {grid_default})")
    p.add_argument("--dt", type=finite_float, default=None, help="time step (default: the "
                   "problem's)")
    p.add_argument("--t-end", type=finite_float, default=None,
                   help="final time (default: the problem's)")
    p.add_argument("--method", default="dg", choices=("dg", "rk4"),
                   help="dg: discrete gradient, energy exact and entropy monotone (default); "
                   "rk4: classical explicit Runge-Kutta at the same fixed step")
    p.add_argument("--save-every", type=positive_int, default=None,
                   help="steps between saved records (default: the problem's)")
    p.add_argument("--devices", type=positive_int, default=1,
                   help="2D problems: split the fields' rows over this many JAX devices, "
                   "slab-decomposed FFTs with one all-to-all per transform "
                   "(default 1; on a CPU host XLA_FLAGS=--xla_force_host_platform_device_count=N "
                   "makes N); must divide --grid")
    p.add_argument("--json", action="store_true", help="print the series as one JSON object")
    p.add_argument("--out", metavar="FILE", help="write fields and series to FILE.nc (NetCDF, "
                   "checkpointed as the run goes)")
    p.add_argument("--resume", action="store_true",
                   help="continue the unfinished --out FILE.nc of the same command (a finished "
                   "one is left as it is)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--plot", metavar="DIR", help="write the figures into the folder DIR: "
                   "series.png (energy exchange, relative energy error, S - S(0)) and field.png")


def positive_option(value: float, option: str, what: str) -> float:
    """``value`` when finite and > 0, else a one-line usage error."""
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option}: expected a positive {what}, got {value}")
    return value


#: The largest diffusion number (coefficient x dt / dx^2) a run takes: far beyond, the implicit
#: step's residual is lost in float64 rounding and its Newton iterates overflow (1e300 did).
MAX_DIFFUSION = 1e6


def check_diffusion(options: list[tuple[str, float]], dt: float, dx: float) -> None:
    """Refuse, naming the option, a transport coefficient whose diffusion number is above
    :data:`MAX_DIFFUSION`."""
    for option, value in options:
        number = value * dt / dx**2
        if not number <= MAX_DIFFUSION:
            raise UsageError(f"{option}: the diffusion number {option[2:]} x dt / dx^2 = "
                             f"{number:.3g} is above {MAX_DIFFUSION:g}; choose {option} <= "
                             f"{MAX_DIFFUSION * dx**2 / dt:.3g} or a smaller --dt")


#: The largest bath heat capacity of the 2D problems: the bath's energy C T (T = 1 at the start)
#: is part of H, so above this the flow's O(1) energy exchange falls below H's rounding
#: (C x 2.2e-16 > 2e-8; 1e308 stalled the Picard iteration, 1e300 hid the heating).
MAX_HEAT_CAPACITY = 1e8
#: The largest Courant number |V| dt / dx of a speed option (a flow amplitude, an Alfven speed
#: B0): as :data:`MAX_DIFFUSION`, beyond it the implicit step is far outside what it resolves.
MAX_COURANT = 1e6


def check_heat_capacity(value: float) -> None:
    """Refuse a bath heat capacity outside (0, :data:`MAX_HEAT_CAPACITY`]."""
    positive_option(value, "--heat-capacity", "heat capacity")
    if value > MAX_HEAT_CAPACITY:
        raise UsageError(f"--heat-capacity: expected C <= {MAX_HEAT_CAPACITY:g} (the bath's "
                         f"energy C would hide the flow's energy below float64 rounding), got "
                         f"{value:g}")


def check_courant(option: str, speed: float, dt: float, dx: float) -> None:
    """Refuse, naming the option, a speed whose Courant number is above :data:`MAX_COURANT`."""
    number = abs(speed) * dt / dx
    if not number <= MAX_COURANT:
        raise UsageError(f"{option}: the Courant number |{option[2:]}| x dt / dx = {number:.3g} "
                         f"is above {MAX_COURANT:g}; choose |{option}| <= "
                         f"{MAX_COURANT * dx / dt:.3g} or a smaller --dt")


@dataclass
class Setup:
    """One continuum run: the system, its initial state and what is reported.

    ``series``: ``{name: fn(z) -> ()}`` of the structured state (JAX), saved at every record;
    ``fields``: ``fn(states) -> {name: (T, n...)}`` of the saved structured states (NumPy);
    ``state_fields``: the state's own component names (stored, so that a resume is exact);
    ``extra``: ``fn(t, series, fields) -> dict`` added to the report (fits, closed forms);
    ``field_dims``: dims of the fields not on ``dims`` (a staggered velocity);
    ``plot``: ``fn(report, states, folder)`` drawing ``field.png`` in place of the default.
    """

    system: Any
    z0: dict[str, Any]
    dt: float
    t_end: float
    save_every: int
    series: dict[str, Callable[[Any], Any]]
    fields: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]
    dims: tuple[str, ...]
    state_fields: tuple[str, ...]
    solver: Any = None
    extra: Callable[..., dict[str, Any]] | None = None
    options: dict[str, Any] = field(default_factory=dict)
    field_dims: dict[str, tuple[str, ...]] = field(default_factory=dict)
    plot: Callable[..., None] | None = None


def check_common(args: argparse.Namespace, command: str, *, grid_default: int,
                 split: bool = True) -> bool:
    """Validate the shared options (one line, exit 2); True when --resume finds --out
    finished. ``split``: whether the problem's fields may be split over ``--devices``."""
    import jax

    if args.grid is None:
        args.grid = grid_default
    if args.grid < 8 or args.grid % 2:
        raise UsageError(f"--grid: expected an even number of points >= 8, got {args.grid}")
    if args.devices > 1 and not split:
        raise UsageError(f"--devices: only the 2D problems split their fields over devices; "
                         f"give --devices 1, got {args.devices}")
    if args.grid % args.devices:
        raise UsageError(f"--devices: the grid {args.grid} must be divisible by the number of "
                         f"devices (its rows are split evenly), got {args.devices}")
    available = jax.device_count()
    if args.devices > available:
        raise UsageError(f"--devices: expected at most the {available} available device(s), "
                         f"got {args.devices}")
    if args.resume and not args.out:
        raise UsageError("--resume: needs --out F.nc (the checkpoint to continue)")
    check_out_file(args.out)
    check_out_dir(args.plot, "--plot")
    if args.resume and args.force:
        raise UsageError("--force: not with --resume (resume keeps the file, force replaces it)")
    return check_existing_out(args.out, command, resume=args.resume, force=args.force)


def steps_and_records(dt: float, t_end: float, save_every: int) -> tuple[int, int]:
    """``(steps, records - 1)``: ``t_end/dt`` must be an integer multiple of ``save_every``."""
    positive_option(dt, "--dt", "time step")
    positive_option(t_end, "--t-end", "final time")
    check_fixed_steps(t_end, dt)
    ratio = t_end / dt
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > 1e-9 * max(1.0, ratio):
        raise UsageError(f"--dt: expected t_end/dt to be a whole number of steps, got "
                         f"{t_end:g}/{dt:g} = {ratio:.6g}")
    if steps % save_every:
        raise UsageError(f"--save-every: expected a divisor of the {steps} steps, got "
                         f"{save_every}")
    return steps, steps // save_every


def classical_rk4(system: Any = None) -> Any:
    r"""The classical fourth-order Runge-Kutta method as a :class:`diffrax.AbstractERK` (diffrax
    ships no classical RK4): tableau :math:`c = (\tfrac12, \tfrac12, 1)`,
    :math:`b = (\tfrac16, \tfrac13, \tfrac13, \tfrac16)`, no error estimate (fixed step only),
    linear interpolation between step ends (saves fall on step ends). One instance, so that
    every run shares its compiled programs.

    For a ``system`` with the hook ``spectral_terms()`` (``(forward, field, inverse)``: the
    field in linearly transformed variables, e.g. :func:`metriplectic.fluids.ns2d.spectral_terms`)
    the same method stepped in those variables (:func:`_transformed_rk4`)."""
    if system is not None and hasattr(system, "spectral_terms"):
        return _transformed_rk4()
    return _tableau_rk4()


@functools.lru_cache(maxsize=1)
def _step_end_linear() -> Any:
    import diffrax

    class _StepEndLinear(diffrax.LocalLinearInterpolation):
        def __init__(self, *, t0: Any, t1: Any, y0: Any, y1: Any, k: Any = None) -> None:
            self.t0, self.t1, self.y0, self.y1 = t0, t1, y0, y1

    return _StepEndLinear


@functools.lru_cache(maxsize=1)
def _transformed_rk4() -> Any:
    r"""Classical RK4 in the variables of the system's ``spectral_terms()`` hook: with
    :math:`\hat y = T y` (``forward``), :math:`\hat f = T f T^{-1}` (``field``),
    :math:`k_1 = \hat f(\hat y_0)`, :math:`k_2 = \hat f(\hat y_0 + \tfrac h2 k_1)`,
    :math:`k_3 = \hat f(\hat y_0 + \tfrac h2 k_2)`, :math:`k_4 = \hat f(\hat y_0 + hk_3)`,
    :math:`\hat y_1 = \hat y_0 + \tfrac h6(k_1 + 2k_2 + 2k_3 + k_4)`: the tableau method of
    :func:`classical_rk4` to round-off, as Runge-Kutta methods commute with linear changes of
    variables. The system reaches the step as the term's ``args`` (what
    :func:`metriplectic.integrate` passes), so one instance serves every system with the hook.

    The driver integrates :math:`\hat y` itself (the solver hook ``state_variables``: it maps
    :math:`y_0` in once and applies ``inverse`` only to the rows it saves, and linear
    interpolation commutes with :math:`T^{-1}`), so a step costs the four field evaluations
    alone; stepped on :math:`y` (``variables=False``, the instance this function returns), each
    step maps in and back (:math:`y_1 = T^{-1}\hat y_1`)."""
    from typing import ClassVar

    import diffrax
    import equinox as eqx
    import jax

    def axpy(a: Any, x: Any, y: Any) -> Any:
        return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)

    class TransformedRK4(diffrax.AbstractSolver):
        variables: bool = eqx.field(static=True, default=False)  # y is the transformed state
        term_structure: ClassVar = diffrax.AbstractTerm
        interpolation_cls: ClassVar = _step_end_linear()

        def order(self, terms: Any) -> int:
            return 4

        def state_variables(self, args: Any) -> tuple[Any, Any, Any, Any]:
            """``(solver, vector_field, forward, inverse)``: this method stepping the
            transformed state (complex leaves as real pairs, :func:`_real_variables`), the
            term's field there, and the maps the driver applies to the initial state and to
            each saved row."""
            forward, _, inverse = _real_variables(args)
            return TransformedRK4(variables=True), _variables_rhs, forward, inverse

        def init(self, terms: Any, t0: Any, t1: Any, y0: Any, args: Any) -> None:
            return None

        def step(self, terms: Any, t0: Any, t1: Any, y0: Any, args: Any, solver_state: Any,
                 made_jump: Any) -> tuple:
            forward, field, inverse = (_real_variables(args) if self.variables
                                       else args.spectral_terms())
            h = t1 - t0
            yh = y0 if self.variables else forward(y0)
            k1 = field(yh)
            k2 = field(axpy(0.5 * h, k1, yh))
            k3 = field(axpy(0.5 * h, k2, yh))
            k4 = field(axpy(h, k3, yh))
            incr = jax.tree_util.tree_map(lambda a, b, c, d: a + 2 * b + 2 * c + d,
                                          k1, k2, k3, k4)
            y1 = axpy(h / 6, incr, yh)
            if not self.variables:
                y1 = inverse(y1).astype(y0.dtype)
            return y1, None, {"y0": y0, "y1": y1}, None, diffrax.RESULTS.successful

        def func(self, terms: Any, t0: Any, y0: Any, args: Any) -> Any:
            return terms.vf(t0, y0, args)

    return TransformedRK4()


def _real_variables(system: Any) -> tuple[Any, Any, Any]:
    """``system.spectral_terms()`` with every complex leaf of the transformed state stored as
    the stack of its real and imaginary parts (diffrax's loop and interpolation on real
    arrays; the field merges and splits them, elementwise)."""
    import jax
    import jax.numpy as jnp

    forward, field, inverse = system.spectral_terms()
    shapes = jax.eval_shape(forward, jax.ShapeDtypeStruct((system.dim,), jnp.float64))
    kinds = jax.tree_util.tree_map(lambda a: bool(jnp.iscomplexobj(a)), shapes)

    def split(tree: Any) -> Any:
        return jax.tree_util.tree_map(lambda x, c: jnp.stack([x.real, x.imag]) if c else x,
                                      tree, kinds)

    def merge(tree: Any) -> Any:
        return jax.tree_util.tree_map(lambda x, c: jax.lax.complex(x[0], x[1]) if c else x,
                                      tree, kinds)

    return (lambda y: split(forward(y)), lambda y: split(field(merge(y))),
            lambda y: inverse(merge(y)))


def _variables_rhs(t: Any, y: Any, system: Any) -> Any:
    # the term's field on the transformed state (module-level: one compiled program per system
    # functions, as the driver's own field)
    return _real_variables(system)[1](y)


@functools.lru_cache(maxsize=1)
def _tableau_rk4() -> Any:
    import numpy as np
    from diffrax._solver.runge_kutta import AbstractERK, ButcherTableau

    _StepEndLinear = _step_end_linear()

    class ClassicalRK4(AbstractERK):
        tableau = ButcherTableau(
            a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
            b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]), b_error=np.zeros(4),
            c=np.array([0.5, 0.5, 1.0]))
        interpolation_cls = _StepEndLinear

        def order(self, terms: Any) -> int:
            return 4

    return ClassicalRK4()


def _segment_rows(rows: int) -> int:
    """The largest divisor of ``rows`` not above ``ceil(rows / _SEGMENTS)``."""
    target = max(1, math.ceil(rows / _SEGMENTS))
    return max(d for d in range(1, target + 1) if rows % d == 0)


def _integrate(setup: Setup, method: str, z: Any, t0: float, rows: int, save_every: int) -> Any:
    from ..integrate import integrate

    kwargs: dict[str, Any] = {}
    if method == "dg":
        kwargs.update(method="discrete-gradient", solver=setup.solver)
    else:
        kwargs.update(method=classical_rk4(setup.system), adaptive=False)
    system = setup.system
    return integrate(system, system.ravel(z), t0 + rows * save_every * setup.dt, t0=t0,
                     dt=setup.dt, n_save=rows, observables=setup.series, **kwargs)


def _dataset(setup: Setup, t: np.ndarray, states: dict[str, np.ndarray],
             series: dict[str, np.ndarray], record: dict[str, Any]) -> Any:
    import numpy as np
    import xarray as xr

    data: dict[str, Any] = {}
    for name, arr in {**setup.fields(states), **states}.items():
        arr = np.asarray(arr)
        if name in setup.field_dims:
            data[name] = (("t", *setup.field_dims[name]), arr)
        elif arr.ndim == 1 + len(setup.dims):
            data[name] = (("t", *setup.dims), arr)
        else:  # a scalar component such as the bath entropy, shape (T, 1)
            data[name] = (("t", *(f"{name}_{i}" for i in range(arr.ndim - 1))), arr)
    for name, arr in series.items():
        data[name] = (("t",), np.asarray(arr))
    return xr.Dataset(data, coords={"t": t}, attrs={"command": record["command"]})


def continuum_run(setup: Setup, args: argparse.Namespace, command: str,
                  problem: str) -> dict[str, Any]:
    """Run ``setup`` in checkpointed segments; the report of the whole run. With
    ``--devices N > 1`` everything is traced under the mesh of :func:`_device_mesh`."""
    with _device_mesh(args.devices):
        return _continuum_run(setup, args, command, problem)


@contextlib.contextmanager
def _device_mesh(n_devices: int) -> Iterator[None]:
    """The context of a run: with ``--devices N > 1`` the mesh of
    :func:`metriplectic.fields.parallel.mesh`, under which the 2D grids' transforms split the
    fields' rows over the devices (:mod:`metriplectic.fields.parallel`)."""
    if n_devices == 1:
        yield
        return
    import jax

    from ..fields import parallel

    with jax.set_mesh(parallel.mesh(n_devices)):
        yield


def _continuum_run(setup: Setup, args: argparse.Namespace, command: str,
                   problem: str) -> dict[str, Any]:
    import numpy as np

    from ..checkpoint import CheckpointError, read_partial, write_partial

    steps, rows = steps_and_records(setup.dt, setup.t_end, setup.save_every)
    system = setup.system
    record = {"command": command, "problem": problem, "method": args.method,
              "grid": args.grid, "dt": setup.dt, "t_end": setup.t_end,
              "save_every": setup.save_every, "params": _params(system), **setup.options}
    keys = ("energy", "entropy", *setup.series)
    t_all: list[np.ndarray] = [np.array([0.0])]
    st_all: dict[str, list[np.ndarray]] = {k: [np.asarray(setup.z0[k])[None]]
                                           for k in setup.state_fields}
    se_all: dict[str, list[np.ndarray]] = {}
    z = setup.z0
    done = 0
    if args.resume and args.out:
        import os

        if os.path.isfile(args.out):
            try:
                ds, _ = read_partial(args.out, record)
            except CheckpointError as exc:
                raise UsageError(str(exc)) from None
            t_all = [np.asarray(ds["t"].values)]
            st_all = {k: [np.asarray(ds[k].values)] for k in setup.state_fields}
            se_all = {k: [np.asarray(ds[k].values)] for k in keys}
            done = len(t_all[0]) - 1
            z = {k: st_all[k][0][-1] for k in setup.state_fields}
    seg = _segment_rows(rows)
    if done < rows:  # compile once (one step per record, the same program), not timed
        _integrate(setup, args.method, z, done * setup.save_every * setup.dt, seg, 1)
    wall = 0.0
    stats: list[dict[str, Any]] = []
    while done < rows:
        t0 = done * setup.save_every * setup.dt
        start = time.perf_counter()
        traj = _integrate(setup, args.method, z, t0, seg, setup.save_every)
        wall += time.perf_counter() - start
        if not np.all(np.isfinite(np.asarray(traj.energy))):
            raise UsageError(f"--dt: the run blew up near t = {t0:g} (non-finite energy); "
                             f"give a smaller --dt (now {setup.dt:g})")
        stats.append(dict(traj.stats))
        zs = [system.unravel(zz) for zz in np.asarray(traj.z)[1:]]
        t_all.append(np.asarray(traj.t)[1:])
        for k in setup.state_fields:
            st_all[k].append(np.stack([np.asarray(s[k]) for s in zs]))
        first = {"energy": np.asarray(traj.energy), "entropy": np.asarray(traj.entropy),
                 **{k: np.asarray(traj.observables[k]) for k in setup.series}}
        for k in keys:
            se_all.setdefault(k, [first[k][:1]]).append(first[k][1:])
        z = zs[-1]
        done += seg
        if args.out:
            write_partial(args.out, _dataset(
                setup, np.concatenate(t_all), {k: np.concatenate(v) for k, v in st_all.items()},
                {k: np.concatenate(v) for k, v in se_all.items()}, record), record,
                complete=done >= rows)
    t = np.concatenate(t_all)
    states = {k: np.concatenate(v) for k, v in st_all.items()}
    series = {k: np.concatenate(v) for k, v in se_all.items()}
    report: dict[str, Any] = {"problem": problem, "method": args.method, "t": t,
                              **{k: series[k] for k in keys}, "steps": steps,
                              "wall_time_s": wall, "grid": args.grid, "dt": setup.dt,
                              "save_every": setup.save_every, "params": _params(system)}
    if stats and args.method == "dg":
        report["solver"] = {"name": stats[-1].get("solver"),
                            "iterations_mean": float(np.mean([s.get("iterations_mean", 0)
                                                              for s in stats])),
                            "iterations_max": int(max(s.get("iterations_max", 0)
                                                      for s in stats))}
    if setup.extra is not None:
        report.update(setup.extra(t, series, states))
    if args.plot:
        _plots(setup, report, states, args.plot)
    return report


def _plots(setup: Setup, report: dict[str, Any], states: dict[str, np.ndarray],
           folder: str) -> None:
    """``series.png`` (energy exchange, relative energy error, S - S(0)) and ``field.png`` (the
    first field at the last record). The equations are dimensionless (box of side 2 pi), so
    every axis says ``[dimensionless]``; the titles carry the problem, grid, step, method and
    parameters."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt

    from .._plotting import floored, plain_formatter, plain_ticks
    from ..io import atomic_path

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    t = report["t"]
    params = ", ".join(f"{k} = {v:g}" for k, v in report.get("params", {}).items())
    title = (f"{report['problem']}: grid = {report['grid']}, dt = {report['dt']:g}, "
             f"{report['method']}" + (f"\n{params}" if params else ""))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for name in report:
        if name.endswith("energy") and name != "energy":
            e = np.asarray(report[name])
            axes[0].plot(t, e - e[0], label=name)
    axes[0].set_xlabel("t [dimensionless]")
    axes[0].set_ylabel("E - E(0) of each part [dimensionless]")
    axes[0].set_title("energy exchange", fontsize=10)
    axes[0].legend(fontsize=8)
    H = np.asarray(report["energy"])
    err, note = floored(np.abs(H - H[0]) / abs(H[0]))
    axes[1].semilogy(t, err, label="|H - H0| / |H0|" + note)
    axes[1].axhline(np.finfo(float).eps, color="k", lw=0.5, ls=":", label="machine eps")
    axes[1].set_xlabel("t [dimensionless]")
    axes[1].set_ylabel("relative energy error [dimensionless]")
    axes[1].set_title("total energy", fontsize=10)
    axes[1].legend(fontsize=7)
    if "entropy" in report:
        S = np.asarray(report["entropy"])
        axes[2].plot(t, S - S[0])
        axes[2].set_title("entropy production", fontsize=10)
    axes[2].set_xlabel("t [dimensionless]")
    axes[2].set_ylabel("S - S(0) [dimensionless]")
    fig.suptitle(title, fontsize=10)
    plain_ticks(fig)
    fig.tight_layout()
    with atomic_path(out / "series.png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    if setup.plot is not None:
        setup.plot(report, states, out)
        return
    fields = setup.fields({k: v[-1:] for k, v in states.items()})
    name, arr = next(iter(fields.items()))
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    if arr.ndim == 3:
        im = ax.imshow(arr[-1].T, origin="lower", extent=(0, 2 * np.pi, 0, 2 * np.pi))
        fig.colorbar(im, ax=ax, label=f"{name} [dimensionless]", format=plain_formatter())
        ax.set_ylabel("y [dimensionless]")
        what = name
    else:  # a perturbation of a uniform state: the deviation from the mean
        f = np.asarray(arr[-1])
        ax.plot(np.linspace(0, 2 * np.pi, f.shape[-1], endpoint=False), f - f.mean())
        ax.set_ylabel(f"{name} - mean({name}) [dimensionless]")
        what = f"{name} - mean({name}), mean {f.mean():.10g}"
    ax.set_xlabel("x [dimensionless]")
    ax.set_title(f"{what} at t = {t[-1]:g}\n{title}", fontsize=8)
    plain_ticks(fig)
    fig.tight_layout()
    with atomic_path(out / "field.png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def report_lines(report: dict[str, Any], names: tuple[str, ...]) -> str:
    """The text summary: first and last values of ``names`` and the energy error."""
    import numpy as np

    H = np.asarray(report["energy"])
    err = float(np.max(np.abs(H - H[0])) / abs(H[0])) if H.size else float("nan")
    lines = [f"{report['problem']}: grid {report['grid']}, dt {report['dt']:g}, "
             f"{report['steps']} steps ({report['method']}), {report['wall_time_s']:.2f} s"]
    for name in names:
        v = np.asarray(report[name])
        if v.size:
            lines.append(f"  {name:26s} {v[0]: .10e} -> {v[-1]: .10e}")
    lines.append(f"  max |H - H0|/|H0|          {err:.2e}")
    return "\n".join(lines) + "\n"


def _params(system: Any) -> dict[str, float]:
    import numpy as np

    return {k: float(np.asarray(v)) for k, v in system.params.items() if np.ndim(v) == 0}
