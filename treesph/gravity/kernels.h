/* Inner loops of the gravity walk: one particle against an interaction list.
 *
 * out[0..2] += acceleration, out[3] += potential, per unit G.  The AVX-512
 * path takes 1/sqrt(r^2) from vrsqrt14pd refined by two Newton-Raphson steps
 * (relative error ~1e-16 from 2^-14: each step squares it), which is several
 * times faster than vsqrtpd + vdivpd.  Elsewhere plain loops that gcc
 * vectorises with the flags in setup.py.
 *
 * Newtonian particles: a = sum m d / r^3, phi = -sum m / r, d = x_j - x_i.
 * Cells (monopole + traceless quadrupole Q, d = x_i - com):
 *   phi = -M/r - (d.Q.d) / (2 r^5),  a = -M d/r^3 + Q.d/r^5 - 5 (d.Q.d) d / (2 r^7).
 */
#ifndef TREESPH_GRAVITY_KERNELS_H
#define TREESPH_GRAVITY_KERNELS_H
#include <math.h>
#include <stdint.h>
#if defined(__AVX512F__)
#include <immintrin.h>

static inline __m512d treesph_rsqrt_pd(__m512d r2)
{
    const __m512d half = _mm512_set1_pd(0.5), three_halves = _mm512_set1_pd(1.5);
    __m512d y = _mm512_rsqrt14_pd(r2);
    __m512d hr2 = _mm512_mul_pd(half, r2);
    y = _mm512_mul_pd(y, _mm512_fnmadd_pd(hr2, _mm512_mul_pd(y, y), three_halves));
    y = _mm512_mul_pd(y, _mm512_fnmadd_pd(hr2, _mm512_mul_pd(y, y), three_halves));
    return y;
}
#endif

static inline void treesph_newtonian(const double *px, const double *py, const double *pz, const double *pm,
                                     int64_t n, double xi, double yi, double zi, double *out)
{
    int64_t j = 0;
    double ax = 0.0, ay = 0.0, az = 0.0, phi = 0.0;
#if defined(__AVX512F__)
    __m512d vax = _mm512_setzero_pd(), vay = _mm512_setzero_pd(), vaz = _mm512_setzero_pd();
    __m512d vphi = _mm512_setzero_pd();
    const __m512d vx = _mm512_set1_pd(xi), vy = _mm512_set1_pd(yi), vz = _mm512_set1_pd(zi);
    const __m512d one = _mm512_set1_pd(1.0);
    for (; j < n; j += 8) {
        __mmask8 m = (n - j >= 8) ? (__mmask8)0xff : (__mmask8)((1u << (n - j)) - 1u);
        __m512d dx = _mm512_sub_pd(_mm512_maskz_loadu_pd(m, px + j), vx);
        __m512d dy = _mm512_sub_pd(_mm512_maskz_loadu_pd(m, py + j), vy);
        __m512d dz = _mm512_sub_pd(_mm512_maskz_loadu_pd(m, pz + j), vz);
        __m512d mass = _mm512_maskz_loadu_pd(m, pm + j);     /* zero in unused lanes */
        __m512d r2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
        r2 = _mm512_mask_blend_pd(m, one, r2);                 /* keep unused lanes finite */
        __m512d inv = treesph_rsqrt_pd(r2);
        __m512d minv = _mm512_mul_pd(mass, inv);
        __m512d f = _mm512_mul_pd(minv, _mm512_mul_pd(inv, inv));
        vax = _mm512_fmadd_pd(f, dx, vax);
        vay = _mm512_fmadd_pd(f, dy, vay);
        vaz = _mm512_fmadd_pd(f, dz, vaz);
        vphi = _mm512_sub_pd(vphi, minv);
    }
    ax = _mm512_reduce_add_pd(vax);
    ay = _mm512_reduce_add_pd(vay);
    az = _mm512_reduce_add_pd(vaz);
    phi = _mm512_reduce_add_pd(vphi);
#else
    for (; j < n; j++) {
        double dx = px[j] - xi, dy = py[j] - yi, dz = pz[j] - zi;
        double r2 = dx * dx + dy * dy + dz * dz;
        double inv = 1.0 / sqrt(r2);
        double minv = pm[j] * inv;
        double f = minv * inv * inv;
        ax += f * dx;
        ay += f * dy;
        az += f * dz;
        phi -= minv;
    }
#endif
    out[0] += ax;
    out[1] += ay;
    out[2] += az;
    out[3] += phi;
}

/* cells: columns cx, cy, cz, mass, qxx, qxy, qxz, qyy, qyz, qzz, each at base + k * stride */
static inline void treesph_quadrupoles(const double *base, int64_t stride, int64_t n,
                                       double xi, double yi, double zi, double *out)
{
    const double *cx = base, *cy = base + stride, *cz = base + 2 * stride, *cm = base + 3 * stride;
    const double *qxx = base + 4 * stride, *qxy = base + 5 * stride, *qxz = base + 6 * stride;
    const double *qyy = base + 7 * stride, *qyz = base + 8 * stride, *qzz = base + 9 * stride;
    int64_t j = 0;
    double ax = 0.0, ay = 0.0, az = 0.0, phi = 0.0;
#if defined(__AVX512F__)
    __m512d vax = _mm512_setzero_pd(), vay = _mm512_setzero_pd(), vaz = _mm512_setzero_pd();
    __m512d vphi = _mm512_setzero_pd();
    const __m512d vx = _mm512_set1_pd(xi), vy = _mm512_set1_pd(yi), vz = _mm512_set1_pd(zi);
    const __m512d one = _mm512_set1_pd(1.0), half = _mm512_set1_pd(0.5), five_halves = _mm512_set1_pd(2.5);
    for (; j < n; j += 8) {
        __mmask8 m = (n - j >= 8) ? (__mmask8)0xff : (__mmask8)((1u << (n - j)) - 1u);
        __m512d dx = _mm512_sub_pd(vx, _mm512_maskz_loadu_pd(m, cx + j));
        __m512d dy = _mm512_sub_pd(vy, _mm512_maskz_loadu_pd(m, cy + j));
        __m512d dz = _mm512_sub_pd(vz, _mm512_maskz_loadu_pd(m, cz + j));
        __m512d mass = _mm512_maskz_loadu_pd(m, cm + j);
        __m512d r2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
        r2 = _mm512_mask_blend_pd(m, one, r2);
        __m512d inv = treesph_rsqrt_pd(r2);
        __m512d inv2 = _mm512_mul_pd(inv, inv);
        __m512d inv3 = _mm512_mul_pd(inv, inv2);
        __m512d inv5 = _mm512_mul_pd(inv3, inv2);
        __m512d a_xx = _mm512_maskz_loadu_pd(m, qxx + j), a_xy = _mm512_maskz_loadu_pd(m, qxy + j);
        __m512d a_xz = _mm512_maskz_loadu_pd(m, qxz + j), a_yy = _mm512_maskz_loadu_pd(m, qyy + j);
        __m512d a_yz = _mm512_maskz_loadu_pd(m, qyz + j), a_zz = _mm512_maskz_loadu_pd(m, qzz + j);
        __m512d qx = _mm512_fmadd_pd(a_xz, dz, _mm512_fmadd_pd(a_xy, dy, _mm512_mul_pd(a_xx, dx)));
        __m512d qy = _mm512_fmadd_pd(a_yz, dz, _mm512_fmadd_pd(a_yy, dy, _mm512_mul_pd(a_xy, dx)));
        __m512d qz = _mm512_fmadd_pd(a_zz, dz, _mm512_fmadd_pd(a_yz, dy, _mm512_mul_pd(a_xz, dx)));
        __m512d rqr = _mm512_fmadd_pd(dz, qz, _mm512_fmadd_pd(dy, qy, _mm512_mul_pd(dx, qx)));
        __m512d mono = _mm512_fmadd_pd(mass, inv3, _mm512_mul_pd(five_halves, _mm512_mul_pd(rqr, _mm512_mul_pd(inv5, inv2))));
        vax = _mm512_add_pd(vax, _mm512_fnmadd_pd(mono, dx, _mm512_mul_pd(qx, inv5)));
        vay = _mm512_add_pd(vay, _mm512_fnmadd_pd(mono, dy, _mm512_mul_pd(qy, inv5)));
        vaz = _mm512_add_pd(vaz, _mm512_fnmadd_pd(mono, dz, _mm512_mul_pd(qz, inv5)));
        vphi = _mm512_sub_pd(vphi, _mm512_fmadd_pd(mass, inv, _mm512_mul_pd(half, _mm512_mul_pd(rqr, inv5))));
    }
    ax = _mm512_reduce_add_pd(vax);
    ay = _mm512_reduce_add_pd(vay);
    az = _mm512_reduce_add_pd(vaz);
    phi = _mm512_reduce_add_pd(vphi);
#else
    for (; j < n; j++) {
        double dx = xi - cx[j], dy = yi - cy[j], dz = zi - cz[j];
        double r2 = dx * dx + dy * dy + dz * dz;
        double inv = 1.0 / sqrt(r2);
        double inv2 = inv * inv, inv3 = inv * inv2, inv5 = inv3 * inv2;
        double qx = qxx[j] * dx + qxy[j] * dy + qxz[j] * dz;
        double qy = qxy[j] * dx + qyy[j] * dy + qyz[j] * dz;
        double qz = qxz[j] * dx + qyz[j] * dy + qzz[j] * dz;
        double rqr = dx * qx + dy * qy + dz * qz;
        double mono = cm[j] * inv3 + 2.5 * rqr * inv5 * inv2;
        ax += qx * inv5 - mono * dx;
        ay += qy * inv5 - mono * dy;
        az += qz * inv5 - mono * dz;
        phi -= cm[j] * inv + 0.5 * rqr * inv5;
    }
#endif
    out[0] += ax;
    out[1] += ay;
    out[2] += az;
    out[3] += phi;
}
#endif
