"""Exact two-body motion about a point mass: the universal-variable Kepler drift.

`kepler_drift(pos, vel, centre, mu, dt, ...)` advances each particle's position
and velocity along its Kepler orbit about `centre` (G M = mu) for its own
interval dt[i], exactly up to round-off, for every orbit type alike (ellipse,
parabola, hyperbola, radial), in one pass over the particles.  It is the drift
of a Wisdom-Holman (1991) split: the hole's field is integrated exactly, the
self-gravity and pressure of the star act as kicks, so the orbit no longer sets
the time step.

Method (Danby 1992, ch. 6.9; Wisdom & Hernandez 2015): with r0 = |x0|,
eta0 = x0 . v0, zeta0 = mu - beta r0 and beta = 2 mu / r0 - v0^2 (mu / a, > 0 when
bound), the universal anomaly s solves Kepler's equation

    r0 s + eta0 G2(s) + zeta0 G3(s) = dt,     G_k(s) = s^k c_k(beta s^2),

c_k the Stumpff functions; its derivative is the new radius r = r0 + eta0 G1 +
zeta0 G2 > 0, so the equation is monotonic in s and a Newton iteration safeguarded
by bisection inside a bracket always converges.  Bound orbits first drop whole
periods from dt.  The Gauss f and g functions then give x = f x0 + g v0 and
v = f' x0 + g' v0 with f = 1 - mu G2 / r0, g = dt - mu G3, f' = -mu G1 / (r r0),
g' = 1 - mu G2 / r.
"""
import numpy as np
cimport numpy as cnp
from libc.math cimport sqrt, sin, cos, sinh, cosh, fabs, floor, M_PI
from libc.stdint cimport uint8_t

cnp.import_array()


cdef inline void _stumpff(double x, double* c0, double* c1, double* c2, double* c3) noexcept nogil:
    """Stumpff functions c0..c3 of x = beta s^2 (series for small |x|, closed forms otherwise)."""
    cdef double r, term
    cdef int k
    if fabs(x) < 0.1:
        # c_k(x) = sum_j (-x)^j / (2j + k)!
        c2[0] = 0.0
        c3[0] = 0.0
        term = 0.5             # 1 / 2!
        for k in range(12):
            c2[0] += term
            term *= -x / ((2 * k + 3) * (2 * k + 4))
        term = 1.0 / 6.0       # 1 / 3!
        for k in range(12):
            c3[0] += term
            term *= -x / ((2 * k + 4) * (2 * k + 5))
        c0[0] = 1.0 - x * c2[0]
        c1[0] = 1.0 - x * c3[0]
        return
    if x > 0.0:
        r = sqrt(x)
        c0[0] = cos(r)
        c1[0] = sin(r) / r
    else:
        r = sqrt(-x)
        c0[0] = cosh(r)
        c1[0] = sinh(r) / r
    c2[0] = (1.0 - c0[0]) / x
    c3[0] = (1.0 - c1[0]) / x


cdef inline double _kepler(double s, double r0, double eta0, double zeta0, double beta, double dt,
                           double* df, double* g1, double* g2, double* g3) noexcept nogil:
    """Kepler's equation at s (its value, and in df its derivative r(s) > 0)."""
    cdef double c0, c1, c2, c3
    _stumpff(beta * s * s, &c0, &c1, &c2, &c3)
    g1[0] = s * c1
    g2[0] = s * s * c2
    g3[0] = s * s * s * c3
    df[0] = r0 + eta0 * g1[0] + zeta0 * g2[0]
    return r0 * s + eta0 * g2[0] + zeta0 * g3[0] - dt


cdef inline int _solve(double r0, double eta0, double zeta0, double beta, double dt, double* s_out,
                       double* g1_out, double* g2_out, double* g3_out) noexcept nogil:
    """The universal anomaly s of Kepler's equation for the interval dt (>= 0); returns the number
    of iterations (-1 if it did not converge).  Newton's method safeguarded by bisection (Press et
    al.'s rtsafe): a step that would leave the bracket, or would not halve the previous one, is a
    bisection, so the far tail of a hyperbola converges as fast as a circle."""
    cdef double s, lo = 0.0, hi, f, df, g1, g2, g3, dx, dxold
    cdef int it
    # a bracket [0, hi] with f(hi) >= 0: the equation grows at least as r_min s
    hi = dt / r0
    if hi <= 0.0:
        hi = 1e-300
    for it in range(400):
        if _kepler(hi, r0, eta0, zeta0, beta, dt, &df, &g1, &g2, &g3) >= 0.0:
            break
        lo = hi
        hi *= 2.0
    s = dt / r0 if dt / r0 < hi else 0.5 * (lo + hi)
    dxold = hi - lo
    dx = dxold
    f = _kepler(s, r0, eta0, zeta0, beta, dt, &df, &g1, &g2, &g3)
    for it in range(200):
        if f > 0.0:
            hi = s
        elif f < 0.0:
            lo = s
        else:
            break
        if ((s - hi) * df - f) * ((s - lo) * df - f) > 0.0 or fabs(2.0 * f) > fabs(dxold * df):
            dxold = dx
            dx = 0.5 * (hi - lo)
            s = lo + dx
        else:
            dxold = dx
            dx = f / df
            s -= dx
        f = _kepler(s, r0, eta0, zeta0, beta, dt, &df, &g1, &g2, &g3)
        if fabs(dx) <= 1e-15 * fabs(s) or hi - lo <= 4e-16 * hi:
            break
    else:
        return -1
    s_out[0] = s
    g1_out[0] = g1
    g2_out[0] = g2
    g3_out[0] = g3
    return it + 1


def kepler_drift(double[:, ::1] pos, double[:, ::1] vel, const double[::1] centre, double mu,
                 const double[::1] dt, const uint8_t[::1] mask=None):
    """Advance pos and vel (n, 3, in place) along their Kepler orbits about `centre` (G M = mu) by
    dt[i] >= 0 each (only where mask[i], if given).  Returns the number of particles whose
    iteration did not converge (they are left where they were; 0 in practice)."""
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int a, iters
    cdef double x0, y0, z0, vx, vy, vz, r0, v2, eta0, beta, zeta0, t, period, s, g1, g2, g3
    cdef double r, f, g, fdot, gdot
    cdef Py_ssize_t failed = 0
    if vel.shape[0] != n or dt.shape[0] != n or (mask is not None and mask.shape[0] != n):
        raise ValueError("pos, vel, dt (and mask) must describe the same particles")
    if not mu > 0.0:
        raise ValueError(f"mu = G M must be > 0, got {mu}")
    with nogil:
        for i in range(n):
            if mask is not None and not mask[i]:
                continue
            t = dt[i]
            if t <= 0.0:
                continue
            x0 = pos[i, 0] - centre[0]
            y0 = pos[i, 1] - centre[1]
            z0 = pos[i, 2] - centre[2]
            vx = vel[i, 0]
            vy = vel[i, 1]
            vz = vel[i, 2]
            r0 = sqrt(x0 * x0 + y0 * y0 + z0 * z0)
            if r0 == 0.0:
                failed += 1
                continue
            v2 = vx * vx + vy * vy + vz * vz
            eta0 = x0 * vx + y0 * vy + z0 * vz
            beta = 2.0 * mu / r0 - v2
            zeta0 = mu - beta * r0
            if beta > 0.0:
                # a bound orbit returns to the same state after a period: drop whole periods
                period = 2.0 * M_PI * mu / (beta * sqrt(beta))
                if t > period:
                    t -= period * floor(t / period)
            iters = _solve(r0, eta0, zeta0, beta, t, &s, &g1, &g2, &g3)
            if iters < 0:
                failed += 1
                continue
            r = r0 + eta0 * g1 + zeta0 * g2
            f = 1.0 - mu * g2 / r0
            g = t - mu * g3
            fdot = -mu * g1 / (r * r0)
            gdot = 1.0 - mu * g2 / r
            pos[i, 0] = centre[0] + f * x0 + g * vx
            pos[i, 1] = centre[1] + f * y0 + g * vy
            pos[i, 2] = centre[2] + f * z0 + g * vz
            vel[i, 0] = fdot * x0 + gdot * vx
            vel[i, 1] = fdot * y0 + gdot * vy
            vel[i, 2] = fdot * z0 + gdot * vz
    return failed
