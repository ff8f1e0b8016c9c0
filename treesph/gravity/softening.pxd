# Spline-kernel gravitational softening as in GADGET-2 (Springel 2005, eq. 4;
# forcetree.c): the potential of a point mass smoothed with the M4 cubic-spline
# kernel of support h.  Exactly Newtonian for r >= h.  Users give the
# Plummer-equivalent softening eps; h = 2.8 eps (same central potential -1/eps).
# The constants below are the exact fractions of the enclosed-mass integrals of
# the 3D M4 kernel (e.g. 32/3 - 192/5 u^2 + 32 u^3 for u < 1/2).


cdef inline void spline_softened(double r2, double h, double* force_over_r, double* potential) noexcept nogil:
    """Per unit mass and G: acceleration = -force_over_r * (x_i - x_j), potential (negative).

    For r >= h (or h == 0) this is Newton: force_over_r = 1/r^3, potential = -1/r.
    Callers skip r == 0 with h == 0 (coincident unsoftened particles).
    """
    cdef double r, u, u2, hinv, hinv3
    if r2 >= h * h:
        r = r2 ** 0.5
        force_over_r[0] = 1.0 / (r2 * r)
        potential[0] = -1.0 / r
        return
    hinv = 1.0 / h
    hinv3 = hinv * hinv * hinv
    r = r2 ** 0.5
    u = r * hinv
    u2 = u * u
    if u < 0.5:
        force_over_r[0] = hinv3 * (32.0 / 3.0 + u2 * (32.0 * u - 192.0 / 5.0))
        potential[0] = hinv * (-14.0 / 5.0 + u2 * (16.0 / 3.0 + u2 * (32.0 / 5.0 * u - 48.0 / 5.0)))
    else:
        force_over_r[0] = hinv3 * (64.0 / 3.0 - 48.0 * u + 192.0 / 5.0 * u2 - 32.0 / 3.0 * u2 * u
                                   - 1.0 / 15.0 / (u2 * u))
        potential[0] = hinv * (-16.0 / 5.0 + 1.0 / (15.0 * u)
                               + u2 * (32.0 / 3.0 + u * (-16.0 + u * (48.0 / 5.0 - 32.0 / 15.0 * u))))
