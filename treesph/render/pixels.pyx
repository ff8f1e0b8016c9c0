# cython: language_level=3
"""SPH images on a pixel grid: each particle's kernel integrated exactly over the pixels it covers.

A particle's share of a pixel is the integral of its (projected) kernel over the pixel's square,
taken from a table of the kernel's cumulative integral I(X, Y) = int_{-1}^{X} int_{-1}^{Y} F
(support radius 1, I(1, 1) = 1): share = I(x1, y1) - I(x0, y1) - I(x1, y0) + I(x0, y0), with the
corners bilinear in the table.  The shares of a particle's pixels telescope to I at the corners
of its whole footprint, so a particle inside the image deposits its weight exactly, to round-off,
however small it is against a pixel (no particle falls between pixel centres).  A kernel many
pixels across (16 or more in radius for a projection, 32 in a 2D run) is sampled at the pixel
centres instead (its share varies little over a pixel), scaled by the analytic integral: its mass
is then right to under 1e-6.  F is the kernel's line-of-sight integral for a projection of
a 3D run and the 2D kernel itself for a 2D run.

Slices sample the 3D kernel at the pixel centres (the SPH interpolant there).
"""
import numpy as np

from libc.math cimport floor, sqrt
from libc.stdlib cimport free, malloc, realloc

from treesph.hydro.kernels cimport kernel_f, kernel_norm, kernel_support


cdef inline double clamp_unit(double v) noexcept nogil:
    if v < -1.0:
        return -1.0
    if v > 1.0:
        return 1.0
    return v


cdef inline double table_coordinate(double v, Py_ssize_t m, Py_ssize_t* k) noexcept nogil:
    """The cell k of an (m + 1)-node table over [-1, 1] holding v (clamped), and v's fraction in it."""
    cdef double t = (clamp_unit(v) + 1.0) * 0.5 * m
    k[0] = <Py_ssize_t>t
    if k[0] >= m:
        k[0] = m - 1
    return t - k[0]


cdef inline int grow(double** buffer, Py_ssize_t* capacity, Py_ssize_t need) noexcept nogil:
    """Make buffer hold `need` doubles (doubling it); -1 when memory runs out (the old one kept)."""
    cdef double* grown
    if need <= capacity[0]:
        return 0
    grown = <double*>realloc(buffer[0], 2 * need * sizeof(double))
    if grown == NULL:
        return -1
    buffer[0] = grown
    capacity[0] = 2 * need
    return 0


# the helpers take raw pointers: a memoryview passed to a function costs an atomic reference
# count per call, more than the lookup itself
cdef inline double radial(const double* profile, Py_ssize_t m, double s2) noexcept nogil:
    """F at s^2 (support radii squared), linear in the (m + 1)-entry table of F(s^2); 0 outside."""
    cdef double f
    cdef Py_ssize_t i
    if s2 >= 1.0:
        return 0.0
    f = s2 * m
    i = <Py_ssize_t>f
    f -= i
    return (1.0 - f) * profile[i] + f * profile[i + 1]


cdef inline bint chord(double x, double dy, double H, double left, double pixel, Py_ssize_t* a0,
                       Py_ssize_t* a1) noexcept nogil:
    """The pixel columns a0..a1 (a margin of one each side) whose centres may lie inside the
    support circle on a row dy (support radii) from the centre; True when the row misses it."""
    cdef double reach
    if dy * dy >= 1.0:
        return True
    reach = sqrt(1.0 - dy * dy) * H
    a0[0] = <Py_ssize_t>floor((x - reach - left) / pixel - 0.5)
    a1[0] = <Py_ssize_t>floor((x + reach - left) / pixel - 0.5) + 1
    return False


def deposit(const double[::1] x, const double[::1] y, const double[::1] support, const double[::1] weight,
            const double[:, ::1] table, const double[::1] profile, double left, double bottom, double pixel,
            double[:, ::1] image, double exact_below=16.0):
    """Add each particle's weight times its share of every pixel, divided by the pixel's area, to
    image (ny, nx) whose pixel (0, 0) has its lower-left corner at (left, bottom).  Particles
    outside deposit what of them falls inside; support > 0 required.

    A kernel under `exact_below` pixels in radius is integrated over each pixel from the cumulative
    `table`, exactly; a larger one is sampled at its pixel centres from the radial `profile`
    (F(s^2)), one cached lookup per pixel instead of four scattered ones, and deposits its weight to
    under 1e-6 (see below).  The midpoint rule errs per pixel by ~ (pixel / H)^2 F'' / 24 F there,
    under 1e-3."""
    cdef Py_ssize_t n = x.shape[0], ny = image.shape[0], nx = image.shape[1]
    cdef Py_ssize_t p, a, b, ia0, ia1, ib0, ib1, wa, wb, ja0, jb0
    cdef double H, inv_H, w, dx, dy, scale
    cdef double* row
    cdef const double* table_data = &table[0, 0]
    cdef Py_ssize_t table_m = table.shape[0] - 1
    cdef const double* profile_data = &profile[0]
    cdef Py_ssize_t profile_m = profile.shape[0] - 1
    if table.shape[1] != table.shape[0]:
        raise ValueError(f"deposit: the cumulative table must be square, got {table.shape[0]} x {table.shape[1]}")
    cdef double inv_area = 1.0 / (pixel * pixel)
    cdef Py_ssize_t cap = 4096
    cdef double* corners = <double*>malloc(cap * sizeof(double))
    cdef double* xs = NULL
    cdef double* ys = NULL
    cdef Py_ssize_t index_cap = 1024, k
    cdef Py_ssize_t* index = <Py_ssize_t*>malloc(index_cap * sizeof(Py_ssize_t))
    cdef Py_ssize_t* grown_index
    cdef const double* row0
    cdef const double* row1
    cdef double gx, gy
    cdef Py_ssize_t a0, a1
    if corners == NULL or index == NULL:
        free(corners)
        free(index)
        raise MemoryError("deposit: no memory for the corner buffer")
    try:
        with nogil:
            for p in range(n):
                H = support[p]
                inv_H = 1.0 / H
                w = weight[p] * inv_area
                # the pixel columns and rows the footprint [x - H, x + H] touches (unclipped)
                ja0 = <Py_ssize_t>floor((x[p] - H - left) / pixel)
                ia1 = <Py_ssize_t>floor((x[p] + H - left) / pixel)
                jb0 = <Py_ssize_t>floor((y[p] - H - bottom) / pixel)
                ib1 = <Py_ssize_t>floor((y[p] + H - bottom) / pixel)
                if ia1 < 0 or ib1 < 0 or ja0 >= nx or jb0 >= ny:
                    continue
                # the part of the footprint inside the image
                ia0 = ja0 if ja0 > 0 else 0
                ib0 = jb0 if jb0 > 0 else 0
                if ia1 >= nx:
                    ia1 = nx - 1
                if ib1 >= ny:
                    ib1 = ny - 1
                if H < exact_below * pixel:
                    wa = ia1 - ia0 + 2
                    wb = ib1 - ib0 + 2
                    if grow(&corners, &cap, wa * wb + wa + wb) != 0:
                        with gil:
                            raise MemoryError("deposit: no memory for the corner buffer")
                    if wa + wb > index_cap:
                        index_cap = 2 * (wa + wb)
                        grown_index = <Py_ssize_t*>realloc(index, index_cap * sizeof(Py_ssize_t))
                        if grown_index == NULL:
                            with gil:
                                raise MemoryError("deposit: no memory for the corner buffer")
                        index = grown_index
                    # each corner column's table column and fraction, each corner row's table row
                    # and fraction, once; I is symmetric (a radial kernel), so I(X, Y) is read as
                    # table[Y, X] and the inner loop over X walks along a row of the table
                    xs = corners + wa * wb
                    ys = xs + wa
                    for a in range(wa):
                        xs[a] = table_coordinate((left + (ia0 + a) * pixel - x[p]) * inv_H, table_m, &index[a])
                    for b in range(wb):
                        ys[b] = table_coordinate((bottom + (ib0 + b) * pixel - y[p]) * inv_H, table_m,
                                                 &index[wa + b])
                    for b in range(wb):
                        row0 = table_data + index[wa + b] * (table_m + 1)
                        row1 = row0 + table_m + 1
                        gy = ys[b]
                        for a in range(wa):
                            k = index[a]
                            gx = xs[a]
                            corners[b * wa + a] = ((1.0 - gy) * ((1.0 - gx) * row0[k] + gx * row0[k + 1])
                                                   + gy * ((1.0 - gx) * row1[k] + gx * row1[k + 1]))
                    for b in range(wb - 1):
                        for a in range(wa - 1):
                            image[ib0 + b, ia0 + a] += w * (corners[(b + 1) * wa + a + 1] - corners[(b + 1) * wa + a]
                                                            - corners[b * wa + a + 1] + corners[b * wa + a])
                else:
                    # a kernel many pixels across: sampled at the pixel centres inside its support
                    # circle, in one pass.  The midpoint sum of F over the pixel lattice equals the
                    # integral, (H / pixel)^2 in the profile's units, up to F's Fourier transform at
                    # the lattice's wavenumbers (Poisson summation) and the table's kinks: measured
                    # at most 6.2e-7 of the weight for a projection from 16 pixels in radius, 6.1e-7
                    # for a 2D kernel from 32 (treesph.render.image.EXACT_BELOW; the test scans radii
                    # and sub-pixel offsets), so the scale is analytic: no second pass or footprint
                    # buffer, whose normalisation cost a third of the time
                    scale = w * pixel * pixel * inv_H * inv_H
                    for b in range(ib0, ib1 + 1):
                        dy = (bottom + (b + 0.5) * pixel - y[p]) * inv_H
                        if chord(x[p], dy, H, left, pixel, &a0, &a1):
                            continue
                        if a0 < ia0:
                            a0 = ia0
                        if a1 > ia1:
                            a1 = ia1
                        row = &image[b, 0]
                        for a in range(a0, a1 + 1):
                            dx = (left + (a + 0.5) * pixel - x[p]) * inv_H
                            row[a] += scale * radial(profile_data, profile_m, dx * dx + dy * dy)
    finally:
        free(corners)
        free(index)


def sample_slice(const double[::1] x, const double[::1] y, const double[::1] z, const double[::1] h,
                 const double[::1] weight, str kernel, double z0, double left, double bottom, double pixel,
                 double[:, ::1] image):
    """Add sum_j weight_j W(|r - r_j|, h_j) (the 3D kernel) at the pixel centres of the plane
    z = z0 to image (ny, nx); h is the smoothing length (support R h)."""
    from treesph.hydro.kernel_table import KERNEL_IDS

    cdef int kind = KERNEL_IDS[kernel]
    cdef double R = kernel_support(kind), sigma = kernel_norm(kind, 3)
    cdef Py_ssize_t n = x.shape[0], ny = image.shape[0], nx = image.shape[1]
    cdef Py_ssize_t p, a, b, ia0, ia1, ib0, ib1
    cdef double H, dz, reach, inv_h, norm, cx, cy, q, f, df, r2
    with nogil:
        for p in range(n):
            H = R * h[p]
            dz = z[p] - z0
            if dz >= H or dz <= -H:
                continue
            reach = sqrt(H * H - dz * dz)
            ia0 = <Py_ssize_t>floor((x[p] - reach - left) / pixel - 0.5)
            ia1 = <Py_ssize_t>floor((x[p] + reach - left) / pixel - 0.5) + 1
            ib0 = <Py_ssize_t>floor((y[p] - reach - bottom) / pixel - 0.5)
            ib1 = <Py_ssize_t>floor((y[p] + reach - bottom) / pixel - 0.5) + 1
            if ia0 < 0:
                ia0 = 0
            if ib0 < 0:
                ib0 = 0
            if ia1 >= nx:
                ia1 = nx - 1
            if ib1 >= ny:
                ib1 = ny - 1
            inv_h = 1.0 / h[p]
            norm = weight[p] * sigma * inv_h * inv_h * inv_h
            for b in range(ib0, ib1 + 1):
                cy = bottom + (b + 0.5) * pixel - y[p]
                for a in range(ia0, ia1 + 1):
                    cx = left + (a + 0.5) * pixel - x[p]
                    r2 = cx * cx + cy * cy + dz * dz
                    q = sqrt(r2) * inv_h
                    if q < R:
                        kernel_f(kind, 3, q, &f, &df)
                        image[b, a] += norm * f
