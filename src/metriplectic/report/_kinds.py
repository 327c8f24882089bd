"""The kinds of run the report knows, as a table: a new kind is one function and one entry.

A run's kind is the first entry of :data:`KINDS` that names its ``command`` attribute (read
from the attribute itself or from the ``run_json`` record), else the first whose ``detect``
accepts its variables, else ``generic``: every data variable along the time axis as a time
series, and every variable on a grid in time (dims ``(t, x)`` or ``(t, x, y)``) as a field with a
time slider. Each kind's ``views`` add to the sections every run gets (conserved quantities,
entropy, fields on a grid, the metadata table).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._run import Run, pick
from ._views import (
    MAX_FRAMES,
    Section,
    fields_section,
    grid_variables,
    line_section,
    points_section,
    scatter3d_section,
    slider_figure,
    snapshot_section,
    sphere_section,
)

__all__ = ["KINDS", "Kind", "kind_of"]


@dataclass(frozen=True)
class Kind:
    """One kind of run file: its name, the commands that write it, a detector and its views."""

    name: str
    commands: tuple[str, ...]
    detect: Callable[[Run], bool]
    views: Callable[[Run], list[Section]]
    description: str = ""


def _has(run: Run, *names: str) -> bool:
    return all(n in run.ds.data_vars for n in names)


def _layout(run: Run) -> dict[str, Any] | None:
    raw = run.ds.attrs.get("layout_json")
    try:
        return json.loads(raw) if isinstance(raw, str) else None
    except ValueError:
        return None


# ------------------------------------------------------------------------------ trajectory
def _trajectory_views(run: Run) -> list[Section]:
    """``simulate``/``reproduce`` runs: components, the momentum sphere or a 3-D attractor."""
    ds = run.ds
    out: list[Section] = []
    system = str(ds.attrs.get("system", ""))
    has_state = "state" in ds.data_vars and ds["state"].ndim == 2 and ds["state"].dims[0] == \
        run.tdim
    names = ([str(c) for c in ds["component"].values]
             if has_state and "component" in ds.coords else [])
    if system.startswith("rigid-body"):
        if names[:3] == ["L1", "L2", "L3"]:
            out += sphere_section(ds["state"].values[:, :3])
        elif "L" in ds.data_vars and ds["L"].ndim == 2 and ds["L"].shape[1] == 3:
            out += sphere_section(ds["L"].values)
    elif has_state and ds["state"].shape[1] == 3:
        out += scatter3d_section(ds["state"].values, tuple(names[:3]) or ("z1", "z2", "z3"),
                                 "Attractor (the three components in 3-D)",
                                 color=run.t)
    if has_state and ds["state"].shape[1] <= 12:
        out += line_section(run, ["state"], "State components")
    extra = [k for k in run.series() if k not in ("energy", "entropy", "state")
             and ds[k].ndim <= 2 and k not in grid_variables(run)]
    if extra:
        out += line_section(run, extra, "Observables and extras")
    return out


def _is_trajectory(run: Run) -> bool:
    return _layout(run) is not None and _has(run, "energy", "entropy")


# ---------------------------------------------------------------------------------- control
def _control_views(run: Run) -> list[Section]:
    """``control``: L on the momentum sphere, torque, power and the angle to the axis."""
    out = sphere_section(run.ds["L"].values, title="Spin on the momentum sphere (closed loop)")
    out += line_section(run, ["torque"], "Torque")
    out += line_section(run, ["power"], "Power torque . omega")
    out += line_section(run, ["angle"], "Angle to the nearest principal axis (rad)", log=True)
    return out


def _is_control(run: Run) -> bool:
    return _has(run, "L", "torque") and run.tdim is not None


# ----------------------------------------------------------------------------------- landau
def _landau_views(run: Run) -> list[Section]:
    """``landau``: particle velocities with a time slider, moments and errors."""
    out = snapshot_section(run, "velocity", "Particle velocities (v1, v2) in time")
    errors = [k for k in ("l2_error", "l1_error", "linf_error", "maxwellian_l2_distance")
              if k in run.ds.data_vars]
    out += line_section(run, errors, "Errors against the exact solution", log=True)
    out += line_section(run, ["fourth_moment", "fourth_moment_exact"], "Fourth moment")
    return out


def _is_landau(run: Run) -> bool:
    return _has(run, "velocity", "weight") and run.ds["velocity"].ndim == 3


# ----------------------------------------------------------------------------------- vlasov
def _vlasov_views(run: Run) -> list[Section]:
    """``vlasov``: field energy (log), phase space (x, v1) of the final particles, E on the mesh."""
    ds = run.ds
    out = line_section(run, ["field_energy", "mode1_abs"], "Field energy and |mode 1| (log)",
                       log=True)
    out += line_section(run, ["kinetic_energy", "field_energy"], "Kinetic and field energy")
    if _has(run, "state_x", "state_v"):
        xv = np.column_stack([ds["state_x"].values, ds["state_v"].values[:, 0]])
        out += points_section(xv, ("x", "v1"), "Phase space (x, v1) of the saved particles",
                              color=ds["state_v"].values[:, 1])
    if "state_E" in ds.data_vars:
        go = _go()
        E = np.asarray(ds["state_E"].values, dtype=float)
        fig = go.Figure(go.Scatter(x=np.arange(E.size), y=E, mode="lines+markers", name="E"))
        fig.update_layout(title="Electric field on the mesh edges (saved state)", height=340,
                          template="plotly_white")
        out.append(Section("Electric field", fig, f"{E.size} edges"))
    return out


def _go() -> Any:
    import plotly.graph_objects as go

    return go


def _is_vlasov(run: Run) -> bool:
    return _has(run, "field_energy", "kinetic_energy")


# ------------------------------------------------------------------------------------ sweep
def _sweep_views(run: Run) -> list[Section]:
    """``sweep``: starts on the sphere coloured by final axis, times to 1 degree, energy error."""
    go = _go()
    ds = run.ds
    L0 = np.asarray(ds["L0"].values, dtype=float)
    axis = np.asarray(ds["axis"].values) if "axis" in ds.data_vars else None
    out = scatter3d_section(L0, ("L1", "L2", "L3"), "Starts on the sphere, by final axis",
                            mode="markers", color=axis, color_range=(0, 3),
                            note="colour: final principal axis (0: not aligned by t_max)")
    for name, title in (("time_to_1deg", "Time to 1 degree of an axis"),
                        ("energy_rel_error_max", "Largest relative energy error per start")):
        if name not in ds.data_vars:
            continue
        y = np.asarray(ds[name].values, dtype=float)
        fig = go.Figure(go.Scatter(x=np.arange(y.size), y=y, mode="markers", name=name))
        fig.update_layout(title=title, height=340, template="plotly_white",
                          xaxis_title="start")
        if name.startswith("energy"):
            fig.update_yaxes(type="log")
        out.append(Section(title, fig, f"{np.isfinite(y).sum()} of {y.size} finite"))
    return out


def _is_sweep(run: Run) -> bool:
    return _has(run, "L0", "axis") and "start" in run.ds.dims


# -------------------------------------------------------------------------------- attractor
def _curve_section(xyz: np.ndarray, names: tuple[str, ...], title: str, note: str = "",
                   color: np.ndarray | None = None) -> list[Section]:
    """A curve in 3-D (three components) or in the plane (two)."""
    if xyz.shape[1] >= 3:
        return scatter3d_section(xyz[:, :3], (names[0], names[1], names[2]), title, note,
                                 color=color)
    go = _go()
    idx = pick(xyz.shape[0])
    fig = go.Figure(go.Scatter(x=xyz[idx, 0], y=xyz[idx, 1], mode="lines", name=title))
    fig.update_layout(title=title, height=460, template="plotly_white",
                      xaxis_title=names[0], yaxis_title=names[1])
    return [Section(title, fig, note)]


def _attractor_views(run: Run) -> list[Section]:
    """``attractor``: the orbit (3-D or plane), the periodic orbit, the Lyapunov exponents'
    running estimates, the Poincare section, and a parameter scan's spectra and returns."""
    go = _go()
    ds = run.ds
    names = (tuple(str(c) for c in ds["component"].values) if "component" in ds.coords
             else ("z1", "z2", "z3"))
    out: list[Section] = []
    system = str(ds.attrs.get("system", "attractor"))
    if "trajectory" in ds.data_vars:
        z = np.asarray(ds["trajectory"].values, dtype=float)
        t = np.asarray(ds["trajectory_time"].values, dtype=float)
        out += _curve_section(z, names, f"The {system} attractor (orbit after the transient)",
                              f"t from {t[0]:.4g} to {t[-1]:.4g}, {t.size} states; colour: t",
                              color=t)
    if "orbit" in ds.data_vars:
        mult = ", ".join(f"{a:+.6g}{b:+.3g}i" for a, b in np.asarray(ds["floquet"].values))
        out += _curve_section(np.asarray(ds["orbit"].values, dtype=float), names,
                              "Periodic orbit",
                              f"period {float(ds.attrs.get('period', np.nan)):.10g}; "
                              f"Floquet multipliers {mult}")
    if "lyapunov_convergence" in ds.data_vars:
        tb = np.asarray(ds["block_time"].values, dtype=float)
        conv = np.asarray(ds["lyapunov_convergence"].values, dtype=float)
        lam = np.asarray(ds["lyapunov"].values, dtype=float)
        err = np.asarray(ds["lyapunov_error"].values, dtype=float)
        fig = go.Figure()
        for i in range(conv.shape[1]):
            fig.add_trace(go.Scatter(x=tb, y=conv[:, i], mode="lines+markers",
                                     name=f"lambda_{i + 1}"))
        fig.update_layout(title="Lyapunov exponents: running estimates", height=400,
                          template="plotly_white", xaxis_title="averaging time",
                          yaxis_title="exponent")
        note = ("final " + ", ".join(f"{v:+.5f} +- {e:.5f}" for v, e in zip(lam, err))
                + f"; sum {float(ds.attrs.get('lyapunov_sum', lam.sum())):.8g} against the mean"
                f" divergence {float(ds.attrs.get('divergence_mean', np.nan)):.8g}; "
                f"Kaplan-Yorke dimension {float(ds.attrs.get('kaplan_yorke', np.nan)):.5f}")
        out.append(Section("Lyapunov exponents", fig, note))
    if "section" in ds.data_vars:
        pts = np.asarray(ds["section"].values, dtype=float)
        plane = str(ds.attrs.get("section_plane", ""))
        coord = plane.partition("=")[0]
        fixed = names.index(coord) if coord in names else int(np.argmin(np.ptp(pts, axis=0)))
        free = [i for i in range(pts.shape[1]) if i != fixed][:2]
        if len(free) == 2:
            out += points_section(pts[:, free], (names[free[0]], names[free[1]]),
                                  f"Poincare section {plane or names[fixed]}",
                                  f"{pts.shape[0]} increasing crossings; colour: time",
                                  color=np.asarray(ds["section_time"].values))
        else:
            fig = go.Figure(go.Scatter(x=np.asarray(ds["section_time"].values),
                                       y=pts[:, free[0]], mode="markers", name="section"))
            fig.update_layout(title=f"Poincare section {plane}", height=380,
                              template="plotly_white", xaxis_title="t",
                              yaxis_title=names[free[0]])
            out.append(Section("Poincare section", fig, f"{pts.shape[0]} crossings"))
    if "scan_lyapunov" in ds.data_vars:
        par = str(ds.attrs.get("scan_parameter", "parameter"))
        vals = np.asarray(ds["scan_values"].values, dtype=float)
        lam = np.asarray(ds["scan_lyapunov"].values, dtype=float)
        err = np.asarray(ds["scan_lyapunov_error"].values, dtype=float)
        fig = go.Figure([go.Scatter(x=vals, y=lam[:, i], mode="lines+markers",
                                    name=f"lambda_{i + 1}",
                                    error_y={"type": "data", "array": err[:, i]})
                         for i in range(lam.shape[1])])
        fig.update_layout(title=f"Lyapunov spectrum against {par}", height=400,
                          template="plotly_white", xaxis_title=par, yaxis_title="exponent")
        out.append(Section("Lyapunov scan", fig, f"{vals.size} values of {par}"))
        if "scan_section" in ds.data_vars:
            pts = np.asarray(ds["scan_section"].values, dtype=float)
            counts = np.asarray(ds["scan_section_count"].values, dtype=int)
            xs = np.concatenate([np.full(c, v) for v, c in zip(vals, counts)])
            ys = np.concatenate([pts[i, :c, 0] for i, c in enumerate(counts)])
            keep = pick(xs.size)
            fig = go.Figure(go.Scattergl(x=xs[keep], y=ys[keep], mode="markers",
                                         marker={"size": 3}, name="returns"))
            fig.update_layout(title=f"Section returns against {par} ({names[0]})", height=400,
                              template="plotly_white", xaxis_title=par,
                              yaxis_title=names[0])
            out.append(Section("Bifurcation diagram", fig, f"{xs.size} returns"))
    return out


def _is_attractor(run: Run) -> bool:
    return any(_has(run, n) for n in ("lyapunov_convergence", "section", "scan_lyapunov"))


# -------------------------------------------------------------------------------- continuum
#: The energy parts of the continuum runs (their sum is the conserved total ``energy``).
_ENERGY_PARTS = ("kinetic_energy", "magnetic_energy", "internal_energy")

#: The fields drawn together under one slider, by command and grid dimension, with a title
#: (the other fields get a figure each).
_MAIN_FIELDS = {("fluid", 1): (("rho", "u", "T"), "Profiles of density rho, velocity u and "
                               "temperature T"),
                ("fluid", 2): (("omega", "u", "v"), "Vorticity omega and velocity (u, v)"),
                ("mhd", 2): (("omega", "j"), "Vorticity omega and current density j")}


def _continuum_views(run: Run) -> list[Section]:
    """``fluid`` and ``mhd``: the energy split into its parts and their exchange, the other
    diagnostics, and the main fields under one time slider."""
    go = _go()
    ds = run.ds
    out: list[Section] = []
    parts = [p for p in _ENERGY_PARTS if p in ds.data_vars]
    if parts and "energy" in ds.data_vars:
        t = run.t
        idx = pick(t.size)
        fig = go.Figure()
        for name in ("energy", *parts):
            x = np.asarray(ds[name].values, dtype=float)
            fig.add_trace(go.Scatter(x=t[idx], y=(x - x[0])[idx], mode="lines",
                                     name=f"{name} - {name}(0)"))
        fig.update_layout(title="Energy exchange: each part's change", height=380,
                          template="plotly_white", xaxis_title="t")
        H = np.asarray(ds["energy"].values, dtype=float)
        moved = {p: float(ds[p].values[-1] - ds[p].values[0]) for p in parts}
        note = ("change by t(end): " + ", ".join(f"{k} {v:+.4g}" for k, v in moved.items())
                + f"; total {float(H[-1] - H[0]):+.3g}")
        out.append(Section("Energy exchange", fig, note))
    grids = grid_variables(run)
    command = run.command or run.record.get("command")
    ndim = run.ds[grids[0]].ndim - 1 if grids else 0
    names, title = _MAIN_FIELDS.get((str(command), ndim), ((), ""))
    main = [n for n in names if n in grids]
    if len(main) > 1:
        out += fields_section(run, main, title)
    if parts and "energy" in ds.data_vars:
        out += line_section(run, ["energy", *parts], "Energy and its parts")
    skip = {"energy", "entropy", "mass", "momentum", *parts, *grids}
    rest = [k for k in run.series() if k not in skip and ds[k].ndim == 1]
    for name in rest:
        out += line_section(run, [name], name)
    return out


def _is_continuum(run: Run) -> bool:
    return "run_json" in run.ds.attrs and run.record.get("command") in ("fluid", "mhd")


# ------------------------------------------------------------------------------------ learn
def _learn_views(run: Run) -> list[Section]:
    """``learn`` (``trajectories.nc``): held-out data against the learned model and the
    baseline with a slider over trajectories, the learned H and S along them and along the
    discrete-gradient runs, the error per trajectory and the loss curves."""
    from plotly.subplots import make_subplots

    go = _go()
    ds = run.ds
    t = run.t
    names = [str(c) for c in ds["component"].values]
    ids = [int(i) for i in ds["trajectory"].values]
    n = len(names)
    keep = pick(len(ids), MAX_FRAMES)
    it = pick(t.size)
    z = {k: np.asarray(ds[k].values, dtype=float) for k in ("z_true", "z_model", "z_baseline")}
    styles = {"z_true": ("data", {"mode": "markers", "marker": {"size": 4, "color": "black"}}),
              "z_model": ("metriplectic model", {"mode": "lines", "line": {"color": "#1f77b4"}}),
              "z_baseline": ("neural ODE", {"mode": "lines",
                                            "line": {"color": "#d62728", "dash": "dash"}})}
    frames = []
    for j in keep:
        data = []
        for c in range(n):
            ax, ay = ("x" if c == 0 else f"x{c + 1}"), ("y" if c == 0 else f"y{c + 1}")
            for key, (label, style) in styles.items():
                data.append(go.Scatter(x=t[it], y=z[key][j, it, c], name=label, xaxis=ax,
                                       yaxis=ay, legendgroup=label, showlegend=c == 0, **style))
        frames.append(data)
    base = make_subplots(rows=n, cols=1, shared_xaxes=True, subplot_titles=names,
                         vertical_spacing=0.06)
    fig = slider_figure(frames, [str(ids[j]) for j in keep],
                        "Held-out trajectories: data, learned model, neural ODE",
                        prefix="trajectory ", base=base)
    for c in range(n):
        lo = min(np.nanmin(z[k][:, :, c]) for k in ("z_true", "z_model"))
        hi = max(np.nanmax(z[k][:, :, c]) for k in ("z_true", "z_model"))
        pad = 0.1 * (hi - lo) or 1.0
        fig.update_yaxes(range=[lo - pad, hi + pad], row=c + 1, col=1)
    fig.update_xaxes(title_text="t", row=n, col=1)
    fig.update_layout(height=max(460, 200 * n + 160))
    em, eb = np.asarray(ds["error_model"].values), np.asarray(ds["error_baseline"].values)
    out = [Section("Learned against true trajectories", fig,
                   f"{len(keep)} of {len(ids)} held-out trajectories; mean relative L2 error "
                   f"{np.mean(em):.3e} (model), {np.mean(eb):.3e} (neural ODE)")]
    fig = make_subplots(rows=1, cols=2, subplot_titles=["learned H - H(0)", "learned S - S(0)"])
    for label, key_h, key_s, tt, dash in (
            ("along the data", "H_true", "S_true", t, "dot"),
            ("along the model's discrete-gradient run", "dg_H", "dg_S",
             np.asarray(ds["dg_t"].values, dtype=float), "solid")):
        H, S = np.asarray(ds[key_h].values), np.asarray(ds[key_s].values)
        ik = pick(tt.size)
        for j in keep[:10]:
            show = bool(j == keep[0])
            fig.add_trace(go.Scatter(x=tt[ik], y=(H[j] - H[j, 0])[ik], mode="lines",
                                     name=label, legendgroup=label, showlegend=show,
                                     line={"dash": dash}), row=1, col=1)
            fig.add_trace(go.Scatter(x=tt[ik], y=(S[j] - S[j, 0])[ik], mode="lines",
                                     name=label, legendgroup=label, showlegend=False,
                                     line={"dash": dash}), row=1, col=2)
    fig.update_layout(title="Learned energy and entropy", height=400, template="plotly_white",
                      legend={"orientation": "h", "y": -0.2})
    dgH, dgS = np.asarray(ds["dg_H"].values), np.asarray(ds["dg_S"].values)
    scale = np.maximum(np.abs(dgH[:, :1]), 1e-300)
    out.append(Section("Learned energy and entropy", fig,
                       f"discrete gradient: max |H - H(0)|/|H(0)| "
                       f"{np.nanmax(np.abs(dgH - dgH[:, :1]) / scale):.2e}, smallest S step "
                       f"{np.nanmin(np.diff(dgS, axis=1)):.2e}; at most 10 trajectories drawn"))
    fig = go.Figure([go.Scatter(x=ids, y=em, mode="markers", name="metriplectic model"),
                     go.Scatter(x=ids, y=eb, mode="markers", name="neural ODE")])
    fig.update_layout(title="Relative L2 error per held-out trajectory", height=360,
                      template="plotly_white", xaxis_title="trajectory")
    fig.update_yaxes(type="log")
    out.append(Section("Error per trajectory", fig))
    fig = go.Figure()
    for key in ("loss", "val", "baseline_loss", "baseline_val"):
        if key in ds.data_vars:
            y = np.asarray(ds[key].values, dtype=float)
            ie = pick(y.size)
            fig.add_trace(go.Scatter(x=(np.arange(y.size) + 1)[ie], y=y[ie], mode="lines",
                                     name=key))
    if fig.data:
        fig.update_layout(title="Loss per epoch", height=360, template="plotly_white",
                          xaxis_title="epoch")
        fig.update_yaxes(type="log")
        out.append(Section("Loss", fig))
    return out


def _is_learn(run: Run) -> bool:
    return _has(run, "z_true", "z_model", "dg_H")


# ---------------------------------------------------------------------------------- generic
def _generic_views(run: Run) -> list[Section]:
    """Any other file: every variable along time with at most 12 components, as time series."""
    fields = set(grid_variables(run))
    out: list[Section] = []
    for name in run.series():
        if name in ("energy", "entropy") or name in fields or run.ds[name].ndim > 2:
            continue
        out += line_section(run, [name], name)
    return out


#: The kinds, in the order they are tried.
KINDS: list[Kind] = [
    Kind("vlasov", ("vlasov",), _is_vlasov, _vlasov_views,
         "collisional Vlasov-Poisson particle-in-cell"),
    Kind("landau", ("landau",), _is_landau, _landau_views,
         "Landau collision operator as a particle system"),
    Kind("control", ("control",), _is_control, _control_views,
         "servo-motor as an attitude controller"),
    Kind("sweep", ("sweep",), _is_sweep, _sweep_views, "many starts over the sphere"),
    Kind("trajectory", ("simulate", "reproduce"), _is_trajectory, _trajectory_views,
         "one integration of a metriplectic system"),
    Kind("attractor", ("attractor",), _is_attractor, _attractor_views,
         "Lyapunov spectrum, section, periodic orbit or scan of an open system"),
    Kind("fluid", ("fluid",), lambda run: _is_continuum(run) and run.record["command"] ==
         "fluid", _continuum_views, "continuum fluid on a periodic grid or between walls"),
    Kind("mhd", ("mhd",), lambda run: _is_continuum(run) and run.record["command"] == "mhd",
         _continuum_views, "2-D incompressible MHD on a periodic grid"),
    Kind("learn", ("learn",), _is_learn, _learn_views,
         "a metriplectic model learned from trajectories, on held-out data"),
]

GENERIC = Kind("generic", (), lambda run: True, _generic_views,
               "time series of every variable along the time axis")


def kind_of(run: Run) -> Kind:
    """The kind of ``run``: by its command when a kind names it, else by its variables."""
    if run.command is not None:
        for kind in KINDS:
            if run.command in kind.commands:
                return kind
    for kind in KINDS:
        if kind.detect(run):
            return kind
    return GENERIC
