/* Inner loop of the 3D short-range TreePM walk: one particle against the
 * group's far list (sources beyond every softening length, coordinates
 * already in the group's periodic frame, so no minimum image per pair).
 *
 * out[0..2] += sum m S_f(u) d / r^3, out[3] -= sum m S_p(u) / r, per unit G,
 * d = x_j - x_i, u = r / (2 r_s), S_f and S_p interpolated linearly in the
 * tables (step_inv entries per unit u).  Sources beyond r_cut contribute
 * nothing.  Written without branches so gcc vectorises it (with gathers for
 * the tables on AVX-512).
 */
#ifndef TREESPH_SHORTRANGE_H
#define TREESPH_SHORTRANGE_H
#include <math.h>
#include <stdint.h>

static inline void treesph_short_far3(const double *restrict px, const double *restrict py,
                                      const double *restrict pz, const double *restrict pm, int64_t n,
                                      double xi, double yi, double zi, double r_cut2, double inv_2rs,
                                      const double *restrict table_f, const double *restrict table_p,
                                      double step_inv, double *out)
{
    double ax = 0.0, ay = 0.0, az = 0.0, phi = 0.0;
    const double scale = inv_2rs * step_inv;
    for (int64_t j = 0; j < n; j++) {
        double dx = px[j] - xi, dy = py[j] - yi, dz = pz[j] - zi;
        double r2 = dx * dx + dy * dy + dz * dz;
        int inside = r2 < r_cut2;
        double r2s = inside ? r2 : r_cut2;
        double rinv = 1.0 / sqrt(r2s);
        double x = r2s * rinv * scale;
        int k = (int)x;
        double frac = x - (double)k;
        double sf = table_f[k] + frac * (table_f[k + 1] - table_f[k]);
        double sp = table_p[k] + frac * (table_p[k + 1] - table_p[k]);
        double w = inside ? pm[j] : 0.0;
        double wr = w * rinv;
        double f = wr * rinv * rinv * sf;
        ax += f * dx;
        ay += f * dy;
        az += f * dz;
        phi -= wr * sp;
    }
    out[0] += ax;
    out[1] += ay;
    out[2] += az;
    out[3] += phi;
}
#endif
