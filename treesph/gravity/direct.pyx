"""Direct O(N^2) summation with the same spline softening: the reference for tests and benchmarks."""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t
from treesph.gravity.softening cimport spline_softened

cnp.import_array()


cdef void _direct(const double[:, ::1] pos, const double[::1] mass, const double[::1] h,
                  const int64_t[::1] targets, double G, double[:, ::1] acc, double[::1] pot) noexcept nogil:
    cdef Py_ssize_t n = pos.shape[0], nt = targets.shape[0], k, j
    cdef int64_t i
    cdef double xi, yi, zi, hi, dx, dy, dz, r2, hij, f, p, ax, ay, az, phi
    for k in range(nt):
        i = targets[k]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        hi = h[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        phi = 0.0
        for j in range(n):
            if j == i:
                continue
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            hij = hi if hi > h[j] else h[j]
            if r2 == 0.0 and hij == 0.0:
                continue
            spline_softened(r2, hij, &f, &p)
            f *= mass[j]
            ax -= f * dx
            ay -= f * dy
            az -= f * dz
            phi += mass[j] * p
        acc[k, 0] = G * ax
        acc[k, 1] = G * ay
        acc[k, 2] = G * az
        pot[k] = G * phi


def direct_sum(pos3, mass, support, targets, double G):
    """Accelerations (len(targets), 3) and potentials of `targets` from all particles.

    pos3 (N, 3), mass (N,), support (N,) spline support h = 2.8 eps per particle.
    """
    cdef double[:, ::1] p = pos3
    cdef double[::1] m = mass
    cdef double[::1] support_view = support
    cdef int64_t[::1] t = targets
    acc = np.empty((t.shape[0], 3))
    pot = np.empty(t.shape[0])
    cdef double[:, ::1] a = acc
    cdef double[::1] ph = pot
    with nogil:
        _direct(p, m, support_view, t, G, a, ph)
    return acc, pot
