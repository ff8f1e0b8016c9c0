"""Cumulative kernel tables for the pixel integration of `treesph.render.pixels.deposit`.

For a kernel of support radius 1 in the image plane, F(X, Y) is what one particle puts on the
plane per unit area (unit total weight): the 3D kernel integrated along the line of sight for a
projection of a 3D run, the 2D kernel itself for a 2D run.  The table holds its cumulative
integral I(X, Y) = int_{-1}^{X} int_{-1}^{Y} F on a (size + 1)^2 grid of corners over [-1, 1]^2,
normalised so that I(1, 1) = 1 exactly (the sum of a particle's pixel shares telescopes to it).
"""
import functools

import numpy as np

from treesph.hydro.sph import evaluate_kernel, support_factor

#: corners per axis - 1 of a table.  Bilinear interpolation of I errs by ~ c^2 / 8 (c = 2 / size,
#: the table's cell in support radii); a pixel's share is a second difference of I over a pixel p,
#: so its relative error is ~ c^2 / (8 p) (times F' / F): 1e-4 at the largest kernels drawn this way
#: (16 pixels in radius, p = 1/16), less for smaller ones.  2 MB: it stays in cache.
TABLE_SIZE = 512
#: fine cells per table cell, per axis, in the integration that builds the table
OVERSAMPLE = 4


def _profile(kernel, dim, radius):
    """F at plane radius `radius` (support units): the 2D kernel, or the 3D kernel integrated
    along the line of sight (Gauss-Legendre in z over the chord, which is smooth inside)."""
    R = support_factor(kernel)
    radius = np.asarray(radius, dtype=np.float64)
    if dim == 2:
        return evaluate_kernel(kernel, 2, radius * R)[0] * R * R
    nodes, weights = np.polynomial.legendre.leggauss(64)
    half = np.sqrt(np.clip(1.0 - radius ** 2, 0.0, None))          # half-chord of the unit sphere
    z = half[:, None] * nodes[None, :]
    q = np.sqrt(radius[:, None] ** 2 + z ** 2) * R
    values = evaluate_kernel(kernel, 3, q.ravel())[0].reshape(q.shape) * R ** 3
    return half * (values @ weights)


#: entries of the radial table F(s^2), s in support radii
RADIAL_SIZE = 4096


@functools.lru_cache(maxsize=None)
def radial_table(kernel, dim, size=RADIAL_SIZE):
    """F on a uniform grid of s^2 in [0, 1] (size + 1 values), normalised to unit integral over the
    plane: what `deposit` samples at the pixel centres of a kernel many pixels across."""
    if dim not in (2, 3):
        raise ValueError(f"images are of 2D and 3D runs; got dim = {dim}")
    s2 = np.linspace(0.0, 1.0, size + 1)
    values = _profile(kernel, dim, np.sqrt(s2))
    # int F dA = pi int F d(s^2): trapezoid on the same grid, exact enough for a normalisation that
    # `deposit` redoes per particle anyway
    total = np.pi * np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(s2))
    values = values / total
    values[-1] = 0.0
    return values


@functools.lru_cache(maxsize=None)
def cumulative_table(kernel, dim, size=TABLE_SIZE):
    """The (size + 1, size + 1) table of I(X, Y) for `kernel` in a `dim`-dimensional run's image."""
    if dim not in (2, 3):
        raise ValueError(f"images are of 2D and 3D runs; got dim = {dim}")
    fine = size * OVERSAMPLE
    centres = -1.0 + (np.arange(fine) + 0.5) * (2.0 / fine)
    # F on the fine cell centres from a radial profile (interpolated: F is radial), summed into the
    # table's cells a band of rows at a time (the whole fine grid would be 130 MB)
    radii = np.linspace(0.0, 1.0, 16385)
    profile = _profile(kernel, dim, radii)
    coarse = np.empty((size, size))
    band = 64
    for start in range(0, size, band):
        rows = centres[start * OVERSAMPLE:(start + band) * OVERSAMPLE]
        cells = np.interp(np.hypot(rows[:, None], centres[None, :]), radii, profile, right=0.0)
        coarse[start:start + band] = cells.reshape(-1, OVERSAMPLE, size, OVERSAMPLE).sum(axis=(1, 3))
    # accumulate along both axes
    table = np.zeros((size + 1, size + 1))
    table[1:, 1:] = np.cumsum(np.cumsum(coarse, axis=0), axis=1)
    table /= table[-1, -1]
    table[-1, -1] = 1.0
    return table
