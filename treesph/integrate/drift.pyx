"""The drift of a KDK step and the predictions at the new time, in one pass over the particles.

x += v_half D (wrapped on periodic axes), D the drift factor of the interval
(dt, or int dt / a^2 in comoving runs); v = v_half + a K_h + a_grav K_g and
u = u_half C + du/dt K_h for every particle, K_h and K_g its kick factors from
the middle of its current step to now (int dt and int dt / a; both dt in
Newtonian runs), C the exact adiabatic cooling of the expansion over the same
interval ((a_mid / a)^(3 (gamma - 1)); 1 in Newtonian runs); for inactive particles also rho *= exp(-div v D) and
h *= exp(div v D / d) (GADGET-2's drift of density and smoothing length).  With move = False
the positions (and v_half) were already advanced along their Kepler orbits about a point mass
(treesph/gravity/kepler.pyx: the drift of a Wisdom-Holman split), and only the predictions run.
"""
from libc.stdint cimport int64_t, uint8_t
from libc.math cimport exp, floor


def drift_and_predict(double[:, ::1] pos, double[:, ::1] vel, const double[:, ::1] vel_half,
                      const double[:, ::1] acc, const double[:, ::1] acc_grav, double[::1] u,
                      const double[::1] u_half, const double[::1] du_dt, double[::1] rho, double[::1] h,
                      const double[::1] div_v, const double[::1] kick_h, const double[::1] kick_g,
                      const double[::1] cooling,
                      const uint8_t[::1] active, double drift, const double[::1] box, int dim, bint hydro,
                      bint split_gravity, bint move=True, const int64_t[::1] t_begin=None,
                      const int64_t[::1] t_end=None, int64_t t_now=0, double tick=0.0):
    """kick_h, kick_g, cooling None (a Newtonian run): each particle's kick factor from the
    middle of its step to now is computed here, t_now tick - (t_begin + t_end) / 2 tick (the
    stepper's tau arithmetic, so the same numbers), and there is no cooling, instead of three
    arrays of N made per step."""
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int a
    cdef double g, L, kh, kg, e
    cdef bint newtonian = kick_h is None
    cdef double now = <double>t_now * tick
    if newtonian and (t_begin is None or t_end is None):
        raise ValueError("drift_and_predict: without kick factors it needs t_begin and t_end")
    if not newtonian and (kick_g is None or cooling is None):
        raise ValueError("drift_and_predict: kick_h needs kick_g and cooling")
    with nogil:
        for i in range(n):
            if newtonian:
                kh = now - (0.5 * <double>(t_begin[i] + t_end[i])) * tick
                kg = kh
            else:
                kh = kick_h[i]
                kg = kick_g[i]
            for a in range(3):
                if move:
                    pos[i, a] += vel_half[i, a] * drift
                    L = box[a]
                    if L > 0.0 and (pos[i, a] < 0.0 or pos[i, a] >= L):
                        pos[i, a] -= L * floor(pos[i, a] / L)
                        if pos[i, a] >= L:  # a tiny negative wraps to L in floating point
                            pos[i, a] = 0.0
                vel[i, a] = vel_half[i, a] + acc[i, a] * kh
                if split_gravity:
                    vel[i, a] += acc_grav[i, a] * kg
            if newtonian:
                u[i] = u_half[i] + du_dt[i] * kh
            else:
                u[i] = u_half[i] * cooling[i] + du_dt[i] * kh
            if hydro and not active[i]:
                # h *= exp(div v D / d), rho *= exp(-div v D) = its d-th power's inverse: one exp
                e = exp(div_v[i] * drift / dim)
                h[i] *= e
                rho[i] /= e * e * e if dim == 3 else (e * e if dim == 2 else e)
