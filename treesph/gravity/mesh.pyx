"""Mass assignment to a periodic mesh and interpolation back (1, 2 or 3D).

The mesh is always a 3D array (unused axes of length 1); cell a of axis k
covers [a, a+1) * spacing[k] + shift[k], its value sits at the cell centre.
`order` 1 is cloud-in-cell (2 cells per axis, window sinc^2), 2 the
triangular-shaped cloud (3 cells, window sinc^3) (Hockney & Eastwood 1988,
ch. 5).  The same kernel assigns and interpolates, so the mesh force on a pair
is antisymmetric and the mesh conserves momentum.  A mesh shifted by half a
cell (`shift`) serves interlacing, which cancels the leading aliases.
"""
import numpy as np
from libc.math cimport floor


cdef inline int _weights(double u, int order, double* w) noexcept nogil:
    """Weights of the cells first, first + 1, ... for cell-centred coordinate u; returns first."""
    cdef int i0
    cdef double f, d
    if order == 1:
        i0 = <int>floor(u)
        f = u - i0
        w[0] = 1.0 - f
        w[1] = f
        return i0
    i0 = <int>floor(u + 0.5)          # nearest cell centre
    d = u - i0
    w[0] = 0.5 * (0.5 - d) * (0.5 - d)
    w[1] = 0.75 - d * d
    w[2] = 0.5 * (0.5 + d) * (0.5 + d)
    return i0 - 1


cdef inline int _wrap(int i, int n) noexcept nogil:
    i = i % n
    if i < 0:
        i += n
    return i


def _check(order, dim, pos):
    if order not in (1, 2):
        raise ValueError(f"assignment order must be 1 (CIC) or 2 (TSC), got {order}")
    if pos.shape[1] != 3:
        raise ValueError(f"positions must be (n, 3), got {pos.shape}")


def deposit(const double[:, ::1] pos, const double[::1] mass, int dim, ngrid, spacing, int order=1,
            shift=(0.0, 0.0, 0.0)):
    """Mass per cell volume on the mesh (nx, ny, nz)."""
    _check(order, dim, np.asarray(pos))
    cdef int nx = ngrid[0], ny = ngrid[1] if dim > 1 else 1, nz = ngrid[2] if dim > 2 else 1
    cdef double hx = spacing[0], hy = spacing[1] if dim > 1 else 1.0, hz = spacing[2] if dim > 2 else 1.0
    cdef double sx = shift[0], sy = shift[1] if dim > 1 else 0.0, sz = shift[2] if dim > 2 else 0.0
    grid = np.zeros((nx, ny, nz))
    cdef double[:, :, ::1] g = grid
    cdef Py_ssize_t p, n = pos.shape[0]
    cdef int i0, j0 = 0, k0 = 0, di, dj, dk, ii, jj, kk, npt = order + 1
    cdef int nyp = npt if dim > 1 else 1, nzp = npt if dim > 2 else 1
    cdef double wx[3]
    cdef double wy[3]
    cdef double wz[3]
    cdef double inv_volume = 1.0 / (hx * (hy if dim > 1 else 1.0) * (hz if dim > 2 else 1.0)), mw
    wy[0] = 1.0
    wz[0] = 1.0
    with nogil:
        for p in range(n):
            i0 = _weights((pos[p, 0] - sx) / hx - 0.5, order, wx)
            if dim > 1:
                j0 = _weights((pos[p, 1] - sy) / hy - 0.5, order, wy)
            if dim > 2:
                k0 = _weights((pos[p, 2] - sz) / hz - 0.5, order, wz)
            mw = mass[p] * inv_volume
            for di in range(npt):
                ii = _wrap(i0 + di, nx)
                for dj in range(nyp):
                    jj = _wrap(j0 + dj, ny)
                    for dk in range(nzp):
                        kk = _wrap(k0 + dk, nz)
                        g[ii, jj, kk] += mw * wx[di] * wy[dj] * wz[dk]
    return grid


def interpolate(const double[:, :, ::1] grid, const double[:, ::1] pos, int dim, spacing, int order=1,
                shift=(0.0, 0.0, 0.0)):
    """The mesh field at the particles (the same kernel as the deposit)."""
    _check(order, dim, np.asarray(pos))
    cdef int nx = grid.shape[0], ny = grid.shape[1], nz = grid.shape[2]
    cdef double hx = spacing[0], hy = spacing[1] if dim > 1 else 1.0, hz = spacing[2] if dim > 2 else 1.0
    cdef double sx = shift[0], sy = shift[1] if dim > 1 else 0.0, sz = shift[2] if dim > 2 else 0.0
    cdef Py_ssize_t p, n = pos.shape[0]
    out = np.zeros(n)
    cdef double[::1] o = out
    cdef int i0, j0 = 0, k0 = 0, di, dj, dk, ii, jj, kk, npt = order + 1
    cdef int nyp = npt if dim > 1 else 1, nzp = npt if dim > 2 else 1
    cdef double wx[3]
    cdef double wy[3]
    cdef double wz[3]
    cdef double s
    wy[0] = 1.0
    wz[0] = 1.0
    with nogil:
        for p in range(n):
            i0 = _weights((pos[p, 0] - sx) / hx - 0.5, order, wx)
            if dim > 1:
                j0 = _weights((pos[p, 1] - sy) / hy - 0.5, order, wy)
            if dim > 2:
                k0 = _weights((pos[p, 2] - sz) / hz - 0.5, order, wz)
            s = 0.0
            for di in range(npt):
                ii = _wrap(i0 + di, nx)
                for dj in range(nyp):
                    jj = _wrap(j0 + dj, ny)
                    for dk in range(nzp):
                        kk = _wrap(k0 + dk, nz)
                        s += grid[ii, jj, kk] * wx[di] * wy[dj] * wz[dk]
            o[p] = s
    return out


def cic_deposit(pos, mass, int dim, ngrid, spacing):
    return deposit(pos, mass, dim, ngrid, spacing, 1)


def cic_interpolate(grid, pos, int dim, spacing):
    return interpolate(grid, pos, dim, spacing, 1)
