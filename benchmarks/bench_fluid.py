"""Per-step cost of 2D Navier-Stokes: the engine's ``rk4`` and ``dg`` paths (what
``metriplectic fluid turbulence --method rk4|dg`` runs) against a pseudo-spectral RK4 step
written in plain NumPy as a user would, at 256^2; the 512^2 step against the 256^2 one, the
peak memory at 512^2 and 1024^2 (a child process per size), and the FFT floor.

Each time is the difference of two runs with different step counts and the same number of
saved records (one compiled program), so compilation and fixed overheads cancel. The machine's
speed drifts (two shared cores), so each of ``--repeats`` rounds times the NumPy step and every
engine step right after it; the medians are printed, and each ratio is the median (and range)
of the ratios formed within one round::

    .venv/bin/python benchmarks/bench_fluid.py [--grid 256] [--steps 4 12] [--repeats 3]
        [--scale-grid 512] [--sizes 512 1024] [--mhd]
    .venv/bin/python benchmarks/bench_fluid.py --fft [--grid 256]

The 512^2 step against the 256^2 one is timed the same way, in this process: each round
also times both methods at ``--scale-grid`` (default 512), and the ratio to the 256^2 step is
formed within the round. The child processes (one per ``--sizes`` grid, ``--big-steps``) give
the peak resident memory, and their one difference of step counts each is printed beside it.

The floor: an RK4 step needs 20 real 2D FFTs (4 inverse and 1 forward per right-hand side on
a spectral state), timed here with NumPy's FFT at 256^2; the floor fraction is that time over
the engine's rk4 step. ``dg`` also prints the nonlinear iterations per step (Picard, the CLI's
settings), the energy drift and the smallest entropy increment; ``--mhd`` adds the Orszag-Tang
MHD step and its ratio to the Navier-Stokes step of the same method. ``--fft`` prints only the
cost of one transform pair per backend (NumPy, SciPy with 1 and 2 workers, XLA in a jitted loop,
single and batched) and of a no-op ``jax.pure_callback``, wall and processor time.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np


def numpy_ns2d_rk4(omega: np.ndarray, nu: float, dt: float, steps: int) -> np.ndarray:
    """omega_t = -u . grad omega + nu Lap omega, 2/3 dealiased, classical RK4 (NumPy FFTs)."""
    n = omega.shape[0]
    k = np.fft.fftfreq(n, 1.0 / n)
    kr = np.fft.rfftfreq(n, 1.0 / n)
    KX, KY = np.meshgrid(k, kr, indexing="ij")
    K2 = KX**2 + KY**2
    inv = np.where(K2 > 0, 1.0 / np.where(K2 > 0, K2, 1.0), 0.0)
    mask = ((3 * np.abs(KX) < n) & (3 * np.abs(KY) < n)).astype(float)

    def rhs(wh: np.ndarray) -> np.ndarray:
        ph = wh * inv  # phi = -Lap^{-1} omega
        u = np.fft.irfft2(1j * KY * ph, s=(n, n))
        v = np.fft.irfft2(-1j * KX * ph, s=(n, n))
        wx = np.fft.irfft2(1j * KX * wh, s=(n, n))
        wy = np.fft.irfft2(1j * KY * wh, s=(n, n))
        return -mask * np.fft.rfft2(u * wx + v * wy) - nu * K2 * wh

    wh = np.fft.rfft2(omega) * mask
    for _ in range(steps):
        k1 = rhs(wh)
        k2 = rhs(wh + 0.5 * dt * k1)
        k3 = rhs(wh + 0.5 * dt * k2)
        k4 = rhs(wh + dt * k3)
        wh = wh + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.fft.irfft2(wh, s=(n, n))


def _solver(module):
    """The solver ``metriplectic fluid|mhd --method dg`` uses (cli/fluid.py, cli/mhd.py)."""
    import metriplectic as mp
    from metriplectic.cli._continuum import STATE_TOL
    from metriplectic.cli.fluid import NS2D_ANDERSON, NS2D_EXTRAPOLATE, NS2D_STATE_TOL
    from metriplectic.cli.mhd import MHD2D_EXTRAPOLATE
    from metriplectic.fluids import ns2d

    if module is ns2d:
        return mp.Picard(preconditioner=module.viscous_preconditioner, anderson=NS2D_ANDERSON,
                         state_tol=NS2D_STATE_TOL, extrapolate=NS2D_EXTRAPOLATE)
    return mp.Picard(preconditioner=module.viscous_preconditioner, anderson=3,
                     state_tol=STATE_TOL, extrapolate=MHD2D_EXTRAPOLATE)


def _problem(physics: str, n: int):
    from metriplectic.fluids import mhd2d, ns2d

    if physics == "ns":
        system = ns2d.ns2d_system(n, nu=0.01, C=10.0)
        return system, system.ravel(ns2d.random_vorticity(n, seed=0)), ns2d
    # Orszag-Tang (what ``metriplectic mhd orszag-tang`` runs), nu = eta = 0.01, B0 = 0
    system = mhd2d.mhd2d_system(n, nu=0.01, eta=0.01, C=10.0, B0=0.0)
    X, Y = np.meshgrid(*(np.arange(n) * 2 * np.pi / n,) * 2, indexing="ij")
    omega = np.cos(X) + np.cos(Y)  # -Lap(cos x + cos y)
    psi = np.cos(Y) + 0.5 * np.cos(2 * X)
    return system, system.ravel(mhd2d.state(omega, psi)), mhd2d


def _engine(method: str, n: int, steps: int, rows: int, physics: str = "ns") -> tuple:
    import metriplectic as mp
    from metriplectic.cli._continuum import classical_rk4

    dt = 0.005
    system, z0, module = _problem(physics, n)
    kw = ({"method": "discrete-gradient", "solver": _solver(module)}
          if method == "dg" else {"method": classical_rk4(system), "adaptive": False})
    start = time.perf_counter()
    traj = mp.integrate(system, z0, steps * dt, dt=dt, n_save=rows, save_states=False, **kw)
    wall = time.perf_counter() - start
    return wall, traj.stats.get("iterations", 0), traj


def _per_step_times(run, s1: int, s2: int, repeats: int) -> tuple[float, float, tuple]:
    """Per step over ``repeats`` differences (t(s2) - t(s1)) / (s2 - s1): the smallest in wall
    time, the median in processor time (all threads of this process; what a loaded machine
    inflates least), and the last runs' outputs."""
    best, cpus, last = float("inf"), [], None
    for _ in range(repeats):
        c = time.process_time()
        w1, *o1 = run(s1)
        c1 = time.process_time() - c
        w2, *o2 = run(s2)
        c2 = time.process_time() - c - c1
        best = min(best, (w2 - w1) / (s2 - s1))
        cpus.append((c2 - c1) / (s2 - s1))
        last = (o1, o2)
    return best, float(np.median(cpus)), last


def _per_step(run, s1: int, s2: int, repeats: int) -> tuple[float, tuple]:
    """The smallest (t(s2) - t(s1)) / (s2 - s1) over ``repeats``, and the last runs' outputs."""
    best, _, last = _per_step_times(run, s1, s2, repeats)
    return best, last


def numpy_fft_floor(n: int, repeats: int = 5, clock=time.perf_counter) -> float:
    """Seconds for the 20 real 2D FFTs of one RK4 step (16 inverse, 4 forward) in NumPy, the
    minimum over ``repeats`` (of ``clock``: wall, or ``time.process_time``)."""
    x = np.random.default_rng(0).standard_normal((n, n))
    xh = np.fft.rfft2(x)
    best = float("inf")
    for _ in range(repeats):
        start = clock()
        for _ in range(4):
            for _ in range(4):
                np.fft.irfft2(xh, s=(n, n))
            np.fft.rfft2(x)
        best = min(best, clock() - start)
    return best


def fft_costs(n: int, repeats: int = 5, loops: int = 40) -> dict[str, tuple[float, float]]:
    """Seconds (wall minimum, processor-time median over ``repeats``) per pair of real 2D
    transforms (one rfft2 and one irfft2) at n^2: NumPy's and SciPy's pocketfft (1 and 2
    workers) called from Python, XLA's FFT inside one jitted loop (one field, and four fields
    in one batched call, per field), and the cost of one ``jax.pure_callback`` that does
    nothing (the price of calling a host FFT from a compiled program)."""
    import jax
    import jax.numpy as jnp
    import scipy.fft

    from metriplectic._jax import enable_x64

    enable_x64()
    x = np.random.default_rng(0).standard_normal((n, n))
    x4 = np.stack([x] * 4)

    def host(fr, fi, a):
        def run():
            c = a
            for _ in range(loops):
                c = fi(fr(c) * 0.5)
            return c
        return run

    def jitted(fn, a):
        def body(_, c):
            return fn(c)
        prog = jax.jit(lambda c: jax.lax.fori_loop(0, loops, body, c))
        aj = jnp.asarray(a)
        return lambda: prog(aj).block_until_ready()

    def xla_pair(c):
        return jnp.fft.irfft2(jnp.fft.rfft2(c, axes=(-2, -1)) * 0.5, s=(n, n), axes=(-2, -1))

    shape = jax.ShapeDtypeStruct((n, n), jnp.float64)

    def callback(c):
        return jax.pure_callback(np.asarray, shape, c) * 0.5

    cases = {
        "numpy": (host(np.fft.rfft2, lambda h: np.fft.irfft2(h, s=(n, n)), x), 1),
        "scipy workers=1": (host(lambda a: scipy.fft.rfft2(a, workers=1),
                                 lambda h: scipy.fft.irfft2(h, s=(n, n), workers=1), x), 1),
        "scipy workers=2": (host(lambda a: scipy.fft.rfft2(a, workers=2),
                                 lambda h: scipy.fft.irfft2(h, s=(n, n), workers=2), x), 1),
        "xla (jit)": (jitted(xla_pair, x), 1),
        "xla (jit) batched x4": (jitted(xla_pair, x4), 4),
        "pure_callback (no-op)": (jitted(callback, x), 1),
    }
    out = {}
    for name, (run, fields) in cases.items():
        run()
        walls, cpus = [], []
        for _ in range(repeats):
            w, c = time.perf_counter(), time.process_time()
            run()
            walls.append(time.perf_counter() - w)
            cpus.append(time.process_time() - c)
        out[name] = (min(walls) / loops / fields, float(np.median(cpus)) / loops / fields)
    return out


def _engine_per_step(method: str, n: int, s1: int, s2: int, repeats: int,
                     physics: str = "ns") -> tuple[float, float, object, float]:
    """Wall per step, iterations per step, the last trajectory, processor time per step."""
    _engine(method, n, s1, s1, physics)  # compile
    per, cpu, ((i1, _), (i2, traj)) = _per_step_times(
        lambda s: _engine(method, n, s, s1, physics), s1, s2, repeats)
    return per, (i2 - i1) / (s2 - s1), traj, cpu


def child(n: int, s1: int, s2: int, methods: list[str]) -> None:
    """One grid size in this process: per-step times and the peak resident memory (JSON)."""
    out: dict = {"grid": n}
    for method in methods:
        out[method] = _engine_per_step(method, n, s1, s2, 1)[0]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=256)
    ap.add_argument("--steps", type=int, nargs=2, default=(4, 12))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale-grid", type=int, default=512,
                    help="the larger grid timed in every round beside --grid (0: none)")
    ap.add_argument("--sizes", type=int, nargs="*", default=(512, 1024),
                    help="grids run in a child process each, for time and peak memory")
    ap.add_argument("--big-steps", type=int, nargs=2, default=(2, 4),
                    help="step counts of the child runs")
    ap.add_argument("--mhd", action="store_true", help="also the MHD (Orszag-Tang) step")
    ap.add_argument("--fft", action="store_true",
                    help="only the cost of one transform pair, per FFT backend, and exit")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--methods", nargs="*", default=("rk4", "dg"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        child(a.child, *a.big_steps, list(a.methods))
        return
    n, (s1, s2) = a.grid, a.steps
    if a.fft:
        print(f"grid {n}^2: one rfft2 + one irfft2, load average {os.getloadavg()[0]:.1f} on "
              f"{os.cpu_count()} cores")
        for name, (wall, cpu) in fft_costs(n).items():
            print(f"  {name:24s} wall {wall * 1e6:8.0f} us   processor {cpu * 1e6:8.0f} us")
        return
    from metriplectic.fluids import ns2d

    omega = np.asarray(ns2d.random_vorticity(n, seed=0)["omega"])
    numpy_ns2d_rk4(omega, 0.01, 0.005, 1)

    def numpy_run(steps: int) -> tuple[float]:
        start = time.perf_counter()
        numpy_ns2d_rk4(omega, 0.01, 0.005, steps)
        return (time.perf_counter() - start,)

    # the machine's speed drifts (shared cores): each repeat times the NumPy step and then
    # every engine step right after it, and the ratios are formed within a repeat
    engines = [(physics, method) for physics in (("ns", "mhd") if a.mhd else ("ns",))
               for method in ("rk4", "dg")]
    big = a.scale_grid
    for physics, method in engines:
        _engine(method, n, s1, s1, physics)  # compile
    if big:
        for method in ("rk4", "dg"):
            _engine(method, big, s1, s1)
    base_w, base_c, per_w, per_c, last = [], [], {e: [] for e in engines}, \
        {e: [] for e in engines}, {}
    scale: dict[str, list[float]] = {"rk4": [], "dg": []}
    for _ in range(a.repeats):
        w, c, _ = _per_step_times(numpy_run, s1, s2, 1)
        base_w.append(w)
        base_c.append(c)
        for physics, method in engines:
            w, c, ((i1, _), (i2, traj)) = _per_step_times(
                lambda s, m=method, p=physics: _engine(m, n, s, s1, p), s1, s2, 1)
            per_w[(physics, method)].append(w)
            per_c[(physics, method)].append(c)
            last[(physics, method)] = ((i2 - i1) / (s2 - s1), traj)
            if big and physics == "ns":
                wb, _, _ = _per_step_times(lambda s, m=method: _engine(m, big, s, s1), s1, s2, 1)
                scale[method].append(wb / w)
    base, base_cpu = float(np.median(base_w)), float(np.median(base_c))
    floor = numpy_fft_floor(n)
    floor_cpu = numpy_fft_floor(n, clock=time.process_time)
    load = [os.getloadavg()[0]]
    print(f"grid {n}^2, dt 0.005, steps {s1} and {s2}, {a.repeats} repeats (medians; each "
          f"ratio formed within a repeat), load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores")
    print(f"numpy RK4 (user-written)   {base * 1e3:9.2f} ms/step  processor "
          f"{base_cpu * 1e3:7.2f} ms/step")
    print(f"20 real 2D FFTs (numpy)    {floor * 1e3:9.2f} ms      floor/numpy step "
          f"{floor / base:5.2f}")
    per_ns = {}
    for physics, method in engines:
        ws, cs = np.array(per_w[(physics, method)]), np.array(per_c[(physics, method)])
        per, cpu = float(np.median(ws)), float(np.median(cs))
        ratios = ws / np.array(base_w)
        its, traj = last[(physics, method)]
        line = (f"{physics:3s} {method:3s}                {per * 1e3:9.2f} ms/step  "
                f"ratio to numpy RK4 {np.median(ratios):6.2f} (range {ratios.min():.2f}-"
                f"{ratios.max():.2f})  processor {cpu * 1e3:7.2f} ms/step "
                f"ratio {np.median(cs / np.array(base_c)):5.2f}")
        if method == "rk4" and physics == "ns":
            line += (f"  FFT floor reached {floor / per:5.2f} "
                     f"(processor {floor_cpu / cpu:5.2f})")
        if method == "dg":
            H = np.asarray(traj.energy)
            line += (f"  iterations/step {its:5.2f}  "
                     f"max |dH|/H {np.max(np.abs(H - H[0])) / abs(H[0]):.1e}  "
                     f"min dS {np.min(np.diff(np.asarray(traj.entropy))):.1e}")
        if physics == "ns":
            per_ns[method] = per
        else:
            line += f"  ratio to NS {method} {per / per_ns[method]:5.2f}"
        print(line, flush=True)
    if big:
        line = f"ns  {big}^2 against {n}^2, each ratio formed within a repeat:"
        for method in ("rk4", "dg"):
            r = np.array(scale[method])
            line += (f"  {method} {np.median(r):5.2f}x (range {r.min():.2f}-{r.max():.2f}, "
                     f"ideal FFT scaling {(big / n) ** 2 * np.log(big) / np.log(n):.2f})")
        print(line, flush=True)
    print(f"load average during the run: {min(load):.1f} to {max(load):.1f}")
    rss = {}
    for size in a.sizes:
        cmd = [sys.executable, __file__, "--child", str(size), "--big-steps",
               *map(str, a.big_steps)]
        res = json.loads(subprocess.run(cmd, check=True, capture_output=True,
                                        text=True).stdout.strip().splitlines()[-1])
        rss[size] = res["peak_rss_mb"]
        line = f"ns  {size}^2: peak RSS {res['peak_rss_mb']:8.0f} MB"
        for method in ("rk4", "dg"):
            line += f"  {method} {res[method] * 1e3:9.1f} ms/step"
            if method in per_ns:
                line += f" ({res[method] / per_ns[method]:5.2f}x the {n}^2 step)"
        print(line, flush=True)
    if len(rss) >= 2:
        (sa, ra), (sb, rb) = sorted(rss.items())[-2:]
        print(f"RSS growth {sa}^2 -> {sb}^2: {(rb - ra) / 1024:.3f} GB")


if __name__ == "__main__":
    main()
