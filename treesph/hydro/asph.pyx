"""ASPH and tensor SPH pair loops: the loops of sph.pyx with an ellipsoidal kernel.

Each gas particle carries, besides its smoothing length h_i, a unimodular
metric tensor M_i (symmetric positive definite, det M = 1; the identity is
SPH).  The kernel is

    W(r, h_i, M_i) = sigma_d / h_i^d f(q),   q = sqrt(r^T M_i r) / h_i,

which is Owen et al.'s (1998, ApJS 116, 155, eq. 8) W(H r) with H = M^(1/2)/h:
only H^T H = M / h^2 enters, so the loops never take a square root of a
matrix.  Its gradient is

    grad_r W = sigma_d f'(q) / (h^(d+1) sqrt(r^T M r)) M r.

The shape is a state variable that the positions do not change, so Price's
(2012) variational derivation carries over with h alone tied to rho: the
density iteration, grad-h term and the three symmetrisations are those of
sph.pyx with this gradient vector in place of dW/dr e_ij (forces are no
longer along e_ij, so angular momentum is not conserved exactly, as Owen et
al. warned in the seed proceedings).  With M = I every sum equals SPH's.

The density pass also returns what the shape evolution needs: the velocity
gradient V_ab = dv_a/dx_b, corrected to be exact for linear velocity fields
(V = D K^-1, D_ab = sum m_j v_ij,a gW_b, K_ab = sum m_j x_ij,a gW_b), and the
neighbour moment S = sum f(q) r r^T / (r^T M r) / sum f(q): with G = M^(1/2),
G S G is the kernel-weighted moment of the neighbours' directions in the
normalised space eta = G r / h, which the nearest neighbours dominate; it is
isotropic when the ellipsoid matches the local particle spacing.

Owen's suppressed viscosity (seed proceedings, sec. 7: a pair-wise closing
time criterion, separate for the momentum and energy equations): a pair gets
the viscous force only if it closes `closing_momentum` times faster than the
resolved (linear) flow predicts, w_ij < k_m min(e . V_ij r_ij, 0), with V_ij
the mean of the two velocity gradients; the viscous heating only if it closes
`closing_energy` times faster.  A smooth (linear) compression - the gas
falling onto a pancake - then gets neither; a shock, whose jump the kernel
cannot resolve, gets both.  With k_e > k_m the momentum viscosity does work
that is not turned into heat, so total energy is not exactly conserved (Owen
et al. said the same of theirs); the loss is measured in the tests.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t, int32_t, uint8_t
from libc.math cimport sqrt, fabs

from treesph.hydro.kernels cimport kernel_f, kernel_norm, kernel_support
from treesph.hydro.pair_terms cimport conduction_speed, physical_approach, signal_velocity, viscous_pressure
from treesph.hydro.smoothing cimport h_step, pow_int
from treesph.tree.hot cimport min_image

cnp.import_array()

from treesph.hydro.kernel_table import KERNEL_IDS as KERNELS
SYMMETRISATIONS = {"variational": 0, "standard": 1, "owen": 2}


cdef inline double _metric_apply(const double* M, double x, double y, double z, double* out) noexcept nogil:
    """out = M r; returns r^T M r (M row-major 3 x 3, symmetric)."""
    out[0] = M[0] * x + M[1] * y + M[2] * z
    out[1] = M[3] * x + M[4] * y + M[5] * z
    out[2] = M[6] * x + M[7] * y + M[8] * z
    return x * out[0] + y * out[1] + z * out[2]


cdef inline double _det(const double* K, int dim) noexcept nogil:
    if dim == 1:
        return K[0]
    if dim == 2:
        return K[0] * K[4] - K[1] * K[3]
    return (K[0] * (K[4] * K[8] - K[5] * K[7]) - K[1] * (K[3] * K[8] - K[5] * K[6])
            + K[2] * (K[3] * K[7] - K[4] * K[6]))


cdef void _solve_gradient(const double* D, double* K, int dim, double scale, double* V) noexcept nogil:
    """V = D K^-1 on the leading dim x dim block (V zero elsewhere).  K is -rho Omega I for a
    well-sampled kernel; where |det K| falls below 1e-2 |scale|^d (a kernel whose neighbours
    nearly lie on a line or plane) the matrix is replaced by scale I, the plain SPH estimate."""
    cdef int a, b
    cdef double det
    cdef double inv[9]
    for a in range(9):
        V[a] = 0.0
        inv[a] = 0.0
    if not (fabs(_det(K, dim)) >= 1e-2 * fabs(pow_int(scale, dim))):
        for a in range(9):
            K[a] = scale if a % 4 == 0 else 0.0
    if dim == 1:
        if K[0] != 0.0:
            V[0] = D[0] / K[0]
        return
    if dim == 2:
        det = K[0] * K[4] - K[1] * K[3]
        if det == 0.0:
            return
        inv[0] = K[4] / det
        inv[1] = -K[1] / det
        inv[3] = -K[3] / det
        inv[4] = K[0] / det
    else:
        det = (K[0] * (K[4] * K[8] - K[5] * K[7]) - K[1] * (K[3] * K[8] - K[5] * K[6])
               + K[2] * (K[3] * K[7] - K[4] * K[6]))
        if det == 0.0:
            return
        inv[0] = (K[4] * K[8] - K[5] * K[7]) / det
        inv[1] = (K[2] * K[7] - K[1] * K[8]) / det
        inv[2] = (K[1] * K[5] - K[2] * K[4]) / det
        inv[3] = (K[5] * K[6] - K[3] * K[8]) / det
        inv[4] = (K[0] * K[8] - K[2] * K[6]) / det
        inv[5] = (K[2] * K[3] - K[0] * K[5]) / det
        inv[6] = (K[3] * K[7] - K[4] * K[6]) / det
        inv[7] = (K[1] * K[6] - K[0] * K[7]) / det
        inv[8] = (K[0] * K[4] - K[1] * K[3]) / det
    for a in range(dim):
        for b in range(dim):
            V[3 * a + b] = D[3 * a] * inv[b] + D[3 * a + 1] * inv[3 + b] + D[3 * a + 2] * inv[6 + b]


def density(const double[:, ::1] pos, const double[:, ::1] vel, const double[::1] mass,
            double[::1] h, const double[:, ::1] metric, const double[::1] stretch,
            const uint8_t[::1] active, const int64_t[::1] offsets, const int32_t[::1] index,
            const double[::1] list_radius, const double[::1] box, int dim, str kernel, double eta,
            double tolerance, int max_iterations,
            double[::1] rho, double[::1] omega, double[::1] div_v, double[:, ::1] curl_v,
            double[::1] neighbours, uint8_t[::1] converged,
            double[:, ::1] velocity_gradient, double[:, ::1] moment):
    """sph.density with the ellipsoidal kernel of metric (n, 9) (row-major 3 x 3, identity on
    unused axes); stretch (n,): the ellipsoid's longest semi-axis over h (1/sqrt of M's
    smallest eigenvalue), so the support R h stretch must fit in the list.  Also the corrected
    velocity gradient (n, 9) and the neighbour moment S (n, 9) of the active particles.  Returns how many need longer lists."""
    cdef bint want_curl = curl_v is not None
    cdef int kind = KERNELS[kernel]
    cdef double R = kernel_support(kind)
    cdef double sigma = kernel_norm(kind, dim)
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int64_t k, j
    cdef int it, a, b
    cdef double hi, lo, hh, rs, drs, hnew, dx, dy, dz, q2, sq, q, f, df
    cdef double inv_h, inv_hd, fac, dvx, dvy, dvz, gx, gy, gz, dv, cx, cy, cz, count, wsum
    cdef double Mr[3]
    cdef double D[9]
    cdef double K[9]
    cdef double S[9]
    cdef double V[9]
    cdef double d3[3]
    cdef double v3[3]
    cdef double g3[3]
    cdef const double* Mi
    cdef double Lx = box[0], Ly = box[1], Lz = box[2]
    cdef int64_t need_longer = 0
    cdef bint done
    if metric.shape[0] != n or metric.shape[1] != 9 or stretch.shape[0] != n:
        raise ValueError(f"metric must be (n, 9) and stretch (n,) for n = {n}")
    with nogil:
        for i in range(n):
            if not active[i] or converged[i]:
                continue
            Mi = &metric[i, 0]
            hh = h[i]
            lo = 0.0
            hi = 1e300
            done = False
            for it in range(max_iterations):
                if R * hh * stretch[i] > list_radius[i]:
                    break
                inv_h = 1.0 / hh
                inv_hd = pow_int(inv_h, dim)
                kernel_f(kind, dim, 0.0, &f, &df)
                rs = mass[i] * sigma * inv_hd * f
                drs = -mass[i] * sigma * inv_hd * inv_h * dim * f
                dv = 0.0
                cx = 0.0
                cy = 0.0
                cz = 0.0
                count = 0.0
                wsum = 0.0
                for a in range(9):
                    D[a] = 0.0
                    K[a] = 0.0
                    S[a] = 0.0
                for k in range(offsets[i], offsets[i + 1]):
                    j = index[k]
                    dx = min_image(pos[i, 0] - pos[j, 0], Lx)
                    dy = min_image(pos[i, 1] - pos[j, 1], Ly)
                    dz = min_image(pos[i, 2] - pos[j, 2], Lz)
                    q2 = _metric_apply(Mi, dx, dy, dz, Mr)
                    if q2 >= R * R * hh * hh:
                        continue
                    count += 1.0
                    sq = sqrt(q2)
                    q = sq * inv_h
                    kernel_f(kind, dim, q, &f, &df)
                    rs += mass[j] * sigma * inv_hd * f
                    drs -= mass[j] * sigma * inv_hd * inv_h * (dim * f + q * df)
                    if sq > 0.0:
                        fac = mass[j] * sigma * inv_hd * inv_h * df / sq
                        gx = fac * Mr[0]
                        gy = fac * Mr[1]
                        gz = fac * Mr[2]
                        dvx = vel[i, 0] - vel[j, 0]
                        dvy = vel[i, 1] - vel[j, 1]
                        dvz = vel[i, 2] - vel[j, 2]
                        dv += dvx * gx + dvy * gy + dvz * gz
                        cx += dvy * gz - dvz * gy
                        cy += dvz * gx - dvx * gz
                        cz += dvx * gy - dvy * gx
                        d3[0] = dx
                        d3[1] = dy
                        d3[2] = dz
                        v3[0] = dvx
                        v3[1] = dvy
                        v3[2] = dvz
                        g3[0] = gx
                        g3[1] = gy
                        g3[2] = gz
                        for a in range(3):
                            for b in range(3):
                                D[3 * a + b] += v3[a] * g3[b]
                                K[3 * a + b] += d3[a] * g3[b]
                                S[3 * a + b] += f * d3[a] * d3[b] / q2
                        wsum += f
                hnew = h_step(hh, rs, drs, mass[i], eta, dim, &lo, &hi)
                if fabs(hnew - hh) < tolerance * hh:
                    done = True
                    break
                hh = hnew
            h[i] = hh
            if not done:
                converged[i] = 0
                need_longer += 1
                continue
            converged[i] = 1
            rho[i] = rs
            omega[i] = 1.0 + hh / (dim * rs) * drs
            div_v[i] = -dv / (omega[i] * rs)
            if want_curl:              # only the Balsara factor reads it
                curl_v[i, 0] = cx / (omega[i] * rs)
                curl_v[i, 1] = cy / (omega[i] * rs)
                curl_v[i, 2] = cz / (omega[i] * rs)
            neighbours[i] = count
            _solve_gradient(D, K, dim, -rs * omega[i], V)
            for a in range(9):
                velocity_gradient[i, a] = V[a]
                moment[i, a] = S[a] / wsum if wsum > 0.0 else 0.0
    return need_longer


def forces(const double[:, ::1] pos, const double[:, ::1] vel, const double[::1] mass,
           const double[::1] h, const double[:, ::1] metric, const double[::1] rho, const double[::1] omega,
           const double[::1] pressure, const double[::1] sound_speed, const double[::1] u,
           const double[::1] alpha, const double[::1] balsara, const uint8_t[::1] active,
           const int64_t[::1] offsets, const int32_t[::1] index, const double[::1] box, int dim, str kernel,
           str symmetrisation, double alpha_u, double[:, ::1] acc, double[::1] du_dt, double[::1] v_signal,
           double scale_factor=1.0, double hubble=0.0, bint suppressed=False,
           const double[:, ::1] velocity_gradient=None, double closing_momentum=1.5, double closing_energy=3.0):
    """sph.forces with the ellipsoidal kernel (see the module docstring); pairs inside either
    particle's ellipsoid contribute; the acceleration is added to acc, as there.  suppressed: Owen's pair-wise viscosity criterion, which
    needs every particle's velocity_gradient (n, 9) (from the density pass)."""
    # no Balsara factor (no switch reads it): 1 for every pair
    cdef const double* bal = &balsara[0] if balsara is not None and balsara.shape[0] > 0 else NULL
    cdef int kind = KERNELS[kernel]
    cdef int form = SYMMETRISATIONS[symmetrisation]
    cdef double R = kernel_support(kind)
    cdef double sigma = kernel_norm(kind, dim)
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int64_t k, j
    cdef int a, b
    cdef double Lx = box[0], Ly = box[1], Lz = box[2]
    cdef double dx, dy, dz, r2, r, inv_r, q2i, q2j, f, df, ex, ey, ez, fi, fj, sq
    cdef double vx, vy, vz, w, pi_term, pj_term, de, ax, ay, az, du, vsig_max, vs
    cdef double rho_bar, visc, vsig_u, inv_hi, inv_hj, w_phys, vg, rg, w_lin, w_lin_phys
    cdef double gi[3]
    cdef double gj[3]
    cdef double gbar[3]
    cdef double fvec[3]
    cdef double e3[3]
    cdef double d3[3]
    cdef bint visc_momentum, visc_energy
    cdef const double* Vi
    cdef const double* Vj
    cdef double inv_a = 1.0 / scale_factor, inv_a2 = 1.0 / (scale_factor * scale_factor)
    cdef double hubble_a = hubble * scale_factor
    if metric.shape[0] != n or metric.shape[1] != 9:
        raise ValueError(f"metric must be (n, 9) for n = {n}")
    if suppressed and (velocity_gradient is None or velocity_gradient.shape[0] != n
                       or velocity_gradient.shape[1] != 9):
        raise ValueError("the suppressed viscosity needs velocity_gradient (n, 9)")
    with nogil:
        for i in range(n):
            if not active[i]:
                continue
            inv_hi = 1.0 / h[i]
            ax = 0.0
            ay = 0.0
            az = 0.0
            du = 0.0
            vsig_max = 0.0
            pi_term = pressure[i] / (omega[i] * rho[i] * rho[i])
            for k in range(offsets[i], offsets[i + 1]):
                j = index[k]
                if j == i:
                    continue
                dx = min_image(pos[i, 0] - pos[j, 0], Lx)
                dy = min_image(pos[i, 1] - pos[j, 1], Ly)
                dz = min_image(pos[i, 2] - pos[j, 2], Lz)
                r2 = dx * dx + dy * dy + dz * dz
                if r2 == 0.0:
                    continue
                inv_hj = 1.0 / h[j]
                # grad_i W(r_ij, h_i, M_i) and grad_i W(r_ij, h_j, M_j)
                q2i = _metric_apply(&metric[i, 0], dx, dy, dz, gi)
                q2j = _metric_apply(&metric[j, 0], dx, dy, dz, gj)
                fi = 0.0
                fj = 0.0
                if q2i < R * R * h[i] * h[i]:
                    sq = sqrt(q2i)
                    kernel_f(kind, dim, sq * inv_hi, &f, &df)
                    fi = sigma * pow_int(inv_hi, dim) * inv_hi * df / sq
                if q2j < R * R * h[j] * h[j]:
                    sq = sqrt(q2j)
                    kernel_f(kind, dim, sq * inv_hj, &f, &df)
                    fj = sigma * pow_int(inv_hj, dim) * inv_hj * df / sq
                if fi == 0.0 and fj == 0.0:
                    continue
                for a in range(3):
                    gi[a] *= fi
                    gj[a] *= fj
                    gbar[a] = 0.5 * (gi[a] + gj[a])
                r = sqrt(r2)
                inv_r = 1.0 / r
                ex = dx * inv_r
                ey = dy * inv_r
                ez = dz * inv_r
                vx = vel[i, 0] - vel[j, 0]
                vy = vel[i, 1] - vel[j, 1]
                vz = vel[i, 2] - vel[j, 2]
                w = vx * ex + vy * ey + vz * ez
                # fvec: acc_i += -m_j fvec; de adds to du_i/dt
                if form == 0:
                    pj_term = pressure[j] / (omega[j] * rho[j] * rho[j])
                    for a in range(3):
                        fvec[a] = pi_term * gi[a] + pj_term * gj[a]
                    de = pi_term * (vx * gi[0] + vy * gi[1] + vz * gi[2]) * inv_a2
                else:
                    if form == 1:
                        pj_term = pressure[i] / (rho[i] * rho[i]) + pressure[j] / (rho[j] * rho[j])
                    else:
                        pj_term = (pressure[i] + pressure[j]) / (rho[i] * rho[j])
                    for a in range(3):
                        fvec[a] = pj_term * gbar[a]
                    de = 0.5 * pj_term * (vx * gbar[0] + vy * gbar[1] + vz * gbar[2]) * inv_a2
                w_phys = physical_approach(w, inv_a, hubble_a, r)
                vs = signal_velocity(sound_speed[i], sound_speed[j], w_phys)
                if vs > vsig_max:
                    vsig_max = vs
                rho_bar = 0.5 * (rho[i] + rho[j])
                if w_phys < 0.0:
                    visc_momentum = True
                    visc_energy = True
                    if suppressed:
                        # the approach the resolved flow predicts: e . (V_i + V_j)/2 . r_ij
                        Vi = &velocity_gradient[i, 0]
                        Vj = &velocity_gradient[j, 0]
                        e3[0] = ex
                        e3[1] = ey
                        e3[2] = ez
                        d3[0] = dx
                        d3[1] = dy
                        d3[2] = dz
                        w_lin = 0.0
                        for a in range(3):
                            for b in range(3):
                                w_lin += 0.5 * (Vi[3 * a + b] + Vj[3 * a + b]) * e3[a] * d3[b]
                        w_lin_phys = physical_approach(w_lin, inv_a, hubble_a, r)
                        if w_lin_phys > 0.0:
                            w_lin_phys = 0.0
                        visc_momentum = w_phys < closing_momentum * w_lin_phys
                        visc_energy = w_phys < closing_energy * w_lin_phys
                    if visc_momentum:
                        visc = viscous_pressure(alpha[i], alpha[j], bal[i] if bal != NULL else 1.0,
                                            bal[j] if bal != NULL else 1.0, sound_speed[i],
                                                sound_speed[j], w_phys, rho_bar)
                        for a in range(3):
                            fvec[a] += visc * gbar[a]
                        if visc_energy:
                            # the physical approach along the mean gradient (Hubble flow included)
                            vg = vx * gbar[0] + vy * gbar[1] + vz * gbar[2]
                            rg = dx * gbar[0] + dy * gbar[1] + dz * gbar[2]
                            de += 0.5 * visc * (vg * inv_a + hubble_a * rg) * inv_a
                if alpha_u > 0.0:
                    vsig_u = conduction_speed(pressure[i], pressure[j], rho_bar)
                    de += (alpha_u * vsig_u * (u[i] - u[j]) * (gbar[0] * ex + gbar[1] * ey + gbar[2] * ez)
                           / rho_bar * inv_a)
                ax -= mass[j] * fvec[0]
                ay -= mass[j] * fvec[1]
                az -= mass[j] * fvec[2]
                du += mass[j] * de
            # added: the caller zeroes acc, and gravity may have added its part already
            acc[i, 0] += ax
            acc[i, 1] += ay
            acc[i, 2] += az
            du_dt[i] = du
            if vsig_max == 0.0:
                vsig_max = 2.0 * sound_speed[i]
            v_signal[i] = vsig_max
