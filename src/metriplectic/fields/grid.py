r"""Periodic grids with Fourier pseudo-spectral operators, in 1D and 2D.

A field is sampled at :math:`x_j = jL/n` (1D) or :math:`(x_i, y_j)` (2D, ``indexing="ij"``: axis 0
is :math:`x`, axis 1 is :math:`y`). Integrals are grid sums times the cell measure
:math:`\Delta A` (:math:`\Delta x` in 1D), which is the trapezoidal rule and hence spectrally
accurate for smooth periodic functions. With ``average=True`` the measure is
:math:`\Delta A/|\Omega|`, so that functionals are box averages (energies per unit area).

The pairing of two fields is :math:`\langle a, b\rangle = \sum_i a_i b_i\,\Delta\mu` and the
variational gradient of a discrete functional :math:`F` for that pairing is

.. math::

    \frac{\delta F}{\delta z}\Big|_i = \frac{1}{\Delta\mu}\frac{\partial F}{\partial z_i},
    \qquad\text{so that}\qquad \delta F = \langle \delta F/\delta z, \delta z\rangle .

**Derivatives.** :math:`D = \mathcal F^{-1}\,\mathrm i k\,\mathcal F`, with the Nyquist mode of
every odd derivative set to zero: :math:`\mathrm i k_{N/2}` would map a real cosine at the
Nyquist frequency to a sine that the grid cannot represent, and dropping it makes :math:`D`
exactly antisymmetric, :math:`\langle a, Db\rangle = -\langle Da, b\rangle` (to round-off). (An
inverse real FFT discards the imaginary part of the Nyquist bin, which amounts to the same; it is
zeroed explicitly so that the operator does not rest on that convention.) Even
derivatives (the Laplacian :math:`\Delta = -|k|^2`) keep the Nyquist mode and are symmetric; the
inverse Laplacian annihilates the mean mode. Note that :math:`D_xD_x \ne \partial_x^2` on the
Nyquist mode; for dealiased fields (no Nyquist content) the two agree.

**Dealiasing.** The 2/3 rule keeps the modes with :math:`|m| < n/3` in every direction
(:math:`m` the integer wavenumber index). It is a symmetric projector :math:`\Pi`; for fields in
its range, grid sums of triple products are exact integrals (the wavenumbers of three modes sum
to less than :math:`n` in modulus), so :math:`\Pi(fg)` of two truncated fields is the exact
projection of their product.

Grids are frozen dataclasses of Python numbers (hashable, static under :func:`jax.jit`); the
wavenumber arrays are built when an operator is traced, never at import.

**Several devices.** Under a context mesh with the axis ``"x"`` of :math:`N > 1` devices
(``with jax.set_mesh(metriplectic.fields.parallel.mesh(N)):``), :meth:`Grid2D.fft` and
:meth:`Grid2D.ifft` are the slab-decomposed transforms of :mod:`metriplectic.fields.parallel`
(rows split, one all-to-all each), and the traced spectral helpers (:meth:`Grid2D.multipliers`,
:meth:`Grid2D.spectral_pairing`) follow their layout: spectra ``(nx, nk)`` with the columns
padded to a multiple of :math:`N`. The NumPy properties (:attr:`Grid2D.k`, :attr:`Grid2D.k2`,
:attr:`Grid2D.dealias_mask`) stay those of :func:`numpy.fft.rfft2`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._jax import enable_x64
from . import parallel

enable_x64()

__all__ = ["Grid1D", "Grid2D", "grid_of"]

TWO_PI = 2.0 * math.pi


def _check_n(n: Any, label: str) -> int:
    if isinstance(n, bool) or int(n) != n or int(n) < 4:
        raise ValueError(f"{label}: expected an integer number of grid points >= 4; got {n!r}")
    return int(n)


def _check_length(L: Any, label: str) -> float:
    L = float(L)
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"{label}: expected a positive finite length; got {L!r}")
    return L


class _GridBase:
    """Operations shared by the 1D and 2D grids (pairing, integrals, gradients)."""

    shape: tuple[int, ...]
    cell: float

    def is_field(self, x: Any) -> bool:
        """Whether ``x`` is a field on this grid (its trailing shape is the grid's)."""
        s = tuple(jnp.shape(x))
        return s[len(s) - len(self.shape):] == self.shape and len(s) >= len(self.shape)

    def integral(self, f: jax.Array) -> jax.Array:
        r""":math:`\int_\Omega f\,dA` (grid sum times :math:`\Delta A`, whatever ``average``)."""
        axes = tuple(range(-len(self.shape), 0))
        return jnp.sum(f, axis=axes) * self.cell_area

    def mean(self, f: jax.Array) -> jax.Array:
        r"""Box average :math:`|\Omega|^{-1}\int_\Omega f\,dA`."""
        axes = tuple(range(-len(self.shape), 0))
        return jnp.mean(f, axis=axes)

    def pairing(self, a: jax.Array, b: jax.Array) -> jax.Array:
        r""":math:`\langle a, b\rangle = \sum_i a_i b_i\,\Delta\mu` of two fields."""
        axes = tuple(range(-len(self.shape), 0))
        return jnp.sum(a * b, axis=axes) * self.cell

    def state_pairing(self, a: Mapping[str, Any], b: Mapping[str, Any]) -> jax.Array:
        r"""Pairing of two dict states: fields by :meth:`pairing`, scalars by their product."""
        total = jnp.asarray(0.0)
        for key in sorted(a):
            if self.is_field(a[key]):
                total = total + self.pairing(a[key], b[key])
            else:
                total = total + jnp.sum(jnp.asarray(a[key]) * jnp.asarray(b[key]))
        return total

    def to_variational(self, g: Mapping[str, Any]) -> dict[str, jax.Array]:
        r"""Coordinate gradient :math:`\partial F/\partial z` to :math:`\delta F/\delta z`:
        fields divided by :math:`\Delta\mu`, scalar components unchanged."""
        return {k: (v / self.cell if self.is_field(v) else v) for k, v in g.items()}

    def to_coordinates(self, g: Mapping[str, Any]) -> dict[str, jax.Array]:
        r"""Inverse of :meth:`to_variational`: fields multiplied by :math:`\Delta\mu`."""
        return {k: (v * self.cell if self.is_field(v) else v) for k, v in g.items()}

    def variational_gradient(self, F: Callable[..., jax.Array], z: Any,
                             *args: Any) -> Any:
        r""":math:`\delta F/\delta z` for the pairing: ``jax.grad`` of ``F`` divided by the cell
        measure (fields; scalar components of a dict state are left as they are)."""
        g = jax.grad(F)(z, *args)
        if isinstance(g, Mapping):
            return self.to_variational(g)
        return g / self.cell


@dataclass(frozen=True)
class Grid1D(_GridBase):
    r"""Periodic 1D grid of ``n`` points on :math:`[0, L)`.

    ``average=True`` makes the pairing measure :math:`\Delta x/L` (box averages).
    """

    n: int
    L: float = TWO_PI
    average: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _check_n(self.n, "n"))
        object.__setattr__(self, "L", _check_length(self.L, "L"))

    @property
    def shape(self) -> tuple[int]:
        return (self.n,)

    @property
    def dx(self) -> float:
        return self.L / self.n

    @property
    def cell_area(self) -> float:
        """:math:`\\Delta x` (the integration weight)."""
        return self.dx

    @property
    def cell(self) -> float:
        """The pairing measure of one point: :math:`\\Delta x`, or :math:`1/n` if averaged."""
        return 1.0 / self.n if self.average else self.dx

    @property
    def x(self) -> np.ndarray:
        """Grid points :math:`x_j = jL/n`."""
        return np.arange(self.n) * self.dx

    @property
    def index(self) -> np.ndarray:
        """Integer wavenumber indices of the rfft modes, ``0 .. n//2``."""
        return np.arange(self.n // 2 + 1)

    @property
    def k(self) -> np.ndarray:
        """Physical wavenumbers :math:`2\\pi m/L` of the rfft modes."""
        return TWO_PI / self.L * self.index

    def _odd(self) -> np.ndarray:
        k = self.k.astype(complex)
        if self.n % 2 == 0:
            k[-1] = 0.0  # Nyquist: zeroed so that D is exactly antisymmetric
        return k

    def fft(self, f: jax.Array) -> jax.Array:
        return jnp.fft.rfft(f, axis=-1)

    def ifft(self, fh: jax.Array) -> jax.Array:
        return jnp.fft.irfft(fh, n=self.n, axis=-1)

    def deriv(self, f: jax.Array, order: int = 1) -> jax.Array:
        r""":math:`\partial^p f` spectrally; odd orders drop the Nyquist mode."""
        if order % 2:
            mult = (1j * self._odd()) ** order
        else:
            mult = (1j * self.k) ** order
        return self.ifft(self.fft(f) * jnp.asarray(mult))

    def laplacian(self, f: jax.Array) -> jax.Array:
        r""":math:`\partial_x^2 f = \mathcal F^{-1}(-k^2\hat f)` (Nyquist kept; symmetric)."""
        return self.ifft(self.fft(f) * jnp.asarray(-self.k**2))

    def inv_laplacian(self, f: jax.Array) -> jax.Array:
        r""":math:`\Delta^{-1} f` on the zero-mean subspace; the mean mode is set to zero."""
        k2 = self.k**2
        inv = np.where(k2 > 0, -1.0 / np.where(k2 > 0, k2, 1.0), 0.0)
        return self.ifft(self.fft(f) * jnp.asarray(inv))

    @property
    def dealias_mask(self) -> np.ndarray:
        """The 2/3-rule mask of the rfft modes: ``True`` where ``3|m| < n``."""
        return 3 * self.index < self.n

    def dealias(self, f: jax.Array) -> jax.Array:
        """The 2/3-rule projector :math:`\\Pi` (symmetric, idempotent)."""
        return self.ifft(self.fft(f) * jnp.asarray(self.dealias_mask, dtype=float))


@dataclass(frozen=True)
class Grid2D(_GridBase):
    r"""Periodic 2D grid of ``nx × ny`` points on :math:`[0, L_x)\times[0, L_y)`.

    Fields have shape ``(nx, ny)``, ``f[i, j] = f(x_i, y_j)``. ``average=True`` makes the
    pairing measure :math:`\Delta A/|\Omega| = 1/(n_xn_y)` (box averages).
    """

    nx: int
    ny: int
    Lx: float = TWO_PI
    Ly: float = TWO_PI
    average: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "nx", _check_n(self.nx, "nx"))
        object.__setattr__(self, "ny", _check_n(self.ny, "ny"))
        object.__setattr__(self, "Lx", _check_length(self.Lx, "Lx"))
        object.__setattr__(self, "Ly", _check_length(self.Ly, "Ly"))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.nx, self.ny)

    @property
    def cell_area(self) -> float:
        """:math:`\\Delta A = \\Delta x\\,\\Delta y`."""
        return self.Lx * self.Ly / (self.nx * self.ny)

    @property
    def cell(self) -> float:
        """The pairing measure of one point: :math:`\\Delta A`, or :math:`1/(n_xn_y)`."""
        return 1.0 / (self.nx * self.ny) if self.average else self.cell_area

    @property
    def xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Grid coordinates ``(X, Y)``, each ``(nx, ny)``."""
        x = np.arange(self.nx) * self.Lx / self.nx
        y = np.arange(self.ny) * self.Ly / self.ny
        return np.meshgrid(x, y, indexing="ij")

    @property
    def index(self) -> tuple[np.ndarray, np.ndarray]:
        """Integer wavenumber indices ``(mx, my)`` of the rfft2 modes, each ``(nx, ny//2+1)``."""
        mx = np.fft.fftfreq(self.nx, 1.0 / self.nx)
        my = np.arange(self.ny // 2 + 1, dtype=float)
        return np.meshgrid(mx, my, indexing="ij")

    @property
    def k(self) -> tuple[np.ndarray, np.ndarray]:
        """Physical wavenumbers ``(kx, ky)`` of the rfft2 modes."""
        mx, my = self.index
        return TWO_PI / self.Lx * mx, TWO_PI / self.Ly * my

    @property
    def k2(self) -> np.ndarray:
        """:math:`|k|^2` of the rfft2 modes."""
        kx, ky = self.k
        return kx**2 + ky**2

    def _odd(self) -> tuple[np.ndarray, np.ndarray]:
        kx, ky = (a.astype(complex) for a in self.k)
        mx, my = self.index
        if self.nx % 2 == 0:
            kx = np.where(mx == -self.nx // 2, 0.0, kx)
        if self.ny % 2 == 0:
            ky = np.where(my == self.ny // 2, 0.0, ky)
        return kx, ky

    def multipliers(self) -> dict[str, jax.Array]:
        r"""The Fourier multipliers of the rfft2 modes, built inside the trace from ``iota``
        in the broadcastable shapes ``(nx, 1)``, ``(1, ny//2 + 1)`` and their product:
        ``ikx``, ``iky`` (:math:`\mathrm ik` with the Nyquist modes dropped), ``k2``
        (:math:`|k|^2`), ``inv_k2`` (:math:`1/|k|^2`, 0 for the mean), ``mask`` (the 2/3 rule).
        Split over devices, the row has the padded width of :func:`parallel.spectral_columns`
        (the padding columns continue the wavenumbers, so every multiplier is finite there and
        the zero padding stays zero).
        The same numbers as :attr:`k`, :attr:`k2`, :attr:`dealias_mask`; built this way because a
        NumPy array of the grid's size becomes a literal of the compiled program, which costs
        several times its size in compilation memory (at 1024^2 the vector field alone took
        +320 MB to compile with literals)."""
        mx = jnp.arange(self.nx, dtype=jnp.float64)
        mx = jnp.where(mx < (self.nx + 1) // 2, mx, mx - self.nx)[:, None]
        # split over devices, the columns past the Nyquist one pad the spectrum (zero there)
        nk = parallel.spectral_columns(self.ny, parallel.devices())
        my = jnp.arange(nk, dtype=jnp.float64)[None, :]
        kx, ky = TWO_PI / self.Lx * mx, TWO_PI / self.Ly * my
        ox = jnp.where(mx == -(self.nx // 2), 0.0, kx) if self.nx % 2 == 0 else kx
        oy = jnp.where(my == self.ny // 2, 0.0, ky) if self.ny % 2 == 0 else ky
        k2 = kx**2 + ky**2
        inv = jnp.where(k2 > 0, 1.0 / jnp.where(k2 > 0, k2, 1.0), 0.0)
        mask = ((3 * jnp.abs(mx) < self.nx) & (3 * my < self.ny)).astype(jnp.float64)
        return {"ikx": 1j * ox, "iky": 1j * oy, "k2": k2, "inv_k2": inv, "mask": mask}

    def fft(self, f: jax.Array) -> jax.Array:
        """The real 2D transform (``jnp.fft.rfft2``; slab-decomposed under a device mesh)."""
        if parallel.devices() > 1:
            return parallel.rfft2(f)
        return jnp.fft.rfft2(f, axes=(-2, -1))

    def ifft(self, fh: jax.Array) -> jax.Array:
        """The inverse of :meth:`fft` (``jnp.fft.irfft2``; slab-decomposed under a mesh)."""
        if parallel.devices() > 1:
            return parallel.irfft2(fh, self.ny)
        return jnp.fft.irfft2(fh, s=(self.nx, self.ny), axes=(-2, -1))

    def deriv_x(self, f: jax.Array) -> jax.Array:
        r""":math:`D_x f` (Nyquist mode dropped; antisymmetric)."""
        return self.ifft(self.fft(f) * self.multipliers()["ikx"])

    def deriv_y(self, f: jax.Array) -> jax.Array:
        r""":math:`D_y f` (Nyquist mode dropped; antisymmetric)."""
        return self.ifft(self.fft(f) * self.multipliers()["iky"])

    def grad(self, f: jax.Array) -> tuple[jax.Array, jax.Array]:
        """:math:`(D_x f, D_y f)` with one forward transform."""
        fh = self.fft(f)
        m = self.multipliers()
        return self.ifft(fh * m["ikx"]), self.ifft(fh * m["iky"])

    def laplacian(self, f: jax.Array) -> jax.Array:
        r""":math:`\Delta f = \mathcal F^{-1}(-|k|^2\hat f)` (symmetric)."""
        return self.ifft(self.fft(f) * -self.multipliers()["k2"])

    def inv_laplacian(self, f: jax.Array) -> jax.Array:
        r""":math:`\Delta^{-1} f` on the zero-mean subspace; the mean mode is set to zero."""
        return self.ifft(self.fft(f) * -self.multipliers()["inv_k2"])

    @property
    def dealias_mask(self) -> np.ndarray:
        """The 2/3-rule mask of the rfft2 modes: ``3|m_x| < n_x`` and ``3|m_y| < n_y``."""
        mx, my = self.index
        return (3 * np.abs(mx) < self.nx) & (3 * np.abs(my) < self.ny)

    def dealias(self, f: jax.Array) -> jax.Array:
        """The 2/3-rule projector :math:`\\Pi` (symmetric, idempotent)."""
        return self.ifft(self.fft(f) * self.multipliers()["mask"])

    def spectral_pairing(self, ah: jax.Array, bh: jax.Array) -> jax.Array:
        r""":math:`\langle a, b\rangle` from the rfft2 spectra of two real fields (Parseval):

        .. math::

            \langle a, b\rangle = \frac{\Delta\mu}{n_xn_y}\sum_k w_k\,
            \mathrm{Re}\big(\overline{\hat a_k}\,\hat b_k\big),

        :math:`w_k = 1` on the columns :math:`m_y = 0` and (even :math:`n_y`) :math:`m_y =
        n_y/2`, which are their own conjugates, and 2 on the others (each stands for itself and
        its conjugate). Equal to :meth:`pairing` to round-off; for ``ah = bh`` a sum of
        non-negative terms, so that a quadratic form such as a dissipation rate is never
        negative by rounding. The padding columns of a spectrum split over devices weigh 0."""
        w = np.zeros(parallel.spectral_columns(self.ny, parallel.devices()))
        w[:self.ny // 2 + 1] = 2.0
        w[0] = 1.0
        if self.ny % 2 == 0:
            w[self.ny // 2] = 1.0
        re = ah.real * bh.real + ah.imag * bh.imag
        # the column weights as a product with the rows (XLA's CPU reduction of the weighted
        # array took twice as long)
        return jnp.sum(re @ jnp.asarray(w), axis=-1) * (self.cell / (self.nx * self.ny))


def grid_of(f: Any, *, L: float = TWO_PI, average: bool = False) -> Grid1D | Grid2D:
    """The square-cell periodic grid of side ``L`` on which the array ``f`` lives (from its shape;
    static under tracing)."""
    shape = tuple(jnp.shape(f))
    if len(shape) == 1:
        return Grid1D(shape[0], L, average)
    if len(shape) == 2:
        return Grid2D(shape[0], shape[1], L, L, average)
    raise ValueError(f"field: expected a 1D or 2D array; got shape {shape}")
