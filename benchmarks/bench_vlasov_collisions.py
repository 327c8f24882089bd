"""One collision sub-step of the Vlasov PIC plasma: processor time per sub-step and sweeps.

    python benchmarks/bench_vlasov_collisions.py [--particles 40000] [--collisions 0.05]
                                                 [--repeats 7]

The quiet Landau start (k = 0.5, 32 cells, dt = 0.1, the default extrapolated mesh
``VLASOV.mesh_h`` / ``VLASOV.mesh_h_coarse``) is collided
for one time step by ``collision_advance`` (compiled once; the minimum over ``--repeats`` calls
of the wall and processor time is printed, with the load average, since the machine may be
shared). The baseline, measured in the same run: the same step solved by the engine's
Picard iteration with its default least squares (an SVD of the Anderson history,
``Picard(anderson=6, least_squares="svd")``), as a user of ``metriplectic.Picard`` would
write it, and the same step without the particle-diagonal preconditioner
(``precondition=False``, the previous default), and the default solver with the previous
state tolerance ``1e-13`` (``collision_solver(state_tol=1e-13)``); the ratios are the
default solver's time over each baseline's. The command only uses
``collision_advance(v, w, cell, dt, C, cells, dx, mesh, substeps)``, so that it also runs on
a version of the library without the ``solver`` argument (then without the baseline).
"""

from __future__ import annotations

import argparse
import inspect
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=40000)
    ap.add_argument("--collisions", type=float, default=0.05)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    from metriplectic.vlasov import collisions as col
    from metriplectic.vlasov.loading import load_landau

    x, v, w = (jnp.asarray(a, float) for a in load_landau(args.particles, 0.5, 0.01))
    cells = 32
    dx = 4 * np.pi / cells
    from metriplectic.kinetic_defaults import VLASOV

    mesh = col.entropy_mesh(float(jnp.max(jnp.abs(v))), VLASOV.mesh_h, VLASOV.mesh_h_coarse)
    cell = col.cell_index(x, dx, cells)

    def timed(**kw):
        f = jax.jit(lambda v, w: col.collision_advance(v, w, cell, 0.1, args.collisions, cells,
                                                       dx, mesh, 1, **kw))
        out = jax.block_until_ready(f(v, w))
        walls, cpus = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            out = jax.block_until_ready(f(v, w))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        sweeps = out[1] if len(out) == 4 else out[1].iterations
        return min(walls), min(cpus), int(sweeps)

    runs = {"default": timed()}
    if "solver" in inspect.signature(col.collision_advance).parameters:
        from metriplectic.integrators.solvers import Picard

        base = col.collision_solver()
        runs["Picard, SVD least squares"] = timed(solver=Picard(
            max_iter=base.max_iter, anderson=base.anderson, state_tol=base.state_tol,
            patience=base.patience))
        runs["state_tol 1e-13"] = timed(solver=col.collision_solver(state_tol=1e-13))
    if "precondition" in inspect.signature(col.collision_advance).parameters:
        runs["unpreconditioned"] = timed(precondition=False)
    print(f"N = {args.particles}, C = {args.collisions}, one collision sub-step of dt = 0.1 "
          f"({col.__file__})")
    for name, (wall, cpu, sweeps) in runs.items():
        print(f"  {name:28s} {wall:.3f} s wall, {cpu:.3f} s processor, {sweeps} sweeps")
    a = runs["default"]
    for name, b in list(runs.items())[1:]:
        print(f"  ratio default / {name}: {a[1] / b[1]:.2f} (processor time), "
              f"sweeps {a[2]} / {b[2]}")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
