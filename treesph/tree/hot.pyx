"""Build of the Warren-Salmon hashed oct-tree.

Particles are sorted by Morton key; a cell is a contiguous range of the sorted
particles.  Cells are created depth first (pre-order, children in key order),
stored as a struct of arrays and entered in a hash table keyed by cell key
(open addressing, linear probing).  Children are found by key arithmetic
(child key = parent key << d | octant) and a per-cell child bit mask, never by
pointers.  A cell is split while it holds more than `leaf_size` particles and
is above the deepest key level; at the deepest level a leaf holds all its
(coincident or nearly coincident) particles, so the build never recurses
without end.

Multipole moments are built only on first use (`build_moments`), so a pure
hydrodynamics run never pays for them.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport uint64_t, int64_t, uint8_t
from libc.stdlib cimport free
from libc.math cimport sqrt

from treesph.tree.growable cimport grown, resize
from treesph.tree.keys cimport bits_per_axis, key_level, key_coords
from treesph.tree.keys import positions_to_keys

cnp.import_array()

HASH_DTYPE = np.dtype([("key", np.uint64), ("cell", np.int64)])


cdef struct CellBuffer:
    int64_t n
    int64_t capacity
    uint64_t* key
    int64_t* start
    int64_t* count
    uint8_t* childmask


cdef int _buffer_grow(CellBuffer* b) noexcept nogil:
    cdef int64_t cap = grown(b.capacity, b.capacity + 1)
    if (resize(<void**>&b.key, cap, sizeof(uint64_t)) != 0 or resize(<void**>&b.start, cap, sizeof(int64_t)) != 0
            or resize(<void**>&b.count, cap, sizeof(int64_t)) != 0
            or resize(<void**>&b.childmask, cap, sizeof(uint8_t)) != 0):
        return -1
    b.capacity = cap
    return 0


cdef inline int64_t _lower_bound(const uint64_t* keys, int64_t lo, int64_t hi, uint64_t value) noexcept nogil:
    """First index in [lo, hi) with keys[index] >= value."""
    cdef int64_t mid
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


cdef inline bint _in_sorted(const uint64_t* keys, int64_t n, uint64_t key) noexcept nogil:
    cdef int64_t lo = 0, hi = n, mid
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo < n and keys[lo] == key


cdef int _build_cells(const uint64_t* pkey, int64_t n, int dim, int64_t leaf_size,
                      const uint64_t* split_keys, int64_t n_split, CellBuffer* b) noexcept nogil:
    """Depth-first construction of the cells over sorted keys; returns 0 or -1 (no memory)."""
    cdef int bits = bits_per_axis(dim)
    cdef int nchild = 1 << dim
    # Pending cells: at most (2**d - 1) siblings per level plus one.
    cdef uint64_t stack_key[1100]
    cdef int64_t stack_start[1100]
    cdef int64_t stack_end[1100]
    cdef int64_t bounds[9]
    cdef int top = 0, level, o, shift
    cdef uint64_t key, ck
    cdef int64_t s, e, c
    cdef uint8_t mask
    stack_key[0] = 1
    stack_start[0] = 0
    stack_end[0] = n
    top = 1
    while top > 0:
        top -= 1
        key = stack_key[top]
        s = stack_start[top]
        e = stack_end[top]
        if b.n == b.capacity:
            if _buffer_grow(b) != 0:
                return -1
        c = b.n
        b.n += 1
        b.key[c] = key
        b.start[c] = s
        b.count[c] = e - s
        b.childmask[c] = 0
        level = key_level(key, dim)
        # a distributed tree splits its global top cells whatever their local count,
        # so the cells below them are the serial tree's
        if level >= bits or (e - s <= leaf_size and not (n_split > 0 and _in_sorted(split_keys, n_split, key))):
            continue
        shift = dim * (bits - level - 1)
        for o in range(nchild):
            ck = ((key << dim) | <uint64_t>o) << shift
            bounds[o] = _lower_bound(pkey, s, e, ck)
        bounds[nchild] = e
        mask = 0
        for o in range(nchild):
            if bounds[o + 1] > bounds[o]:
                mask |= <uint8_t>(1 << o)
        b.childmask[c] = mask
        # push in reverse so octant 0 is processed first (pre-order, key order)
        for o in range(nchild - 1, -1, -1):
            if bounds[o + 1] > bounds[o]:
                stack_key[top] = (key << dim) | <uint64_t>o
                stack_start[top] = bounds[o]
                stack_end[top] = bounds[o + 1]
                top += 1
    return 0


cdef void _fill_table(HashSlot* table, uint64_t mask, int dim, int bits, const uint64_t* cell_key,
                      int64_t ncells) noexcept nogil:
    cdef int64_t c
    cdef uint64_t slot
    for c in range(ncells):
        slot = hash_slot(cell_key[c], dim, bits)
        while table[slot].key != 0:
            slot = (slot + 1) & mask
        table[slot].key = cell_key[c]
        table[slot].cell = c


cdef void _bounding_boxes(TreeData* t) noexcept nogil:
    """Tight bounding boxes: leaves from their particles, parents from their children.

    A parent precedes its children, so a reverse sweep meets every child before its parent (the
    parents from cell_parent: a refit runs this every step, and a hash lookup per cell was a third
    of it).
    """
    cdef int64_t c, p, i
    cdef int a
    for c in range(3 * t.n_cells):
        t.cell_lo[c] = 1e300
        t.cell_hi[c] = -1e300
    for c in range(t.n_cells - 1, -1, -1):
        if t.cell_childmask[c] == 0:
            for i in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                for a in range(3):
                    if t.pos[3 * i + a] < t.cell_lo[3 * c + a]:
                        t.cell_lo[3 * c + a] = t.pos[3 * i + a]
                    if t.pos[3 * i + a] > t.cell_hi[3 * c + a]:
                        t.cell_hi[3 * c + a] = t.pos[3 * i + a]
        if c > 0:
            p = t.cell_parent[c] if t.cell_parent != NULL else parent_cell(t, c)
            for a in range(3):
                if t.cell_lo[3 * c + a] < t.cell_lo[3 * p + a]:
                    t.cell_lo[3 * p + a] = t.cell_lo[3 * c + a]
                if t.cell_hi[3 * c + a] > t.cell_hi[3 * p + a]:
                    t.cell_hi[3 * p + a] = t.cell_hi[3 * c + a]


cdef void _find_parents(TreeData* t) noexcept nogil:
    """cell_parent of every cell from the hash table (after _fill_table; once per tree)."""
    cdef int64_t c
    if t.n_cells > 0:
        t.cell_parent[0] = -1
    for c in range(1, t.n_cells):
        t.cell_parent[c] = parent_cell(t, c)


cdef void _moments(TreeData* t) noexcept nogil:
    """Mass, centre of mass, traceless quadrupole, bmax, B3, B4 and centre offset of every cell.

    Mass, centre of mass and quadrupole: leaves from their particles, a parent
    by pulling its children's in reverse octant order (parallel-axis shift for
    Q_ab = sum m (3 d_a d_b - d^2 delta_ab), d = x - com), so they depend only on
    the children, never on where particles live: a distributed tree that
    assembles the same children gets the same bits.  bmax and the Salmon &
    Warren (1994) moments B_n = sum m |x - com|^n are exact sums over each
    cell's particle range in key order (a distributed tree continues the same
    sums rank after rank).  Cells flagged `given` keep what they hold.
    """
    cdef int64_t c, ch, i, n = t.n_cells
    cdef int a, o, level, nchild = 1 << t.dim
    cdef double m, d[3], d2, r, r3, s[3], s2, side, mc
    cdef double* Q
    cdef uint64_t coords[3]
    # pass A: mass and centre of mass
    for c in range(n - 1, -1, -1):
        if t.cell_given != NULL and t.cell_given[c]:
            continue
        t.cell_mass[c] = 0.0
        for a in range(3):
            t.cell_com[3 * c + a] = 0.0
        if t.cell_childmask[c] == 0:
            for i in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                m = t.mass[i]
                t.cell_mass[c] += m
                for a in range(3):
                    t.cell_com[3 * c + a] += m * t.pos[3 * i + a]
        else:
            for o in range(nchild - 1, -1, -1):
                if t.cell_childmask[c] & (1 << o):
                    ch = child_cell(t, c, o)
                    mc = t.cell_mass[ch]
                    t.cell_mass[c] += mc
                    for a in range(3):
                        t.cell_com[3 * c + a] += mc * t.cell_com[3 * ch + a]
        if t.cell_mass[c] > 0.0:
            for a in range(3):
                t.cell_com[3 * c + a] /= t.cell_mass[c]
        else:  # massless cell: centre of its bounding box
            for a in range(3):
                t.cell_com[3 * c + a] = 0.5 * (t.cell_lo[3 * c + a] + t.cell_hi[3 * c + a])
    # pass B: quadrupole about each centre of mass; bmax, B3, B4 over the particle range
    for c in range(n - 1, -1, -1):
        if t.cell_given != NULL and t.cell_given[c]:
            continue
        Q = &t.cell_quad[6 * c]
        for a in range(6):
            Q[a] = 0.0
        if t.cell_childmask[c] == 0:
            for i in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                m = t.mass[i]
                for a in range(3):
                    d[a] = t.pos[3 * i + a] - t.cell_com[3 * c + a]
                d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                Q[0] += m * (3.0 * d[0] * d[0] - d2)
                Q[1] += m * 3.0 * d[0] * d[1]
                Q[2] += m * 3.0 * d[0] * d[2]
                Q[3] += m * (3.0 * d[1] * d[1] - d2)
                Q[4] += m * 3.0 * d[1] * d[2]
                Q[5] += m * (3.0 * d[2] * d[2] - d2)
        else:
            for o in range(nchild - 1, -1, -1):
                if not (t.cell_childmask[c] & (1 << o)):
                    continue
                ch = child_cell(t, c, o)
                mc = t.cell_mass[ch]
                for a in range(3):
                    s[a] = t.cell_com[3 * ch + a] - t.cell_com[3 * c + a]
                s2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
                Q[0] += t.cell_quad[6 * ch + 0] + mc * (3.0 * s[0] * s[0] - s2)
                Q[1] += t.cell_quad[6 * ch + 1] + mc * 3.0 * s[0] * s[1]
                Q[2] += t.cell_quad[6 * ch + 2] + mc * 3.0 * s[0] * s[2]
                Q[3] += t.cell_quad[6 * ch + 3] + mc * (3.0 * s[1] * s[1] - s2)
                Q[4] += t.cell_quad[6 * ch + 4] + mc * 3.0 * s[1] * s[2]
                Q[5] += t.cell_quad[6 * ch + 5] + mc * (3.0 * s[2] * s[2] - s2)
        t.cell_bmax[c] = 0.0
        t.cell_b2[c] = 0.0
        t.cell_b3[c] = 0.0
        t.cell_b4[c] = 0.0
        range_moments(t, t.cell_start[c], t.cell_start[c] + t.cell_count[c], &t.cell_com[3 * c],
                      &t.cell_bmax[c], &t.cell_b2[c], &t.cell_b3[c], &t.cell_b4[c])
        t.cell_delta[c] = centre_offset(t, t.cell_key[c], &t.cell_com[3 * c])


cdef void range_moments(const TreeData* t, int64_t start, int64_t end, const double* com,
                        double* bmax, double* b2, double* b3, double* b4) noexcept nogil:
    """Continue bmax = max |x - com|, B2, B3 and B4 over particles [start, end), in order."""
    cdef int64_t i
    cdef int a
    cdef double d2, r, r3, dx
    for i in range(start, end):
        d2 = 0.0
        for a in range(3):
            dx = t.pos[3 * i + a] - com[a]
            d2 += dx * dx
        r = sqrt(d2)
        if r > bmax[0]:
            bmax[0] = r
        r3 = r * d2
        b2[0] += t.mass[i] * d2
        b3[0] += t.mass[i] * r3
        b4[0] += t.mass[i] * r3 * r


cdef double centre_offset(const TreeData* t, uint64_t key, const double* com) noexcept nogil:
    """Distance from a centre of mass to the geometric centre of the cell `key` (Barnes 1994)."""
    cdef int level = key_level(key, t.dim), a
    cdef uint64_t coords[3]
    cdef double d2 = 0.0, side, r
    key_coords(key, t.dim, coords)
    for a in range(t.dim):
        side = t.root_size[a] / <double>(1ULL << level)
        r = t.root_lo[a] + (coords[a] + 0.5) * side - com[a]
        d2 += r * r
    return sqrt(d2)


cdef void _pull_boxes(TreeData* t, double* hmax) noexcept nogil:
    """Boxes and largest softening of cells not `given`, from their children (reverse pre-order)."""
    cdef int64_t c, ch
    cdef int a, o, nchild = 1 << t.dim
    for c in range(t.n_cells - 1, -1, -1):
        if t.cell_given[c] or t.cell_childmask[c] == 0:
            continue
        for a in range(3):
            t.cell_lo[3 * c + a] = 1e300
            t.cell_hi[3 * c + a] = -1e300
        hmax[c] = 0.0
        for o in range(nchild):
            if not (t.cell_childmask[c] & (1 << o)):
                continue
            ch = child_cell(t, c, o)
            for a in range(3):
                if t.cell_lo[3 * ch + a] < t.cell_lo[3 * c + a]:
                    t.cell_lo[3 * c + a] = t.cell_lo[3 * ch + a]
                if t.cell_hi[3 * ch + a] > t.cell_hi[3 * c + a]:
                    t.cell_hi[3 * c + a] = t.cell_hi[3 * ch + a]
            if hmax[ch] > hmax[c]:
                hmax[c] = hmax[ch]


def _is_identity(order):
    """Whether a permutation leaves every element in place (no temporary array)."""
    cdef const int64_t[::1] o = np.ascontiguousarray(order, dtype=np.int64)
    cdef Py_ssize_t i
    cdef bint same = True
    with nogil:
        for i in range(o.shape[0]):
            if o[i] != i:
                same = False
                break
    return same


def _shareable(values, shape):
    return (isinstance(values, np.ndarray) and values.dtype == np.float64 and values.shape == shape
            and values.flags.c_contiguous)


cdef void _set_geometry(TreeData* t, int dim, int64_t n, object root_lo, object root_size, object box):
    """The root box, the periods and the particle count (a built and an assembled tree alike)."""
    cdef int a
    t.dim = dim
    t.n_particles = n
    t.periodic = 0
    t.root_side = 0.0
    for a in range(3):
        t.box[a] = float(box[a])
        if t.box[a] > 0.0:
            t.periodic = 1
        t.root_lo[a] = float(root_lo[a])
        t.root_size[a] = float(root_size[a])
        if a < dim and t.root_size[a] > t.root_side:
            t.root_side = t.root_size[a]


cdef double* _dptr(object arr):
    return <double*>cnp.PyArray_DATA(arr)


cdef class HashedOctTree:
    """The hashed oct-tree over particles (low level; use `treesph.Tree`).

    Parameters
    ----------
    pos3 : (N, 3) float64, input order, unused axes zero
    mass : (N,) float64
    dim : 1, 2 or 3
    root_lo, root_size : (3,) lower corner and edge lengths of the root cell
    box : (3,) period of each axis, 0 for an open axis
    leaf_size : most particles in a leaf (above the deepest key level)
    tiebreak : (N,) integers ordering particles with equal keys (optional)
    split_keys : cell keys that must be split whatever their count (optional)
    keys : (N,) uint64 the particles' keys, instead of computing them from pos3 (optional)
    """

    def __init__(self, pos3, mass, int dim, root_lo, root_size, box, Py_ssize_t leaf_size, tiebreak=None,
                 split_keys=None, keys=None, share=False, _empty=False):
        """share: when the particles come in key order already, the tree reads the caller's
        positions and masses (C-contiguous float64) instead of copies, as after `adopt`: the
        caller must then refit before a walk after any change to them."""
        if _empty:  # HashedOctTree.assemble fills the object
            return
        cdef Py_ssize_t n = pos3.shape[0]
        cdef int a
        self.dim = dim
        self.leaf_size = leaf_size
        # keys: the particles' keys at an earlier build (a restart rebuilding the tree a run had refit
        # since): the cells follow them, the boxes and moments the positions
        keys = positions_to_keys(pos3, root_lo, root_size, dim) if keys is None else np.asarray(keys, dtype=np.uint64)
        # particles sharing a full-depth key keep a deterministic order: by
        # `tiebreak` (particle IDs in a simulation) when given, else by input position
        order = np.argsort(keys, kind="stable") if tiebreak is None else np.lexsort((tiebreak, keys))
        self.order = order
        mass = np.asarray(mass, dtype=np.float64)
        if share and _is_identity(order) and _shareable(pos3, (n, 3)) and _shareable(mass, (n,)):
            # in key order already (a distributed tree's moved particles, an SPH view): no copies
            self.keys = np.ascontiguousarray(keys)
            self.pos = pos3
            self.mass = mass
        else:
            self.keys = np.ascontiguousarray(keys[order])
            self.pos = np.ascontiguousarray(pos3[order])
            self.mass = np.ascontiguousarray(mass[order])

        t = &self.data
        _set_geometry(t, dim, n, root_lo, root_size, box)
        t.pos = _dptr(self.pos)
        t.mass = _dptr(self.mass)
        t.pkey = <uint64_t*>cnp.PyArray_DATA(self.keys)

        cdef CellBuffer b
        b.n = 0
        b.capacity = 0
        b.key = NULL
        b.start = NULL
        b.count = NULL
        b.childmask = NULL
        cdef int status
        cdef int64_t ls = leaf_size
        split = np.zeros(1, dtype=np.uint64) if split_keys is None else np.unique(np.asarray(split_keys, dtype=np.uint64))
        cdef uint64_t[::1] sk = split if split.size else np.zeros(1, dtype=np.uint64)
        cdef int64_t n_split = 0 if split_keys is None else split.size
        with nogil:
            status = _build_cells(t.pkey, n, dim, ls, &sk[0], n_split, &b)
        try:
            if status != 0:
                raise MemoryError("tree build: out of memory")
            nc = b.n
            self.cell_key = np.asarray(<uint64_t[:nc]>b.key).copy()
            self.cell_start = np.asarray(<int64_t[:nc]>b.start).copy()
            self.cell_count = np.asarray(<int64_t[:nc]>b.count).copy()
            self.cell_childmask = np.asarray(<uint8_t[:nc]>b.childmask).copy()
        finally:
            free(b.key)
            free(b.start)
            free(b.count)
            free(b.childmask)
        t.n_cells = nc
        t.cell_key = <uint64_t*>cnp.PyArray_DATA(self.cell_key)
        t.cell_start = <int64_t*>cnp.PyArray_DATA(self.cell_start)
        t.cell_count = <int64_t*>cnp.PyArray_DATA(self.cell_count)
        t.cell_childmask = <uint8_t*>cnp.PyArray_DATA(self.cell_childmask)

        # every parent claims one block of 2**d slots for its children: keep the
        # block load and the slot load below ~0.8 (sizes are rounded up to 2**k)
        n_parents = int(np.count_nonzero(self.cell_childmask))
        need = max(int(1.25 * nc), int(1.25 * (1 << dim) * n_parents), 2 * (1 << dim))
        bits = dim + 1
        while (1 << bits) < need:
            bits += 1
        size = 1 << bits
        self.table = np.zeros(size, dtype=HASH_DTYPE)
        t.table = <HashSlot*>cnp.PyArray_DATA(self.table)
        t.table_mask = size - 1
        t.table_bits = bits
        self.cell_lo = np.empty((nc, 3))
        self.cell_hi = np.empty((nc, 3))
        t.cell_lo = _dptr(self.cell_lo)
        t.cell_hi = _dptr(self.cell_hi)
        self.cell_parent = np.empty(nc, dtype=np.int64)
        t.cell_parent = <int64_t*>cnp.PyArray_DATA(self.cell_parent)
        with nogil:
            _fill_table(t.table, t.table_mask, dim, t.table_bits, t.cell_key, t.n_cells)
            _find_parents(t)
            _bounding_boxes(t)
        t.cell_mass = NULL
        t.cell_com = NULL
        t.cell_quad = NULL
        t.cell_bmax = NULL
        t.cell_b2 = NULL
        t.cell_b3 = NULL
        t.cell_b4 = NULL
        t.cell_delta = NULL
        t.cell_given = NULL
        t.cell_closed = NULL
        self.moment_builds = 0

    cdef TreeData* ptr(self):
        return &self.data

    @staticmethod
    def assemble(int dim, root_lo, root_size, box, pos3, mass, cells, given, closed):
        """A tree from explicit cells (a distributed tree's view on one rank).

        cells: dict of arrays key, start, count, childmask, lo, hi and, for cells
        flagged `given`, mass, com, quad, bmax, b2, b3, b4, delta, hmax (contiguous float64
        arrays are shared with the tree, not copied; the tree writes the moments of the cells
        not given into them).  Cell 0 is the root
        and a parent precedes its children.  `closed` cells have children
        elsewhere that a walk must never need.  Moments of the other cells are
        computed from their children or particles.
        """
        self = HashedOctTree(None, None, dim, None, None, None, 0, _empty=True)
        n = len(mass)
        nc = len(cells["key"])
        self.dim = dim
        self.leaf_size = 0
        self.order = np.arange(n)
        self.pos = np.ascontiguousarray(pos3, dtype=np.float64)
        self.mass = np.ascontiguousarray(mass, dtype=np.float64)
        self.keys = np.zeros(n, dtype=np.uint64)
        t = &self.data
        _set_geometry(t, dim, n, root_lo, root_size, box)
        t.pos = _dptr(self.pos) if n else NULL
        t.mass = _dptr(self.mass) if n else NULL
        t.pkey = <uint64_t*>cnp.PyArray_DATA(self.keys)
        self.cell_key = np.ascontiguousarray(cells["key"], dtype=np.uint64)
        self.cell_start = np.ascontiguousarray(cells["start"], dtype=np.int64)
        self.cell_count = np.ascontiguousarray(cells["count"], dtype=np.int64)
        self.cell_childmask = np.ascontiguousarray(cells["childmask"], dtype=np.uint8)
        self.cell_lo = np.ascontiguousarray(cells["lo"], dtype=np.float64).reshape(nc, 3)
        self.cell_hi = np.ascontiguousarray(cells["hi"], dtype=np.float64).reshape(nc, 3)
        t.n_cells = nc
        t.cell_key = <uint64_t*>cnp.PyArray_DATA(self.cell_key)
        t.cell_start = <int64_t*>cnp.PyArray_DATA(self.cell_start)
        t.cell_count = <int64_t*>cnp.PyArray_DATA(self.cell_count)
        t.cell_childmask = <uint8_t*>cnp.PyArray_DATA(self.cell_childmask)
        t.cell_lo = _dptr(self.cell_lo)
        t.cell_hi = _dptr(self.cell_hi)
        n_parents = int(np.count_nonzero(self.cell_childmask))
        need = max(int(1.25 * nc), int(1.25 * (1 << dim) * n_parents), 2 * (1 << dim))
        bits = dim + 1
        while (1 << bits) < need:
            bits += 1
        self.table = np.zeros(1 << bits, dtype=HASH_DTYPE)
        t.table = <HashSlot*>cnp.PyArray_DATA(self.table)
        t.table_mask = (1 << bits) - 1
        t.table_bits = bits
        self.cell_parent = np.empty(nc, dtype=np.int64)
        t.cell_parent = <int64_t*>cnp.PyArray_DATA(self.cell_parent)
        with nogil:
            _fill_table(t.table, t.table_mask, dim, t.table_bits, t.cell_key, t.n_cells)
            _find_parents(t)
        def field(name, shape):
            # the caller's contiguous float64 arrays are shared, not copied (a distributed walk's
            # merged tree holds ~200 B per cell): given cells are only read, the others written
            if name not in cells:
                return np.zeros(shape)
            values = np.asarray(cells[name])
            if values.dtype == np.float64 and values.flags.c_contiguous and values.size == int(np.prod(shape)):
                return values.reshape(shape)
            arr = np.zeros(shape)
            arr[...] = values.reshape(shape)
            return arr

        self.cell_mass = field("mass", (nc,))
        self.cell_com = field("com", (nc, 3))
        self.cell_quad = field("quad", (nc, 6))
        self.cell_bmax = field("bmax", (nc,))
        self.cell_b2 = field("b2", (nc,))
        self.cell_b3 = field("b3", (nc,))
        self.cell_b4 = field("b4", (nc,))
        self.cell_delta = field("delta", (nc,))
        t.cell_mass = _dptr(self.cell_mass)
        t.cell_com = _dptr(self.cell_com)
        t.cell_quad = _dptr(self.cell_quad)
        t.cell_bmax = _dptr(self.cell_bmax)
        t.cell_b2 = _dptr(self.cell_b2)
        t.cell_b3 = _dptr(self.cell_b3)
        t.cell_b4 = _dptr(self.cell_b4)
        t.cell_delta = _dptr(self.cell_delta)
        self.cell_given = np.ascontiguousarray(given, dtype=np.uint8)
        self.cell_closed = np.ascontiguousarray(closed, dtype=np.uint8)
        t.cell_given = <uint8_t*>cnp.PyArray_DATA(self.cell_given)
        t.cell_closed = <uint8_t*>cnp.PyArray_DATA(self.cell_closed)
        self.moment_builds = 0
        self.cell_hmax = field("hmax", (nc,))
        cdef double[::1] hm = self.cell_hmax
        with nogil:
            _pull_boxes(t, &hm[0])
            _moments(t)
        self.moment_builds = 1
        return self

    def partial_range_moments(self, starts, ends, coms, bmax, b2, b3, b4):
        """Continue bmax, B2, B3, B4 (arrays, updated in place) of cells over particle ranges
        [starts, ends) with centres of mass `coms` (m, 3): one rank's share of a
        distributed cell, added in key order after the previous ranks' shares."""
        self.build_moments()
        cdef int64_t[::1] s = np.ascontiguousarray(starts, dtype=np.int64)
        cdef int64_t[::1] e = np.ascontiguousarray(ends, dtype=np.int64)
        cdef double[:, ::1] c = np.ascontiguousarray(coms, dtype=np.float64)
        cdef double[::1] bm = bmax
        cdef double[::1] v2 = b2
        cdef double[::1] v3 = b3
        cdef double[::1] v4 = b4
        cdef Py_ssize_t k
        with nogil:
            for k in range(s.shape[0]):
                range_moments(&self.data, s[k], e[k], &c[k, 0], &bm[k], &v2[k], &v3[k], &v4[k])

    def centre_offsets(self, keys, coms):
        """Barnes (1994) centre offsets of cells `keys` with centres of mass `coms`."""
        cdef uint64_t[::1] k = np.ascontiguousarray(keys, dtype=np.uint64)
        cdef double[:, ::1] c = np.ascontiguousarray(coms, dtype=np.float64)
        out = np.empty(k.shape[0])
        cdef double[::1] o = out
        cdef Py_ssize_t i
        with nogil:
            for i in range(k.shape[0]):
                o[i] = centre_offset(&self.data, k[i], &c[i, 0])
        return out

    def refit(self, pos3):
        """Move the particles (key order kept) and recompute the cells' boxes and moments.

        The cell structure stays as built: particles that drifted out of their
        geometric cell leave their keys stale, but every walk reads only what
        is recomputed here from the actual positions (bounding boxes; moments,
        bmax, B3, B4), so results stay exact; only efficiency decays, and a
        simulation rebuilds every few steps.
        """
        cdef double[:, ::1] src = np.ascontiguousarray(pos3, dtype=np.float64)
        cdef double[:, ::1] dst = self.pos
        if src.shape[0] != dst.shape[0] or src.shape[1] != 3:
            raise ValueError(f"refit needs positions of shape ({dst.shape[0]}, 3), got {tuple(pos3.shape)}")
        if pos3 is not self.pos:                # an adopted array has moved with the particles already
            dst[...] = src
        with nogil:
            _bounding_boxes(&self.data)
        if self.data.cell_mass != NULL:
            with nogil:
                _moments(&self.data)
            self.moment_builds += 1

    def adopt(self, pos3, mass):
        """Take the caller's arrays -- the particles' own, in the tree's key order and equal to its
        copies -- as the tree's positions and masses, and free the copies (32 B/particle).  The
        tree then reads the particles as they drift: the caller must refit it (with this same
        array: no copy) before any walk after a drift, as TreeBuilder.update does every step."""
        if not (isinstance(pos3, np.ndarray) and isinstance(mass, np.ndarray)
                and pos3.dtype == np.float64 and mass.dtype == np.float64
                and pos3.shape == self.pos.shape and mass.shape == self.mass.shape
                and pos3.flags.c_contiguous and mass.flags.c_contiguous):
            raise ValueError(f"adopt needs C-contiguous float64 arrays of shapes {self.pos.shape} and "
                             f"{self.mass.shape}")
        if not (np.array_equal(pos3, self.pos) and np.array_equal(mass, self.mass)):
            raise ValueError("adopt needs the tree's own positions and masses (the particles in key order)")
        self.pos = pos3
        self.mass = mass
        self.data.pos = _dptr(pos3) if pos3.shape[0] else NULL
        self.data.mass = _dptr(mass) if mass.shape[0] else NULL

    @property
    def n_cells(self):
        return self.data.n_cells

    @property
    def has_moments(self):
        return self.data.cell_mass != NULL

    @property
    def root(self):
        """(lower corner, edge lengths, periods) of the root cell, each (3,)."""
        t = &self.data
        return (np.array([t.root_lo[a] for a in range(3)]),
                np.array([t.root_size[a] for a in range(3)]),
                np.array([t.box[a] for a in range(3)]))

    def build_moments(self):
        """Compute the multipole moments once (gravity calls this; SPH never does)."""
        if self.data.cell_mass != NULL:
            return
        nc = self.data.n_cells
        self.cell_mass = np.empty(nc)
        self.cell_com = np.empty((nc, 3))
        self.cell_quad = np.empty((nc, 6))
        self.cell_bmax = np.empty(nc)
        self.cell_b2 = np.empty(nc)
        self.cell_b3 = np.empty(nc)
        self.cell_b4 = np.empty(nc)
        self.cell_delta = np.empty(nc)
        t = &self.data
        t.cell_mass = _dptr(self.cell_mass)
        t.cell_com = _dptr(self.cell_com)
        t.cell_quad = _dptr(self.cell_quad)
        t.cell_bmax = _dptr(self.cell_bmax)
        t.cell_b2 = _dptr(self.cell_b2)
        t.cell_b3 = _dptr(self.cell_b3)
        t.cell_b4 = _dptr(self.cell_b4)
        t.cell_delta = _dptr(self.cell_delta)
        with nogil:
            _moments(t)
        self.moment_builds += 1

    def find(self, keys):
        """Cell index of each key (-1 where no such cell): the hash-table lookup."""
        cdef uint64_t[::1] k = np.ascontiguousarray(keys, dtype=np.uint64).ravel()
        out = np.empty(k.shape[0], dtype=np.int64)
        cdef int64_t[::1] o = out
        cdef Py_ssize_t i
        with nogil:
            for i in range(k.shape[0]):
                o[i] = find_cell(&self.data, k[i])
        return out

    def leaves(self):
        """Indices of the leaf cells, in key order."""
        return np.flatnonzero(self.cell_childmask == 0)

    def groups(self, Py_ssize_t group_size):
        """Particle groups sharing one interaction list: (start, count, lo, hi), key order.

        A group is a cell with at most `group_size` particles, or a run of
        consecutive sibling cells (contiguous in key order) whose particles add up
        to at most `group_size`: merging small siblings keeps groups near the
        target size, so one walk serves more particles.  lo/hi (ngroups, 3) is the
        group's tight bounding box.
        """
        cdef int64_t nc = self.data.n_cells
        start = np.empty(nc, dtype=np.int64)
        count = np.empty(nc, dtype=np.int64)
        lo = np.empty((nc, 3))
        hi = np.empty((nc, 3))
        cdef GroupOut g
        g.n = 0
        g.start = <int64_t*>cnp.PyArray_DATA(start)
        g.count = <int64_t*>cnp.PyArray_DATA(count)
        g.lo = <double*>cnp.PyArray_DATA(lo)
        g.hi = <double*>cnp.PyArray_DATA(hi)
        with nogil:
            _groups(&self.data, group_size, 0, &g)
        ng = g.n
        return start[:ng].copy(), count[:ng].copy(), lo[:ng].copy(), hi[:ng].copy()

    def memory_bytes(self):
        """Bytes held by the tree's arrays (particles in key order, cells, hash table, moments)."""
        total = 0
        for arr in (self.order, self.pos, self.mass, self.keys, self.cell_key,
                    self.cell_start, self.cell_count, self.cell_childmask, self.cell_parent, self.cell_lo, self.cell_hi,
                    self.table, self.cell_mass, self.cell_com, self.cell_quad, self.cell_bmax,
                    self.cell_b2, self.cell_b3, self.cell_b4, self.cell_delta):
            if arr is not None:
                total += arr.nbytes
        return total


cdef struct GroupOut:
    int64_t n
    int64_t* start
    int64_t* count
    double* lo
    double* hi


cdef void _group_open(const TreeData* t, GroupOut* g, int64_t c) noexcept nogil:
    cdef int a
    cdef int64_t k = g.n
    g.start[k] = t.cell_start[c]
    g.count[k] = t.cell_count[c]
    for a in range(3):
        g.lo[3 * k + a] = t.cell_lo[3 * c + a]
        g.hi[3 * k + a] = t.cell_hi[3 * c + a]
    g.n += 1


cdef void _group_extend(const TreeData* t, GroupOut* g, int64_t c) noexcept nogil:
    cdef int a
    cdef int64_t k = g.n - 1
    g.count[k] += t.cell_count[c]
    for a in range(3):
        if t.cell_lo[3 * c + a] < g.lo[3 * k + a]:
            g.lo[3 * k + a] = t.cell_lo[3 * c + a]
        if t.cell_hi[3 * c + a] > g.hi[3 * k + a]:
            g.hi[3 * k + a] = t.cell_hi[3 * c + a]


cdef void _groups(const TreeData* t, int64_t group_size, int64_t c, GroupOut* g) noexcept nogil:
    # Recursion depth is at most the number of key levels (63 in 1D).
    cdef int o, nchild = 1 << t.dim
    cdef int64_t child
    cdef bint run_open = False
    if t.cell_count[c] <= group_size or t.cell_childmask[c] == 0:
        _group_open(t, g, c)
        return
    for o in range(nchild):
        if not (t.cell_childmask[c] & (1 << o)):
            continue
        child = child_cell(t, c, o)
        if t.cell_count[child] <= group_size:
            if run_open and g.count[g.n - 1] + t.cell_count[child] <= group_size:
                _group_extend(t, g, child)
            else:
                _group_open(t, g, child)
                run_open = True
        else:
            run_open = False
            _groups(t, group_size, child, g)
