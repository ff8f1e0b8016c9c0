"""Neighbour search on the hashed oct-tree, cell against cell.

One traversal descends the tree carrying a list of the cells that can hold
neighbours of the current cell A (the list of A's parent, filtered against A
and opened where its cells are as large as A).  At the group level (the
largest cells, or runs of small sibling cells, with at most `group_size`
particles) the list is opened down to leaves; their particles are copied into
contiguous candidate arrays, and every particle of the group tests them.  Upper
levels are thus visited once for all groups, not once per group.

Distances use the minimum image on periodic axes.  Candidates are moved to the
image nearest the group's centre, which is the minimum image of every pair as
long as the group is narrower than L - 2 r_max on each periodic axis (no pair
can then be closer through another image); wider groups (only with a handful
of particles per period) test the minimum image pair by pair.  The result is
exact: the same set as brute force.

Modes: gather, |r_ij| < radius_i; symmetric, |r_ij| < max(radius_i, radius_j).
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t, int32_t, uint8_t
from libc.stdlib cimport free
from cython.view cimport array as cvarray

from treesph.tree.growable cimport grown, resize

from treesph.tree.hot cimport (HashedOctTree, TreeData, box_gap2, cell_max_sweep, child_cell, min_image,
                              point_box_gap2)
from treesph.tree.keys cimport key_level

cnp.import_array()

cdef extern from "select.h" nogil:
    int64_t treesph_count_within(const double* cx, const double* cy, const double* cz, const int64_t* cidx,
                                 int64_t n, double x, double y, double z, double r2, int64_t self)
    int64_t treesph_select_within(const double* cx, const double* cy, const double* cz, const int64_t* cidx,
                                  int64_t n, double x, double y, double z, double r2, int64_t self,
                                  int64_t* out)
    int64_t treesph_count_within_sym(const double* cx, const double* cy, const double* cz, const double* cr,
                                     const int64_t* cidx, int64_t n, double x, double y, double z, double r,
                                     int64_t self)
    int64_t treesph_select_within_sym(const double* cx, const double* cy, const double* cz, const double* cr,
                                      const int64_t* cidx, int64_t n, double x, double y, double z, double r,
                                      int64_t self, int64_t* out)


cdef struct IndexBuffer:
    int64_t n
    int64_t cap
    int64_t* data


cdef inline int _reserve_index(IndexBuffer* b, int64_t need) noexcept nogil:
    cdef int64_t cap
    if need <= b.cap:
        return 0
    cap = grown(b.cap, need)
    if resize(<void**>&b.data, cap, sizeof(int64_t)) != 0:
        return -1
    b.cap = cap
    return 0


cdef struct Candidates:
    # particles of the candidate leaves, contiguous, moved to the image nearest
    # the group's centre on periodic axes
    int64_t n
    int64_t cap
    double* x
    double* y
    double* z
    double* r
    int64_t* index


cdef int _reserve_candidates(Candidates* c, int64_t need) noexcept nogil:
    cdef int64_t cap
    if need <= c.cap:
        return 0
    cap = grown(c.cap, need)
    if (resize(<void**>&c.x, cap, sizeof(double)) != 0 or resize(<void**>&c.y, cap, sizeof(double)) != 0
            or resize(<void**>&c.z, cap, sizeof(double)) != 0 or resize(<void**>&c.r, cap, sizeof(double)) != 0
            or resize(<void**>&c.index, cap, sizeof(int64_t)) != 0):
        return -1
    c.cap = cap
    return 0


cdef struct GroupLists:
    # The groups of one search, in key order, each with its tight box and the
    # leaves that can hold its particles' neighbours.
    int64_t n
    int64_t cap
    int64_t* start
    int64_t* count
    double* box          # (n, 6): lo xyz, hi xyz
    int64_t* leaf_end    # group g's leaves are leaves.data[leaf_end[g-1]:leaf_end[g]]
    IndexBuffer leaves


cdef int _reserve_groups(GroupLists* g, int64_t need) noexcept nogil:
    cdef int64_t cap
    if need <= g.cap:
        return 0
    cap = grown(g.cap, need)
    if (resize(<void**>&g.start, cap, sizeof(int64_t)) != 0 or resize(<void**>&g.count, cap, sizeof(int64_t)) != 0
            or resize(<void**>&g.leaf_end, cap, sizeof(int64_t)) != 0
            or resize(<void**>&g.box, cap, 6 * sizeof(double)) != 0):
        return -1
    g.cap = cap
    return 0


cdef void _free_groups(GroupLists* g) noexcept nogil:
    free(g.start)
    free(g.count)
    free(g.leaf_end)
    free(g.box)
    free(g.leaves.data)


cdef struct Search:
    const TreeData* t
    const double* radius
    const double* cell_rmax
    const uint8_t* active      # NULL: every particle wants its neighbours
    const uint8_t* candidate   # NULL: every particle can be a neighbour
    const int64_t* cell_active
    bint symmetric
    int64_t group_size
    double rmax_all
    IndexBuffer lists      # stack of per-level cell lists
    Candidates cand
    GroupLists groups      # every group with its candidate leaves (pass 0 builds it)
    IndexBuffer scratch    # hits of the current particle
    int filling            # 0: count the neighbours of each particle; 1: write them; 2: append in key order
    int32_t* direct        # filling 2: growable output, rows in key order
    int64_t direct_n
    int64_t direct_cap
    int64_t* counts        # (N,) key order, pass 0
    const int64_t* row_offset  # (N+1,) offsets of the output rows, pass 1
    const int64_t* perm    # key order -> output numbering (NULL: key order)
    int32_t* index         # output, pass 1
    int64_t tests


cdef inline bint _near(const Search* s, const double* alo, const double* ahi, double reach_a,
                       int64_t b) noexcept nogil:
    cdef double reach = reach_a
    if s.symmetric and s.cell_rmax[b] > reach:
        reach = s.cell_rmax[b]
    return box_gap2(s.t, alo, ahi, &s.t.cell_lo[3 * b], &s.t.cell_hi[3 * b]) < reach * reach


cdef int _refine(Search* s, const double* alo, const double* ahi, double reach_a, int level_a,
                 int64_t begin, int64_t end, IndexBuffer* into) noexcept nogil:
    """Append to `into` the cells of lists[begin:end] near box A, opened until each is a
    leaf or deeper than level_a (level_a = 64: down to leaves)."""
    cdef const TreeData* t = s.t
    cdef int64_t k, b, q, child
    cdef int o, nchild = 1 << t.dim
    q = into.n
    for k in range(begin, end):
        b = s.lists.data[k]
        if _near(s, alo, ahi, reach_a, b):
            if _reserve_index(into, into.n + 1) != 0:
                return -1
            into.data[into.n] = b
            into.n += 1
    while q < into.n:
        b = into.data[q]
        if t.cell_childmask[b] == 0 or key_level(t.cell_key[b], t.dim) > level_a:
            q += 1
            continue
        into.n -= 1
        into.data[q] = into.data[into.n]
        if _reserve_index(into, into.n + nchild) != 0:
            return -1
        for o in range(nchild):
            if t.cell_childmask[b] & (1 << o):
                child = child_cell(t, b, o)
                if _near(s, alo, ahi, reach_a, child):
                    into.data[into.n] = child
                    into.n += 1
    return 0


cdef inline int64_t _test_shifted(int64_t i, double xi, double yi, double zi, double ri, bint symmetric,
                                  const Candidates* cand, int64_t* out, bint count_only) noexcept nogil:
    """Candidates (already at their nearest image) within reach of particle i."""
    cdef const double* cx = cand.x
    cdef const double* cy = cand.y
    cdef const double* cz = cand.z
    cdef const double* cr = cand.r
    cdef const int64_t* cidx = cand.index
    cdef double ri2 = ri * ri
    if not symmetric:
        if count_only:
            return treesph_count_within(cx, cy, cz, cidx, cand.n, xi, yi, zi, ri2, i)
        return treesph_select_within(cx, cy, cz, cidx, cand.n, xi, yi, zi, ri2, i, out)
    if count_only:
        return treesph_count_within_sym(cx, cy, cz, cr, cidx, cand.n, xi, yi, zi, ri, i)
    return treesph_select_within_sym(cx, cy, cz, cr, cidx, cand.n, xi, yi, zi, ri, i, out)


cdef inline int64_t _test_min_image(int64_t i, double xi, double yi, double zi, double ri, bint symmetric,
                                    const Candidates* cand, const double* period, int64_t* out,
                                    int64_t nout) noexcept nogil:
    cdef int64_t k, j
    cdef double dx, dy, dz, d2, rij2, ri2 = ri * ri
    for k in range(cand.n):
        dx = min_image(cand.x[k] - xi, period[0])
        dy = min_image(cand.y[k] - yi, period[1])
        dz = min_image(cand.z[k] - zi, period[2])
        d2 = dx * dx + dy * dy + dz * dz
        rij2 = ri2
        if symmetric and cand.r[k] > ri:
            rij2 = cand.r[k] * cand.r[k]
        j = cand.index[k]
        out[nout] = j
        nout += (d2 < rij2) & (j != i)
    return nout


cdef inline void _sort_cells(int64_t* cells, int64_t n) noexcept nogil:
    """Ascending insertion sort: a group's few dozen leaves, nearly in order already."""
    cdef int64_t i, j, c
    for i in range(1, n):
        c = cells[i]
        j = i - 1
        while j >= 0 and cells[j] > c:
            cells[j + 1] = cells[j]
            j -= 1
        cells[j + 1] = c


cdef int _record_group(Search* s, int64_t gstart, int64_t gcount, const double* glo, const double* ghi,
                       int64_t begin, int64_t end) noexcept nogil:
    """Store a group and the leaves (opened from lists[begin:end]) that can hold its neighbours."""
    cdef GroupLists* g = &s.groups
    cdef int64_t i, k
    cdef int a
    cdef double rg = 0.0
    cdef bint any_active = False
    cdef int64_t first
    cdef double lo[3]
    cdef double hi[3]
    cdef const double* x
    for i in range(gstart, gstart + gcount):
        if s.active == NULL or s.active[i]:
            any_active = True
            if s.radius[i] > rg:
                rg = s.radius[i]
    if not any_active:
        return 0
    if s.active != NULL:
        # with individual steps a group is often only partly active: the box of its active
        # particles alone (inside the cell's tight box; positions are padded to 3 components)
        # has fewer candidate leaves
        for a in range(3):
            lo[a] = ghi[a]
            hi[a] = glo[a]
        for i in range(gstart, gstart + gcount):
            if s.active[i]:
                x = &s.t.pos[3 * i]
                for a in range(3):
                    if x[a] < lo[a]:
                        lo[a] = x[a]
                    if x[a] > hi[a]:
                        hi[a] = x[a]
        glo = lo
        ghi = hi
    if _reserve_groups(g, g.n + 1) != 0:
        return -1
    first = g.leaves.n
    if _refine(s, glo, ghi, rg, 64, begin, end, &g.leaves) != 0:
        return -1
    # the leaves in key order (the refinement's swaps leave them in an order that depends on the
    # group's box, i.e. on which particles are active): every row then lists its neighbours in
    # ascending index, so a particle's sums -- to the last bit -- do not depend on what else is
    # active or on how the active set is split into chunks
    _sort_cells(&g.leaves.data[first], g.leaves.n - first)
    k = g.n
    g.start[k] = gstart
    g.count[k] = gcount
    for a in range(3):
        g.box[6 * k + a] = glo[a]
        g.box[6 * k + 3 + a] = ghi[a]
    g.leaf_end[k] = g.leaves.n
    g.n += 1
    return 0


cdef int _test_group(Search* s, int64_t gi) noexcept nogil:
    """Count (pass 0) or write (pass 1) the neighbours of every particle of group gi."""
    cdef const TreeData* t = s.t
    cdef const GroupLists* g = &s.groups
    cdef int64_t i, li, leaf, j, k, dst, cap
    cdef int64_t first = g.leaf_end[gi - 1] if gi > 0 else 0
    cdef int a
    cdef double centre[3]
    cdef const double* gbox = &g.box[6 * gi]
    cdef bint shifted = True
    k = 0
    for li in range(first, g.leaf_end[gi]):
        k += t.cell_count[g.leaves.data[li]]
    if _reserve_candidates(&s.cand, k) != 0 or _reserve_index(&s.scratch, k + 8) != 0:
        return -1
    for a in range(3):
        centre[a] = 0.5 * (gbox[a] + gbox[3 + a])
        if t.box[a] > 0.0 and gbox[3 + a] - gbox[a] > t.box[a] - 2.0 * s.rmax_all:
            shifted = False
    k = 0
    for li in range(first, g.leaf_end[gi]):
        leaf = g.leaves.data[li]
        for j in range(t.cell_start[leaf], t.cell_start[leaf] + t.cell_count[leaf]):
            if s.candidate != NULL and not s.candidate[j]:
                continue
            s.cand.x[k] = t.pos[3 * j]
            s.cand.y[k] = t.pos[3 * j + 1]
            s.cand.z[k] = t.pos[3 * j + 2]
            if shifted and t.periodic:
                s.cand.x[k] = centre[0] + min_image(s.cand.x[k] - centre[0], t.box[0])
                s.cand.y[k] = centre[1] + min_image(s.cand.y[k] - centre[1], t.box[1])
                s.cand.z[k] = centre[2] + min_image(s.cand.z[k] - centre[2], t.box[2])
            s.cand.r[k] = s.radius[j]
            s.cand.index[k] = j
            k += 1
    s.cand.n = k
    for i in range(g.start[gi], g.start[gi] + g.count[gi]):
        if s.active != NULL and not s.active[i]:
            continue
        s.tests += s.cand.n
        if shifted:
            k = _test_shifted(i, t.pos[3 * i], t.pos[3 * i + 1], t.pos[3 * i + 2], s.radius[i],
                              s.symmetric, &s.cand, s.scratch.data, not s.filling)
        else:
            k = _test_min_image(i, t.pos[3 * i], t.pos[3 * i + 1], t.pos[3 * i + 2], s.radius[i],
                                s.symmetric, &s.cand, t.box, s.scratch.data, 0)
        if not s.filling:
            s.counts[i] = k
        elif s.filling == 2:
            if s.direct_n + k > s.direct_cap:
                cap = grown(s.direct_cap, s.direct_n + k)
                if resize(<void**>&s.direct, cap, sizeof(int32_t)) != 0:
                    return -1
                s.direct_cap = cap
            for li in range(k):
                s.direct[s.direct_n + li] = <int32_t>s.scratch.data[li]
            s.direct_n += k
            s.counts[i] = k
        elif s.perm != NULL:
            dst = s.row_offset[s.perm[i]]
            for li in range(k):
                s.index[dst + li] = <int32_t>s.perm[s.scratch.data[li]]
        else:
            dst = s.row_offset[i]
            for li in range(k):
                s.index[dst + li] = <int32_t>s.scratch.data[li]
    return 0


cdef int _descend(Search* s, int64_t cell, int64_t begin, int64_t end) noexcept nogil:
    """Neighbours of every particle in `cell`, given the cells lists[begin:end] that may hold them."""
    cdef const TreeData* t = s.t
    cdef int o, a, nchild = 1 << t.dim
    cdef int64_t child, mine, mine_end, run_start = -1, run_count = 0
    cdef double run_lo[3]
    cdef double run_hi[3]
    if s.cell_active[cell] == 0:
        return 0
    if t.cell_count[cell] <= s.group_size or t.cell_childmask[cell] == 0:
        return _record_group(s, t.cell_start[cell], t.cell_count[cell], &t.cell_lo[3 * cell],
                             &t.cell_hi[3 * cell], begin, end)
    mine = s.lists.n
    if _refine(s, &t.cell_lo[3 * cell], &t.cell_hi[3 * cell], s.cell_rmax[cell],
               key_level(t.cell_key[cell], t.dim), begin, end, &s.lists) != 0:
        return -1
    mine_end = s.lists.n
    # small children in runs of consecutive siblings form groups; large ones recurse
    for o in range(nchild + 1):
        child = -1
        if o < nchild and t.cell_childmask[cell] & (1 << o):
            child = child_cell(t, cell, o)
        if o < nchild and child < 0:
            continue
        if child >= 0 and t.cell_count[child] <= s.group_size and (
                run_start < 0 or run_count + t.cell_count[child] <= s.group_size):
            if run_start < 0:
                run_start = t.cell_start[child]
                run_count = 0
                for a in range(3):
                    run_lo[a] = t.cell_lo[3 * child + a]
                    run_hi[a] = t.cell_hi[3 * child + a]
            run_count += t.cell_count[child]
            for a in range(3):
                if t.cell_lo[3 * child + a] < run_lo[a]:
                    run_lo[a] = t.cell_lo[3 * child + a]
                if t.cell_hi[3 * child + a] > run_hi[a]:
                    run_hi[a] = t.cell_hi[3 * child + a]
            continue
        if run_start >= 0:
            if _record_group(s, run_start, run_count, run_lo, run_hi, mine, mine_end) != 0:
                return -1
            run_start = -1
        if child < 0:
            continue
        if t.cell_count[child] <= s.group_size:
            # a small child that did not fit the run just closed opens a new run
            run_start = t.cell_start[child]
            run_count = t.cell_count[child]
            for a in range(3):
                run_lo[a] = t.cell_lo[3 * child + a]
                run_hi[a] = t.cell_hi[3 * child + a]
        else:
            if _descend(s, child, mine, mine_end) != 0:
                return -1
    s.lists.n = mine
    return 0


def neighbor_search(HashedOctTree tree, radius, bint symmetric, Py_ssize_t group_size, bint input_order,
                    active=None, candidates=None):
    """Neighbour lists as CSR: offsets (N+1,) int64, index (nnz,) int32, candidate tests.

    radius: (N,) in key order.  active: optional (N,) uint8 mask in key order;
    rows of inactive particles are then left empty (their neighbours are not
    searched, though they may appear as neighbours).  candidates: optional (N,)
    uint8 mask of the particles that may be neighbours (SPH among gas only,
    with dark matter in the same tree).  input_order: rows and indices in the caller's
    numbering (tree.order maps key order to it); otherwise in key order.  The
    descent records each group's candidate leaves once.  In key order one pass
    appends the rows; in the caller's order a counting pass sizes the rows and
    a second pass writes straight into the final arrays.  The candidate tests
    returned count one pass.
    """
    cdef const TreeData* t = tree.ptr()
    cdef int64_t n = t.n_particles
    if n >= 2**31 - 1:
        raise ValueError(f"{n} particles: neighbour indices are int32, at most 2**31 - 2 particles per tree")
    cdef double[::1] r = np.ascontiguousarray(radius, dtype=np.float64)
    counts = np.zeros(n, dtype=np.int64)
    cdef int64_t[::1] cv = counts
    cell_rmax = np.empty(t.n_cells)
    cdef double[::1] crm = cell_rmax
    cell_active = np.empty(t.n_cells, dtype=np.int64)
    cdef int64_t[::1] cav = cell_active
    cdef const uint8_t[::1] cand_mask
    if candidates is not None:
        cand_mask = np.ascontiguousarray(candidates, dtype=np.uint8)
        if cand_mask.shape[0] != n:
            raise ValueError(f"candidates mask must have {n} entries, got {cand_mask.shape[0]}")
    cdef const uint8_t[::1] act
    if active is not None:
        act = np.ascontiguousarray(active, dtype=np.uint8)
        if act.shape[0] != n:
            raise ValueError(f"active mask must have {n} entries, got {act.shape[0]}")
    cdef int64_t[::1] perm = np.ascontiguousarray(tree.order, dtype=np.int64)
    cdef Search s
    s.t = t
    s.radius = &r[0]
    s.cell_rmax = &crm[0]
    s.cell_active = &cav[0]
    s.active = &act[0] if active is not None else NULL
    s.candidate = &cand_mask[0] if candidates is not None else NULL
    s.symmetric = symmetric
    s.group_size = group_size
    s.counts = &cv[0]
    s.tests = 0
    s.filling = 0
    s.perm = NULL
    s.row_offset = NULL
    s.index = NULL
    s.lists.n = s.lists.cap = 0
    s.lists.data = NULL
    s.groups.n = s.groups.cap = 0
    s.groups.start = s.groups.count = s.groups.leaf_end = NULL
    s.groups.box = NULL
    s.groups.leaves.n = s.groups.leaves.cap = 0
    s.groups.leaves.data = NULL
    s.scratch.n = s.scratch.cap = 0
    s.scratch.data = NULL
    s.direct = NULL
    s.direct_n = s.direct_cap = 0
    s.cand.n = s.cand.cap = 0
    s.cand.x = s.cand.y = s.cand.z = s.cand.r = NULL
    s.cand.index = NULL
    cdef int status = 0
    cdef int64_t gi
    cdef int64_t[::1] off
    cdef int32_t[::1] idx
    cdef cvarray owner
    try:
        with nogil:
            cell_max_sweep(t, &r[0], &crm[0], s.active, &cav[0])
            s.rmax_all = crm[0]
            if _reserve_index(&s.lists, 1) != 0:
                status = -1
            else:
                s.lists.data[0] = 0
                s.lists.n = 1
                status = _descend(&s, 0, 0, 1)
            if status == 0:
                # key order: one pass appends the rows as the groups come (they are in key
                # order); the caller's order needs the counts first, then a second pass
                s.filling = 0 if input_order else 2
                for gi in range(s.groups.n):
                    if _test_group(&s, gi) != 0:
                        status = -1
                        break
        if status != 0:
            raise MemoryError("neighbour search: out of memory")
        offsets = np.zeros(n + 1, dtype=np.int64)
        if not input_order:
            np.cumsum(counts, out=offsets[1:])
            if s.direct_n == 0:
                return offsets, np.empty(0, dtype=np.int32), int(s.tests)
            # the index array is the search's own buffer, trimmed to its length and handed to
            # numpy (freed with it): a copy would hold the lists twice at the run's memory peak
            resize(<void**>&s.direct, s.direct_n, sizeof(int32_t))   # a shrink; its failure keeps the block
            owner = cvarray(shape=(s.direct_n,), itemsize=sizeof(int32_t), format="i", mode="c",
                            allocate_buffer=False)
            owner.data = <char*>s.direct
            owner.callback_free_data = free
            s.direct = NULL
            return offsets, np.asarray(owner), int(s.tests)
        in_input_order = np.empty_like(counts)
        in_input_order[tree.order] = counts
        np.cumsum(in_input_order, out=offsets[1:])
        index = np.empty(int(offsets[n]), dtype=np.int32)
        off = offsets
        idx = index
        s.filling = 1
        s.row_offset = &off[0]
        s.index = &idx[0] if idx.shape[0] > 0 else NULL
        s.perm = &perm[0]
        with nogil:
            for gi in range(s.groups.n):
                if _test_group(&s, gi) != 0:
                    status = -1
                    break
        if status != 0:
            raise MemoryError("neighbour search: out of memory")
    finally:
        free(s.lists.data)
        _free_groups(&s.groups)
        free(s.scratch.data)
        free(s.cand.x)
        free(s.cand.y)
        free(s.cand.z)
        free(s.cand.r)
        free(s.cand.index)
        free(s.direct)
    return offsets, index, int(s.tests) // 2  # two passes over the same candidates


def particles_near_boxes(HashedOctTree tree, radius, box_lo, box_hi, box_reach, bint symmetric):
    """Mask (key order) of the particles that can be neighbours of particles in any of the boxes.

    Particle j qualifies for box b when its (minimum-image) distance to the box
    is below box_reach[b] (gather), or below max(box_reach[b], radius_j)
    (symmetric).  This is what a rank sends another as halo (ghost) particles:
    the boxes are the other rank's groups with their largest search radius.
    """
    cdef const TreeData* t = tree.ptr()
    cdef int64_t n = t.n_particles
    mask = np.zeros(n, dtype=np.uint8)
    if n == 0:
        return mask
    cdef double[::1] r = np.ascontiguousarray(radius, dtype=np.float64)
    cdef double[:, ::1] lo = np.ascontiguousarray(box_lo, dtype=np.float64).reshape(-1, 3)
    cdef double[:, ::1] hi = np.ascontiguousarray(box_hi, dtype=np.float64).reshape(-1, 3)
    cdef double[::1] reach_b = np.ascontiguousarray(box_reach, dtype=np.float64)
    cdef uint8_t[::1] m = mask
    cell_rmax = np.empty(t.n_cells)
    cell_active = np.empty(t.n_cells, dtype=np.int64)
    cdef double[::1] crm = cell_rmax
    cdef int64_t[::1] cav = cell_active
    cdef int64_t stack[1100]
    cdef int top, o, nchild = 1 << t.dim
    cdef int64_t c, j
    cdef Py_ssize_t b
    cdef double reach
    with nogil:
        cell_max_sweep(t, &r[0], &crm[0], NULL, &cav[0])
        for b in range(lo.shape[0]):
            stack[0] = 0
            top = 1
            while top > 0:
                top -= 1
                c = stack[top]
                reach = reach_b[b]
                if symmetric and crm[c] > reach:
                    reach = crm[c]
                if box_gap2(t, &lo[b, 0], &hi[b, 0], &t.cell_lo[3 * c], &t.cell_hi[3 * c]) >= reach * reach:
                    continue
                if t.cell_childmask[c] == 0:
                    for j in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                        if m[j]:
                            continue
                        reach = reach_b[b]
                        if symmetric and r[j] > reach:
                            reach = r[j]
                        if point_box_gap2(t, &t.pos[3 * j], &lo[b, 0], &hi[b, 0]) < reach * reach:
                            m[j] = 1
                else:
                    for o in range(nchild - 1, -1, -1):
                        if t.cell_childmask[c] & (1 << o):
                            stack[top] = child_cell(t, c, o)
                            top += 1
    return mask


def cross_neighbor_search(HashedOctTree queries, query_radius, active, HashedOctTree sources, source_radius,
                          first_offsets, first_index, int64_t base, Py_ssize_t n_rows, source_candidates=None):
    """Symmetric neighbour lists of a tree's active particles among another tree's particles,
    appended to the lists they already have (CSR over the queries' key order).

    Under MPI the queries are a rank's own particles (their tree, their key order) and the sources
    the other ranks' ghosts, held in rows base, base + 1, ... after them in the same arrays: row i
    of the result lists first_index[first_offsets[i]:first_offsets[i + 1]] (its own neighbours),
    then every source j (key order of `sources`) with |r_ij| < max(query_radius_i,
    source_radius_j) as base + j, ascending (minimum image on periodic axes).  Rows from the
    queries' count up to n_rows (the ghosts' own rows) are empty.  source_candidates: optional
    uint8 mask of the sources that may be neighbours (gas, in a run with dark matter).
    Returns (offsets (n_rows + 1,) int64, index int32): the SPH loops then read local and ghost
    particles from one set of arrays without a tree over both."""
    cdef const TreeData* q = queries.ptr()
    cdef const TreeData* src = sources.ptr()
    cdef int64_t nq = q.n_particles, ns = src.n_particles
    cdef const double[::1] rq = np.ascontiguousarray(query_radius, dtype=np.float64)
    cdef const double[::1] rs = np.ascontiguousarray(source_radius, dtype=np.float64)
    cdef const uint8_t[::1] act = np.ascontiguousarray(active, dtype=np.uint8)
    cdef const int64_t[::1] off1 = np.ascontiguousarray(first_offsets, dtype=np.int64)
    cdef const int32_t[::1] idx1 = np.ascontiguousarray(first_index, dtype=np.int32)
    if rq.shape[0] != nq or act.shape[0] != nq or off1.shape[0] != nq + 1:
        raise ValueError(f"cross_neighbor_search: {nq} queries need radius and active of {nq} and offsets of "
                         f"{nq + 1} entries, got {rq.shape[0]}, {act.shape[0]} and {off1.shape[0]}")
    if rs.shape[0] != ns:
        raise ValueError(f"cross_neighbor_search: {ns} sources need {ns} radii, got {rs.shape[0]}")
    if idx1.shape[0] < off1[nq] or off1[0] < 0:
        raise ValueError(f"cross_neighbor_search: the first lists' offsets reach {off1[nq]}, their index holds "
                         f"{idx1.shape[0]}")
    if n_rows < nq or base < nq or base + ns > n_rows or base + ns >= 2**31 - 1:
        raise ValueError(f"cross_neighbor_search: rows {n_rows} and base {base} do not hold {nq} queries and "
                         f"{ns} sources")
    if ns == 0:
        # no ghosts: the rows are the first lists as they are (no copy of them), the ghosts' rows empty
        return np.concatenate([first_offsets, np.full(n_rows - nq, off1[nq], dtype=np.int64)]), first_index
    cdef const uint8_t[::1] cand
    cdef bint use_cand = source_candidates is not None
    if use_cand:
        cand = np.ascontiguousarray(source_candidates, dtype=np.uint8)
        if cand.shape[0] != ns:
            raise ValueError(f"cross_neighbor_search: source_candidates must have {ns} entries, got {cand.shape[0]}")
    counts = np.zeros(nq, dtype=np.int64)
    starts = np.zeros(nq, dtype=np.int64)
    cdef int64_t[::1] cnt = counts
    cdef int64_t[::1] seg = starts
    cell_rmax = np.zeros(max(src.n_cells, 1))
    cdef double[::1] crm = cell_rmax
    cdef int64_t stack[1100]
    cdef IndexBuffer leaves
    leaves.n = leaves.cap = 0
    leaves.data = NULL
    cdef int32_t* hits = NULL
    cdef int64_t n_hits = 0, cap_hits = 0, cap
    cdef int64_t c, i, j, b, li, k, top
    cdef int o, a, nchild = 1 << src.dim
    cdef double lo[3]
    cdef double hi[3]
    cdef double rg, reach, dx, dy, dz, rij
    cdef bint any_active, failed = False
    cdef const double* x
    with nogil:
        if ns > 0:
            cell_max_sweep(src, &rs[0], &crm[0], NULL, NULL)
        for c in range(q.n_cells if ns > 0 else 0):
            if q.cell_childmask[c] != 0:
                continue
            # the leaf's active particles: their box and largest radius
            any_active = False
            rg = 0.0
            for a in range(3):
                lo[a] = 1e300
                hi[a] = -1e300
            for i in range(q.cell_start[c], q.cell_start[c] + q.cell_count[c]):
                if not act[i]:
                    continue
                any_active = True
                if rq[i] > rg:
                    rg = rq[i]
                x = &q.pos[3 * i]
                for a in range(3):
                    if x[a] < lo[a]:
                        lo[a] = x[a]
                    if x[a] > hi[a]:
                        hi[a] = x[a]
            if not any_active:
                continue
            # the source leaves within reach of the box (symmetric: the sources' radii too)
            leaves.n = 0
            stack[0] = 0
            top = 1
            while top > 0:
                top -= 1
                b = stack[top]
                reach = rg if rg > crm[b] else crm[b]
                if box_gap2(src, lo, hi, &src.cell_lo[3 * b], &src.cell_hi[3 * b]) >= reach * reach:
                    continue
                if src.cell_childmask[b] == 0:
                    if _reserve_index(&leaves, leaves.n + 1) != 0:
                        failed = True
                        break
                    leaves.data[leaves.n] = b
                    leaves.n += 1
                else:
                    for o in range(nchild - 1, -1, -1):
                        if src.cell_childmask[b] & (1 << o):
                            stack[top] = child_cell(src, b, o)
                            top += 1
            if failed:
                break
            # the leaves by their first particle: each row lists its ghosts in ascending index, whatever
            # else is active (a row's sums, to the last bit, do not depend on the active set)
            for li in range(1, leaves.n):
                b = leaves.data[li]
                k = li - 1
                while k >= 0 and src.cell_start[leaves.data[k]] > src.cell_start[b]:
                    leaves.data[k + 1] = leaves.data[k]
                    k -= 1
                leaves.data[k + 1] = b
            for i in range(q.cell_start[c], q.cell_start[c] + q.cell_count[c]):
                if not act[i]:
                    continue
                seg[i] = n_hits
                x = &q.pos[3 * i]
                for li in range(leaves.n):
                    b = leaves.data[li]
                    for j in range(src.cell_start[b], src.cell_start[b] + src.cell_count[b]):
                        if use_cand and not cand[j]:
                            continue
                        dx = min_image(src.pos[3 * j] - x[0], src.box[0])
                        dy = min_image(src.pos[3 * j + 1] - x[1], src.box[1])
                        dz = min_image(src.pos[3 * j + 2] - x[2], src.box[2])
                        rij = rq[i] if rq[i] > rs[j] else rs[j]
                        if dx * dx + dy * dy + dz * dz < rij * rij:
                            if n_hits == cap_hits:
                                cap = grown(cap_hits, n_hits + 1)
                                if resize(<void**>&hits, cap, sizeof(int32_t)) != 0:
                                    failed = True
                                    break
                                cap_hits = cap
                            hits[n_hits] = <int32_t>(base + j)
                            n_hits += 1
                    if failed:
                        break
                if failed:
                    break
                cnt[i] = n_hits - seg[i]
            if failed:
                break
    free(leaves.data)
    if failed:
        free(hits)
        raise MemoryError("cross_neighbor_search: out of memory for the ghost neighbour lists")
    cdef int64_t total = off1[nq] - off1[0] + n_hits
    try:
        offsets = np.zeros(n_rows + 1, dtype=np.int64)
        index = np.empty(total, dtype=np.int32)
    except MemoryError:
        free(hits)
        raise
    cdef int64_t[::1] off = offsets
    cdef int32_t[::1] out = index
    cdef int64_t dst = 0
    with nogil:
        for i in range(nq):
            for k in range(off1[i], off1[i + 1]):
                out[dst] = idx1[k]
                dst += 1
            for k in range(seg[i], seg[i] + cnt[i]):
                out[dst] = hits[k]
                dst += 1
            off[i + 1] = dst
        for i in range(nq, n_rows):
            off[i + 1] = dst
    free(hits)
    return offsets, index
