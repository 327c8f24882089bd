"""Vlasov-Poisson on :func:`metriplectic.integrate` against the same split as a plain scan.

    python benchmarks/bench_vlasov_engine.py [--particles 4000] [--cells 32] [--t-end 4]
                                             [--dt 0.1] [--collisions 0]

The library's run (:func:`metriplectic.vlasov.simulation.run`: one ``integrate`` call,
``DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=<PIC push>,
metric_flow=<collision step>)`` on the plasma with its field in the state, the diagnostics as
observables, no states kept) against the baseline a user would write: the same sub-steps
(:func:`metriplectic.vlasov.pic.hamiltonian_step`,
:func:`metriplectic.vlasov.collisions.collision_advance`) composed as
:math:`\\Phi^H_{\\Delta t/2}\\circ\\Phi^C_{\\Delta t}\\circ\\Phi^H_{\\Delta t/2}` (one
:math:`\\Phi^H_{\\Delta t}` without collisions) in one compiled ``jax.lax.scan`` with the same
diagnostics per step (the library's own loop until it moved onto the engine). Both from the
same particles in one process; printed for each: the processor time of the whole first call
(tracing, compilation, stepping), of a second call (the engine reuses its compiled program;
the scan, a new ``jax.jit`` of a new closure as a call of such a function makes, compiles
again), their difference, and the ratio engine / scan of each; then the largest differences
of the mode, energy and entropy series (the two must agree to round-off). The
compiled-program cache is off (``METRIPLECTIC_NO_CACHE``), so the engine compiles as the scan
does. The machine may be shared: processor times are the numbers to compare, wall times are
printed with the load average.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("METRIPLECTIC_NO_CACHE", "1")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from metriplectic.kinetic_defaults import VLASOV  # noqa: E402
from metriplectic.vlasov import collisions as col  # noqa: E402
from metriplectic.vlasov import pic  # noqa: E402


def scan_run(x, v, w, *, length: float, cells: int, collisions: float, dt: float,
             steps: int) -> dict:
    """The split run as one compiled ``jax.lax.scan`` (defaults of
    :func:`metriplectic.vlasov.simulation.run` otherwise): the series ``energy``, ``mode1``,
    ``entropy`` at ``t = 0, dt, ..., steps dt``."""
    grid = pic.Grid(float(length), int(cells))
    x, v, w = (jnp.asarray(a, float) for a in (x, v, w))
    vmax = float(np.max(np.abs(np.asarray(v))))
    nseg = pic.segments_needed(vmax + 1.0, dt, grid)
    mesh = col.entropy_mesh(vmax, VLASOV.mesh_h, VLASOV.mesh_h_coarse)
    dx, C = grid.dx, float(collisions)
    gamma = col.kernel_gamma(VLASOV.kernel)
    cap = None
    if C > 0 and gamma != 0:
        counts = np.bincount(np.asarray(col.cell_index(x, dx, cells)), minlength=cells)
        cap = int(min(len(w), int(1.5 * counts.max()) + 16))

    def diag(x, v, E, w):
        return dict(energy=pic.field_energy(E, grid) + pic.kinetic_energy(v, w),
                    mode1=pic.mode(E, grid, 1),
                    entropy=col.entropy(v, w, col.cell_index(x, dx, cells), cells, dx, mesh))

    def step(carry, w):
        x, v, E = carry
        if C > 0:
            x, v, E = pic.hamiltonian_step(x, v, E, w, 0.5 * dt, grid, nseg)[:3]
            cell = col.cell_index(x, dx, cells)
            v = col.collision_advance(v, w, cell, dt, C, cells, dx, mesh,
                                      VLASOV.collision_substeps, gamma=gamma, cap=cap)[0]
            x, v, E = pic.hamiltonian_step(x, v, E, w, 0.5 * dt, grid, nseg)[:3]
        else:
            x, v, E = pic.hamiltonian_step(x, v, E, w, dt, grid, nseg)[:3]
        return (x, v, E), diag(x, v, E, w)

    E0 = pic.gauss_field(x, w, grid)
    # w is an argument, not a closure constant: XLA would otherwise constant-fold the deposits
    program = jax.jit(lambda c, w: jax.lax.scan(lambda cc, _: step(cc, w), c, None,
                                                length=steps))
    carry, series = program((x, v, E0), w)
    jax.block_until_ready(carry)
    first = diag(x, v, E0, w)
    return {k: np.concatenate([np.asarray(first[k])[None], np.asarray(series[k])])
            for k in series}


def _timed(fn) -> tuple:
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--cells", type=int, default=32)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--dt", type=float, default=VLASOV.dt)
    ap.add_argument("--collisions", type=float, default=0.0)
    args = ap.parse_args()

    from metriplectic.vlasov.loading import load_landau
    from metriplectic.vlasov.simulation import run

    steps = int(round(args.t_end / args.dt))
    x, v, w = load_landau(args.particles, 0.5, 0.01, VLASOV.seed)
    kw = dict(length=4 * np.pi, cells=args.cells, collisions=args.collisions, dt=args.dt,
              steps=steps)
    rows = {}
    for name, fn in (("scan (jax.lax.scan)", lambda: scan_run(x, v, w, **kw)),
                     ("engine (simulation.run)", lambda: run(x, v, w, **kw))):
        out, cpu1, wall1 = _timed(fn)
        _, cpu2, wall2 = _timed(fn)
        rows[name] = (out, cpu1, cpu2, wall1, wall2)
    print(f"N = {args.particles}, M = {args.cells}, C = {args.collisions:g}, dt = {args.dt}, "
          f"{steps} steps, saved at every step")
    for name, (_, cpu1, cpu2, wall1, wall2) in rows.items():
        print(f"  {name:30s} first call {cpu1:7.2f} s processor ({wall1:7.2f} s wall), "
              f"second {cpu2:6.3f} s ({wall2:6.3f} s), difference ~{cpu1 - cpu2:6.2f} s")
    (lo, l1, l2, _, _), (en, e1, e2, _, _) = rows.values()
    print(f"  ratio engine / scan (processor): first call {e1 / l1:.3f}, second call "
          f"{e2 / l2:.3f}")
    print(f"  max|d mode1| = {np.max(np.abs(en['mode1'] - lo['mode1'])):.2e}, "
          f"max|d energy| = {np.max(np.abs(en['energy'] - lo['energy'])):.2e}, "
          f"max|d entropy| = {np.max(np.abs(en['entropy'] - lo['entropy'])):.2e}; "
          f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
