/* One row of a large kernel sampled at the pixel centres (treesph/render/pixels.pyx).

   In C for what Cython cannot say: `restrict` (the row written and the tables read do not
   overlap) and a 32-bit table index.  With the branch-free table below the loop runs 1.4x faster
   than it did in Cython (measured here: 19.4 s -> 13.7 s for 10^6 kernels 25 pixels in radius,
   before the pyramid took most of the samples away). */
#ifndef TREESPH_RENDER_ROW_H
#define TREESPH_RENDER_ROW_H

/* row[a] += scale * F(s^2) for a = a0..a1, s^2 = (x0 + a step)^2 + dy2 (support radii), F linear in
   the table value[i] (+ slope[i] per unit fraction) of m cells over s^2 in [0, 1].  The tables hold
   m + 1 entries with value[m] = slope[m] = 0, so a pixel outside the support (s^2 >= 1, clamped to
   the last entry) adds nothing and the loop needs no branch.  Returns the sum of the F added (the
   caller's check of the kernel's lattice sum against its integral). */
static inline double sample_row(double *restrict row, const double *restrict value, const double *restrict slope,
                                int m, long a0, long a1, double x0, double step, double dy2, double scale)
{
    const double cells = (double)m;
    double total = 0.0;
    for (long a = a0; a <= a1; a++) {
        const double dx = x0 + (double)a * step;
        double t = (dx * dx + dy2) * cells;
        t = t < cells ? t : cells;
        const int i = (int)t;
        const double f = value[i] + (t - (double)i) * slope[i];
        row[a] += scale * f;
        total += f;
    }
    return total;
}

/* fine[j][i] += the cubic (four-point Lagrange) interpolation of coarse (ny_c x nx_c) at fine pixel
   (i, j)'s centre.  The coarse pixels are twice as large and the coarse image has a margin of two
   pixels beyond the fine one on every side (its lower-left corner two coarse pixels below and left
   of the fine one's, ny_c >= (ny_f + 1) / 2 + 4), so the interpolation needs no edge rule.  A fine
   centre lies a quarter of a coarse pixel from its parent's: the weights on the coarse centres at
   -2, -1, 0, +1 from the parent are (-5, 35, 105, -7) / 128 for an even fine pixel (mirrored for an
   odd one).  Per axis they add up to 2 over the fine pixels each coarse pixel reaches, so every
   coarse pixel hands its value times four fine pixels' area to the fine grid (what lands outside
   the fine image is the mass outside it): the prolongation keeps the mass.  Its error is of fourth
   order in coarse pixel / H: 3e-3 of an isolated M4 kernel's peak at 8 coarse pixels in radius
   (bilinear weights: 3e-2).  The negative weights leave a fringe just outside a kernel's support,
   down to -4e-4 of its peak.  `line` is scratch for nx_c values. */
static inline void prolong(double *restrict fine, long ny_f, long nx_f, const double *restrict coarse, long ny_c,
                           long nx_c, double *restrict line)
{
    static const double even[4] = {-5.0 / 128.0, 35.0 / 128.0, 105.0 / 128.0, -7.0 / 128.0};
    static const double odd[4] = {-7.0 / 128.0, 105.0 / 128.0, 35.0 / 128.0, -5.0 / 128.0};
    (void)ny_c;
    for (long j = 0; j < ny_f; j++) {
        /* the parent row is j / 2 + 2 (the margin); the four rows start two (even j) or one (odd j)
           before it */
        const long first = j / 2 + ((j % 2 == 0) ? 0 : 1);
        const double *weights_y = (j % 2 == 0) ? even : odd;
        const double *r0 = coarse + first * nx_c, *r1 = r0 + nx_c, *r2 = r1 + nx_c, *r3 = r2 + nx_c;
        for (long c = 0; c < nx_c; c++)
            line[c] = weights_y[0] * r0[c] + weights_y[1] * r1[c] + weights_y[2] * r2[c] + weights_y[3] * r3[c];
        double *out = fine + j * nx_f;
        for (long i = 0; i < nx_f; i += 2) {
            const double *l = line + i / 2;
            out[i] += even[0] * l[0] + even[1] * l[1] + even[2] * l[2] + even[3] * l[3];
            if (i + 1 < nx_f)
                out[i + 1] += odd[0] * l[1] + odd[1] * l[2] + odd[2] * l[3] + odd[3] * l[4];
        }
    }
}

#endif
