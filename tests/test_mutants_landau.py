"""The Landau discrete-gradient stepper's statistics, written to kill mutants of
metriplectic.landau.step: the largest per-step changes it reports are those of its steps."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from metriplectic.landau.driver import setup


def test_dg_advance_reports_its_largest_per_step_changes():
    p = setup("bkw2d", 8)
    advance = p.dg_advance()
    w = np.asarray(p.w)[:, None]
    v = jnp.asarray(p.v0)
    dH, dP = [], []
    for _ in range(3):  # one step at a time: the same arithmetic as three steps in one call
        v1, _ = advance(v, 0.01, 1)
        a, b = np.asarray(v), np.asarray(v1)
        dH.append(abs(0.5 * np.sum(w * b * b) - 0.5 * np.sum(w * a * a)))
        dP.append(float(np.abs(np.sum(w * b, axis=0) - np.sum(w * a, axis=0)).max()))
        v = v1
    _, st = advance(jnp.asarray(p.v0), 0.01, 3)
    assert max(dP) > 0 and max(dH) > 0  # round-off: a statistic stuck at 0 would be caught
    assert max(dP) < 1e-14 and max(dH) < 1e-14  # conserved to round-off
    assert st["dP_max"] == max(dP) and st["dH_max"] == max(dH)


def test_blob_density_on_the_grid_is_the_gaussian_sum_at_its_centres():
    """The separable (tensor-product) blob density equals sum_q w_q psi(x - v_q) evaluated
    point by point, for an anisotropic cloud (each axis its own spread and offset)."""
    from metriplectic.landau.entropy import Grid, blob_density, particle_density

    rng = np.random.default_rng(3)
    for d in (2, 3):
        grid = Grid(-3.0, 3.0, 5, d)
        v = rng.normal(size=(40, d)) * np.array([0.5, 1.0, 1.5][:d]) + np.array(
            [0.7, -0.4, 0.1][:d])
        w = rng.uniform(0.2, 1.0, 40)
        f = np.asarray(blob_density(jnp.asarray(v), jnp.asarray(w), grid, 0.3))
        direct = np.asarray(particle_density(jnp.asarray(grid.points()), jnp.asarray(v),
                                             jnp.asarray(w), 0.3)).reshape((5,) * d)
        np.testing.assert_allclose(f, direct, rtol=1e-13, atol=1e-15 * direct.max())


def test_kernel_matrix_is_c_times_z_to_the_gamma_times_the_projector():
    """A(z) = C |z|^gamma (|z|^2 I - z z^T): A z = 0, and on a vector orthogonal to z it is
    C |z|^(gamma + 2)."""
    from metriplectic.landau.kernel import kernel_matrix

    z = np.array([1.0, -2.0, 0.5])
    r = np.linalg.norm(z)
    for gamma in (0.0, -3.0, 1.5):
        A = kernel_matrix(z, 0.3, gamma)
        np.testing.assert_allclose(A @ z, 0.0, atol=1e-14 * r ** (gamma + 3))
        y = np.cross(z, [0.0, 0.0, 1.0])
        np.testing.assert_allclose(A @ y, 0.3 * r ** (gamma + 2) * y, rtol=1e-14)
    assert not np.any(kernel_matrix(np.zeros(3), 0.3, -3.0))  # the pair i = j
