# Growable column-major lists of doubles, the interaction lists of the tree walks
# (walk.pyx: particles, sources, cells; shortrange.pyx: far and near sources).  The columns
# share one block, so growing copies each column to its new offset; the growth rule is
# treesph/tree/growable.pxd's.
from libc.stdint cimport int64_t
from libc.stdlib cimport malloc, free
from libc.string cimport memcpy

from treesph.tree.growable cimport grown


cdef struct Columns:
    int ncol
    int64_t n
    int64_t cap
    double* data      # column k at data + k * cap


cdef inline int reserve(Columns* c, int64_t need) noexcept nogil:
    """Room for `need` rows (doubling, at least 256), keeping the rows held; -1 when out of memory."""
    cdef int64_t cap, k
    cdef double* fresh
    if need <= c.cap:
        return 0
    cap = grown(c.cap, need)
    fresh = <double*>malloc(c.ncol * cap * sizeof(double))
    if fresh == NULL:
        return -1
    if c.data != NULL:
        for k in range(c.ncol):
            memcpy(fresh + k * cap, c.data + k * c.cap, c.n * sizeof(double))
        free(c.data)
    c.data = fresh
    c.cap = cap
    return 0
