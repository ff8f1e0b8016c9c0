"""Cloud-in-cell assignment to a periodic mesh and interpolation back (1, 2 or 3D).

The mesh is always a 3D array (unused axes of length 1); cell a of axis k
covers [a, a+1) * spacing[k], its value sits at the cell centre.  The same
kernel assigns and interpolates, so the mesh force on a pair is antisymmetric
and the mesh conserves momentum (Hockney & Eastwood 1988, ch. 5).
"""
import numpy as np
from libc.math cimport floor


def cic_deposit(const double[:, ::1] pos, const double[::1] mass, int dim, ngrid, spacing):
    """Mass per cell volume on the mesh (nx, ny, nz)."""
    cdef int nx = ngrid[0], ny = ngrid[1] if dim > 1 else 1, nz = ngrid[2] if dim > 2 else 1
    cdef double hx = spacing[0], hy = spacing[1] if dim > 1 else 1.0, hz = spacing[2] if dim > 2 else 1.0
    grid = np.zeros((nx, ny, nz))
    cdef double[:, :, ::1] g = grid
    cdef Py_ssize_t p, n = pos.shape[0]
    cdef int i0, j0, k0, di, dj, dk, ii, jj, kk
    cdef double fx, fy, fz, wx, wy, wz, ux, uy, uz
    cdef double inv_volume = 1.0 / (hx * (hy if dim > 1 else 1.0) * (hz if dim > 2 else 1.0))
    with nogil:
        for p in range(n):
            ux = pos[p, 0] / hx - 0.5
            i0 = <int>floor(ux)
            fx = ux - i0
            uy = pos[p, 1] / hy - 0.5 if dim > 1 else 0.0
            j0 = <int>floor(uy) if dim > 1 else 0
            fy = uy - j0 if dim > 1 else 0.0
            uz = pos[p, 2] / hz - 0.5 if dim > 2 else 0.0
            k0 = <int>floor(uz) if dim > 2 else 0
            fz = uz - k0 if dim > 2 else 0.0
            for di in range(2):
                wx = (1.0 - fx) if di == 0 else fx
                ii = (i0 + di) % nx
                if ii < 0:
                    ii += nx
                for dj in range(2 if dim > 1 else 1):
                    wy = ((1.0 - fy) if dj == 0 else fy) if dim > 1 else 1.0
                    jj = (j0 + dj) % ny
                    if jj < 0:
                        jj += ny
                    for dk in range(2 if dim > 2 else 1):
                        wz = ((1.0 - fz) if dk == 0 else fz) if dim > 2 else 1.0
                        kk = (k0 + dk) % nz
                        if kk < 0:
                            kk += nz
                        g[ii, jj, kk] += mass[p] * wx * wy * wz * inv_volume
    return grid


def cic_interpolate(const double[:, :, ::1] grid, const double[:, ::1] pos, int dim, spacing):
    """The mesh field at the particles (same kernel as the deposit)."""
    cdef int nx = grid.shape[0], ny = grid.shape[1], nz = grid.shape[2]
    cdef double hx = spacing[0], hy = spacing[1] if dim > 1 else 1.0, hz = spacing[2] if dim > 2 else 1.0
    cdef Py_ssize_t p, n = pos.shape[0]
    out = np.zeros(n)
    cdef double[::1] o = out
    cdef int i0, j0, k0, di, dj, dk, ii, jj, kk
    cdef double fx, fy, fz, wx, wy, wz, ux, uy, uz, s
    with nogil:
        for p in range(n):
            ux = pos[p, 0] / hx - 0.5
            i0 = <int>floor(ux)
            fx = ux - i0
            uy = pos[p, 1] / hy - 0.5 if dim > 1 else 0.0
            j0 = <int>floor(uy) if dim > 1 else 0
            fy = uy - j0 if dim > 1 else 0.0
            uz = pos[p, 2] / hz - 0.5 if dim > 2 else 0.0
            k0 = <int>floor(uz) if dim > 2 else 0
            fz = uz - k0 if dim > 2 else 0.0
            s = 0.0
            for di in range(2):
                wx = (1.0 - fx) if di == 0 else fx
                ii = (i0 + di) % nx
                if ii < 0:
                    ii += nx
                for dj in range(2 if dim > 1 else 1):
                    wy = ((1.0 - fy) if dj == 0 else fy) if dim > 1 else 1.0
                    jj = (j0 + dj) % ny
                    if jj < 0:
                        jj += ny
                    for dk in range(2 if dim > 2 else 1):
                        wz = ((1.0 - fz) if dk == 0 else fz) if dim > 2 else 1.0
                        kk = (k0 + dk) % nz
                        if kk < 0:
                            kk += nz
                        s += grid[ii, jj, kk] * wx * wy * wz
            o[p] = s
    return out
