"""Time-step bins: the neighbour limiter of Saitoh & Makino (2009).

A particle's step may be at most 2**max_log2_ratio (default 4x) longer than any
neighbour's: an active particle takes at least bin (max neighbour bin - 2),
and an inactive neighbour whose step is too long is woken up (Durier & Dalla
Vecchia 2012): it will end its step early, at the next boundary of the allowed
bin.  Bins: dt = dt_max / 2**bin.
"""
import numpy as np
from libc.stdint cimport int64_t, int32_t, int16_t, uint8_t


def limit_bins(const uint8_t[::1] active, int16_t[::1] bins, const int64_t[::1] offsets,
               const int32_t[::1] index, int max_log2_ratio, int16_t[::1] wake):
    """Raise the bins of active particles to within max_log2_ratio of their neighbours'
    and set wake[j] (else -1) to the bin an inactive neighbour j must shorten its step to.
    Returns the number of particles woken."""
    cdef Py_ssize_t n = bins.shape[0], i
    cdef int64_t k, j
    cdef int m, need
    cdef int64_t woken = 0
    cdef bint changed = True
    with nogil:
        for i in range(n):
            wake[i] = -1
        # raising one bin may oblige its neighbours in turn: sweep to a fixed point
        while changed:
            changed = False
            for i in range(n):
                if not active[i]:
                    continue
                m = bins[i]
                for k in range(offsets[i], offsets[i + 1]):
                    j = index[k]
                    if bins[j] > m:
                        m = bins[j]
                if bins[i] < m - max_log2_ratio:
                    bins[i] = m - max_log2_ratio
                    changed = True
        for i in range(n):
            if not active[i]:
                continue
            need = bins[i] - max_log2_ratio
            for k in range(offsets[i], offsets[i + 1]):
                j = index[k]
                if not active[j] and bins[j] < need and wake[j] < need:
                    if wake[j] < 0:
                        woken += 1
                    wake[j] = need
    return woken
