"""Every figure of every command, drawn and read back by a checker.

``simulate --plot`` runs a tiny run of the user's own file in-process; the other commands'
figures are drawn by the plotting functions their ``--plot`` calls, from arrays shaped like a
run's output (see the note above ``T``).

The checker (:func:`problems`) holds each Axes of a drawn figure to what a reader needs:
- an axis that shows tick labels has a label, and the label ends with its unit in brackets
  (``t [1/ω_p]``, ``angle [deg]``, ``[dimensionless]`` where the quantity has none);
- the figure's titles (suptitle or Axes titles) carry the run's parameters;
- no axis uses matplotlib's offset notation (``1e-12+1.055e-1``): a drift is plotted relative
  to its start, not as an offset of the raw value;
- an entropy panel shows S - S(0) (or a production), not S, whose change is invisible next to
  its size;
- a log axis neither drops non-positive values silently nor clips zeros to a floor without
  saying so;
- tick labels do not repeat (a raw value near a constant, its offset turned off).

``Figure.savefig`` is wrapped so that the figures are kept for the checks; the negative controls
give the checker each of these mistakes in turn, and the positive control the same figure fixed.
"""

from __future__ import annotations

import contextlib
import io
import re
import shutil
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.figure  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from metriplectic.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
UNIT = re.compile(r"\[[^\[\]]+\]\s*$")
ENTROPY = re.compile(r"entropy|(^|[^\w(])S([^\w(]|$)")
RELATIVE = re.compile(r"S\s*\(0\)|S₀|S_0|production|dS|ΔS")
CLIP_WORDS = re.compile(r"clip|zero|floor|below", re.I)


def _nows(text: str) -> str:
    return "".join(text.split())


def _texts(ax: Any) -> str:
    parts = [ax.get_title(loc) for loc in ("left", "center", "right")]
    parts += [ax.xaxis.get_label().get_text(), ax.yaxis.get_label().get_text()]
    parts += [t.get_text() for t in ax.texts]
    legend = ax.get_legend()
    if legend is not None:
        parts += [t.get_text() for t in legend.get_texts()]
    return " ".join(parts)


def _axes_of(ax: Any) -> list[tuple[str, Any]]:
    out = [("x", ax.xaxis), ("y", ax.yaxis)]
    if hasattr(ax, "zaxis"):
        out.append(("z", ax.zaxis))
    return out


def _shows_ticks(axis: Any) -> bool:
    return axis.get_visible() and any(t.get_visible() and t.get_text().strip()
                                      for t in axis.get_ticklabels())


def problems(fig: Any, params: list[str]) -> list[str]:
    """What a reader of ``fig`` would miss; ``params`` must appear in its titles (spaces
    ignored, so ``"k=0.5"`` matches ``k = 0.5``)."""
    fig.canvas.draw()
    found: list[str] = []
    titles = [fig._suptitle.get_text() if fig._suptitle is not None else ""]
    titles += [ax.get_title(loc) for ax in fig.axes for loc in ("left", "center", "right")]
    if not any(t.strip() for t in titles):
        found.append("no title")
    joined = _nows(" ".join(titles))
    found += [f"title lacks {p!r}" for p in params if _nows(p) not in joined]
    for i, ax in enumerate(fig.axes):
        where = f"axes {i} ({ax.get_title() or ax.yaxis.get_label().get_text()!r})"
        for name, axis in _axes_of(ax):
            label = axis.get_label().get_text()
            if _shows_ticks(axis):
                ticks = [t.get_text() for t in axis.get_ticklabels()
                         if t.get_visible() and t.get_text().strip()]
                if axis.get_scale() == "linear" and len(set(ticks)) < len(ticks):
                    found.append(f"{where}: {name} tick labels repeat {ticks} (a raw value "
                                 "near a constant: plot its change)")
                if not label.strip():
                    found.append(f"{where}: no {name} label")
                elif not UNIT.search(label):
                    found.append(f"{where}: {name} label {label!r} has no [unit]")
            offset = axis.get_offset_text().get_text()
            if offset:
                found.append(f"{where}: {name} axis offset text {offset!r}")
        ylabel = ax.yaxis.get_label().get_text()
        text = ylabel if ylabel.strip() else ax.get_title()  # what the panel says it shows
        if ENTROPY.search(text) and not RELATIVE.search(text):
            found.append(f"{where}: entropy shown raw ({text!r}), not S - S(0)")
        if ax.get_yscale() == "log":
            words = _texts(ax)
            for line in ax.get_lines():
                if line.get_transform() is not ax.transData:  # axvline: y in axes fractions
                    continue
                y = np.asarray(line.get_ydata(), float)
                y = y[np.isfinite(y)]
                if y.size < 2:
                    continue
                if np.any(y <= 0):
                    found.append(f"{where}: {line.get_label()!r} has values <= 0 on a log axis "
                                 "(dropped silently)")
                floor = y.min()
                if 0 < floor < 1e-6 and 10.0 ** round(np.log10(floor)) == floor and \
                        not CLIP_WORDS.search(words):
                    found.append(f"{where}: {line.get_label()!r} clipped at {floor:g} unsaid")
    return found


class Recorder:
    """``Figure.savefig`` that keeps the figure (once per figure) and writes an empty file in
    its place: :func:`problems` draws it once, the check needs no PNG or SVG encoding."""

    def __init__(self) -> None:
        self.figures: dict[str, Any] = {}
        self._orig = matplotlib.figure.Figure.savefig

    def __enter__(self) -> Recorder:
        rec = self

        def savefig(fig: Any, fname: Any, *args: Any, **kw: Any) -> None:
            name = Path(str(fname)).name
            if not name.endswith((".png", ".svg")):  # an atomic write's temporary: its target
                name = re.sub(r"^\.?(.*?\.(png|svg)).*$", r"\1", name)
            if all(f is not fig for f in rec.figures.values()):
                rec.figures[Path(name).stem] = fig
            Path(fname).write_bytes(b"")

        matplotlib.figure.Figure.savefig = savefig
        return self

    def __exit__(self, *exc: Any) -> None:
        matplotlib.figure.Figure.savefig = self._orig


def _run(argv: list[str]) -> tuple[dict[str, Any], str, str]:
    out, err = io.StringIO(), io.StringIO()
    with Recorder() as rec, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, (argv, err.getvalue())
    return rec.figures, out.getvalue(), err.getvalue()


def _drift(n: int, scale: float, seed: int) -> np.ndarray:
    """Round-off-sized noise about 1: what a conserved quantity looks like to a plot."""
    return 1.0 + scale * np.finfo(float).eps * np.random.default_rng(seed).standard_normal(n)




# ------------------------------------------------------------------------- the figures
# A tiny run of the command a newcomer meets first (`simulate` of their own file, --plot wiring
# included); the others are drawn by their plotting functions from arrays shaped like a run's
# output, with the worst case for a plot: conserved quantities at round-off, exact zeros on log
# axes, an entropy of size 1 changing by 1e-6. (Their runs compile for minutes in all; their
# --plot options are run by each command's own tests.)
T = np.linspace(0.0, 2.0, 41)


def _simulate(d: Path) -> tuple[dict[str, Any], str]:
    figs, out, _ = _run(["simulate", "examples/my_pendulum.py:make", "--set", "gamma=0.37",
                         "--t-end", "2", "--n-save", "20", "--plot", str(d)])
    return figs, out


def _control(d: Path) -> tuple[dict[str, Any], str]:
    from metriplectic.control import ControlResult, plot_run

    n = len(T)
    L = np.stack([0.1 * np.exp(-T), np.ones(n), 0.1 * np.exp(-T)], axis=1)
    angle = np.arctan(0.14 * np.exp(-T))
    angle[-2:] = 0.0  # on the axis to round-off: the log axis must say where it draws it
    res = ControlResult(t=T, L=L, torque=1e-3 * L, omega=L / 5, power=1e-19 * np.sin(T),
                        energy=0.1 * _drift(n, 4, 10), angle=angle,
                        summary={"controller": "servo", "gain": 0.13, "inertia": [10, 5, 1],
                                 "time_to_1deg": 1.2})
    with Recorder() as rec:
        plot_run(res, d)
    return rec.figures, ""


def _landau(d: Path, monkeypatch: Any) -> tuple[dict[str, Any], str]:
    from types import SimpleNamespace

    import metriplectic.landau.driver as driver
    from metriplectic.landau.plots import write_figures

    p = driver.setup("bkw2d", 8)
    n = 3
    t = np.array([0.0, 0.1, 0.2])
    e = np.array([0.0, 0.0, 2.2e-16])  # exact zeros: the log axis must say where it draws them
    obs = {"fourth_moment": 8.0 * _drift(n, 4, 1), "entropy": 3.2 + 1e-6 * t,
           "f_log_f": -3.2 - 1e-6 * t, "energy_error": e, "momentum_error": e,
           "l2_error": np.array([0.01, 0.011, 0.012])}
    r = SimpleNamespace(problem=p, obs=obs, t=t, v=np.stack([p.v0] * n), method="dg", dt=0.05)
    side = []

    def fake(problem: Any, method: str, dt: float, t_end: float, n_save: int) -> Any:
        side.append(problem.n)
        return SimpleNamespace(obs={"l2_error": np.array([0.04 * (8 / problem.n) ** 2])})

    monkeypatch.setattr(driver, "simulate", fake)
    said: list[str] = []
    with Recorder() as rec:
        write_figures(r, str(d), say=said.append)
    assert side == [4, 6]
    return rec.figures, "\n".join(said)


def _vlasov_report(collisions: float) -> dict[str, Any]:
    n = len(T)
    rep = {"t": T, "field_energy": 1e-3 * np.exp(-0.3 * T), "mode1_abs": 0.03 * np.exp(-0.15 * T),
           "kinetic_energy": 12.5 * _drift(n, 8, 2), "energy": 12.5 * _drift(n, 8, 3),
           "momentum": 1e-17 * np.random.default_rng(4).standard_normal((n, 2)),
           "entropy": 40.0 + 1e-5 * np.sin(T) + 1e-6 * T, "k": 0.5, "alpha": 0.013,
           "particles": 2000, "cells": 16, "collisions": collisions, "kernel": "maxwell",
           "dt": 0.05, "fit": {"gamma": -0.15, "omega": 1.41, "window": [0.0, 2.0],
                               "amplitude": 0.03},
           "reference": {"gamma": -0.1533, "omega": 1.4156}}
    if collisions > 0:
        rep["collision_entropy_change"] = np.full(n - 1, 2e-8)
    return rep


def _vlasov(d: Path, collisions: float) -> tuple[dict[str, Any], str]:
    from metriplectic.vlasov.report import write_plots

    with Recorder() as rec:
        write_plots(_vlasov_report(collisions), d)
    return rec.figures, ""


def _continuum(d: Path, dims: int) -> tuple[dict[str, Any], str]:
    from types import SimpleNamespace

    from metriplectic.cli._continuum import _plots

    n, m = len(T), 8
    x = np.linspace(0, 2 * np.pi, m, endpoint=False)
    if dims == 1:  # the sound wave: a density 1 + 1e-6 cos x
        states = {"rho": 1.0 + 1e-6 * np.cos(x)[None, :] * np.cos(T)[:, None]}
    else:
        states = {"omega": np.sin(x)[None, :, None] * np.cos(x)[None, None, :] * np.ones((n, 1, 1))}
    name = next(iter(states))
    setup = SimpleNamespace(fields=lambda st: {name: st[name]}, plot=None)
    H = 3.0 * _drift(n, 4, 5)
    H[:3] = 3.0  # exact zeros of |H - H0|
    report = {"problem": "sound-wave" if dims == 1 else "taylor-green", "grid": m,
              "dt": 0.05, "method": "dg", "params": {"mu": 0.02, "kappa": 0.021},
              "t": T, "kinetic_energy": 1e-13 * np.cos(T) ** 2,
              "internal_energy": 3.0 - 1e-13 * np.cos(T) ** 2, "energy": H,
              "entropy": 30.0 + 1e-9 * T}
    with Recorder() as rec:
        _plots(setup, report, states, str(d))
    return rec.figures, ""


def _sweep(d: Path) -> tuple[dict[str, Any], str]:
    from metriplectic import sweep as sw

    L0 = sw.fibonacci_sphere(6)
    res = sw.SweepResult(L0=L0, axis=np.array([1, 1, 3, 1, 0, 1]), L_final_norm=np.ones(6),
                         time_to_1deg=np.full(6, 50.0),
                         time_to_angle_tol=np.array([90.0, 80, 70, 60, np.nan, 95]),
                         energy_rel_error_max=np.full(6, 1e-12), t_final=np.full(6, 90.0),
                         steps=np.full(6, 100))
    res.attrs = {"inertia": [10.0, 5.0, 1.0], "gain": 0.1, "t_max": 100.0,
                 "rtol": sw.DEFAULT_RTOL, "angle_tol": sw.ANGLE_TOL, "chunk": 6}
    with Recorder() as rec:
        sw.plot_sweep(res, d)
    return rec.figures, ""


def _reproduce(d: Path) -> tuple[dict[str, Any], str]:
    from metriplectic.reproduce import RunResult, _figure_pair
    from metriplectic.trajectory import Trajectory

    n = len(T)
    L = np.stack([0.1 * np.exp(-T), np.ones(n), 0.1 * np.exp(-T)], axis=1)
    traj = Trajectory(t=T, z=L, energy=0.1 * _drift(n, 4, 6), entropy=0.5 + 1e-3 * T,
                      names=("L1", "L2", "L3"), method="dopri8")
    res = RunResult(gain=0.1, L0=(0.1, 1.0, 0.1), traj=traj, t_end=2.0, summary={"axis": 2})
    d.mkdir()
    with Recorder() as rec:
        _figure_pair(res, 0, (10.0, 5.0, 1.0), d)
    return rec.figures, ""


def _cycle(d: Path) -> tuple[dict[str, Any], str]:
    from metriplectic.cycle.figures import plot_cycle_convergence

    n = len(T)
    dist = 0.5 * np.exp(-8 * T)
    dist[-3:] = 0.0  # reached the family to round-off
    chi = np.stack([np.pi / 2 + 0.1 * np.exp(-T), 0.2 * T, 0.3 * T], axis=1)
    data = {"t": T, "p": np.stack([0.1 * np.exp(-T)] * 3, axis=1), "chi": chi,
            "L": np.stack([0.1 * np.exp(-T), np.ones(n), 0.1 * np.exp(-T)], axis=1),
            "distance": dist, "cycle_chi": chi, "cycle_p": np.zeros((n, 3)),
            "reference_t0": 0.5, "reference_d0": 0.01, "rate": -2.0, "inertia": [5.0, 10.0, 1.0],
            "gain": 0.1, "omega": 0.44}
    with Recorder() as rec:
        plot_cycle_convergence(data, d / "cycle_convergence")
    return rec.figures, ""


def _attractor(d: Path) -> tuple[dict[str, Any], str]:
    from types import SimpleNamespace as NS

    from metriplectic.attractors.plots import plot_results

    lam = NS(convergence_t=T[1:], convergence=np.stack([0.9 + 0.1 / T[1:], 0 * T[1:],
                                                        -14.5 + 0.1 / T[1:]], axis=1),
             exponents=np.array([0.9, 0.0, -14.5]), errors=np.array([0.01, 0.01, 0.02]))
    pts = np.random.default_rng(7).standard_normal((50, 3))
    scan = ("rho", np.array([10.0, 28.0]), [lam, lam])
    data = {"lyapunov": lam, "section": NS(coord="z", value=27.0, points=pts),
            "orbit": NS(orbit=pts[:, :2], period=1.5), "scan": scan,
            "scan_section": (np.stack([pts, pts]), np.array([50, 40]), "z = 27")}
    out = {"system": "lorenz", "parameters": {"sigma": 10.0, "rho": 28.0, "beta": 8 / 3}}
    with Recorder() as rec:
        plot_results(d, out, data, NS(names=("x", "y", "z")))
    return rec.figures, ""


def _learn(d: Path) -> tuple[dict[str, Any], str]:
    from types import SimpleNamespace as NS

    from metriplectic.learn.report import write_report

    n, k = len(T), 4
    z = np.stack([np.stack([np.cos(T + j), np.sin(T + j), 0.1 * T], axis=1) for j in range(k)])
    H = 1.0 + 0 * T
    z[:, :, 2] += 40.0  # an entropy component of size 40 changing by 0.2
    def H_of(zi):  # the learned H and S of a model (the report evaluates them along runs)
        return 0.5 * (zi[0] ** 2 + zi[1] ** 2) + 0.0 * zi[2]

    def S_of(zi):
        return zi[2]

    result = NS(data=NS(t=T, z=z, names=("q", "p", "S"), dim=3), test_index=np.array([1, 3]),
                model=NS(H=H_of, S=S_of),
                metrics={"epochs": 3}, hyper={"width": 24, "depth": 2, "rank": 1,
                                               "config": {"epochs": 3, "seed": 0}},
                history={"loss": [1.0, 0.5, 0.3], "val": [1.1, 0.6, 0.35],
                         "baseline_loss": [1.0, 0.7, 0.5], "baseline_val": [1.2, 0.8, 0.6]},
                predictions={"model": z[[1, 3]], "baseline": z[[1, 3]] * 1.01, "dg_t": T,
                             "dg_H": np.stack([H * _drift(n, 4, 8)] * 2),
                             "dg_S": np.stack([2.0 + 1e-7 * T] * 2)})
    d.mkdir()
    with Recorder() as rec:
        write_report(d, result)
    return rec.figures, ""


#: figure set -> (what draws it, {figure name: parameters its titles must carry})
CASES: dict[str, tuple[Any, dict[str, list[str]]]] = {
    "simulate": (_simulate, {"my-pendulum": ["gamma=0.37", "C=10", "dopri8"]}),
    "control": (_control, {"control": ["gain=0.13", "I=(10,5,1)", "L(0)=(0.1,1,0.1)"]}),
    "landau": (_landau, {f"bkw2d-{k}": ["n=8", "dt=0.05", "dg"] for k in
                         ("density", "fourth-moment", "entropy-energy", "l2-error")}),
    "vlasov": (lambda d: _vlasov(d, 0.05), {"landau-damping": [
        "k=0.5", "alpha=0.013", "particles=2000", "cells=16", "collisions=0.05", "dt=0.05"]}),
    "vlasov-collisionless": (lambda d: _vlasov(d, 0.0), {"landau-damping": ["collisions=0"]}),
    "fluid": (lambda d: _continuum(d, 1), {"series": ["grid=8", "dt=0.05", "mu=0.02"],
                                           "field": ["grid=8", "kappa=0.021"]}),
    "fluid-2d": (lambda d: _continuum(d, 2), {"series": ["grid=8"], "field": ["grid=8"]}),
    "sweep": (_sweep, {"sweep_map": ["2kC'=0.1", "I=(10,5,1)"]}),
    "reproduce": (_reproduce, {"figure01": ["2kC′=0.1", "L(0)=(0.1,1,0.1)", "I=(10,5,1)"],
                               "figure02": ["2kC′=0.1", "L(0)=(0.1,1,0.1)", "I=(10,5,1)"]}),
    "reproduce-cycle": (_cycle, {"cycle_convergence": ["(5,10,1)", "2kC'=+0.1"]}),
    "attractor": (_attractor, {f: ["rho=28", "sigma=10"] for f in (
        "lyapunov_convergence", "poincare_section", "periodic_orbit", "scan_lyapunov",
        "bifurcation")}),
    "learn": (_learn, {f: ["width=24", "depth=2", "seed=0"] for f in (
        "trajectories", "energy_entropy", "loss")}),
}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    home = tmp_path_factory.mktemp("figures")
    (home / "examples").mkdir()
    shutil.copy(ROOT / "examples" / "my_pendulum.py", home / "examples")
    mp_ = pytest.MonkeyPatch()
    try:  # undone even when a drawing fails: the patches must not reach other test files
        mp_.chdir(home)
        done = {}
        for key, (draw, _) in CASES.items():
            done[key] = draw(home / key, mp_) if draw is _landau else draw(home / key)
        yield done
    finally:
        mp_.undo()
        plt.close("all")


FIGS = [(key, name) for key, (_, figs) in CASES.items() for name in figs]


@pytest.mark.parametrize(("case", "name"), FIGS, ids=[f"{c}-{n}" for c, n in FIGS])
def test_figure_is_labelled_with_units_parameters_and_relative_drifts(rendered, case, name):
    figures = rendered[case][0]
    assert name in figures, sorted(figures)
    found = problems(figures[name], CASES[case][1][name])
    assert not found, "\n".join(found)


@pytest.mark.parametrize("case", list(CASES))
def test_every_written_figure_is_checked(rendered, case):
    assert sorted(rendered[case][0]) == sorted(CASES[case][1])


def test_plot_side_runs_and_written_files_are_announced(rendered):
    assert rendered["landau"][1] == ("the L2-error figure also runs n = 4, 6 (same case, method, "
                                     "dt and t_end)")
    assert rendered["simulate"][1].rstrip().endswith("my-pendulum.png")


def _entropy_axes(fig: Any) -> Any:
    return next(ax for ax in fig.axes if "S - S(0)" in ax.yaxis.get_label().get_text())


def test_vlasov_entropy_panel_says_why_it_falls(rendered):
    """The regularised entropy is no Casimir of the particle bracket: the panel says so, and in a
    collisional run draws the collision sub-steps' own production, which never falls."""
    ax = _entropy_axes(rendered["vlasov"][0]["landau-damping"])
    assert "Casimir" in ax.get_title(loc="left")
    lines = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in ax.get_lines()}
    col = next(v for k, v in lines.items() if k.startswith("collision sub-steps"))
    assert col[0] == 0 and np.all(np.diff(col) >= 0)
    np.testing.assert_allclose(col[-1], 2e-8 * (len(T) - 1))
    # read back from a file, the series of the collision sub-steps is absent: not drawn as 0
    rep = _vlasov_report(0.05)
    del rep["collision_entropy_change"]
    from metriplectic.vlasov.report import write_plots

    with Recorder() as rec:
        write_plots(rep, Path("back"))
    back = _entropy_axes(rec.figures["landau-damping"])
    assert "collisions only raise S" in back.get_title(loc="left")
    assert not any(ln.get_label().startswith("collision") for ln in back.get_lines())
    bare = _entropy_axes(rendered["vlasov-collisionless"][0]["landau-damping"])
    assert "collisionless" in bare.get_title(loc="left")
    assert not any(ln.get_label().startswith("collision") for ln in bare.get_lines())


# ------------------------------------------------------------------ negative controls
def _bad(kind: str) -> Any:
    fig, ax = plt.subplots()
    t = np.linspace(0, 1, 11)
    if kind == "unlabelled":
        ax.plot(t, t)
        ax.set_title("k = 0.5")
    elif kind == "no unit":
        ax.plot(t, t)
        ax.set(xlabel="t", ylabel="x [m]", title="k = 0.5")
    elif kind == "offset":  # a conserved energy drawn raw
        ax.plot(t, 0.1055 * _drift(11, 4, 9))
        ax.set(xlabel="t [s]", ylabel="H [J]", title="k = 0.5")
    elif kind == "raw entropy":
        ax.plot(t, 40 + t)
        ax.set(xlabel="t [s]", ylabel="entropy S [J/K]", title="k = 0.5")
    elif kind == "silent clip":
        ax.semilogy(t, np.maximum(np.where(t > 0.5, 0.0, t), 1e-17))
        ax.set(xlabel="t [s]", ylabel="error [dimensionless]", title="k = 0.5")
    elif kind == "dropped zeros":
        ax.semilogy(t, np.where(t > 0.5, 0.0, t + 1e-3))
        ax.set(xlabel="t [s]", ylabel="error [dimensionless]", title="k = 0.5")
    elif kind == "repeated ticks":  # an offset turned off, the raw value kept
        from metriplectic._plotting import plain_ticks

        ax.plot(t, 0.1055 + 1e-13 * t)
        ax.set(xlabel="t [s]", ylabel="H [J]", title="k = 0.5")
        plain_ticks(fig)
    elif kind == "no parameters":
        ax.plot(t, t)
        ax.set(xlabel="t [s]", ylabel="x [m]", title="a run")
    return fig


@pytest.mark.parametrize(("kind", "needle"), [
    ("unlabelled", "no x label"), ("no unit", "has no [unit]"), ("offset", "offset text"),
    ("raw entropy", "entropy shown raw"), ("silent clip", "clipped at 1e-17 unsaid"),
    ("dropped zeros", "dropped silently"), ("repeated ticks", "tick labels repeat"),
    ("no parameters", "title lacks 'k=0.5'"),
])
def test_checker_fails_a_figure_that_misleads(kind, needle):
    fig = _bad(kind)
    found = problems(fig, ["k=0.5"])
    plt.close(fig)
    assert any(needle in f for f in found), found


def test_checker_passes_the_same_figure_fixed():
    good = _bad("no unit")
    good.axes[0].set_xlabel("t [s]")
    assert problems(good, ["k=0.5"]) == []
    plt.close(good)
