/* Distance selection for the neighbour search: which candidates lie within a
 * radius of a point.  The AVX-512 path compares eight candidates at once and
 * writes the hits with one compress-store; elsewhere a branch-free scalar
 * loop does the same.  The caller's output needs room for n + 8 entries. */
#ifndef TREESPH_SELECT_H
#define TREESPH_SELECT_H
#include <stdint.h>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

/* Count of candidates k != self with |c_k - x|^2 < r2 (gather mode). */
static inline int64_t treesph_count_within(const double *cx, const double *cy, const double *cz,
                                           const int64_t *cidx, int64_t n, double x, double y, double z,
                                           double r2, int64_t self)
{
    int64_t k, hits = 0;
    for (k = 0; k < n; k++) {
        double dx = cx[k] - x, dy = cy[k] - y, dz = cz[k] - z;
        hits += (dx * dx + dy * dy + dz * dz < r2) & (cidx[k] != self);
    }
    return hits;
}

/* Writes the indices of those candidates to out; returns how many. */
static inline int64_t treesph_select_within(const double *cx, const double *cy, const double *cz,
                                            const int64_t *cidx, int64_t n, double x, double y, double z,
                                            double r2, int64_t self, int64_t *out)
{
    int64_t k = 0, nout = 0;
#if defined(__AVX512F__)
    __m512d vx = _mm512_set1_pd(x), vy = _mm512_set1_pd(y), vz = _mm512_set1_pd(z), vr2 = _mm512_set1_pd(r2);
    __m512i vself = _mm512_set1_epi64(self);
    for (; k + 8 <= n; k += 8) {
        __m512d dx = _mm512_sub_pd(_mm512_loadu_pd(cx + k), vx);
        __m512d dy = _mm512_sub_pd(_mm512_loadu_pd(cy + k), vy);
        __m512d dz = _mm512_sub_pd(_mm512_loadu_pd(cz + k), vz);
        __m512d d2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
        __m512i idx = _mm512_loadu_si512((const void *)(cidx + k));
        __mmask8 m = _mm512_cmp_pd_mask(d2, vr2, _CMP_LT_OQ) & _mm512_cmpneq_epi64_mask(idx, vself);
        /* compress in a register, then a plain store of all eight lanes: the
         * memory form of vpcompressq is microcoded (slow) on AMD Zen 4 */
        _mm512_storeu_si512((void *)(out + nout), _mm512_maskz_compress_epi64(m, idx));
        nout += __builtin_popcount((unsigned)m);
    }
#endif
    for (; k < n; k++) {
        double dx = cx[k] - x, dy = cy[k] - y, dz = cz[k] - z;
        out[nout] = cidx[k];
        nout += (dx * dx + dy * dy + dz * dz < r2) & (cidx[k] != self);
    }
    return nout;
}
/* Symmetric mode: |c_k - x|^2 < max(r, r_k)^2, r_k the candidate's own radius. */
static inline int64_t treesph_count_within_sym(const double *cx, const double *cy, const double *cz,
                                               const double *cr, const int64_t *cidx, int64_t n,
                                               double x, double y, double z, double r, int64_t self)
{
    int64_t k, hits = 0;
    for (k = 0; k < n; k++) {
        double dx = cx[k] - x, dy = cy[k] - y, dz = cz[k] - z;
        double reach = cr[k] > r ? cr[k] : r;
        hits += (dx * dx + dy * dy + dz * dz < reach * reach) & (cidx[k] != self);
    }
    return hits;
}

static inline int64_t treesph_select_within_sym(const double *cx, const double *cy, const double *cz,
                                                const double *cr, const int64_t *cidx, int64_t n,
                                                double x, double y, double z, double r, int64_t self,
                                                int64_t *out)
{
    int64_t k = 0, nout = 0;
#if defined(__AVX512F__)
    __m512d vx = _mm512_set1_pd(x), vy = _mm512_set1_pd(y), vz = _mm512_set1_pd(z), vr = _mm512_set1_pd(r);
    __m512i vself = _mm512_set1_epi64(self);
    for (; k + 8 <= n; k += 8) {
        __m512d dx = _mm512_sub_pd(_mm512_loadu_pd(cx + k), vx);
        __m512d dy = _mm512_sub_pd(_mm512_loadu_pd(cy + k), vy);
        __m512d dz = _mm512_sub_pd(_mm512_loadu_pd(cz + k), vz);
        __m512d d2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
        __m512d reach = _mm512_max_pd(_mm512_loadu_pd(cr + k), vr);
        __m512i idx = _mm512_loadu_si512((const void *)(cidx + k));
        __mmask8 m = _mm512_cmp_pd_mask(d2, _mm512_mul_pd(reach, reach), _CMP_LT_OQ)
                     & _mm512_cmpneq_epi64_mask(idx, vself);
        _mm512_storeu_si512((void *)(out + nout), _mm512_maskz_compress_epi64(m, idx));
        nout += __builtin_popcount((unsigned)m);
    }
#endif
    for (; k < n; k++) {
        double dx = cx[k] - x, dy = cy[k] - y, dz = cz[k] - z;
        double reach = cr[k] > r ? cr[k] : r;
        out[nout] = cidx[k];
        nout += (dx * dx + dy * dy + dz * dz < reach * reach) & (cidx[k] != self);
    }
    return nout;
}
#endif
