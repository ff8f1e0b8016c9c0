# Morton ("octal") keys with the Warren-Salmon place-holder bit.
#
# A key of a cell at level l in d dimensions is  1 << (d*l)  |  interleaved
# path digits; the leading 1 makes the level readable from the key alone, so a
# single integer names a cell at any depth (Warren & Salmon 1993, "A parallel
# hashed oct-tree N-body algorithm").  Bits per axis: 63 (1D), 31 (2D), 21 (3D),
# so every key fits in 64 bits.  Axis 0 is the most significant bit of a digit.
from libc.stdint cimport uint64_t, int64_t

cdef extern from *:
    """
    static inline int treesph_clz64(unsigned long long x) { return x ? __builtin_clzll(x) : 64; }
    """
    int treesph_clz64(unsigned long long x) noexcept nogil

cdef inline int bits_per_axis(int dim) noexcept nogil:
    if dim == 1:
        return 63
    elif dim == 2:
        return 31
    return 21

cdef inline uint64_t spread2(uint64_t x) noexcept nogil:
    # 31 (or 32) bits -> every other bit
    x &= 0xffffffffULL
    x = (x | (x << 16)) & 0x0000ffff0000ffffULL
    x = (x | (x << 8)) & 0x00ff00ff00ff00ffULL
    x = (x | (x << 4)) & 0x0f0f0f0f0f0f0f0fULL
    x = (x | (x << 2)) & 0x3333333333333333ULL
    x = (x | (x << 1)) & 0x5555555555555555ULL
    return x

cdef inline uint64_t compact2(uint64_t x) noexcept nogil:
    x &= 0x5555555555555555ULL
    x = (x | (x >> 1)) & 0x3333333333333333ULL
    x = (x | (x >> 2)) & 0x0f0f0f0f0f0f0f0fULL
    x = (x | (x >> 4)) & 0x00ff00ff00ff00ffULL
    x = (x | (x >> 8)) & 0x0000ffff0000ffffULL
    x = (x | (x >> 16)) & 0x00000000ffffffffULL
    return x

cdef inline uint64_t spread3(uint64_t x) noexcept nogil:
    # 21 bits -> every third bit
    x &= 0x1fffffULL
    x = (x | (x << 32)) & 0x1f00000000ffffULL
    x = (x | (x << 16)) & 0x1f0000ff0000ffULL
    x = (x | (x << 8)) & 0x100f00f00f00f00fULL
    x = (x | (x << 4)) & 0x10c30c30c30c30c3ULL
    x = (x | (x << 2)) & 0x1249249249249249ULL
    return x

cdef inline uint64_t compact3(uint64_t x) noexcept nogil:
    x &= 0x1249249249249249ULL
    x = (x | (x >> 2)) & 0x10c30c30c30c30c3ULL
    x = (x | (x >> 4)) & 0x100f00f00f00f00fULL
    x = (x | (x >> 8)) & 0x1f0000ff0000ffULL
    x = (x | (x >> 16)) & 0x1f00000000ffffULL
    x = (x | (x >> 32)) & 0x1fffffULL
    return x

cdef inline uint64_t interleave(uint64_t ix, uint64_t iy, uint64_t iz, int dim) noexcept nogil:
    """Full-depth key (with place-holder bit) of integer cell coordinates."""
    if dim == 3:
        return (1ULL << 63) | (spread3(ix) << 2) | (spread3(iy) << 1) | spread3(iz)
    elif dim == 2:
        return (1ULL << 62) | (spread2(ix) << 1) | spread2(iy)
    return (1ULL << 63) | ix

cdef inline int key_level(uint64_t key, int dim) noexcept nogil:
    """Level of the cell a key names (root = 0)."""
    return (63 - treesph_clz64(key)) // dim

cdef inline void key_coords(uint64_t key, int dim, uint64_t* coords) noexcept nogil:
    """Integer coordinates of a cell's lower corner, in units of its own size."""
    cdef int level = key_level(key, dim)
    cdef uint64_t path = key ^ (1ULL << (dim * level))
    if dim == 3:
        coords[0] = compact3(path >> 2)
        coords[1] = compact3(path >> 1)
        coords[2] = compact3(path)
    elif dim == 2:
        coords[0] = compact2(path >> 1)
        coords[1] = compact2(path)
        coords[2] = 0
    else:
        coords[0] = path
        coords[1] = 0
        coords[2] = 0
