"""The short-range half of TreePM gravity: a group-wise tree walk in a periodic box.

The Newtonian Green's function is split at the scale r_s (Hockney & Eastwood
1988; Bagla 2002; Springel 2005, eqs. 19-21, GADGET-2): the mesh carries the
long-range part exp(-k^2 r_s^2) / k^2 and this walk the rest, which falls off
like a Gaussian and is cut at r_cut (treesph uses 6 r_s: the truncated force
is 4e-4 (3D) or 1e-4 (2D) of Newton's there).  Per unit G and source mass, d = x_j - x_i the
minimum image, u = r / (2 r_s):

* 3D point masses:  a = d / r^3 [erfc(u) + (2u / sqrt(pi)) exp(-u^2)],
                    phi = -erfc(u) / r;
* 2D rods (mass per length; the 2D Newton force 2 G m / r):
                    a = 2 d / s^2 exp(-s^2 / 4 r_s^2),  phi = -E1(s^2 / 4 r_s^2),
  s^2 = r^2 + eps^2 (Plummer softening; eps = 0 is the exact split).

3D softening is GADGET's spline (Springel 2005, eq. 4) times the truncation
factor, as in GADGET-2.  Cells are used as monopoles only (the walk's error is
set by the Salmon-Warren monopole bound or a Barnes-Hut angle), and a cell
whose bounding box lies wholly beyond r_cut is skipped: the walk costs about
the number of particles within r_cut, independent of the box.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t, uint8_t
from libc.stdlib cimport free
from libc.math cimport sqrt, exp, erfc, log, fabs, M_PI

from treesph.tree.hot cimport HashedOctTree, TreeData, child_cell, box_gap2, point_box_gap2, min_image
from treesph.gravity.softening cimport spline_softened
from treesph.gravity.columns cimport Columns, reserve

cnp.import_array()

cdef double EULER_GAMMA = 0.57721566490153286061
cdef double SPLINE_SUPPORT_PER_EPS = 2.8


cdef double exponential_integral(double x) noexcept nogil:
    """E1(x) = int_x^inf e^-t / t dt for x > 0 (Abramowitz & Stegun 5.1.11 below 1;
    the continued fraction 5.1.22 by the modified Lentz method above)."""
    cdef double total, term, b, c, d, h, delta, an
    cdef int k
    if x <= 0.0:
        return 1e300
    if x <= 1.0:
        total = -EULER_GAMMA - log(x)
        term = 1.0
        for k in range(1, 40):
            term *= -x / k
            total -= term / k
            if fabs(term) < 1e-17 * fabs(total):
                break
        return total
    if x > 700.0:
        return 0.0
    b = x + 1.0
    c = 1e300
    d = 1.0 / b
    h = d
    for k in range(1, 200):
        an = -<double>k * k
        b += 2.0
        d = 1.0 / (an * d + b)
        c = b + an / c
        delta = c * d
        h *= delta
        if fabs(delta - 1.0) < 1e-16:
            break
    return h * exp(-x)


def exponential_integral_e1(x):
    """E1 at an array of points (exposed for the tests)."""
    cdef double[::1] xv = np.ascontiguousarray(x, dtype=np.float64).ravel()
    out = np.empty(xv.shape[0])
    cdef double[::1] o = out
    cdef Py_ssize_t i
    for i in range(xv.shape[0]):
        o[i] = exponential_integral(xv[i])
    return out.reshape(np.shape(x))


cdef inline void _push(Columns* L, double x, double y, double z, double m, double h, double index) noexcept nogil:
    cdef int64_t k = L.n
    L.data[k] = x
    L.data[L.cap + k] = y
    L.data[2 * L.cap + k] = z
    L.data[3 * L.cap + k] = m
    L.data[4 * L.cap + k] = h
    L.data[5 * L.cap + k] = index
    L.n += 1


cdef inline void _push_source(Columns* F, Columns* N, bint far, bint framed, const TreeData* t, const double* centre,
                              const double* x, double m, double h, double index) noexcept nogil:
    """A source on the far list (Newtonian beyond softening, vectorised loop) or the near list, in
    the group's frame (the minimum image of x - centre) when `framed`, else as it is."""
    cdef double r[3]
    cdef int a
    for a in range(3):
        r[a] = min_image(x[a] - centre[a], t.box[a]) if framed else x[a]
    if far and framed:
        _push(F, r[0], r[1], r[2], m, 0.0, -1.0)
    else:
        _push(N, r[0], r[1], r[2], m, h, index)


cdef int _walk_group(const TreeData* t, const double* glo, const double* ghi, double hgroup,
                     const double* support, const double* cell_hmax, const double* rcrit2,
                     int criterion, double tol_abs, double G, int law, double r_cut2, double half_box,
                     bint framed, const double* centre, double gap_floor2, Columns* F, Columns* N,
                     int64_t* n_cells) noexcept nogil:
    cdef int64_t stack[1100]
    cdef int top = 1, o, nchild = 1 << t.dim
    cdef int64_t c, j
    cdef double r2, r, reach, hsoft, ratio, bound, hj
    cdef bint accept
    cdef double gdiag = sqrt((ghi[0] - glo[0]) ** 2 + (ghi[1] - glo[1]) ** 2 + (ghi[2] - glo[2]) ** 2)
    F.n = 0
    N.n = 0
    n_cells[0] = 0
    stack[0] = 0
    while top > 0:
        top -= 1
        c = stack[top]
        if t.cell_mass[c] <= 0.0 or box_gap2(t, glo, ghi, &t.cell_lo[3 * c], &t.cell_hi[3 * c]) > r_cut2:
            continue
        r2 = point_box_gap2(t, &t.cell_com[3 * c], glo, ghi)
        hsoft = hgroup if hgroup > cell_hmax[c] else cell_hmax[c]
        reach = t.cell_bmax[c] + hsoft
        accept = False
        # a monopole needs one image of the whole cell for the whole group: far side within L/2;
        # and clear of the group's box by more than round-off (a one-particle leaf with no
        # softening has reach 0, and may hold a duplicate of a member)
        if r2 > reach * reach + gap_floor2 and sqrt(r2) + t.cell_bmax[c] + gdiag < half_box:
            if criterion == 0:
                accept = r2 > rcrit2[c]
            else:
                # Salmon & Warren (1994) p = 1 bound, G/r^2/(1-b/r)^2 (3 B2/r^2 - 2 B3/r^3) in 3D;
                # a rod's field is 2G/r, one power of r longer-ranged: the bound times 2r
                r = sqrt(r2)
                ratio = t.cell_bmax[c] / r
                bound = G / (r2 * (1.0 - ratio) * (1.0 - ratio)) * (3.0 * t.cell_b2[c] / r2
                                                                      - 2.0 * t.cell_b3[c] / (r2 * r))
                if law == 2:
                    bound *= 2.0 * r
                accept = bound <= tol_abs
        if accept:
            if reserve(F, F.n + 1) != 0 or reserve(N, N.n + 1) != 0:
                return -1
            # 2D's Plummer-like softening never ends: there every source keeps it, on the near list
            _push_source(F, N, law == 3, framed, t, centre, &t.cell_com[3 * c], t.cell_mass[c], 0.0, -1.0)
            n_cells[0] += 1
        elif t.cell_childmask[c] == 0:
            if reserve(F, F.n + t.cell_count[c]) != 0 or reserve(N, N.n + t.cell_count[c]) != 0:
                return -1
            for j in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                hj = support[j] if support[j] > hgroup else hgroup
                # far: beyond every softening of the group, and clear of its box by more than
                # round-off (the box's own members sit on its faces; a duplicate may too)
                _push_source(F, N, law == 3 and point_box_gap2(t, &t.pos[3 * j], glo, ghi) > hj * hj + gap_floor2,
                             framed, t, centre, &t.pos[3 * j], t.mass[j], support[j], <double>j)
        else:
            for o in range(nchild - 1, -1, -1):
                if t.cell_childmask[c] & (1 << o):
                    stack[top] = child_cell(t, c, o)
                    top += 1
    return 0


cdef extern from "shortrange.h" nogil:
    void treesph_short_far3(const double* px, const double* py, const double* pz, const double* pm, int64_t n,
                            double xi, double yi, double zi, double r_cut2, double inv_2rs,
                            const double* table_f, const double* table_p, double step_inv, double* out)


#: intervals of the truncation-factor tables (linear interpolation: relative error ~1e-7)
DEF TABLE_SIZE = 4096


cdef struct Tables:
    double step_inv     # table index per unit of the argument
    double limit        # last tabulated argument
    double* force       # 3D: erfc(u) + 2u/sqrt(pi) exp(-u^2) at u = r / 2 r_s
    double* potential   # 3D: erfc(u); 2D: E1(x) + ln x at x = s^2 / 4 r_s^2 (smooth at 0)


cdef void _fill_tables(Tables* T, int law, double cut) noexcept nogil:
    cdef int k
    cdef double arg
    cdef double two_over_sqrt_pi = 2.0 / sqrt(M_PI)
    T.limit = 0.5 * cut if law == 3 else 0.25 * cut * cut
    T.limit *= 1.01
    T.step_inv = TABLE_SIZE / T.limit
    for k in range(TABLE_SIZE + 2):
        arg = k / T.step_inv
        if law == 3:
            T.force[k] = erfc(arg) + two_over_sqrt_pi * arg * exp(-arg * arg)
            T.potential[k] = erfc(arg)
        else:
            T.force[k] = exp(-arg)
            T.potential[k] = (exponential_integral(arg) + log(arg)) if arg > 0.0 else -EULER_GAMMA


cdef inline double _lookup(const double* table, const Tables* T, double arg) noexcept nogil:
    cdef double x = arg * T.step_inv
    cdef int k = <int>x
    if k >= TABLE_SIZE:
        return table[TABLE_SIZE]
    x -= k
    return table[k] + x * (table[k + 1] - table[k])


cdef void _evaluate(const TreeData* t, int64_t i, const double* xi3, const double* support, const Columns* F,
                    const Columns* N, int law, double r_split, double r_cut2, const Tables* T,
                    double* out) noexcept nogil:
    """out[0..2] += acceleration, out[3] += potential of particle i at xi3 (in the lists' frame), per unit G."""
    cdef int64_t j
    cdef double xi = xi3[0], yi = xi3[1], zi = xi3[2], hi = support[i]
    cdef double dx, dy, dz, r2, hij, f, p, s2, x, eps
    cdef double inv_2rs = 0.5 / r_split, inv_4rs2 = 0.25 / (r_split * r_split)
    if F.n > 0:    # 3D only: the spline ends at its support, so far sources are exactly Newtonian
        treesph_short_far3(F.data, F.data + F.cap, F.data + 2 * F.cap, F.data + 3 * F.cap, F.n, xi, yi, zi,
                           r_cut2, inv_2rs, T.force, T.potential, T.step_inv, out)
    cdef const double* lx = N.data
    cdef const double* ly = N.data + N.cap
    cdef const double* lz = N.data + 2 * N.cap
    cdef const double* lm = N.data + 3 * N.cap
    cdef const double* lh = N.data + 4 * N.cap
    cdef const double* li = N.data + 5 * N.cap
    for j in range(N.n):
        if <int64_t>li[j] == i:
            continue
        dx = min_image(lx[j] - xi, t.box[0])
        dy = min_image(ly[j] - yi, t.box[1])
        dz = min_image(lz[j] - zi, t.box[2])
        r2 = dx * dx + dy * dy + dz * dz
        if r2 > r_cut2:
            continue
        hij = hi if hi > lh[j] else lh[j]
        if law == 3:
            if r2 == 0.0 and hij == 0.0:
                continue
            spline_softened(r2, hij, &f, &p)
            x = sqrt(r2) * inv_2rs
            f *= _lookup(T.force, T, x)
            p *= _lookup(T.potential, T, x)
        else:
            eps = hij / SPLINE_SUPPORT_PER_EPS
            s2 = r2 + eps * eps
            if s2 == 0.0:
                continue
            x = s2 * inv_4rs2
            f = 2.0 * exp(-x) / s2
            p = log(x) - _lookup(T.potential, T, x)
        out[0] += lm[j] * f * dx
        out[1] += lm[j] * f * dy
        out[2] += lm[j] * f * dz
        out[3] += lm[j] * p


def short_range_gravity(HashedOctTree tree, support, active, double G, double r_split, double r_cut,
                        double theta, str criterion, double tolerance, reference_acc, Py_ssize_t group_size):
    """Short-range TreePM accelerations (N, 3), potentials (N,) and interactions (N,), key order.

    support: (N,) softening support per particle (key order); active: (N,) bool
    or None, the particles that get forces (others are sources only: halo
    copies under MPI); criterion "bh" (angle theta) or "sw" (tolerance relative
    to |reference_acc| of the group's particles, or absolute when it is None).
    The law is the tree's dimension: rods in 2D, point masses in 3D.
    """
    if criterion not in ("bh", "sw"):
        raise ValueError(f"criterion must be 'bh' or 'sw', got {criterion!r}")
    if tree.dim not in (2, 3):
        raise ValueError(f"short-range gravity is for 2D and 3D boxes (1D is exact), got dimension {tree.dim}")
    if not (r_split > 0.0 and r_cut > 0.0):
        raise ValueError(f"r_split and r_cut must be > 0, got {r_split}, {r_cut}")
    tree.build_moments()
    cdef const TreeData* t = tree.ptr()
    cdef int64_t n = t.n_particles
    for a in range(tree.dim):
        if not (t.box[a] > 0.0) or not (r_cut < 0.5 * t.box[a]):
            raise ValueError(f"short-range gravity needs a periodic box with r_cut < L/2 on every axis; "
                             f"axis {a}: L = {t.box[a]}, r_cut = {r_cut}")
    acc = np.zeros((n, 3))
    pot = np.zeros(n)
    work = np.zeros(n)
    if n == 0:
        return acc, pot, work
    cdef double[::1] h = np.ascontiguousarray(support, dtype=np.float64)
    act_arr = np.ones(n, dtype=np.uint8) if active is None else np.ascontiguousarray(active, dtype=np.uint8)
    cdef uint8_t[::1] act = act_arr
    gstart, gcount, glo, ghi = tree.groups(group_size)
    cdef int64_t[::1] gs = gstart
    cdef int64_t[::1] gc = gcount
    cdef double[:, ::1] gl = glo
    cdef double[:, ::1] gh = ghi
    cdef int crit = 0 if criterion == "bh" else 1
    from treesph.gravity.walk import _acceptance_radius2, cell_support_max
    rcrit2 = _acceptance_radius2(tree, 0, theta) if crit == 0 else np.full(t.n_cells, np.inf)
    cdef double[::1] rc2 = rcrit2
    cdef double[::1] chm = cell_support_max(tree, support)
    cdef bint relative = reference_acc is not None
    cdef double[::1] amag = (np.sqrt(np.einsum("ij,ij->i", reference_acc, reference_acc)) if relative
                             else np.zeros(1))
    cdef double[:, ::1] av = acc
    cdef double[::1] pv = pot
    cdef double[::1] wv = work
    cdef Tables T
    table_force = np.empty(TABLE_SIZE + 2)
    table_potential = np.empty(TABLE_SIZE + 2)
    cdef double[::1] tf = table_force
    cdef double[::1] tp = table_potential
    T.force = &tf[0]
    T.potential = &tp[0]
    _fill_tables(&T, tree.dim, r_cut / r_split)
    cdef Columns F, N
    # six columns each: x, y, z, mass, support, index (the far list leaves the last two unused)
    F.ncol = N.ncol = 6
    F.n = N.n = 0
    F.cap = N.cap = 0
    F.data = N.data = NULL
    cdef double centre[3]
    cdef double xi3[3]
    cdef bint framed
    cdef int a3
    cdef int law = tree.dim, status = 0
    cdef int64_t gi, i, ncell
    cdef double hgroup, tol_abs, amin, r_cut2 = r_cut * r_cut
    cdef double half_box = 0.5 * min(t.box[a] for a in range(tree.dim))
    cdef double gap_floor2 = (1e-12 * 2.0 * half_box) ** 2
    cdef double out[4]
    cdef bint any_active
    with nogil:
        for gi in range(gs.shape[0]):
            any_active = False
            hgroup = 0.0
            amin = 1e300
            for i in range(gs[gi], gs[gi] + gc[gi]):
                if act[i]:
                    any_active = True
                    if relative and amag[i] < amin:
                        amin = amag[i]
                if h[i] > hgroup:
                    hgroup = h[i]
            if not any_active:
                continue
            tol_abs = tolerance * amin if relative else tolerance
            # the group's frame: sources as minimum images about its centre, valid for every pair
            # within r_cut when half the group's extent plus r_cut stays below half the box
            for a3 in range(3):
                centre[a3] = 0.5 * (gl[gi, a3] + gh[gi, a3])
            framed = 0.5 * sqrt((gh[gi, 0] - gl[gi, 0]) ** 2 + (gh[gi, 1] - gl[gi, 1]) ** 2
                                + (gh[gi, 2] - gl[gi, 2]) ** 2) + r_cut < half_box
            if _walk_group(t, &gl[gi, 0], &gh[gi, 0], hgroup, &h[0], &chm[0], &rc2[0], crit, tol_abs, G, law,
                           r_cut2, half_box, framed, centre, gap_floor2, &F, &N, &ncell) != 0:
                status = -1
                break
            for i in range(gs[gi], gs[gi] + gc[gi]):
                if not act[i]:
                    continue
                out[0] = 0.0
                out[1] = 0.0
                out[2] = 0.0
                out[3] = 0.0
                for a3 in range(3):
                    xi3[a3] = min_image(t.pos[3 * i + a3] - centre[a3], t.box[a3]) if framed else t.pos[3 * i + a3]
                _evaluate(t, i, xi3, &h[0], &F, &N, law, r_split, r_cut2, &T, out)
                av[i, 0] = G * out[0]
                av[i, 1] = G * out[1]
                av[i, 2] = G * out[2]
                pv[i] = G * out[3]
                wv[i] = <double>(F.n + N.n)
    free(F.data)
    free(N.data)
    if status != 0:
        raise MemoryError("short-range walk: out of memory for the interaction lists")
    return acc, pot, work
