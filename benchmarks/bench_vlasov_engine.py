"""Vlasov-Poisson through :func:`metriplectic.integrate` against its own time loop, piece by piece.

    python benchmarks/bench_vlasov_engine.py [--particles 4000] [--cells 32] [--t-end 4]
                                             [--dt 0.1] [--collisions 0]

The library's run (:func:`metriplectic.vlasov.simulation.run`, one compiled ``lax.scan`` of the
Strang split with its diagnostics) against the same run written for the one driver: the plasma
with its field in the state (Ampere form, :func:`run_system` below), stepped by
``integrate(..., method=DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=<PIC
push>, metric_flow=<collision step>))`` with the diagnostics as observables
(``save_states=False``, the entropy read from the trajectory's ``entropy``), saved at every
step. Both from the same particles in one process; printed for each: the processor time of
the whole first call (tracing, compilation, stepping), of a second call (the compiled program
reused: the stepping and the driver's host work), their difference (the compilation), and the
ratio engine / loop of each; then the largest differences of the mode and energy series (the
two must agree to round-off). The compiled-program cache is off (``METRIPLECTIC_NO_CACHE``), so
the engine compiles as the loop does. The machine may be shared: processor times are the
numbers to compare, wall times are printed with the load average.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

os.environ.setdefault("METRIPLECTIC_NO_CACHE", "1")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from metriplectic.kinetic_defaults import VLASOV  # noqa: E402
from metriplectic.vlasov import collisions as col  # noqa: E402
from metriplectic.vlasov import pic  # noqa: E402

#: The step record carried in the state (field ``record``): what the sub-steps of the last
#: step did, so that each saved row holds its step's record. Hamiltonian sub-steps write the
#: first slot ``*_a``, or the second ``*_b`` after a collision sub-step (``phase`` 1).
RECORD = ("newton_a", "newton_b", "residual_a", "residual_b", "cells_a", "cells_b", "phase",
          "collision_entropy_change", "newton_C", "residual_C", "collision_substeps",
          "occupancy")
_R = {name: i for i, name in enumerate(RECORD)}


def _deposit(a, s, M):
    """Edge sums of the particle values ``a`` with the weights of :func:`.pic._interp` at the
    edge coordinates ``s`` (its transpose)."""
    m = jnp.floor(s)
    f = s - m
    m = m.astype(jnp.int32)
    return jnp.zeros(M, a.dtype).at[m % M].add((1 - f) * a).at[(m + 1) % M].add(f * a)


def run_system(w, grid: pic.Grid, collisions: float, mesh: Any, *, field: bool = True,
               kernel: str = VLASOV.kernel, cap: int | None = None) -> Any:
    r"""The plasma of a run as a :class:`metriplectic.MetriplecticSystem` with the field kept
    in the state (Ampere form), fields ``x (N,)``, ``v (N, 2)``, ``E (M,)`` and ``record``
    (:data:`RECORD`, read by no function of the system):

    .. math::

       H = \sum_i\tfrac12 w_i|v_i|^2 + \tfrac12\Delta x\sum_j E_{j+1/2}^2,\qquad
       (Ju)_{x_i} = \frac{u_{v_{x,i}}}{w_i},\quad
       (Ju)_{v_{x,i}} = -\frac{u_{x_i}}{w_i} - \frac{(B^T P u_E)_i}{\Delta x},\quad
       (Ju)_E = \frac{P B u_{v_x}}{\Delta x},

    :math:`B` the deposit of particle values on the edges by the hat function (the transpose
    of the linear interpolation of the field at the particles), :math:`P` the removal of the
    mean. :math:`J` is antisymmetric (:math:`a^TJb = -b^TJa` term by term) and
    :math:`J\nabla H` is :math:`\dot x = v_x`, :math:`\dot v_x = -E(x)`,
    :math:`\dot E = P B(wv_x)/\Delta x` (Ampere's law, charge :math:`-1`), the flow that
    :func:`.pic.hamiltonian_step` discretises. :math:`\mathsf G` is the cell-local Landau
    operator of :mod:`.collisions` on the velocities; ``collisions = 0`` gives no metric part
    and ``field=False`` (with collisions) no Poisson part, so the engine's splitting makes one
    sub-step of the whole step (:func:`metriplectic.integrators.dg_scheme._substeps`).
    """
    from metriplectic.operators import Operator
    from metriplectic.system import MetriplecticSystem

    w = np.asarray(w, float)
    N, M, dx = w.shape[0], grid.cells, grid.dx
    C = float(collisions)
    gamma = col.kernel_gamma(kernel)

    def H(z: Any, p: Any) -> Any:
        return pic.kinetic_energy(z["v"], p["w"]) + pic.field_energy(z["E"], grid)

    def S(z: Any, p: Any) -> Any:
        return col.entropy(z["v"], p["w"], col.cell_index(z["x"], dx, M), M, dx, mesh)

    def J_mv(z: Any, u: Any, p: Any) -> Any:
        wp = p["w"]
        s = z["x"] / dx - 0.5
        uE = u["E"] - jnp.mean(u["E"])
        pull = pic._interp(uE, s, M) / dx
        push = _deposit(u["v"][:, 0], s, M) / dx
        return {"x": u["v"][:, 0] / wp,
                "v": jnp.stack([-u["x"] / wp - pull, jnp.zeros_like(u["x"])], axis=1),
                "E": push - jnp.mean(push), "record": jnp.zeros_like(u["record"])}

    def G_mv(z: Any, u: Any, p: Any) -> Any:
        wp = p["w"]
        cell = col.cell_index(z["x"], dx, M)
        dv = col.field(z["v"], u["v"] / wp[:, None], wp, cell, M, dx, C, gamma, cap)
        return {"x": jnp.zeros_like(u["x"]), "v": dv, "E": jnp.zeros_like(u["E"]),
                "record": jnp.zeros_like(u["record"])}

    hamiltonian = field or C == 0
    return MetriplecticSystem(
        J=Operator(J_mv, name="particle bracket (Ampere form)") if hamiltonian else None,
        G=Operator(G_mv, name="cell-local Landau") if C > 0 else None,
        H=H, S=S, fields={"x": (N,), "v": (N, 2), "E": (M,), "record": (len(RECORD),)},
        dims={"x": ("particle",), "v": ("particle", "velocity"), "E": ("edge",),
              "record": ("entry",)},
        params={"w": w}, name="vlasov-pic-ampere",
        description=f"1D2V PIC plasma with its field, N = {N}, M = {M}, C = {C:g} ({kernel})")


def _flows(grid: pic.Grid, collisions: float, mesh: Any, nseg: int, maxit: int,
           substeps: int, kernel: str, cap: int | None) -> tuple:
    """The sub-steps of the split run, ``(system, z, dt) -> (z', info)`` on the flat state of
    :func:`run_system`: the energy-conserving PIC push (:func:`.pic.hamiltonian_step`) and the
    collision sub-step (:func:`.collisions.collision_advance`), each writing its part of the
    step record."""
    from metriplectic.integrators import dg_scheme as dg

    M, dx, C = grid.cells, grid.dx, float(collisions)
    gamma = col.kernel_gamma(kernel)

    def push(system: Any, z: Any, dt: Any) -> tuple:
        s = system.unravel(z)
        w = system.params["w"]
        x, v, E, it, err, cm = pic.hamiltonian_step(s["x"], s["v"], s["E"], w, dt, grid, nseg,
                                                    maxit)
        rec = s["record"]
        second = rec[_R["phase"]] == 1
        vals = jnp.stack([it.astype(rec.dtype), err, cm])
        a = rec.at[jnp.array([_R["newton_a"], _R["residual_a"], _R["cells_a"]])].set(vals)
        b = rec.at[jnp.array([_R["newton_b"], _R["residual_b"], _R["cells_b"]])].set(vals)
        rec = jnp.where(second, b.at[_R["phase"]].set(0.0), a)
        out = system.ravel({"x": x, "v": v, "E": E, "record": rec})
        # a fixed-point iteration run to its round-off floor: accepted as the PIC push always was
        info = dg._StepInfo(iterations=it, status=jnp.asarray(dg._CONVERGED), residual=err,
                            correction=err, krylov=jnp.asarray(0))
        return out, info

    def collide(system: Any, z: Any, dt: Any) -> tuple:
        s = system.unravel(z)
        w = system.params["w"]
        x, v = s["x"], s["v"]
        cell = col.cell_index(x, dx, M)
        s_before = col.entropy(v, w, cell, M, dx, mesh)
        v, info, nsub = col.collision_advance(v, w, cell, dt, C, M, dx, mesh, substeps,
                                              gamma=gamma, cap=cap)
        occ = jnp.max(jnp.bincount(cell, length=M))
        s_after = col.entropy(v, w, cell, M, dx, mesh)
        rec = s["record"]
        keys = ("collision_entropy_change", "newton_C", "residual_C", "collision_substeps",
                "occupancy", "phase")
        vals = jnp.stack([s_after - s_before, info.iterations, info.residual, nsub, occ, 1]
                         ).astype(rec.dtype)
        rec = rec.at[jnp.array([_R[k] for k in keys])].set(vals)
        return system.ravel({"x": x, "v": v, "E": s["E"], "record": rec}), info

    return push, collide


def _observables(w: np.ndarray, grid: pic.Grid, mesh: Any) -> dict[str, Any]:
    """The diagnostics of every saved state, as :func:`metriplectic.integrate` observables."""
    wj = jnp.asarray(w)
    M, dx = grid.cells, grid.dx

    def mode1(z: Any) -> Any:
        m = pic.mode(z["E"], grid, 1)
        return jnp.stack([m.real, m.imag])

    return {
        "field_energy": lambda z: pic.field_energy(z["E"], grid),
        "kinetic_energy": lambda z: pic.kinetic_energy(z["v"], wj),
        "momentum": lambda z: jnp.sum(wj[:, None] * z["v"], axis=0),
        "regularised_entropy": lambda z: col.entropy(z["v"], wj, col.cell_index(z["x"], dx, M),
                                                     M, dx, mesh),
        "mode1": mode1,
        "vmax": lambda z: jnp.max(jnp.abs(z["v"])),
        "step_record": lambda z: z["record"],
    }



def engine_run(x, v, w, *, length: float, cells: int, collisions: float, dt: float,
               steps: int) -> dict:
    """The run of :func:`metriplectic.vlasov.simulation.run` (defaults otherwise) as one
    :func:`metriplectic.integrate` call: the series ``energy``, ``mode1``, ``entropy``."""
    from metriplectic.integrate import integrate
    from metriplectic.integrators.discrete_gradient import DiscreteGradient

    grid = pic.Grid(float(length), int(cells))
    x, v, w = (jnp.asarray(a, float) for a in (x, v, w))
    vmax = float(np.max(np.abs(np.asarray(v))))
    nseg = pic.segments_needed(vmax + 1.0, dt, grid)
    mesh = col.entropy_mesh(vmax, VLASOV.mesh_h, VLASOV.mesh_h_coarse)
    C = float(collisions)
    cap = None
    if C > 0 and col.kernel_gamma(VLASOV.kernel) != 0:
        counts = np.bincount(np.asarray(col.cell_index(x, grid.dx, cells)), minlength=cells)
        cap = int(min(len(w), int(1.5 * counts.max()) + 16))
    system = run_system(np.asarray(w), grid, C, mesh, cap=cap)
    push, collide = _flows(grid, C, mesh, nseg, VLASOV.hamiltonian_maxit,
                           VLASOV.collision_substeps, VLASOV.kernel, cap)
    method = DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=push,
                              metric_flow=collide)
    obs = {k: f for k, f in _observables(np.asarray(w), grid, mesh).items()
           if k != "regularised_entropy"}  # the system's S: the trajectory's entropy
    z0 = system.ravel({"x": x, "v": v, "E": pic.gauss_field(x, w, grid),
                       "record": jnp.zeros(len(RECORD))})
    traj = integrate(system, z0, steps * dt, method=method, dt=dt, n_save=steps,
                     observables=obs, save_states=False)
    m = np.asarray(traj.observables["mode1"])
    return {"energy": np.asarray(traj.energy), "mode1": m[:, 0] + 1j * m[:, 1],
            "entropy": np.asarray(traj.entropy)}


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
    for name, fn in (("loop (vlasov.simulation.run)", lambda: run(x, v, w, **kw)),
                     ("engine (integrate)", lambda: engine_run(x, v, w, **kw))):
        out, cpu1, wall1 = _timed(fn)
        _, cpu2, wall2 = _timed(fn)
        rows[name] = (out, cpu1, cpu2, wall1, wall2)
    print(f"N = {args.particles}, M = {args.cells}, C = {args.collisions:g}, dt = {args.dt}, "
          f"{steps} steps, saved at every step")
    for name, (_, cpu1, cpu2, wall1, wall2) in rows.items():
        print(f"  {name:30s} first call {cpu1:7.2f} s processor ({wall1:7.2f} s wall), "
              f"second {cpu2:6.3f} s ({wall2:6.3f} s), compilation ~{cpu1 - cpu2:6.2f} s")
    (lo, l1, l2, _, _), (en, e1, e2, _, _) = rows.values()
    print(f"  ratio engine / loop (processor): first call {e1 / l1:.3f}, second call "
          f"{e2 / l2:.3f}, compilation {(e1 - e2) / max(l1 - l2, 1e-9):.3f}")
    print(f"  max|d mode1| = {np.max(np.abs(en['mode1'] - lo['mode1'])):.2e}, "
          f"max|d energy| = {np.max(np.abs(en['energy'] - lo['energy'])):.2e}, "
          f"max|d entropy| = {np.max(np.abs(en['entropy'] - lo['entropy'])):.2e}; "
          f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
