r"""The collisional Vlasov-Poisson run: Strang splitting of the PIC and collision sub-steps.

One step of length :math:`\Delta t` is :math:`\Phi^H_{\Delta t/2}\circ\Phi^C_{\Delta t}\circ
\Phi^H_{\Delta t/2}` (:mod:`.pic` and :mod:`.collisions`); without collisions it is one
:math:`\Phi^H_{\Delta t}`. The run is the engine's: :func:`metriplectic.integrate` (or, with a
checkpoint, :func:`metriplectic.checkpoint.integrate_checkpointed`) on the plasma of
:func:`run_system` with ``DiscreteGradient(split="strang-hamiltonian")``, whose two sub-steps are
this package's PIC push and collision step (:func:`_flows`); the diagnostics are observables of
the returned :class:`~metriplectic.Trajectory`, and :class:`VlasovRun` is a view of it.
Both sub-steps conserve the energy :math:`H = \sum\tfrac12 w|v|^2 + \tfrac12\Delta x\sum E^2`
to round-off, so the composition does.
Both conserve the total momentum to round-off as well (the PIC sub-step after removing the grid
self-force from the particle forces, see :mod:`.pic`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from ..checkpoint import state_digest
from ..integrate import largest_divisor
from ..kinetic_defaults import RELAXATION, VLASOV
from . import collisions as col
from . import pic
from .loading import load_anisotropic, load_landau

__all__ = ["RECORD", "VlasovRun", "default_t_end", "run", "run_system", "landau_damping",
           "relaxation", "structure_diagnostics"]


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
    from ..operators import Operator
    from ..system import MetriplecticSystem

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
    from ..integrators import dg_scheme as dg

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


def _observables(w: np.ndarray, grid: pic.Grid) -> dict[str, Any]:
    """The diagnostics of every saved state, as :func:`metriplectic.integrate` observables
    (the regularised entropy is the system's S, saved as the trajectory's entropy)."""
    wj = jnp.asarray(w)

    def mode1(z: Any) -> Any:
        m = pic.mode(z["E"], grid, 1)
        return jnp.stack([m.real, m.imag])

    return {
        "field_energy": lambda z: pic.field_energy(z["E"], grid),
        "kinetic_energy": lambda z: pic.kinetic_energy(z["v"], wj),
        "momentum": lambda z: jnp.sum(wj[:, None] * z["v"], axis=0),
        "mode1": mode1,
        "vmax": lambda z: jnp.max(jnp.abs(z["v"])),
        "step_record": lambda z: z["record"],
    }


class VlasovRun(dict):
    r"""The series of one run of :func:`run` (a ``dict``: ``"t"``, ``"energy"``,
    ``"momentum"``, ``"entropy"``, ``"mode1"``, ... and ``"final"``), with a notebook summary:
    a view of the engine's :class:`~metriplectic.Trajectory` (``"trajectory"``; its
    observables, entropy and end state), made by :meth:`from_trajectory`.

    The summary: particles, cells, steps, times, the relative energy drift
    :math:`\max_t |E(t) - E(0)| / |E(0)|` with :math:`E` the field plus kinetic energy, the
    momentum drift :math:`\max_t |P(t) - P(0)|_\infty` (the cell scheme keeps it to round-off),
    :math:`S(t_\mathrm{end}) - S(0)` (not monotone: S is no Casimir of the Vlasov bracket; see
    docs/vlasov.md) and the collision sub-steps' own production, which never falls.
    """

    def _repr_html_(self) -> str:
        from .._html import summary_table

        t, E = np.asarray(self["t"]), np.asarray(self["energy"])
        P, S = np.asarray(self["momentum"]), np.asarray(self["entropy"])
        x, _, _ = self["final"]
        rows: list[tuple[str, Any]] = [
            ("particles", int(np.size(x))), ("cells", int(self["grid"].cells)),
            ("steps", int(t.size - 1)),
            ("t", f"{float(t[0]):g} to {float(t[-1]):g}"),
            ("max |E - E(0)| / |E(0)|", f"{np.max(np.abs(E - E[0])) / abs(E[0]):.3e}"),
            ("max |P - P(0)|", f"{np.max(np.abs(P - P[0])):.3e}"),
            ("S(end) - S(0)", f"{float(S[-1] - S[0]):.6e}"),
        ]
        if "collision_entropy_change" in self:
            dS = np.asarray(self["collision_entropy_change"])
            rows.append(("collisions' entropy production", f"{float(np.sum(dS)):.6e}"))
        rows.append(("stepping wall time [s]", f"{float(self['wall_s']):.3g}"))
        return summary_table(rows, "metriplectic-vlasov-run")

    @classmethod
    def from_trajectory(cls, traj: Any, system: Any, **extra: Any) -> VlasovRun:
        """The series of ``traj`` (a run of :func:`run_system`'s plasma with
        :func:`_observables`, saved at every step) under the names of the run: the energies,
        momentum, entropy and ``mode1`` (complex) at ``t = 0, dt, ...``; the per-step record of
        the sub-steps (:data:`RECORD`) at the step ends; ``"final"``, the particles and field
        ``(x, v, E)`` at the end. ``extra``: further entries (``grid``, ``mesh``, times)."""
        ob = {k: np.asarray(v) for k, v in traj.observables.items()}
        out: dict[str, Any] = {k: ob[k] for k in ("field_energy", "kinetic_energy", "momentum",
                                                  "vmax")}
        out["entropy"] = np.asarray(traj.entropy)
        out["mode1"] = ob["mode1"][:, 0] + 1j * ob["mode1"][:, 1]
        rec = {name: ob["step_record"][1:, i] for i, name in enumerate(RECORD)}
        out["collision_entropy_change"] = rec["collision_entropy_change"]
        out["newton_H"] = (rec["newton_a"] + rec["newton_b"]).astype(np.int64)
        out["residual_H"] = np.maximum(rec["residual_a"], rec["residual_b"])
        out["newton_C"] = rec["newton_C"].astype(np.int64)
        out["residual_C"] = rec["residual_C"]
        out["collision_substeps"] = rec["collision_substeps"].astype(np.int64)
        out["max_cells"] = np.maximum(rec["cells_a"], rec["cells_b"])
        out["occupancy"] = rec["occupancy"].astype(np.int64)
        out["t"] = np.asarray(traj.t)
        out["energy"] = out["field_energy"] + out["kinetic_energy"]
        final = system.layout.unravel_numpy(np.asarray(traj.z_final))
        out["final"] = tuple(np.asarray(final[key]) for key in ("x", "v", "E"))
        out["trajectory"] = traj
        out.update(extra)
        return cls(out)


def run(x, v, w, *, length: float, cells: int, collisions: float, dt: float, steps: int,
        h: float = VLASOV.mesh_h, h_coarse: float = VLASOV.mesh_h_coarse,
        substeps: int = VLASOV.collision_substeps, field: bool = True,
        maxit: int = VLASOV.hamiltonian_maxit, kernel: str = VLASOV.kernel,
        cap: int | None = None, checkpoint: Any = None,
        resume: bool = False, segment: int | None = None) -> VlasovRun:
    """Integrate ``steps`` steps from the particles ``x (N,)``, ``v (N, 2)``, ``w (N,)``.

    One :func:`metriplectic.integrate` call on the plasma of :func:`run_system` (its field in
    the state) with ``DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=<PIC push>,
    metric_flow=<collision step>)`` (:func:`_flows`), its diagnostics observables saved at
    every step (:func:`_observables`, no states kept). ``field=False`` drops the Hamiltonian
    sub-step (positions frozen): the homogeneous collisional relaxation; without collisions
    the system has no metric and a step is one push. The collision sub-step of length ``dt``
    is ``substeps`` discrete-gradient steps of ``dt / substeps``, halved automatically where
    the implicit solve does not reach round-off (its contraction degrades as
    ``dt C |v_i - v_j|^2 / h^2`` grows); ``h`` is the velocity-mesh spacing of the
    regularised entropy, ``h_coarse > h`` the second spacing of the extrapolated entropy
    (:class:`.collisions.ExtrapolatedMesh`; 0: one mesh).
    Returns the :class:`VlasovRun` view of the trajectory: NumPy time series at
    ``t = 0, dt, ..., steps dt``.

    With ``checkpoint`` (a ``.nc`` path) the run is
    :func:`metriplectic.checkpoint.integrate_checkpointed` (``command="vlasov"``) in segments
    of ``segment`` steps (default: the largest divisor of ``steps`` not above ``steps / 16``,
    so that every segment is one compiled program): after each, the diagnostics so far and
    the last state (particles, field, step record) are written atomically, marked
    incomplete; ``resume=True`` continues such a file of the same run (its options are part
    of the run record), and reads a finished one back. A segment depends only on the state at
    its start, so a resumed run equals an uninterrupted one bit for bit.
    """
    from ..integrate import integrate
    from ..integrators.discrete_gradient import DiscreteGradient

    if dt <= 0 or not np.isfinite(dt):
        raise ValueError(f"dt: expected a positive step, got {dt}")
    if cells < 4:
        raise ValueError(f"cells: expected at least 4 cells, got {cells}")
    if collisions < 0 or not np.isfinite(collisions):
        raise ValueError(f"collisions: expected C >= 0, got {collisions}")
    grid = pic.Grid(float(length), int(cells))
    x = jnp.asarray(x, float)
    v = jnp.asarray(v, float)
    w = jnp.asarray(w, float)
    vmax = float(np.max(np.abs(np.asarray(v))))
    nseg = pic.segments_needed(vmax + 1.0, dt, grid)
    mesh = col.entropy_mesh(vmax, h, h_coarse)
    E0 = pic.gauss_field(x, w, grid)
    C = float(collisions)

    gamma = col.kernel_gamma(kernel)
    if gamma != 0 and cap is None:
        counts = np.bincount(np.asarray(col.cell_index(x, grid.dx, cells)), minlength=cells)
        cap = int(min(len(w), int(1.5 * counts.max()) + 16))
    if substeps < 1:
        raise ValueError(f"substeps: expected a positive integer, got {substeps}")
    if segment is None:
        segment = steps if checkpoint is None else largest_divisor(steps, -(-steps // 16))
    if segment < 1 or steps % segment:
        raise ValueError(f"segment: expected a divisor of steps = {steps}; got {segment}")
    record = {"command": "vlasov", "length": float(length), "cells": int(cells), "C": C,
              "dt": float(dt), "steps": int(steps), "h": float(h), "substeps": int(substeps),
              **({"h_coarse": float(h_coarse)} if h_coarse else {}),
              "field": bool(field), "maxit": int(maxit), "kernel": kernel,
              "cap": None if cap is None else int(cap), "segment": int(segment),
              "particles_sha256": state_digest(x, v, w)}
    system = run_system(np.asarray(w), grid, C, mesh, field=field, kernel=kernel, cap=cap)
    push, collide = _flows(grid, C, mesh, nseg, maxit, substeps, kernel, cap)
    method = DiscreteGradient(split="strang-hamiltonian", hamiltonian_flow=push,
                              metric_flow=collide)
    obs = _observables(np.asarray(w), grid)
    z0 = system.ravel({"x": x, "v": v, "E": E0, "record": jnp.zeros(len(RECORD))})
    path = None if checkpoint is None else Path(checkpoint)
    finished = _finished_run(path, record) if resume and path is not None else None
    wall = cpu = compile_s = 0.0
    if finished is not None:
        traj, wall, cpu = finished
    else:
        t1 = time.perf_counter()
        if path is None and segment == steps:
            traj = integrate(system, z0, steps * dt, method=method, dt=dt, n_save=steps,
                             observables=obs, save_states=False)
        else:
            from ..checkpoint import integrate_checkpointed

            if path is None:
                raise ValueError("segment: segments are the checkpoints of a run; give "
                                 "checkpoint= or leave segment unset")
            traj = integrate_checkpointed(
                system, z0, steps * dt, out=path, resume=resume, method=method, dt=dt,
                n_save=steps, segment_saves=segment, observables=obs, save_states=False,
                command="vlasov", record=record)
        # the compiled program's runs alone (all segments, those before a resume included);
        # the rest of the call is tracing, compiling (or loading) and the driver's host work
        wall, cpu = float(traj.stats["solve_wall_s"]), float(traj.stats["solve_cpu_s"])
        compile_s = max(time.perf_counter() - t1 - wall, 0.0)
    out = VlasovRun.from_trajectory(traj, system, wall_s=wall, compile_s=compile_s, cpu_s=cpu,
                                    mesh=mesh, grid=grid)
    out["t"] = dt * np.arange(steps + 1)
    if np.max(out["max_cells"]) > nseg - 1:
        raise RuntimeError(f"a particle crossed more than {nseg - 1} cells in one step: "
                           "reduce --dt")
    if gamma != 0 and C > 0 and np.max(out["occupancy"]) > cap:
        raise RuntimeError(f"a collision cell held {int(np.max(out['occupancy']))} particles, "
                           f"more than the table width {cap}: pass a larger cap")
    if np.max(out["vmax"]) > mesh.inner:
        raise RuntimeError("a velocity left the entropy mesh: increase its extent (h)")
    return out


def _finished_run(path: Path, record: dict[str, Any]) -> tuple | None:
    """``(trajectory, wall_s, cpu_s)`` of the finished file of this run at ``path`` (the
    command's file, :func:`.report.write_netcdf`: the engine's rows as ``series_*``, the last
    state as ``state_*``), or None when there is none (a file of another run is refused)."""
    import xarray as xr

    from ..checkpoint import CheckpointError, _same_run
    from ..trajectory import Trajectory

    if not path.exists():
        return None
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            if not int(ds.attrs.get("complete", 0)) or "series_energy" not in ds.data_vars:
                return None
            ds = ds.load()
        old = json.loads(ds.attrs["run_json"])
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"--resume: cannot read {str(path)!r} as a checkpoint ({exc})") \
            from None
    _same_run(path, {k: old.get(k) for k in record}, record)
    series = {k[len("series_"):]: ds[k].values for k in ds.data_vars if k.startswith("series_")}
    z_end = np.concatenate([np.asarray(ds[f"state_{k}"].values).ravel()
                            for k in ("x", "v", "E", "record")])
    traj = Trajectory(t=np.asarray(ds["series_time"].values), z=None, energy=series.pop("energy"),
                      entropy=series.pop("entropy"), names=None, method=str(old["method"]),
                      observables=series, z_end=z_end,
                      layout=_layout(len(ds["state_x"]), len(ds["state_E"])))
    return traj, float(ds.attrs.get("wall_s", 0.0)), float(ds.attrs.get("cpu_s", 0.0))


def _layout(N: int, M: int) -> Any:
    """The state layout of :func:`run_system` for ``N`` particles and ``M`` cells."""
    from ..state import StateLayout

    return StateLayout.from_args(fields={"x": (N,), "v": (N, 2), "E": (M,),
                                         "record": (len(RECORD),)})


def landau_damping(k: float = VLASOV.k, alpha: float = VLASOV.alpha,
                   particles: int = VLASOV.particles, cells: int = VLASOV.cells,
                   collisions: float = VLASOV.collisions, dt: float = VLASOV.dt,
                   t_end: float | None = None, h: float = VLASOV.mesh_h,
                   h_coarse: float = VLASOV.mesh_h_coarse,
                   substeps: int = VLASOV.collision_substeps, kernel: str = VLASOV.kernel,
                   checkpoint: Any = None, resume: bool = False,
                   seed: int = VLASOV.seed) -> dict[str, Any]:
    """Linear Landau damping from the quiet start of :math:`(1 + \\alpha\\cos kx) M(v)`
    (``seed > 0``: its Cranley-Patterson rotation, :func:`.loading.load_landau`; ``checkpoint``,
    ``resume``: see :func:`run`; defaults: :data:`metriplectic.kinetic_defaults.VLASOV`, ``t_end``
    its ``t_end`` without collisions and ``t_end_collisional`` with)."""
    t_end = default_t_end(collisions) if t_end is None else t_end
    if t_end <= 0 or not np.isfinite(t_end):
        raise ValueError(f"t-end: expected a positive time, got {t_end}")
    x, v, w = load_landau(particles, k, alpha, seed)
    steps = max(1, int(round(t_end / dt)))
    return run(x, v, w, length=2 * np.pi / k, cells=cells, collisions=collisions, dt=dt,
               steps=steps, h=h, h_coarse=h_coarse, substeps=substeps, kernel=kernel,
               checkpoint=checkpoint, resume=resume)


def default_t_end(collisions: float) -> float:
    """The default final time: ``VLASOV.t_end``, or ``VLASOV.t_end_collisional`` when
    ``collisions > 0``."""
    return VLASOV.t_end_collisional if collisions > 0 else VLASOV.t_end


def relaxation(particles: int = RELAXATION.particles, cells: int = RELAXATION.cells,
               collisions: float = RELAXATION.collisions, tx: float = RELAXATION.tx,
               ty: float = RELAXATION.ty, dt: float = RELAXATION.dt,
               t_end: float = RELAXATION.t_end, h: float = VLASOV.mesh_h,
               h_coarse: float = VLASOV.mesh_h_coarse,
               substeps: int = VLASOV.collision_substeps,
               kernel: str = VLASOV.kernel) -> dict[str, Any]:
    """Homogeneous relaxation of an anisotropic Maxwellian (collisions only, no field, the
    positions frozen): the run of :func:`run`, whose ``"final"`` holds the relaxed particles."""
    x, v, w = load_anisotropic(particles, 1.0, tx, ty)
    steps = max(1, int(round(t_end / dt)))
    out = run(x, v, w, length=2 * np.pi, cells=cells, collisions=collisions, dt=dt, steps=steps,
              h=h, h_coarse=h_coarse, substeps=substeps, field=False, kernel=kernel)
    return out


def structure_diagnostics(x, v, w, length: float, cells: int, collisions: float,
                          h: float = VLASOV.mesh_h, kernel: str = VLASOV.kernel,
                          h_coarse: float = VLASOV.mesh_h_coarse) -> dict[str, float]:
    r"""Sizes of :math:`J\nabla S`, :math:`J\nabla H`, :math:`\mathsf G\nabla H` and
    :math:`\mathsf G\nabla S` at one state (flat Euclidean norms), from the
    :class:`metriplectic.MetriplecticSystem` of :mod:`.system` (``C = 1`` when ``collisions``
    is 0, for scale).

    The particle bracket :math:`\{F, G\} = \sum_i w_i^{-1}(F_{x_i}G_{v_{x,i}} - F_{v_{x,i}}G_{x_i})`
    gives :math:`J\nabla S = (S_{v_x}/w, -S_x/w)`: the regularised entropy is a function of the
    velocities, so :math:`J\nabla S \neq 0` and the entropy is not a Casimir. The system is
    metriplectic only in the weaker split sense (each sub-step keeps its own structure).
    """
    from .system import structure_report, vlasov_system

    v = np.asarray(v, float)
    system = vlasov_system(w, length, cells, collisions if collisions > 0 else 1.0, h,
                           vmax=float(np.max(np.abs(v))), kernel=kernel, h_coarse=h_coarse)
    return structure_report(system, {"x": np.asarray(x, float), "v": v})
