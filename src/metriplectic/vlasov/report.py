"""The ``landau-damping`` run as a JSON-ready report, its NetCDF file and its figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_path, atomic_write_with
from ..kinetic_defaults import VLASOV
from .dispersion import collisional_root, landau_root
from .fit import fit_damping, seed_calibrated
from .simulation import landau_damping, structure_diagnostics

__all__ = ["landau_report", "write_netcdf", "write_plots"]


def landau_report(k: float = VLASOV.k, alpha: float = VLASOV.alpha,
                  particles: int = VLASOV.particles, cells: int = VLASOV.cells,
                  collisions: float = VLASOV.collisions, kernel: str = VLASOV.kernel,
                  dt: float = VLASOV.dt, t_end: float | None = None, h: float = VLASOV.mesh_h,
                  h_coarse: float = VLASOV.mesh_h_coarse,
                  substeps: int = VLASOV.collision_substeps,
                  checkpoint: Any = None, resume: bool = False,
                  seed: int = VLASOV.seed) -> dict[str, Any]:
    """Run :func:`~.simulation.landau_damping` and collect series, fit, references, errors
    (``checkpoint``, ``resume``: see :func:`~.simulation.run`; ``seed``: the quiet start's
    rotation, :func:`.loading.load_landau`; ``t_end`` None: :func:`.simulation.default_t_end`).

    ``reference`` is the physics: the collisionless root, or the unsmoothed linearised
    Landau-operator mode; ``reference_scheme`` (collisional Maxwell runs) the mode of the
    operator the particle scheme discretises at this mesh (smoothed, or extrapolated)."""
    r = landau_damping(k=k, alpha=alpha, particles=particles, cells=cells,
                       collisions=collisions, dt=dt, t_end=t_end, h=h, h_coarse=h_coarse,
                       substeps=substeps,
                       kernel=kernel, checkpoint=checkpoint, resume=resume, seed=seed)
    fit = seed_calibrated(fit_damping(r["t"], r["mode1"]), collisions)
    mesh = r["mesh"]
    scheme = None
    if collisions > 0 and kernel != "maxwell":
        om = None
        source = "none: no linearised reference is computed for the Coulomb kernel"
    elif collisions > 0:
        om = collisional_root(k, collisions, degree=VLASOV.hermite_degree)
        source = "Hermite eigenvalue of the linearised Maxwell-molecule Vlasov-Landau operator"
        smoothing = mesh.smoothing() if hasattr(mesh, "smoothing") else mesh.h**2 / 4
        sc = collisional_root(k, collisions, degree=VLASOV.hermite_degree, sigma2=smoothing)
        scheme = {"gamma": sc.imag, "omega": sc.real,
                  "source": "the same with the entropy's smoothing: "
                  + (f"extrapolated, h = {mesh.fine.h:g} and {mesh.coarse.h:g}"
                     if hasattr(mesh, "smoothing") else f"kernel variance h^2/4, h = {mesh.h:g}")}
    else:
        om = landau_root(k)
        source = "root of 1 + (1 + zeta Z(zeta))/k^2 (scipy.special.wofz)"
    E = r["energy"]
    P = r["momentum"]
    from .loading import load_landau

    x0, v0, w0 = load_landau(particles, k, alpha, seed)
    struct = structure_diagnostics(x0, v0, w0, 2 * np.pi / k, cells, collisions, h, kernel,
                                   h_coarse)
    dS = r["collision_entropy_change"]
    return {
        "problem": "landau-damping",
        "k": k, "alpha": alpha, "particles": particles, "cells": cells, "seed": seed,
        "collisions": collisions, "kernel": kernel, "dt": dt, "t_end": float(r["t"][-1]),
        "t": r["t"], "field_energy": r["field_energy"], "kinetic_energy": r["kinetic_energy"],
        "energy": E, "momentum": P, "entropy": r["entropy"],
        "mode1_abs": np.abs(r["mode1"]),
        "fit": fit,
        "reference": {"gamma": None if om is None else om.imag,
                      "omega": None if om is None else om.real, "source": source},
        "reference_scheme": scheme,
        "energy_error": float(np.max(np.abs(E - E[0])) / abs(E[0])),
        "momentum_error": np.max(np.abs(P - P[0]), axis=0),
        "collision_entropy_change_min": float(dS.min()) if collisions > 0 else None,
        "collision_entropy_change": dS if collisions > 0 else np.zeros(len(r["t"]) - 1),
        "structure": struct,
        "stats": {"newton_H_max": int(r["newton_H"].max()),
                  "residual_H_max": float(r["residual_H"].max()),
                  "newton_C_max": int(r["newton_C"].max()),
                  "collision_substeps_max": int(r["collision_substeps"].max()),
                  "residual_C_max": float(r["residual_C"].max()),
                  "velocity_mesh": _mesh_json(mesh)},
        "wall_s": r["wall_s"], "compile_s": r["compile_s"], "cpu_s": r["cpu_s"],
        "pushes_per_s": particles * (len(r["t"]) - 1) / r["wall_s"],
    }


def _mesh_json(mesh: Any) -> dict[str, Any]:
    if hasattr(mesh, "fine"):
        a, b = mesh.weights
        return {"lo": mesh.fine.lo, "h": mesh.fine.h, "nodes": mesh.fine.nodes,
                "h_coarse": mesh.coarse.h, "nodes_coarse": mesh.coarse.nodes,
                "weights": [a, b]}
    return {"lo": mesh.lo, "h": mesh.h, "nodes": mesh.nodes}


def write_netcdf(rep: dict[str, Any], path: str | Path) -> None:
    import xarray as xr

    ds = xr.Dataset(
        {name: ("t", np.asarray(rep[name])) for name in
         ("field_energy", "kinetic_energy", "energy", "entropy", "mode1_abs")},
        coords={"t": np.asarray(rep["t"])},
    )
    ds["momentum"] = (("t", "component"), np.asarray(rep["momentum"]))
    ds = ds.assign_coords(component=["x", "y"])
    ds.attrs["command"] = "vlasov"
    for key in ("k", "alpha", "particles", "cells", "collisions", "dt", "kernel"):
        ds.attrs[key] = rep[key]
    for key in ("gamma", "omega"):
        ds.attrs[f"fit_{key}"] = rep["fit"][key]
        if f"{key}_error" in rep["fit"]:
            ds.attrs[f"fit_{key}_error"] = rep["fit"][f"{key}_error"]
        if rep["reference"][key] is not None:
            ds.attrs[f"reference_{key}"] = rep["reference"][key]
    ds.attrs["fit_window"] = np.asarray(rep["fit"]["window"])
    if "error_method" in rep["fit"]:
        ds.attrs["fit_error_method"] = rep["fit"]["error_method"]
    for key in ("wall_s", "cpu_s"):  # the run's stepping time, as the report states it
        if key in rep:
            ds.attrs[key] = float(rep[key])
    base = _checkpoint_at(path)
    if base is not None:  # the run's own checkpoint: keep its last state, rows and record
        base = _run_part(base)
        attrs = {**base.attrs, **ds.attrs}
        ds = base.drop_vars([k for k in ds.variables if k in base.variables]).merge(ds)
        ds.attrs = attrs
    atomic_write_with(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))


def _run_part(ckpt: Any) -> Any:
    """What the finished file keeps of the run's checkpoint (the file of
    :func:`metriplectic.checkpoint.integrate_checkpointed`, no states but the last): the last
    particles, field and step record as ``state_x``, ``state_v``, ``state_E``,
    ``state_record``; the engine's rows (H, S, observables) as ``series_*`` on the axis
    ``series_time`` (apart from the report's ``t``); the run record and ``complete``. A file
    already in this form is kept as it is."""
    if "layout_json" not in ckpt.attrs:
        return ckpt
    keep = {k: ckpt.attrs[k] for k in ("run_json", "complete", "command") if k in ckpt.attrs}
    finals = [k for k in ckpt.data_vars if k.startswith("final_")]
    out = ckpt.rename({k: "state_" + k[len("final_"):] for k in finals})
    out = out.rename({k: "series_" + k for k in out.data_vars if not k.startswith("state_")})
    out = out.rename({"time": "series_time"})
    out.attrs = keep
    return out


def _checkpoint_at(path: str | Path) -> Any:
    """The complete checkpoint a checkpointed run left at ``path`` (loaded), or None."""
    import xarray as xr

    if not Path(path).exists():
        return None
    try:
        with xr.open_dataset(path, engine="h5netcdf") as old:
            if "run_json" in old.attrs and int(old.attrs.get("complete", 0)) == 1:
                return old.load()
    except (OSError, ValueError):
        pass
    return None


def write_plots(rep: dict[str, Any], directory: str | Path) -> list[Path]:
    r"""``DIR/landau-damping.png``: field energy with the fitted damping, relative drifts of
    energy and momentum, and the regularised entropy.

    Units: :math:`\omega_p = v_{th} = \lambda_D = 1` (time in :math:`1/\omega_p`). The entropy
    panel shows :math:`S - S(0)` and, in a collisional run, the part the collision sub-steps
    produced (cumulative, never negative: a discrete gradient). The rest is the PIC push: the
    regularised entropy is not a Casimir of the particle bracket (:math:`J\nabla S \neq 0`)
    and depends on which cell each particle sits in, so it falls and jumps between collisions;
    the panel says so.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._plotting import plain_ticks

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(rep["t"])
    fit = rep["fit"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 9.5), sharex=True)
    ax = axes[0]
    ax.semilogy(t, rep["field_energy"], lw=1, label="field energy")
    ax.semilogy(t, np.asarray(rep["mode1_abs"]) ** 2, lw=1, label="|E_1|^2")
    if np.isfinite(fit["gamma"]):
        t0, t1 = fit["window"]
        tw = np.linspace(t0, t1, 50)
        ax.semilogy(tw, fit["amplitude"] ** 2 * np.exp(2 * fit["gamma"] * tw), "k--",
                    label=f"fit gamma = {fit['gamma']:.4f}, omega = {fit['omega']:.4f}")
    ref = rep.get("reference", {})
    if ref.get("gamma") is not None:
        ax.plot([], [], " ", label=f"reference gamma = {ref['gamma']:.4f}, "
                f"omega = {ref['omega']:.4f}")
    ax.legend(fontsize=8)
    ax.set_ylabel("energy [normalised units]")
    E = np.asarray(rep["energy"])
    P = np.asarray(rep["momentum"])
    axes[1].plot(t, (E - E[0]) / abs(E[0]), "C0", label="energy")
    axes[1].set_ylabel("(H - H(0)) / H(0)\n[dimensionless]", color="C0")
    twin = axes[1].twinx()
    twin.plot(t, P[:, 0] - P[0, 0], "C1", lw=1, label="momentum x")
    twin.plot(t, P[:, 1] - P[0, 1], "C2", lw=1, label="momentum y")
    twin.set_ylabel("P - P(0) [normalised units]")
    twin.legend(fontsize=8, loc="upper right")
    S = np.asarray(rep["entropy"])
    axes[2].plot(t, S - S[0], label="regularised entropy, whole steps")
    dS = np.asarray(rep.get("collision_entropy_change", []), float)
    if rep["collisions"] > 0 and dS.size == len(t) - 1:  # absent from a file read back
        axes[2].plot(t, np.concatenate([[0.0], np.cumsum(dS)]), "C3--",
                     label="collision sub-steps alone (cumulative, >= 0)")
    if rep["collisions"] > 0:
        note = ("the collisions only raise S; the PIC push changes the regularised S too\n"
                "(not a Casimir: J grad S != 0; particles change cells), so S - S(0) can fall")
    else:
        note = ("collisionless: S is not a Casimir of the particle bracket (J grad S != 0),\n"
                "so the regularised S changes with the PIC push alone and may fall")
    axes[2].set_title(note, fontsize=7, loc="left")
    axes[2].legend(fontsize=8, loc="upper left")
    axes[2].set_ylabel("S - S(0) [normalised units]")
    axes[2].set_xlabel("t [1/omega_p]")
    fig.suptitle(f"Landau damping: k = {rep['k']:g}, alpha = {rep['alpha']:g}, "
                 f"particles = {rep['particles']}, cells = {rep['cells']}, dt = {rep['dt']:g},\n"
                 f"collisions = {rep['collisions']:g} ({rep['kernel']}); units "
                 "omega_p = v_th = lambda_D = 1", fontsize=9)
    plain_ticks(fig)
    fig.tight_layout()
    path = out / "landau-damping.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return [path]
