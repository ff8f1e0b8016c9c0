"""The drift of a KDK step and the predictions at the new time, in one pass over the particles.

x += v_half dt (wrapped on periodic axes); v = v_half + a (t - t_mid) and
u = u_half + du/dt (t - t_mid) for every particle (t_mid the middle of its
current step); for inactive particles also rho *= exp(-div v dt) and
h *= exp(div v dt / d) (GADGET-2's drift of density and smoothing length).
"""
from libc.stdint cimport int64_t, uint8_t
from libc.math cimport exp, floor


def drift_and_predict(double[:, ::1] pos, double[:, ::1] vel, const double[:, ::1] vel_half,
                      const double[:, ::1] acc, double[::1] u, const double[::1] u_half,
                      const double[::1] du_dt, double[::1] rho, double[::1] h, const double[::1] div_v,
                      const int64_t[::1] t_begin, const int64_t[::1] t_end, const uint8_t[::1] active,
                      int64_t t_now, double tick, double dt, const double[::1] box, int dim, bint hydro):
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int a
    cdef double lag, g, L
    with nogil:
        for i in range(n):
            lag = (t_now - 0.5 * (t_begin[i] + t_end[i])) * tick
            for a in range(3):
                pos[i, a] += vel_half[i, a] * dt
                L = box[a]
                if L > 0.0 and (pos[i, a] < 0.0 or pos[i, a] >= L):
                    pos[i, a] -= L * floor(pos[i, a] / L)
                    if pos[i, a] >= L:  # a tiny negative wraps to L in floating point
                        pos[i, a] = 0.0
                vel[i, a] = vel_half[i, a] + acc[i, a] * lag
            u[i] = u_half[i] + du_dt[i] * lag
            if hydro and not active[i]:
                g = div_v[i] * dt
                rho[i] *= exp(-g)
                h[i] *= exp(g / dim)
