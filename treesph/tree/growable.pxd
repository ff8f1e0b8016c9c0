# Growable scratch arrays of the tree build and the walks (the cell list of the build, the
# neighbour search's candidate, group and index lists, its key-order output): each keeps its
# typed pointers, so the loops read plain C arrays, and grows all its columns together through
# these two helpers -- one growth rule and one out-of-memory path instead of a copy per buffer.
from libc.stdint cimport int64_t
from libc.stdlib cimport realloc


cdef inline int64_t grown(int64_t capacity, int64_t need) noexcept nogil:
    """A capacity for `need` items: at least double the old one (amortised O(1) appends), at least 256."""
    cdef int64_t out = 2 * capacity
    if out < need:
        out = need
    if out < 256:
        out = 256
    return out


cdef inline int resize(void** column, int64_t capacity, size_t itemsize) noexcept nogil:
    """realloc one column to `capacity` items, keeping its contents; -1 (the column untouched) when
    out of memory, which the callers turn into MemoryError."""
    cdef void* p = realloc(column[0], capacity * itemsize)
    if p == NULL:
        return -1
    column[0] = p
    return 0
