# Pieces the SPH and ASPH pair loops share: integer powers and one step of the smoothing-length
# iteration h = eta (m / rho)^(1/d) (Price 2012, sec. 2.3).

cdef inline double pow_int(double x, int d) noexcept nogil:
    if d == 1:
        return x
    if d == 2:
        return x * x
    return x * x * x


cdef inline double h_step(double h, double rho_sum, double drho_dh, double mass, double eta, int dim,
                          double* lo, double* hi) noexcept nogil:
    """The next h: Newton-Raphson on f(h) = rho_sum(h) - m (eta/h)^d, bisection inside the
    bracket [lo, hi] (updated here) whenever the Newton step leaves it, doubling the volume
    while no upper bound is known."""
    cdef double rh = mass * pow_int(eta / h, dim)
    cdef double F = rho_sum - rh
    cdef double dF = drho_dh + dim * rh / h
    cdef double hnew
    if F < 0.0:
        lo[0] = h
    else:
        hi[0] = h
    hnew = h - F / dF if dF > 0.0 else -1.0
    if not (hnew > lo[0] and hnew < hi[0]):
        hnew = h * 2.0 ** (1.0 / dim) if hi[0] >= 1e300 else 0.5 * (lo[0] + hi[0])
    return hnew
