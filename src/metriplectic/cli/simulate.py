"""``metriplectic simulate NAME``: integrate a built-in example and print or save the trajectory."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ._common import (
    UsageError,
    check_out_file,
    emit_json,
    finite_float,
    positive_float,
    positive_int,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="integrate a built-in system",
        description="Integrate a built-in system (see `metriplectic examples`) and print the "
        "trajectory as JSON (--json) or save it as NetCDF/CSV (--out).",
    )
    p.add_argument("name", metavar="NAME", help="a built-in example, e.g. rigid-body")
    p.add_argument("--t-end", type=positive_float, help="final time (default: the example's)")
    p.add_argument("--method", default=None,
                   help="dopri8 (default), tsit5, dopri5, kvaerno5, discrete-gradient")
    p.add_argument("--dt", type=positive_float,
                   help="fixed step of the discrete-gradient scheme (initial step otherwise)")
    p.add_argument("--rtol", type=positive_float, help="relative tolerance (adaptive methods)")
    p.add_argument("--atol", type=positive_float, help="absolute tolerance (adaptive methods)")
    p.add_argument("--n-save", type=positive_int, default=None,
                   help="save N+1 equally spaced times from 0 to t-end inclusive (default 1000; "
                   "discrete-gradient: the largest divisor of its step count up to 1000)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change a parameter of the example (repeatable); vectors as a,b,c")
    p.add_argument("--json", action="store_true", help="print the trajectory as JSON on stdout")
    p.add_argument("--out", help="save to FILE.nc (NetCDF, checkpointed as the run goes) or "
                   "FILE.csv")
    p.add_argument("--resume", action="store_true",
                   help="continue the incomplete FILE.nc of an interrupted run of the same "
                   "command")
    rb = p.add_argument_group("rigid-body options")
    rb.add_argument("--inertia", type=positive_float, nargs=3, metavar=("I1", "I2", "I3"))
    rb.add_argument("--gain", type=finite_float, help="servo gain 2kC'(L^2) (default 0.1)")
    rb.add_argument("--L0", type=finite_float, nargs=3, metavar=("A", "B", "C"))
    rb.add_argument("--coordinates", choices=("L", "euler"), default="L",
                    help="L: angular momentum (default); euler: Euler angles and momenta")
    rb.add_argument("--chi0", type=finite_float, nargs=3, metavar=("A", "B", "C"),
                    help="initial Euler angles (theta, phi, psi) with --coordinates euler")
    p.set_defaults(func=run)


def parse_set(items: list[str]) -> dict[str, Any]:
    """Parse ``key=value`` pairs; vector values are comma-separated."""
    import numpy as np

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set: expected KEY=VALUE; got {item!r}")
        try:
            parts = [float(v) for v in value.replace(",", " ").split()]
        except ValueError:
            raise UsageError(
                f"--set {key}: expected a number or a list a,b,c; got {value!r}"
            ) from None
        if not parts:
            raise UsageError(f"--set {key}: missing value")
        if not all(np.isfinite(parts)):
            raise UsageError(f"--set {key}: expected finite numbers; got {value!r}")
        out[key] = parts[0] if len(parts) == 1 else tuple(parts)
    return out


def run(args: argparse.Namespace) -> int:
    from ..integrate import integrate
    from ..integrators.methods import get_method
    from ..zoo import get_example

    check_out_file(args.out, suffixes=(".nc", ".csv"))  # before any work, naming --out
    try:
        ex = get_example(args.name)
    except KeyError as exc:
        raise UsageError(f"NAME: {exc.args[0]}") from None
    overrides = parse_set(args.set)
    is_rb = ex.name == "rigid-body"
    if not is_rb:
        used = [f for f in ("inertia", "gain", "L0", "chi0") if getattr(args, f) is not None]
        if used or args.coordinates != "L":
            raise UsageError(f"--{used[0] if used else 'coordinates'}: only for rigid-body; "
                             f"use --set KEY=VALUE for {ex.name}, valid keys {sorted(ex.defaults)}")
    else:
        for key in ("inertia", "gain", "L0"):
            if getattr(args, key) is not None:
                overrides[key] = getattr(args, key)
        if args.chi0 is not None and args.coordinates != "euler":
            raise UsageError("--chi0: only with --coordinates euler")
    saved = False
    method = args.method or ex.method
    info = get_method(method)
    dt = args.dt
    if info.family == "discrete-gradient" and dt is None:
        dt = ex.dt
    t_end = args.t_end if args.t_end is not None else ex.t_end
    rtol = args.rtol if args.rtol is not None else ex.rtol
    atol = args.atol if args.atol is not None else ex.atol
    if is_rb and args.coordinates == "euler":
        from ..zoo import rigid_body_euler as rbe

        inertia = overrides.get("inertia", ex.defaults["inertia"])
        gain = overrides.get("gain", ex.defaults["gain"])
        L0 = overrides.get("L0", ex.defaults["L0"])
        chi0 = args.chi0 if args.chi0 is not None else rbe.DEFAULT_CHI0
        system, z0 = rbe.make_euler(inertia=inertia, gain=gain, L0=L0, chi0=chi0)
        traj = rbe.integrate_euler(system, z0, t_end, method=method, dt=dt, rtol=rtol,
                                   atol=atol, n_save=args.n_save)
    else:
        system, z0 = ex.build(**overrides)
        if args.out is not None and args.out.lower().endswith(".nc"):
            # checkpointed as it goes: a killed run leaves a valid file marked incomplete
            from ..checkpoint import integrate_checkpointed

            traj = integrate_checkpointed(system, z0, t_end, out=args.out, resume=args.resume,
                                          method=method, dt=dt, rtol=rtol, atol=atol,
                                          n_save=args.n_save)
            saved = True
        else:
            traj = integrate(system, z0, t_end, method=method, dt=dt, rtol=rtol,
                             atol=atol, n_save=args.n_save)
    if args.resume and not saved:
        raise UsageError("--resume: needs --out FILE.nc (the checkpoint to continue)")
    if args.out is not None and not saved:
        try:
            traj.save(args.out)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if args.json:
        out = traj.to_dict()
        if is_rb and "L" not in out:
            out["L"] = out["state"]  # the rigid body's state is L itself
        if is_rb:  # the user-facing parameters (the system stores k = |gain| and the sign)
            out["inertia"] = list(map(float, overrides.get("inertia", ex.defaults["inertia"])))
            out["gain"] = float(overrides.get("gain", ex.defaults["gain"]))
        emit_json(out)
    elif args.out is None:
        _summary(traj)
    return 0


def _summary(traj: Any) -> None:
    import numpy as np

    err = float(np.nanmax(traj.energy_error()))
    ds = np.diff(traj.entropy, axis=-1)
    lines = [
        f"system   {traj.system}  ({traj.method})",
        f"t        {traj.t[0]:g} .. {traj.t[-1]:g}  ({len(traj.t)} saved times)",
        "z_final  " + "  ".join(f"{n}={v:.10g}" for n, v in zip(traj.names, traj.z_final)),
        f"H        {traj.energy[0]:.15g} -> {traj.energy[-1]:.15g}  (max rel. error {err:.2e})",
        f"S        {traj.entropy[0]:.15g} -> {traj.entropy[-1]:.15g}  "
        f"(min saved increment {float(np.nanmin(ds)) if ds.size else 0.0:.2e})",
        f"stats    {traj.stats}",
    ]
    sys.stdout.write("\n".join(lines) + "\n")
