"""Group-wise multipole tree walk: accelerations and potentials.

For each group (the largest cells with at most `group_size` particles) the
tree is walked once from the root and the cells and particles it needs are
gathered into three interaction lists shared by all the group's particles:

* cells accepted by the opening criterion: monopole + traceless quadrupole;
* particles farther from the group's box than any softening length: Newtonian;
* particles within a softening length of the group's box: spline softened.

The first two loops carry no branches and vectorise; the third is short.

Opening criteria (r = distance from the cell's centre of mass to the nearest
point of the group's bounding box; a cell is always opened if r <= bmax + h,
so a cell never acts on its own members nor within softening range):

* ``"bh"``, Barnes-Hut with the Barnes (1994) offset: accept when
  r > l / theta + delta, l the cell's edge, delta the distance between its
  centre of mass and geometric centre.  theta = 0 opens everything (direct sum).
* ``"sw"``, Salmon & Warren (1994) error bound for a p = 2 expansion:
  accept when  G / r^2 / (1 - b/r)^2 (4 B3 / r^3 - 3 B4 / r^4) <= tol,
  b = bmax, B_n = sum m |x - com|^n; tol absolute (acceleration units) or
  relative to the smallest |a| of the group's particles.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t, uint8_t, uint64_t
from libc.stdlib cimport free
from libc.math cimport sqrt

from treesph.tree.hot cimport HashedOctTree, TreeData, cell_max_sweep, child_cell, point_box_gap2
from treesph.gravity.softening cimport spline_softened
from treesph.tree.keys cimport key_level
from treesph.gravity.columns cimport Columns, reserve

cnp.import_array()

CRITERIA = {"bh": 0, "sw": 1}


cdef inline int _accept(const TreeData* t, int64_t c, const double* glo, const double* ghi, double hgroup,
                        const double* cell_hmax, const double* rcrit2, int criterion, double tol_abs,
                        double G) noexcept nogil:
    """The opening criterion: 0 open cell c, 1 use its monopole, 2 its monopole + quadrupole.

    Salmon & Warren (1994): a cell is used at the lowest order whose error bound
    is below the tolerance -- monopole (p = 1, the dipole vanishes about the
    centre of mass) G/r^2/(1-b/r)^2 (3 B2/r^2 - 2 B3/r^3), else quadrupole
    (p = 2) G/r^2/(1-b/r)^2 (4 B3/r^3 - 3 B4/r^4).  Barnes-Hut always uses the
    quadrupole."""
    cdef double r2 = point_box_gap2(t, &t.cell_com[3 * c], glo, ghi)
    cdef double hsoft = hgroup if hgroup > cell_hmax[c] else cell_hmax[c]
    cdef double reach = t.cell_bmax[c] + hsoft
    cdef double r, ratio, scale
    if not (r2 > reach * reach and t.cell_mass[c] > 0.0):
        return 0
    if criterion == 0:
        return 2 if r2 > rcrit2[c] else 0
    r = sqrt(r2)
    ratio = t.cell_bmax[c] / r
    scale = G / (r2 * (1.0 - ratio) * (1.0 - ratio))
    if scale * (3.0 * t.cell_b2[c] / r2 - 2.0 * t.cell_b3[c] / (r2 * r)) <= tol_abs:
        return 1
    if scale * (4.0 * t.cell_b3[c] / (r2 * r) - 3.0 * t.cell_b4[c] / (r2 * r2)) <= tol_abs:
        return 2
    return 0


cdef int _walk_group(const TreeData* t, const double* glo, const double* ghi, double hgroup,
                     const double* support, const double* cell_hmax, const double* rcrit2,
                     int criterion, double tol_abs, double G,
                     Columns* P, Columns* S, Columns* C, int64_t* closed_opened,
                     int64_t* n_monopoles) noexcept nogil:
    cdef int64_t stack[1100]
    cdef int top = 1, o, nchild = 1 << t.dim, order
    cdef int64_t c, j, k
    cdef double r2, hj
    P.n = 0
    S.n = 0
    C.n = 0
    n_monopoles[0] = 0
    stack[0] = 0
    while top > 0:
        top -= 1
        c = stack[top]
        order = _accept(t, c, glo, ghi, hgroup, cell_hmax, rcrit2, criterion, tol_abs, G)
        if order == 1:
            # a monopole is a pseudo-particle beyond every softening length: the Newtonian list
            if reserve(P, P.n + 1) != 0:
                return -1
            k = P.n
            P.data[k] = t.cell_com[3 * c]
            P.data[P.cap + k] = t.cell_com[3 * c + 1]
            P.data[2 * P.cap + k] = t.cell_com[3 * c + 2]
            P.data[3 * P.cap + k] = t.cell_mass[c]
            P.n += 1
            n_monopoles[0] += 1
        elif order == 2:
            if reserve(C, C.n + 1) != 0:
                return -1
            k = C.n
            C.data[k] = t.cell_com[3 * c]
            C.data[C.cap + k] = t.cell_com[3 * c + 1]
            C.data[2 * C.cap + k] = t.cell_com[3 * c + 2]
            C.data[3 * C.cap + k] = t.cell_mass[c]
            for o in range(6):
                C.data[(4 + o) * C.cap + k] = t.cell_quad[6 * c + o]
            C.n += 1
        elif t.cell_closed != NULL and t.cell_closed[c]:
            # a distributed tree lacks this cell's contents: its owner's LET said no group here
            # would open it; count the breach (tests demand zero) rather than lose its mass silently
            closed_opened[0] += 1
        elif t.cell_childmask[c] == 0:
            if reserve(P, P.n + t.cell_count[c]) != 0 or reserve(S, S.n + t.cell_count[c]) != 0:
                return -1
            for j in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                hj = support[j] if support[j] > hgroup else hgroup
                r2 = point_box_gap2(t, &t.pos[3 * j], glo, ghi)
                if r2 > hj * hj:
                    k = P.n
                    P.data[k] = t.pos[3 * j]
                    P.data[P.cap + k] = t.pos[3 * j + 1]
                    P.data[2 * P.cap + k] = t.pos[3 * j + 2]
                    P.data[3 * P.cap + k] = t.mass[j]
                    P.n += 1
                else:
                    k = S.n
                    S.data[k] = t.pos[3 * j]
                    S.data[S.cap + k] = t.pos[3 * j + 1]
                    S.data[2 * S.cap + k] = t.pos[3 * j + 2]
                    S.data[3 * S.cap + k] = t.mass[j]
                    S.data[4 * S.cap + k] = support[j]
                    S.data[5 * S.cap + k] = <double>j
                    S.n += 1
        else:
            for o in range(nchild - 1, -1, -1):
                if t.cell_childmask[c] & (1 << o):
                    stack[top] = child_cell(t, c, o)
                    top += 1
    return 0


cdef void _mark_group(const TreeData* t, const double* glo, const double* ghi, double hgroup,
                      const double* cell_hmax, const double* rcrit2, int criterion, double tol_abs, double G,
                      uint8_t* visited, uint8_t* opened) noexcept nogil:
    """The walk of one group, recording which cells it visits and which it opens (no lists)."""
    cdef int64_t stack[1100]
    cdef int top = 1, o, nchild = 1 << t.dim
    cdef int64_t c
    stack[0] = 0
    while top > 0:
        top -= 1
        c = stack[top]
        visited[c] = 1
        if _accept(t, c, glo, ghi, hgroup, cell_hmax, rcrit2, criterion, tol_abs, G) != 0:
            continue
        opened[c] = 1
        if t.cell_childmask[c] == 0 or (t.cell_closed != NULL and t.cell_closed[c]):
            continue
        for o in range(nchild - 1, -1, -1):
            if t.cell_childmask[c] & (1 << o):
                stack[top] = child_cell(t, c, o)
                top += 1


def mark_walks(HashedOctTree tree, group_lo, group_hi, group_hsoft, group_tolerance, cell_hmax,
               double G, double theta, str criterion):
    """Cells visited and cells opened by the walks of the given groups (a locally
    essential tree: what another rank's groups will need of this rank's cells)."""
    cdef int crit = CRITERIA[criterion]
    tree.build_moments()
    cdef const TreeData* t = tree.ptr()
    rcrit2 = _acceptance_radius2(tree, crit, theta)
    cdef double[::1] rc2 = rcrit2
    cdef double[::1] chm = np.ascontiguousarray(cell_hmax, dtype=np.float64)
    cdef double[:, ::1] gl = np.ascontiguousarray(group_lo, dtype=np.float64).reshape(-1, 3)
    cdef double[:, ::1] gh = np.ascontiguousarray(group_hi, dtype=np.float64).reshape(-1, 3)
    cdef double[::1] hs = np.ascontiguousarray(group_hsoft, dtype=np.float64)
    cdef double[::1] tol = np.ascontiguousarray(group_tolerance, dtype=np.float64)
    visited = np.zeros(t.n_cells, dtype=np.uint8)
    opened = np.zeros(t.n_cells, dtype=np.uint8)
    cdef uint8_t[::1] vv = visited
    cdef uint8_t[::1] ov = opened
    cdef Py_ssize_t g
    with nogil:
        for g in range(gl.shape[0]):
            _mark_group(t, &gl[g, 0], &gh[g, 0], hs[g], &chm[0], &rc2[0], crit, tol[g], G, &vv[0], &ov[0])
    return visited, opened


def _acceptance_radius2(HashedOctTree tree, int crit, double theta):
    """Barnes-Hut: squared acceptance radius (l / theta + delta)^2 per cell, once per call."""
    cdef const TreeData* t = tree.ptr()
    if crit == 0 and theta > 0.0:
        side = t.root_side * 0.5 ** cell_levels(tree.cell_key, t.dim)
        return np.ascontiguousarray((side / theta + tree.cell_delta) ** 2)
    return np.full(t.n_cells, np.inf)


cdef extern from "kernels.h" nogil:
    void treesph_newtonian(const double* px, const double* py, const double* pz, const double* pm,
                           int64_t n, double xi, double yi, double zi, double* out)
    void treesph_quadrupoles(const double* base, int64_t stride, int64_t n,
                             double xi, double yi, double zi, double* out)


cdef void _evaluate_group(const TreeData* t, int64_t gstart, int64_t gcount, const double* support, double G,
                          const Columns* P, const Columns* S, const Columns* C,
                          double* acc, double* pot, double* work, const uint8_t* active) noexcept nogil:
    cdef int64_t i, j, js
    cdef double out[4]
    cdef double xi, yi, zi, hi, hij, dx, dy, dz, r2, f, p
    cdef const double* sx = S.data
    cdef const double* sy = S.data + S.cap
    cdef const double* sz = S.data + 2 * S.cap
    cdef const double* sm = S.data + 3 * S.cap
    cdef const double* sh = S.data + 4 * S.cap
    cdef const double* sidx = S.data + 5 * S.cap
    for i in range(gstart, gstart + gcount):
        if active != NULL and active[i] == 0:
            continue
        xi = t.pos[3 * i]
        yi = t.pos[3 * i + 1]
        zi = t.pos[3 * i + 2]
        hi = support[i]
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        out[3] = 0.0
        if P.n > 0:
            treesph_newtonian(P.data, P.data + P.cap, P.data + 2 * P.cap, P.data + 3 * P.cap, P.n,
                              xi, yi, zi, out)
        if C.n > 0:
            treesph_quadrupoles(C.data, C.cap, C.n, xi, yi, zi, out)
        for j in range(S.n):
            js = <int64_t>sidx[j]
            if js == i:
                continue
            dx = sx[j] - xi
            dy = sy[j] - yi
            dz = sz[j] - zi
            r2 = dx * dx + dy * dy + dz * dz
            hij = hi if hi > sh[j] else sh[j]
            if r2 == 0.0 and hij == 0.0:
                continue
            spline_softened(r2, hij, &f, &p)
            out[0] += sm[j] * f * dx
            out[1] += sm[j] * f * dy
            out[2] += sm[j] * f * dz
            out[3] += sm[j] * p
        # added, so a caller's own arrays can take them (gravity first, hydrodynamics after)
        acc[3 * i] += G * out[0]
        acc[3 * i + 1] += G * out[1]
        acc[3 * i + 2] += G * out[2]
        pot[i] = G * out[3]
        work[i] += <double>(P.n + S.n + C.n)


def tree_gravity(HashedOctTree tree, support, double G, double theta, str criterion,
                 double tolerance, reference_acc, Py_ssize_t group_size, groups=None, cell_hmax=None,
                 group_tolerance=None, active=None, n_targets=None, out=None):
    """Accelerations (N, 3), potentials (N,) and interactions per particle (N,), all in key order.

    support: (N,) spline softening support per particle in key order.
    reference_acc: (N, 3) accelerations or (N, 1) magnitudes in key order for the relative "sw"
    tolerance (only each row's norm counts), or None
    (then `tolerance` is absolute).  groups: explicit (start, count, lo, hi)
    (a distributed tree's groups; default: the tree's own), cell_hmax: each
    cell's largest softening support (default: from the particles).  Only the
    groups' particles get forces.  active: (N,) bool in key order, or None (all):
    only active particles get forces, and a group without one is not walked
    (individual time steps: the walk costs what the active set needs; an
    active particle's force does not depend on the others' activity, as the
    group and its tolerance are the same).  Also returns (particle-particle,
    particle-cell) interaction totals and the number of closed cells a walk
    wanted to open (0 unless a distributed tree is inconsistent).  n_targets: only the first
    n_targets particles are in the groups (a distributed tree's own, before the essential ones):
    the outputs and `active` have that many rows.  out: (acc (n, 3), pot (n,), work (n,)) of the
    caller (C-contiguous float64, e.g. the particles' own): the walk adds to acc and work and sets
    pot, for the walked particles only, instead of returning new arrays (40 B/particle less at
    the walk's peak); then returns them.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {sorted(CRITERIA)}, got {criterion!r}")
    cdef int crit = CRITERIA[criterion]
    tree.build_moments()
    cdef const TreeData* t = tree.ptr()
    cdef int64_t n = t.n_particles
    cdef double[::1] h = np.ascontiguousarray(support, dtype=np.float64) if n else np.zeros(1)
    if groups is None:
        gstart, gcount, glo, ghi = tree.groups(group_size)
    else:
        gstart, gcount, glo, ghi = groups
    cdef int64_t[::1] gs = np.ascontiguousarray(gstart, dtype=np.int64)
    cdef int64_t[::1] gc = np.ascontiguousarray(gcount, dtype=np.int64)
    cdef double[:, ::1] gl = np.ascontiguousarray(glo, dtype=np.float64).reshape(-1, 3)
    cdef double[:, ::1] gh = np.ascontiguousarray(ghi, dtype=np.float64).reshape(-1, 3)
    cdef int64_t ng = gs.shape[0]
    cdef int64_t n_out = n if n_targets is None else int(n_targets)
    if n_out > n or (ng and int(np.max(np.asarray(gs) + np.asarray(gc))) > n_out):
        raise ValueError(f"the groups reach past the {n_out} target particles (of {n})")
    if out is None:
        acc, pot, work = np.zeros((n_out, 3)), np.zeros(n_out), np.zeros(n_out)
    else:
        acc, pot, work = out
        if not (acc.shape == (n_out, 3) and pot.shape == (n_out,) and work.shape == (n_out,)):
            raise ValueError(f"out must be arrays of shapes ({n_out}, 3), ({n_out},), ({n_out},)")
    rcrit2 = _acceptance_radius2(tree, crit, theta)
    cdef double[::1] rc2 = rcrit2
    cdef double[:, ::1] a = acc if n_out else np.zeros((1, 3))
    cdef double[::1] ph = pot if n_out else np.zeros(1)
    cdef double[::1] wk = work if n_out else np.zeros(1)
    cdef bint given_hmax = cell_hmax is not None
    cell_hmax = np.empty(t.n_cells) if cell_hmax is None else np.ascontiguousarray(cell_hmax, dtype=np.float64)
    cdef double[::1] chm = cell_hmax
    cdef bint relative = reference_acc is not None
    cdef double[::1] amag = (np.sqrt(np.einsum("ij,ij->i", reference_acc, reference_acc))
                             if relative else np.zeros(1))
    cdef bint per_group_tol = group_tolerance is not None
    cdef double[::1] gtol = (np.ascontiguousarray(group_tolerance, dtype=np.float64) if per_group_tol
                             else np.zeros(1))
    if active is not None and len(active) != n_out:
        raise ValueError(f"active has {len(active)} entries for {n_out} particles")
    cdef bint some = active is not None and n_out > 0
    cdef uint8_t[::1] act = (np.ascontiguousarray(active, dtype=np.uint8) if some else np.zeros(1, dtype=np.uint8))
    cdef const uint8_t* act_ptr = &act[0] if some else NULL
    cdef int64_t nact
    cdef Columns P, S, C
    P.ncol = 4
    S.ncol = 6
    C.ncol = 10
    P.n = S.n = C.n = 0
    P.cap = S.cap = C.cap = 0
    P.data = S.data = C.data = NULL
    cdef int64_t gi, i, npp = 0, npc = 0, closed_opened = 0, nmono = 0
    cdef double tol_abs, hgroup
    cdef int status = 0
    with nogil:
        if not given_hmax:
            cell_max_sweep(t, &h[0], &chm[0], NULL, NULL)
        for gi in range(ng):
            nact = gc[gi]
            if some:
                nact = 0
                for i in range(gs[gi], gs[gi] + gc[gi]):
                    nact += act_ptr[i]
                if nact == 0:
                    continue
            hgroup = group_support_max(&h[0], gs[gi], gc[gi])
            if per_group_tol:
                tol_abs = gtol[gi]
            else:
                tol_abs = group_tolerance_abs(&amag[0], relative, tolerance, gs[gi], gc[gi])
            if _walk_group(t, &gl[gi, 0], &gh[gi, 0], hgroup, &h[0], &chm[0], &rc2[0], crit, tol_abs, G,
                           &P, &S, &C, &closed_opened, &nmono) != 0:
                status = -1
                break
            _evaluate_group(t, gs[gi], gc[gi], &h[0], G, &P, &S, &C, &a[0, 0], &ph[0], &wk[0], act_ptr)
            npp += nact * (P.n - nmono + S.n)
            npc += nact * (C.n + nmono)
    free(P.data)
    free(S.data)
    free(C.data)
    if status != 0:
        raise MemoryError("tree walk: out of memory for the interaction lists")
    return acc, pot, work, (int(npp), int(npc), int(closed_opened))


cdef inline double group_support_max(const double* h, int64_t start, int64_t count) noexcept nogil:
    cdef double hg = 0.0
    cdef int64_t i
    for i in range(start, start + count):
        if h[i] > hg:
            hg = h[i]
    return hg


cdef inline double group_tolerance_abs(const double* amag, bint relative, double tolerance,
                                       int64_t start, int64_t count) noexcept nogil:
    """Salmon-Warren tolerance of a group: absolute, or relative to its smallest |a|."""
    cdef double amin = 1e300
    cdef int64_t i
    if not relative:
        return tolerance
    for i in range(start, start + count):
        if amag[i] < amin:
            amin = amag[i]
    return tolerance * amin


def group_parameters(support, reference_acc, double tolerance, gstart, gcount):
    """(largest softening support, absolute tolerance) of each group, as the walk computes them."""
    cdef double[::1] h = np.ascontiguousarray(support, dtype=np.float64)
    cdef bint relative = reference_acc is not None
    cdef double[::1] amag = (np.sqrt(np.einsum("ij,ij->i", reference_acc, reference_acc))
                             if relative else np.zeros(1))
    cdef int64_t[::1] gs = np.ascontiguousarray(gstart, dtype=np.int64)
    cdef int64_t[::1] gc = np.ascontiguousarray(gcount, dtype=np.int64)
    hs = np.zeros(gs.shape[0])
    tol = np.zeros(gs.shape[0])
    cdef double[::1] hv = hs
    cdef double[::1] tv = tol
    cdef Py_ssize_t g
    for g in range(gs.shape[0]):
        hv[g] = group_support_max(&h[0], gs[g], gc[g])
        tv[g] = group_tolerance_abs(&amag[0], relative, tolerance, gs[g], gc[g])
    return hs, tol


def cell_support_max(HashedOctTree tree, support):
    """Largest softening support in each cell of a local tree."""
    cdef const TreeData* t = tree.ptr()
    cdef double[::1] h = np.ascontiguousarray(support, dtype=np.float64)
    out = np.empty(t.n_cells)
    cdef double[::1] o = out
    with nogil:
        cell_max_sweep(t, &h[0], &o[0], NULL, NULL)
    return out


def cell_levels(cell_key, int dim):
    """Level of each cell from its key (position of the place-holder bit)."""
    cdef uint64_t[::1] k = np.ascontiguousarray(cell_key, dtype=np.uint64)
    out = np.empty(k.shape[0])
    cdef double[::1] o = out
    cdef Py_ssize_t c
    with nogil:
        for c in range(k.shape[0]):
            o[c] = key_level(k[c], dim)
    return out
