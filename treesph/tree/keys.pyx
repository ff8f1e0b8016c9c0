"""Morton keys in 1, 2 and 3 dimensions (Python access to keys.pxd)."""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport uint64_t, int64_t
from libc.math cimport floor

cnp.import_array()


def max_level(int dim):
    """Deepest level of a key in `dim` dimensions (bits per axis)."""
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim!r}")
    return bits_per_axis(dim)


cdef void _positions_to_keys(const double[:, ::1] pos, const double* lo, const double* size,
                             int dim, uint64_t[::1] out) noexcept nogil:
    cdef Py_ssize_t i, n = pos.shape[0]
    cdef int a, bits = bits_per_axis(dim)
    cdef double scale = <double>(1ULL << bits)
    cdef uint64_t top = (1ULL << bits) - 1
    cdef uint64_t c[3]
    cdef double u
    for i in range(n):
        for a in range(3):
            c[a] = 0
        for a in range(dim):
            u = (pos[i, a] - lo[a]) / size[a] * scale
            if u <= 0.0:
                c[a] = 0
            elif u >= scale:
                c[a] = top
            else:
                c[a] = <uint64_t>floor(u)
                if c[a] > top:
                    c[a] = top
        out[i] = interleave(c[0], c[1], c[2], dim)


def positions_to_keys(pos, lo, size, int dim):
    """Full-depth keys of positions `pos` (N, 3 or N, dim) in the root box [lo, lo + size).

    Positions on or beyond the root box's faces are clamped to the edge cells.
    """
    cdef double[:, ::1] p = np.ascontiguousarray(pos, dtype=np.float64)
    if p.shape[1] < dim:
        raise ValueError(f"positions have {p.shape[1]} columns, need at least dim={dim}")
    cdef double clo[3]
    cdef double csize[3]
    lo = np.asarray(lo, dtype=np.float64).ravel()
    size = np.asarray(size, dtype=np.float64).ravel()
    for a in range(3):
        clo[a] = lo[a] if a < lo.size else 0.0
        csize[a] = size[a] if a < size.size else 1.0
    out = np.empty(p.shape[0], dtype=np.uint64)
    cdef uint64_t[::1] o = out
    with nogil:
        _positions_to_keys(p, clo, csize, dim, o)
    return out


def coords_to_keys(coords, int dim):
    """Full-depth keys of integer coordinates (N, dim), each in [0, 2**bits_per_axis)."""
    c = np.asarray(coords, dtype=np.uint64)
    if c.ndim != 2 or c.shape[1] != dim:
        raise ValueError(f"coords must have shape (N, {dim}), got {c.shape}")
    cdef uint64_t top = (1ULL << bits_per_axis(dim))
    if c.size and c.max() >= top:
        raise ValueError(f"integer coordinates must be below 2**{bits_per_axis(dim)}")
    cdef uint64_t[:, ::1] cc = np.ascontiguousarray(c)
    out = np.empty(c.shape[0], dtype=np.uint64)
    cdef uint64_t[::1] o = out
    cdef Py_ssize_t i
    cdef uint64_t x, y, z
    with nogil:
        for i in range(cc.shape[0]):
            x = cc[i, 0]
            y = cc[i, 1] if dim > 1 else 0
            z = cc[i, 2] if dim > 2 else 0
            o[i] = interleave(x, y, z, dim)
    return out


def keys_to_coords(keys, int dim):
    """Level and integer lower-corner coordinates (in units of the cell size) of each key."""
    cdef uint64_t[::1] k = np.ascontiguousarray(keys, dtype=np.uint64)
    cdef Py_ssize_t i, n = k.shape[0]
    levels = np.empty(n, dtype=np.int64)
    coords = np.zeros((n, dim), dtype=np.uint64)
    cdef int64_t[::1] lv = levels
    cdef uint64_t[:, ::1] cc = coords
    cdef uint64_t c[3]
    cdef int a
    with nogil:
        for i in range(n):
            lv[i] = key_level(k[i], dim)
            key_coords(k[i], dim, c)
            for a in range(dim):
                cc[i, a] = c[a]
    return levels, coords


def parent_keys(keys, int dim, int levels_up=1):
    """Key of the ancestor `levels_up` levels above each key (key arithmetic: shift by d bits per level)."""
    k = np.asarray(keys, dtype=np.uint64)
    return k >> np.uint64(dim * levels_up)
