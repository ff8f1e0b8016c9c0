# cython: language_level=3
"""SPH images on a pixel grid: each particle's kernel integrated exactly over the pixels it covers.

A particle's share of a pixel is the integral of its (projected) kernel over the pixel's square,
taken from a table of the kernel's cumulative integral I(X, Y) = int_{-1}^{X} int_{-1}^{Y} F
(support radius 1, I(1, 1) = 1): share = I(x1, y1) - I(x0, y1) - I(x1, y0) + I(x0, y0), with the
corners bilinear in the table.  The shares of a particle's pixels telescope to I at the corners
of its whole footprint, so a particle inside the image deposits its weight exactly, to round-off,
however small it is against a pixel (no particle falls between pixel centres).  A kernel many
pixels across (16 or more in radius for a projection, 32 in a 2D run) is sampled at pixel centres
instead (its share varies little over a pixel), scaled by the analytic integral, on the coarsest
level of a pyramid of images (pixels 2^L times larger) where it keeps half that radius; the levels
are interpolated onto the image (row.h's prolong, cubic and mass-keeping).  F is the kernel's
line-of-sight integral for a projection of a 3D run and the 2D kernel itself for a 2D run.

Slices sample the 3D kernel at the pixel centres (the SPH interpolant there).
"""
import numpy as np

from libc.math cimport floor, sqrt
from libc.stdlib cimport free, malloc, realloc

from treesph.hydro.kernels cimport kernel_f, kernel_norm, kernel_support


cdef extern from "row.h" nogil:
    double sample_row(double* row, const double* value, const double* slope, int m, long a0, long a1,
                      double x0, double step, double dy2, double scale)
    void prolong(double* fine, long ny_f, long nx_f, const double* coarse, long ny_c, long nx_c, double* line)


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
# count per call, more than the work itself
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


cdef inline void footprint(double x, double y, double H, double left, double bottom, double pixel,
                           Py_ssize_t* ja0, Py_ssize_t* jb0, Py_ssize_t* ia0, Py_ssize_t* ia1,
                           Py_ssize_t* ib0, Py_ssize_t* ib1) noexcept nogil:
    """The pixel columns and rows the square [x - H, x + H] x [y - H, y + H] touches on a grid of
    pixels from (left, bottom): the first ones unclipped (ja0, jb0) and clipped at 0 (ia0, ib0), the
    last ones (ia1, ib1) unclipped (the caller clips them at its grid's size)."""
    ja0[0] = <Py_ssize_t>floor((x - H - left) / pixel)
    ia1[0] = <Py_ssize_t>floor((x + H - left) / pixel)
    jb0[0] = <Py_ssize_t>floor((y - H - bottom) / pixel)
    ib1[0] = <Py_ssize_t>floor((y + H - bottom) / pixel)
    ia0[0] = ja0[0] if ja0[0] > 0 else 0
    ib0[0] = jb0[0] if jb0[0] > 0 else 0


def deposit(const double[::1] x, const double[::1] y, const double[::1] support, const double[::1] weight,
            const double[:, ::1] table, const double[::1] profile, double left, double bottom, double pixel,
            double[:, ::1] image, double exact_below=16.0, int max_level=-1):
    """Add each particle's weight times its share of every pixel, divided by the pixel's area, to
    image (ny, nx) whose pixel (0, 0) has its lower-left corner at (left, bottom).  Particles
    outside deposit what of them falls inside; support > 0 required.

    A kernel under `exact_below` pixels in radius is integrated over each pixel from the cumulative
    `table`, exactly.  A larger one is sampled at pixel centres from the radial `profile` (F(s^2)),
    on the coarsest of a pyramid of images (pixels 2^L times larger) where it is still at least
    exact_below / 2 pixels in radius, so that no kernel costs more than about pi exact_below^2
    samples however large it is; the levels are then added to the image by a cubic prolongation
    (row.h, which keeps the mass).  Up to `max_level` levels (-1: as many as keep 64 pixels across the
    image's narrower side; 0: every kernel sampled on the image itself).

    Mass: on the image itself a sampled kernel deposits its weight to under 1e-6 (the lattice sum
    against the analytic integral, below); on a coarser level, where it may be only 8 pixels in
    radius (7e-6), the lattice sum's residual is added at the kernel's centre pixel, so its weight is
    kept to round-off (a kernel cut by the level's edge keeps the analytic share).  Per pixel: the
    midpoint rule errs by ~ (pixel / H)^2 F'' / 24 F; the prolongation is of fourth order in the
    coarse pixel over the image's own scale: at most 3.4e-3 of an isolated M4 kernel's peak at 8
    coarse pixels in radius, a median 2e-4 where kernels overlap (tests/test_render.py)."""
    cdef Py_ssize_t n = x.shape[0], ny = image.shape[0], nx = image.shape[1]
    cdef Py_ssize_t p, a, b, ia0, ia1, ib0, ib1, wa, wb, ja0, jb0
    cdef double H, inv_H, w, dx, dy, scale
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
    # the profile's slope per cell, for the branch-free row loop (row.h); 0 at the last entry, as
    # the profile is, so that a pixel clamped there adds nothing
    cdef double* slope = <double*>malloc((profile_m + 1) * sizeof(double))
    if corners == NULL or index == NULL or slope == NULL:
        free(corners)
        free(index)
        free(slope)
        raise MemoryError("deposit: no memory for the corner buffer")
    if profile[profile_m] != 0.0:
        free(corners)
        free(index)
        free(slope)
        raise ValueError("deposit: the radial profile must vanish at the support's edge (its last entry)")
    for k in range(profile_m):
        slope[k] = profile[k + 1] - profile[k]
    slope[profile_m] = 0.0

    # the pyramid: level L has pixels 2^L times larger and a margin of two of its pixels around the
    # level below (so that the interpolation onto it needs no edge rule: row.h's prolong)
    cdef double largest = 0.0
    for p in range(n):
        if support[p] > largest:
            largest = support[p]
    cdef int levels = 0
    cdef Py_ssize_t narrow = nx if nx < ny else ny
    while ((max_level < 0 or levels < max_level) and largest >= exact_below * pixel * (1 << levels)
           and narrow >= 64 * (1 << (levels + 1)) and levels < 30):
        levels += 1
    pyramid = [image]
    for k in range(levels):
        pyramid.append(np.zeros(((pyramid[k].shape[0] + 1) // 2 + 4, (pyramid[k].shape[1] + 1) // 2 + 4)))
    cdef double* level_data[31]
    cdef Py_ssize_t level_nx[31]
    cdef Py_ssize_t level_ny[31]
    cdef double level_left[31]
    cdef double level_bottom[31]
    cdef double[:, ::1] level_view
    for k in range(levels + 1):
        level_view = pyramid[k]
        level_data[k] = &level_view[0, 0]
        level_ny[k] = level_view.shape[0]
        level_nx[k] = level_view.shape[1]
        level_left[k] = left if k == 0 else level_left[k - 1] - 2.0 * pixel * (1 << k)
        level_bottom[k] = bottom if k == 0 else level_bottom[k - 1] - 2.0 * pixel * (1 << k)
    cdef int level
    cdef double level_pixel, lattice_sum, residual, lx, ly
    cdef Py_ssize_t cx, cy, lnx, lny
    cdef double* level_image
    cdef double* line = NULL
    try:
        with nogil:
            for p in range(n):
                H = support[p]
                inv_H = 1.0 / H
                w = weight[p] * inv_area
                # the pixel columns and rows the footprint [x - H, x + H] touches
                footprint(x[p], y[p], H, left, bottom, pixel, &ja0, &jb0, &ia0, &ia1, &ib0, &ib1)
                # (a sampled kernel may also reach the image through a coarse level's margin, two
                # of its pixels, under H wide, beyond the image: it is tested on its level)
                if (ia1 < 0 or ib1 < 0 or ja0 >= nx or jb0 >= ny) and (levels == 0 or H < exact_below * pixel):
                    continue
                # the part of the footprint inside the image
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
                    # circle, in one pass, on the coarsest level where it is >= exact_below / 2
                    # pixels in radius.  The midpoint sum of F over the pixel lattice equals the
                    # integral, (H / pixel)^2 in the profile's units, up to F's Fourier transform at
                    # the lattice's wavenumbers (Poisson summation) and the table's kinks: measured
                    # at most 6.2e-7 of the weight for a projection from 16 pixels in radius, 6.1e-7
                    # for a 2D kernel from 32 (treesph.render.image.EXACT_BELOW; the test scans radii
                    # and sub-pixel offsets), so the scale is analytic: no second pass or footprint
                    # buffer, whose normalisation cost a third of the time
                    level = 0
                    while level < levels and H >= exact_below * pixel * (1 << level):
                        level += 1
                    level_pixel = pixel * (1 << level)
                    level_image = level_data[level]
                    lnx = level_nx[level]
                    lny = level_ny[level]
                    lx = level_left[level]
                    ly = level_bottom[level]
                    footprint(x[p], y[p], H, lx, ly, level_pixel, &ja0, &jb0, &ia0, &ia1, &ib0, &ib1)
                    if ia1 >= lnx:
                        ia1 = lnx - 1
                    if ib1 >= lny:
                        ib1 = lny - 1
                    # the value added per sample is weight F / H^2 (a density per area), whatever
                    # the level's pixel
                    scale = weight[p] * inv_H * inv_H
                    lattice_sum = 0.0
                    for b in range(ib0, ib1 + 1):
                        dy = (ly + (b + 0.5) * level_pixel - y[p]) * inv_H
                        if chord(x[p], dy, H, lx, level_pixel, &a0, &a1):
                            continue
                        if a0 < ia0:
                            a0 = ia0
                        if a1 > ia1:
                            a1 = ia1
                        lattice_sum += sample_row(level_image + b * lnx, profile_data, slope, <int>profile_m,
                                                  a0, a1, (lx + 0.5 * level_pixel - x[p]) * inv_H,
                                                  level_pixel * inv_H, dy * dy, scale)
                    # on a coarser level (8 pixels in radius and up, 7e-6) the residual of the
                    # lattice sum goes to the centre pixel, when the whole kernel is on the level
                    if level > 0 and ja0 >= 0 and jb0 >= 0 and ia1 < lnx - 1 and ib1 < lny - 1:
                        residual = weight[p] - scale * lattice_sum * level_pixel * level_pixel
                        cx = <Py_ssize_t>floor((x[p] - lx) / level_pixel)
                        cy = <Py_ssize_t>floor((y[p] - ly) / level_pixel)
                        level_image[cy * lnx + cx] += residual / (level_pixel * level_pixel)
            # the levels into the image, coarsest first
            if levels > 0:
                line = <double*>malloc(level_nx[1] * sizeof(double))
                if line == NULL:
                    with gil:
                        raise MemoryError("deposit: no memory for the prolongation")
                for level in range(levels, 0, -1):
                    prolong(level_data[level - 1], level_ny[level - 1], level_nx[level - 1], level_data[level],
                            level_ny[level], level_nx[level], line)
    finally:
        free(corners)
        free(index)
        free(slope)
        free(line)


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
