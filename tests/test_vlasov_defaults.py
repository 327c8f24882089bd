"""The collisional default scheme against the unsmoothed Landau operator (Hermite, no particles),
the seeds of the quiet start, and the error bars of a short run's JSON.

The PIC confirmation of the defaults over several seeds is ``python benchmarks/bench_vlasov_
convergence.py --seeds`` (minutes per run; docs/vlasov.md)."""

from __future__ import annotations

import numpy as np
import pytest

from metriplectic.cli import main
from metriplectic.kinetic_defaults import VLASOV
from metriplectic.vlasov import collisions as col
from metriplectic.vlasov.dispersion import collisional_root
from metriplectic.vlasov.loading import load_landau

#: degree 20 holds these modes to 1e-6 (exact, extrapolated) and 1e-3 (one mesh, h = 0.6) of
#: degree 40, at a tenth of its cost
DEGREE = 20
K, C = 0.5, 0.1


@pytest.fixture(scope="module")
def unsmoothed():
    return collisional_root(K, C, degree=DEGREE)


def _scheme_root(h, h_coarse):
    mesh = col.entropy_mesh(4.0, h, h_coarse)
    sm = mesh.smoothing() if hasattr(mesh, "smoothing") else h * h / 4
    return collisional_root(K, C, degree=DEGREE, sigma2=sm)


def test_default_scheme_mode_is_the_landau_mode(unsmoothed):
    """The operator the default collisional run discretises (the extrapolated entropy of
    ``VLASOV.mesh_h`` / ``VLASOV.mesh_h_coarse``) has its Landau mode within 2.5 % (gamma) and
    0.2 % (omega) of the unsmoothed linearised Landau operator's: the rest of the 5 % / 2 %
    acceptance is left to the particle noise."""
    assert VLASOV.mesh_h_coarse > VLASOV.mesh_h > 0
    s = _scheme_root(VLASOV.mesh_h, VLASOV.mesh_h_coarse)
    assert abs(s.imag / unsmoothed.imag - 1) < 0.025, (s, unsmoothed)
    assert abs(s.real / unsmoothed.real - 1) < 0.002, (s, unsmoothed)


def test_default_collisional_t_end_keeps_the_fifth_peak(unsmoothed):
    """The collisional default final time holds the field's fifth peak (the latest end of a
    measured fit window at N = 1e5: 12.2) with a quarter of the peak spacing to spare, and a
    sixth would lie beyond t = 14 (the old default) too, so 13 keeps every peak 14 kept. The
    peaks of the projected mode are pi/omega apart from the first one near t = 2.6 (every
    measured window starts at 2.5 to 2.6). Negative control: t = 12 would cut the fifth peak."""
    first, spacing = 2.6, np.pi / unsmoothed.real
    fifth, sixth = first + 4 * spacing, first + 5 * spacing
    assert fifth + 0.25 * spacing < VLASOV.t_end_collisional < sixth
    assert sixth > 14.0
    assert not fifth + 0.25 * spacing < 12.0


def test_old_single_mesh_scheme_is_biased(unsmoothed):
    """Negative control: one mesh of h = 0.6 (the old default) is more than 5 % off in gamma,
    and the extrapolation's bias is O(h^4): halving it from 0.5 / 0.8 to 0.25 / 0.4 divides the
    bias by more than 8."""
    s = _scheme_root(0.6, 0.0)
    assert abs(s.imag / unsmoothed.imag - 1) > 0.05, s
    big = abs(_scheme_root(0.5, 0.8).imag / unsmoothed.imag - 1)
    small = abs(_scheme_root(0.25, 0.4).imag / unsmoothed.imag - 1)
    assert big / small > 8, (big, small)


def test_seed_zero_is_the_quiet_start_and_seeds_differ():
    """Seed 0 is the unrotated Hammersley set; a seed rotates it (another, equally quiet
    sample: the mean velocity stays at the O(log^3 N / N) of the quiet start)."""
    x0, v0, w0 = load_landau(4096, 0.5, 0.01)
    xs, vs, ws = load_landau(4096, 0.5, 0.01, seed=0)
    assert np.array_equal(x0, xs) and np.array_equal(v0, vs)
    x1, v1, _ = load_landau(4096, 0.5, 0.01, seed=1)
    x2, v2, _ = load_landau(4096, 0.5, 0.01, seed=1)
    assert np.array_equal(v1, v2)  # reproducible
    assert np.max(np.abs(v1 - v0)) > 0.1 and np.all(np.isfinite(v1))
    for v in (v0, v1):
        assert np.max(np.abs(v.mean(axis=0))) < 1e-2
        assert np.max(np.abs(v.var(axis=0) - 1)) < 2e-2
    # the density perturbation is the loaded one for every seed
    for x in (x0, x1):
        n1 = np.mean(np.exp(-1j * 0.5 * x)) * 2
        assert abs(abs(n1) - 0.01) < 1e-3, n1
    with pytest.raises(ValueError, match="seed"):
        load_landau(16, seed=-1)


def test_short_run_reports_error_bars(tmp_path, capsys):
    """One small run (the JSON keys themselves: tests/test_vlasov_cli.py): the text prints both
    errors with their method, and the file keeps the seed-calibrated errors."""
    out = tmp_path / "run.nc"
    code = main(["vlasov", "landau-damping", "--particles", "4000", "--cells", "16",
                 "--t-end", "10", "--seed", "3", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and text.count("+/-") >= 2 and "seeds" in text
    import metriplectic as mp

    fit = mp.load(out)["fit"]
    for key in ("gamma_error", "omega_error"):
        assert np.isfinite(fit[key]) and fit[key] > 0, fit
    assert "seeds" in fit["error_method"]
    from metriplectic.vlasov.fit import fit_damping, seed_calibrated

    t = np.arange(0, 20, 0.1)
    raw = fit_damping(t, 0.02 * np.exp(-0.15 * t) * np.cos(1.4 * t) + 1e-4 * np.sin(7 * t))
    cal = seed_calibrated(raw, 0.1)
    assert cal["gamma_error_residual"] == raw["gamma_error"] < cal["gamma_error"]


# -- the preconditioned collision solve --------------------------------------------------------

@pytest.fixture(scope="module")
def small_collision():
    import jax.numpy as jnp

    x, v, w = (jnp.asarray(a, float) for a in load_landau(400, K, 0.01))
    cells = 4
    dx = 2 * np.pi / K / cells
    mesh = col.entropy_mesh(float(jnp.max(jnp.abs(v))), VLASOV.mesh_h, VLASOV.mesh_h_coarse)
    return v, w, col.cell_index(x, dx, cells), cells, dx, mesh


def test_entropy_grad_hessian_is_autodiffs(small_collision):
    """The closed-form gradient and particle-diagonal Hessian blocks of the (extrapolated)
    mesh entropy equal JAX's autodiff of :func:`entropy` to round-off; negative control: the
    blocks without the self term (the density's own 1/f part) are off by more than 10 %."""
    import jax
    import jax.numpy as jnp

    v, w, cell, cells, dx, mesh = small_collision
    n = 24  # the first particles' blocks (the full Hessian is (2N, 2N))
    S = lambda u: col.entropy(u, w, cell, cells, dx, mesh)  # noqa: E731
    g, hs = col.entropy_grad_hessian(v, w, cell, cells, dx, mesh)
    assert np.max(np.abs(g - jax.grad(S)(v))) < 1e-13 * np.max(np.abs(g))
    basis = jnp.zeros((2 * n,) + v.shape).at[jnp.arange(2 * n), jnp.arange(2 * n) // 2,
                                             jnp.arange(2 * n) % 2].set(1.0)
    cols = np.asarray(jax.jit(jax.vmap(lambda e: jax.jvp(jax.grad(S), (v,), (e,))[1]))(basis))
    i = np.arange(n)
    ref = np.stack([cols[2 * i, i, 0], cols[2 * i, i, 1], cols[2 * i + 1, i, 1]], axis=1)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(np.asarray(hs[:n]) - ref)) < 1e-12 * scale
    # the self term: Hessian of S at fixed density minus the full block, by a finite difference
    # of the gradient with the particle's weight in the deposit frozen
    d = col.diffusion_blocks(v, w, cell, cells, dx, 0.1)
    vv = np.asarray(v)
    z = vv[:, None] - vv[None]
    same = (np.asarray(cell)[:, None] == np.asarray(cell)[None]) * np.asarray(w)[None]
    pair = 0.1 / dx * np.einsum("ij,ijkl->ikl", same,
                                np.sum(z * z, -1)[..., None, None] * np.eye(2)
                                - z[..., :, None] * z[..., None, :])
    assert np.max(np.abs(pair[:, [0, 0, 1], [0, 1, 1]] - d)) < 1e-13 * np.max(np.abs(pair))
    # negative control: a block of the log term alone (w_i -> 0 in the self part) is not it
    tiny = col.entropy_grad_hessian(v, w.at[:n].multiply(1e-8), cell, cells, dx, mesh)[1]
    assert np.max(np.abs(np.asarray(tiny[:n]) * 1e8 - ref)) > 0.1 * scale


@pytest.mark.slow
def test_preconditioned_collision_step_same_state_fewer_sweeps(small_collision):
    """The particle-diagonal preconditioner (the entropy's self term inverted) reaches the
    unpreconditioned step's state to the solver's tolerance, exact in energy and cell
    momentum, the entropy raised, in fewer sweeps; negative control: stopped after 3 sweeps it
    is not accepted (the acceptance still tests the residual itself). Slow (three compiled
    solves); its numbers at the default N: ``python benchmarks/bench_vlasov_collisions.py``."""
    import jax.numpy as jnp

    v, w, cell, cells, dx, mesh = small_collision
    out = {}
    for pre in (False, True):
        v1, info, n = col.collision_advance(v, w, cell, 0.1, 0.1, cells, dx, mesh, 1,
                                            precondition=pre)
        assert int(info.status) == 1, info
        out[pre] = (np.asarray(v1), int(info.iterations), int(n))
    (v0, it0, n0), (vp, itp, nP) = out[False], out[True]
    vmax = float(jnp.max(jnp.abs(v)))
    assert np.max(np.abs(vp - v0)) < 1e-11 * vmax
    assert itp < it0 and nP <= n0, (it0, itp)
    wv = np.asarray(w)
    e0, e1 = 0.5 * np.sum(wv[:, None] * np.asarray(v) ** 2), 0.5 * np.sum(wv[:, None] * vp**2)
    assert abs(e1 - e0) < 20 * np.finfo(float).eps * e0
    for c in range(cells):
        m = np.asarray(cell) == c
        dp = (wv[m, None] * (vp[m] - np.asarray(v)[m])).sum(0)
        assert np.max(np.abs(dp)) < 4 * np.finfo(float).eps * np.sum(wv[m, None] * np.abs(vp[m]))
    s = lambda u: float(col.entropy(jnp.asarray(u), w, cell, cells, dx, mesh))  # noqa: E731
    assert s(vp) > s(v)
    short = col.collision_solver(maxit=3)
    _, info3 = col.collision_step(v, w, cell, 0.1, 0.1, cells, dx, mesh, short, precondition=True)
    assert int(info3.status) != 1
