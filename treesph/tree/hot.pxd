# The hashed oct-tree's data, shared by the walks (gravity, neighbours, SPH).
# Struct of arrays; particles are stored in key order and padded to three
# components (unused axes are zero), so one walk serves 1, 2 and 3 dimensions.
from libc.stdint cimport uint64_t, int64_t, uint8_t

cdef struct HashSlot:
    uint64_t key        # 0 marks an empty slot (a real key has its place-holder bit)
    int64_t cell

cdef struct TreeData:
    int dim
    int periodic
    double box[3]        # period per axis, 0 where the axis is open
    double root_lo[3]
    double root_size[3]
    double root_side     # largest root edge (cell side at level l = root_side / 2**l)
    int64_t n_particles
    int64_t n_cells
    # particles, key order
    double* pos          # (n, 3)
    double* mass
    uint64_t* pkey
    # cells, pre-order (a parent precedes its children)
    uint64_t* cell_key
    int64_t* cell_start
    int64_t* cell_count
    uint8_t* cell_childmask   # bit o set if child o exists; 0 for a leaf
    int64_t* cell_parent # index of each cell's parent (-1 for the root), looked up once per build
    double* cell_lo      # tight bounding box of the members, (n_cells, 3)
    double* cell_hi
    # hash table, open addressing with linear probing
    HashSlot* table
    uint64_t table_mask
    int table_bits       # table size = 2**table_bits
    # multipole moments; NULL until built (a pure hydro run never builds them)
    double* cell_mass
    double* cell_com     # (n_cells, 3)
    double* cell_quad    # (n_cells, 6) traceless: xx xy xz yy yz zz
    double* cell_bmax    # largest distance from the centre of mass to a member
    double* cell_b2      # sum m |x - com|^2   (monopole error bound)
    double* cell_b3      # sum m |x - com|^3   (Salmon & Warren 1994 error bound)
    double* cell_b4      # sum m |x - com|^4
    double* cell_delta   # distance from the centre of mass to the geometric centre
    # optional per-cell flags of assembled (distributed) trees; NULL in a local tree
    uint8_t* cell_given  # moments supplied from outside: the moment pass leaves them
    uint8_t* cell_closed # children not present here: a walk must never open the cell

cdef inline uint64_t hash_slot(uint64_t key, int dim, int table_bits) noexcept nogil:
    # Children of one cell share an aligned block of 2**d consecutive slots, so a
    # walk that opens a cell finds its children in one or two cache lines (the
    # locality Warren & Salmon (1993) got from hashing on the key's low bits).
    # The block is chosen by Fibonacci hashing of the parent key: hashing on raw
    # low bits clusters badly under linear probing when the tree is deep and
    # uneven (measured: 45% of a Plummer-sphere walk spent probing).
    cdef uint64_t parent = key >> dim
    cdef uint64_t block = (parent * 0x9E3779B97F4A7C15ULL) >> (64 - (table_bits - dim))
    return (block << dim) | (key & ((1ULL << dim) - 1))

cdef inline int64_t find_cell(const TreeData* t, uint64_t key) noexcept nogil:
    """Index of the cell with `key`, or -1."""
    cdef uint64_t slot = hash_slot(key, t.dim, t.table_bits)
    cdef uint64_t k
    while True:
        k = t.table[slot].key
        if k == key:
            return t.table[slot].cell
        if k == 0:
            return -1
        slot = (slot + 1) & t.table_mask

cdef inline int64_t child_cell(const TreeData* t, int64_t cell, int octant) noexcept nogil:
    """Child `octant` of `cell` by key arithmetic: (key << d) | octant."""
    return find_cell(t, (t.cell_key[cell] << t.dim) | <uint64_t>octant)

cdef inline int64_t parent_cell(const TreeData* t, int64_t cell) noexcept nogil:
    """The parent of a cell other than the root (key >> d)."""
    return find_cell(t, t.cell_key[cell] >> t.dim)

cdef inline void cell_max_sweep(const TreeData* t, const double* value, double* cell_max,
                                const uint8_t* active, int64_t* cell_active) noexcept nogil:
    """Largest per-particle `value` in every cell, and (cell_active not NULL) how many of its
    particles are active (active NULL: all): leaves from their particles, parents from their
    children.  A parent precedes its children, so the reverse sweep meets every child before its
    parent; the parents come from cell_parent (every search runs this over all cells: no hash
    lookup per cell)."""
    cdef int64_t c, i, p
    for c in range(t.n_cells):
        cell_max[c] = 0.0
        if cell_active != NULL:
            cell_active[c] = 0
    for c in range(t.n_cells - 1, -1, -1):
        if t.cell_childmask[c] == 0:
            for i in range(t.cell_start[c], t.cell_start[c] + t.cell_count[c]):
                if value[i] > cell_max[c]:
                    cell_max[c] = value[i]
                if cell_active != NULL and (active == NULL or active[i]):
                    cell_active[c] += 1
        if c > 0:
            p = t.cell_parent[c] if t.cell_parent != NULL else parent_cell(t, c)
            if cell_max[c] > cell_max[p]:
                cell_max[p] = cell_max[c]
            if cell_active != NULL:
                cell_active[p] += cell_active[c]

cdef inline double box_gap2(const TreeData* t, const double* alo, const double* ahi,
                            const double* blo, const double* bhi) noexcept nogil:
    """Squared smallest distance between two axis-aligned boxes (minimum image on periodic axes)."""
    cdef double g2 = 0.0, gap, dc, L
    cdef int a
    for a in range(3):
        L = t.box[a]
        if L > 0.0:
            dc = 0.5 * ((blo[a] + bhi[a]) - (alo[a] + ahi[a]))
            if dc > 0.5 * L:
                dc -= L
            elif dc < -0.5 * L:
                dc += L
            gap = (dc if dc > 0.0 else -dc) - 0.5 * ((ahi[a] - alo[a]) + (bhi[a] - blo[a]))
        else:
            if blo[a] > ahi[a]:
                gap = blo[a] - ahi[a]
            elif alo[a] > bhi[a]:
                gap = alo[a] - bhi[a]
            else:
                gap = 0.0
        if gap > 0.0:
            g2 += gap * gap
    return g2

cdef inline double point_box_gap2(const TreeData* t, const double* x,
                                  const double* blo, const double* bhi) noexcept nogil:
    """Squared smallest distance from a point to a box (minimum image on periodic axes)."""
    return box_gap2(t, x, x, blo, bhi)

cdef inline double min_image(double dx, double L) noexcept nogil:
    if L > 0.0:
        if dx > 0.5 * L:
            dx -= L
        elif dx < -0.5 * L:
            dx += L
    return dx

cdef void range_moments(const TreeData* t, int64_t start, int64_t end, const double* com,
                        double* bmax, double* b2, double* b3, double* b4) noexcept nogil
cdef double centre_offset(const TreeData* t, uint64_t key, const double* com) noexcept nogil

cdef class HashedOctTree:
    cdef TreeData data
    cdef readonly int dim
    cdef readonly Py_ssize_t leaf_size
    cdef readonly object order          # sorted position -> input index
    cdef readonly object pos            # (n, 3) key order
    cdef readonly object mass
    cdef readonly object keys
    cdef readonly object cell_key
    cdef readonly object cell_start
    cdef readonly object cell_count
    cdef readonly object cell_childmask
    cdef readonly object cell_parent
    cdef readonly object cell_lo
    cdef readonly object cell_hi
    cdef readonly object table
    cdef readonly object cell_mass
    cdef readonly object cell_com
    cdef readonly object cell_quad
    cdef readonly object cell_bmax
    cdef readonly object cell_b2
    cdef readonly object cell_b3
    cdef readonly object cell_b4
    cdef readonly object cell_delta
    cdef readonly object cell_hmax
    cdef readonly object cell_given
    cdef readonly object cell_closed
    cdef readonly int moment_builds
    cdef TreeData* ptr(self)
