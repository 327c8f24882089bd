"""The field layer: spectral derivatives, exact antisymmetry, Laplacian inverse, dealiasing, the
pairing and variational gradients, skew forms and flux metrics (with negative controls)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic.fields import (
    Grid1D,
    Grid2D,
    apply_flux_metric,
    grid_of,
    poisson_2d,
    skew_advection_1d,
    skew_part,
)

EPS = np.finfo(float).eps
RNG = np.random.default_rng(20261223)


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def test_derivative_exact_on_trig_polynomials_1d():
    g = Grid1D(24)
    x = g.x
    f = np.sin(3 * x) + 0.5 * np.cos(7 * x) + 2.0
    df = 3 * np.cos(3 * x) - 3.5 * np.sin(7 * x)
    d2f = -9 * np.sin(3 * x) - 24.5 * np.cos(7 * x)
    assert np.max(np.abs(g.deriv(f) - df)) < 200 * EPS
    assert np.max(np.abs(g.deriv(f, 2) - d2f)) < 500 * EPS
    d3f = -27 * np.cos(3 * x) + 171.5 * np.sin(7 * x)
    assert np.max(np.abs(g.deriv(f, 3) - d3f)) < 100 * EPS * np.max(np.abs(d3f))
    assert np.max(np.abs(g.laplacian(f) - d2f)) < 500 * EPS
    # the Nyquist cosine: an odd derivative drops it, the Laplacian keeps it
    nyq = np.cos(12 * x)
    assert np.max(np.abs(g.deriv(nyq))) < 10 * EPS
    assert _rel(g.laplacian(nyq), -144 * nyq) < 100 * EPS
    # other lengths scale the wavenumbers
    g3 = Grid1D(16, L=3.0)
    y = g3.x
    assert np.max(np.abs(g3.deriv(np.sin(2 * np.pi * y / 3)) - 2 * np.pi / 3
                         * np.cos(2 * np.pi * y / 3))) < 50 * EPS


def test_derivative_exact_on_trig_polynomials_2d():
    g = Grid2D(16, 12, 2 * np.pi, 4.0)
    X, Y = g.xy
    a = 2 * np.pi / 4.0
    f = np.sin(2 * X) * np.cos(3 * a * Y) + np.cos(5 * X)
    fx = 2 * np.cos(2 * X) * np.cos(3 * a * Y) - 5 * np.sin(5 * X)
    fy = -3 * a * np.sin(2 * X) * np.sin(3 * a * Y)
    lap = -(4 + 9 * a**2) * np.sin(2 * X) * np.cos(3 * a * Y) - 25 * np.cos(5 * X)
    assert np.max(np.abs(g.deriv_x(f) - fx)) < 100 * EPS
    assert np.max(np.abs(g.deriv_y(f) - fy)) < 100 * EPS
    gx, gy = g.grad(f)
    assert np.max(np.abs(gx - fx)) < 100 * EPS and np.max(np.abs(gy - fy)) < 100 * EPS
    assert np.max(np.abs(g.laplacian(f) - lap)) < 1e3 * EPS
    assert np.max(np.abs(g.deriv_x(np.cos(8 * X)))) < 10 * EPS  # Nyquist in x dropped
    assert np.max(np.abs(g.deriv_y(np.cos(6 * a * Y)))) < 10 * EPS  # Nyquist in y dropped


def test_derivative_is_antisymmetric_under_the_pairing():
    for g in (Grid1D(32), Grid1D(31, L=5.0, average=True)):
        a, b = RNG.standard_normal((2, g.n))
        lhs, rhs = g.pairing(a, g.deriv(b)), -g.pairing(g.deriv(a), b)
        scale = float(g.pairing(np.abs(a), np.abs(g.deriv(b))))
        assert abs(float(lhs - rhs)) < 50 * EPS * scale
        # the Laplacian and its inverse are symmetric
        assert abs(float(g.pairing(a, g.laplacian(b)) - g.pairing(g.laplacian(a), b))) < (
            1e3 * EPS * float(g.pairing(np.abs(a), np.abs(g.laplacian(b)))))
    g = Grid2D(16, 20, 3.0, 2.0)
    a, b = RNG.standard_normal((2, 16, 20))
    for D in (g.deriv_x, g.deriv_y):
        scale = float(g.pairing(np.abs(a), np.abs(D(b))))
        assert abs(float(g.pairing(a, D(b)) + g.pairing(D(a), b))) < 50 * EPS * scale


def test_inverse_laplacian():
    g = Grid2D(16, 16)
    f = RNG.standard_normal((16, 16))
    back = g.laplacian(g.inv_laplacian(f))
    assert np.max(np.abs(back - (f - f.mean()))) < 1e3 * EPS
    assert abs(float(g.mean(g.inv_laplacian(f)))) < 100 * EPS
    X, Y = g.xy
    s = np.sin(2 * X) * np.sin(3 * Y)
    assert np.max(np.abs(g.inv_laplacian(s) + s / 13)) < 100 * EPS
    g1 = Grid1D(20)
    assert np.max(np.abs(g1.inv_laplacian(np.cos(3 * g1.x) + 4) + np.cos(3 * g1.x) / 9)) < (
        100 * EPS)


def test_dealiasing_mask_and_projector():
    g = Grid2D(32, 24)
    mask = g.dealias_mask
    mx, my = g.index
    assert np.all(mask == ((np.abs(mx) <= 10) & (my <= 7)))
    assert mask.sum() == 21 * 8
    f = RNG.standard_normal((32, 24))
    pf = g.dealias(f)
    assert np.max(np.abs(g.dealias(pf) - pf)) < 100 * EPS  # idempotent
    h = RNG.standard_normal((32, 24))
    assert abs(float(g.pairing(h, pf) - g.pairing(g.dealias(h), f))) < 1e3 * EPS * (
        float(g.pairing(np.abs(h), np.abs(f))))  # symmetric
    X, Y = g.xy
    assert np.max(np.abs(g.dealias(np.cos(10 * X) * np.cos(7 * Y))
                         - np.cos(10 * X) * np.cos(7 * Y))) < 100 * EPS
    assert np.max(np.abs(g.dealias(np.cos(11 * X)))) < 100 * EPS
    assert np.max(np.abs(g.dealias(np.cos(8 * Y)))) < 100 * EPS
    g1 = Grid1D(30)
    assert g1.dealias_mask.sum() == 10  # 3 m < 30: m = 0 .. 9


def test_triple_products_of_dealiased_fields_are_exact_integrals():
    """For 2/3-truncated fields the grid sum of a b c equals the integral (computed on a grid
    twice as fine); without truncation it does not (negative control)."""
    n = 24
    g, fine = Grid2D(n, n), Grid2D(2 * n, 2 * n)

    def upsample(f):
        fh = np.fft.fft2(f)
        big = np.zeros((2 * n, 2 * n), complex)
        idx = np.fft.fftfreq(n, 1 / n).astype(int)
        big[np.ix_(idx % (2 * n), idx % (2 * n))] = fh
        # the Nyquist rows/columns are empty for truncated fields; raw fields need the split
        return np.real(np.fft.ifft2(big)) * 4

    raw = RNG.standard_normal((3, n, n))
    trunc = [np.asarray(g.dealias(f)) for f in raw]
    exact = fine.integral(np.prod([upsample(f) for f in trunc], axis=0))
    grid_sum = g.integral(trunc[0] * trunc[1] * trunc[2])
    assert abs(float(grid_sum - exact)) < 1e3 * EPS * float(g.integral(np.abs(trunc[0])))
    # raw white noise: the grid sum of a triple product is not the integral of the
    # band-limited interpolants (aliasing); drop the Nyquist content so upsampling is exact
    half = [np.asarray(Grid2D(n, n).ifft(Grid2D(n, n).fft(f) * _no_nyquist(n))) for f in raw]
    exact_raw = fine.integral(np.prod([upsample(f) for f in half], axis=0))
    assert abs(float(g.integral(half[0] * half[1] * half[2]) - exact_raw)) > 1e-3


def _no_nyquist(n):
    mx, my = Grid2D(n, n).index
    return ((np.abs(mx) < n // 2) & (my < n // 2)).astype(float)


def test_integral_mean_pairing_and_state_pairing():
    g = Grid2D(8, 10, 2.0, 3.0)
    X, Y = g.xy
    f = 1.0 + np.cos(np.pi * X) ** 2
    assert abs(float(g.integral(f)) - 6.0 * 1.5) < 100 * EPS
    assert abs(float(g.mean(f)) - 1.5) < 100 * EPS
    ga = Grid2D(8, 10, 2.0, 3.0, average=True)
    assert abs(float(ga.pairing(f, f)) - float(g.pairing(f, f)) / 6.0) < 100 * EPS
    a = {"w": f, "S": jnp.array([2.0])}
    b = {"w": 2 * f, "S": jnp.array([3.0])}
    assert abs(float(ga.state_pairing(a, b)) - (2 * float(ga.pairing(f, f)) + 6.0)) < 100 * EPS
    assert grid_of(np.zeros(12)) == Grid1D(12)
    assert grid_of(np.zeros((6, 8)), average=True) == Grid2D(6, 8, average=True)


@pytest.mark.parametrize("shape", [(8, 10), (6, 7)])
def test_spectral_pairing_is_parseval(shape):
    """<a, b> from rfft2 spectra equals the grid pairing (even and odd n_y), and is a sum of
    non-negative terms for a = b; weight 2 on the self-conjugate column fails (control)."""
    g = Grid2D(*shape, average=True)
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((2, *shape))
    ah, bh = g.fft(a), g.fft(b)
    ref = float(g.pairing(a, b))
    assert abs(float(g.spectral_pairing(ah, bh)) - ref) < 100 * EPS * float(
        np.sqrt(g.pairing(a, a) * g.pairing(b, b)))
    assert float(g.spectral_pairing(ah, ah)) > 0
    wrong = float(jnp.sum(2 * (ah.real * bh.real + ah.imag * bh.imag))) * g.cell / a.size
    assert abs(wrong - ref) > 1e-3 * abs(ref)


@pytest.mark.parametrize("average", [False, True])
def test_variational_gradient_matches_finite_differences(average):
    g = Grid1D(16, L=3.0, average=average)

    def F(z):
        return g.integral(z**4 + jnp.sin(z) * g.deriv(z) ** 2) + 0.5 * g.pairing(z, z)

    z = jnp.asarray(1.0 + 0.3 * RNG.standard_normal(16))
    dz = jnp.asarray(RNG.standard_normal(16))
    grad = g.variational_gradient(F, z)
    eps = 1e-5
    fd = (F(z + eps * dz) - F(z - eps * dz)) / (2 * eps)
    assert abs(float(g.pairing(grad, dz) - fd)) < 1e-8 * abs(float(fd))
    # a dict state: field entries divided by the cell measure, scalars unchanged
    g2 = Grid2D(8, 8, average=average)

    def K(z):
        return g2.mean(z["w"] ** 3) * z["S"][0] + z["S"][0] ** 2

    zs = {"w": jnp.asarray(RNG.standard_normal((8, 8))), "S": jnp.array([0.7])}
    dzs = {"w": jnp.asarray(RNG.standard_normal((8, 8))), "S": jnp.array([0.3])}
    gs = g2.variational_gradient(K, zs)
    fd = (K(jax.tree.map(lambda a, b: a + eps * b, zs, dzs))
          - K(jax.tree.map(lambda a, b: a - eps * b, zs, dzs))) / (2 * eps)
    assert abs(float(g2.state_pairing(gs, dzs) - fd)) < 1e-8 * abs(float(fd))
    assert abs(float(gs["S"][0]) - float(g2.mean(zs["w"] ** 3) + 1.4)) < 100 * EPS


def test_skew_forms_are_antisymmetric_and_broken_ones_are_not():
    g = Grid2D(16, 16)
    f, a, b = RNG.standard_normal((3, 16, 16))
    for dealias in (True, False):
        lhs = g.pairing(a, poisson_2d(g, f, b, dealias=dealias))
        rhs = g.pairing(b, poisson_2d(g, f, a, dealias=dealias))
        scale = float(g.pairing(np.abs(a), np.abs(poisson_2d(g, f, b, dealias=dealias))))
        assert abs(float(lhs + rhs)) < 100 * EPS * scale
    # continuum limit: P(f) b = [b, f] on smooth fields
    X, Y = g.xy
    F, B = np.sin(X) * np.cos(2 * Y), np.cos(X + Y)
    bracket = -np.sin(X + Y) * (-2 * np.sin(X) * np.sin(2 * Y)) + np.sin(X + Y) * (
        np.cos(X) * np.cos(2 * Y))
    assert np.max(np.abs(poisson_2d(g, F, B) - bracket)) < 1e3 * EPS

    g1 = Grid1D(32)
    c, p, q = RNG.standard_normal((3, 32))
    A = skew_advection_1d(g1, c, q)
    scale = float(g1.pairing(np.abs(p), np.abs(A)))
    assert abs(float(g1.pairing(p, A) + g1.pairing(q, skew_advection_1d(g1, c, p)))) < (
        100 * EPS * scale)

    def half(v):  # negative control: the advective half alone, -c D v, is not skew
        return -c * g1.deriv(v)

    assert abs(float(g1.pairing(p, half(q)) + g1.pairing(q, half(p)))) > 1e-3 * scale
    # skew_part makes any operator antisymmetric given its adjoint
    J = skew_part(half, lambda v: g1.deriv(c * v))
    assert abs(float(g1.pairing(p, J(q)) + g1.pairing(q, J(p)))) < 100 * EPS * scale


def test_flux_metric_symmetric_psd_degenerate():
    g = Grid1D(32)
    D = g.deriv
    h = {"a": jnp.asarray(RNG.standard_normal(32)), "s": jnp.asarray(1.5 + np.cos(g.x))}

    def B(v):
        return h["s"] * D(v["a"]) - v["s"] * D(h["a"])

    def BT(w):
        return {"a": -D(h["s"] * w), "s": -w * D(h["a"])}

    W = 0.3 / h["s"]
    v, w = ({"a": jnp.asarray(RNG.standard_normal(32)), "s": jnp.asarray(RNG.standard_normal(32))}
            for _ in range(2))

    def pair(x, y):
        return float(g.pairing(x["a"], y["a"]) + g.pairing(x["s"], y["s"]))

    Gv, Gw = apply_flux_metric([(B, BT, W)], v), apply_flux_metric([(B, BT, W)], w)
    scale = np.sqrt(pair(Gv, Gv) * pair(w, w))
    assert abs(pair(w, Gv) - pair(v, Gw)) < 100 * EPS * scale
    assert pair(v, Gv) > 0
    Gh = apply_flux_metric([(B, BT, W)], h)
    assert np.sqrt(pair(Gh, Gh)) < 100 * EPS * scale * np.sqrt(pair(h, h) / pair(w, w))
    # negative control: a negative weight makes it indefinite along some direction
    q = apply_flux_metric([(B, BT, -W)], v)
    assert pair(v, q) < 0
    with pytest.raises(ValueError, match="at least one"):
        apply_flux_metric([], v)


def test_bad_grids_are_refused():
    with pytest.raises(ValueError, match="n: expected an integer"):
        Grid1D(2)
    with pytest.raises(ValueError, match="Lx: expected a positive"):
        Grid2D(8, 8, -1.0)
    with pytest.raises(ValueError, match="field: expected a 1D or 2D"):
        grid_of(np.zeros((2, 2, 2)))
