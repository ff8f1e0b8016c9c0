"""SPH pair loops: density with adaptive smoothing length, and the force pass.

Both run over the tree's neighbour lists (CSR, key order, int32 indices) for
the active particles only; every array is in key order, positions padded to
three components.  Formulas follow Price (2012, J. Comput. Phys. 231, 759),
"Smoothed particle hydrodynamics and magnetohydrodynamics":

density      rho_i = sum_j m_j W(r_ij, h_i),  h_i = eta (m_i / rho_i)^(1/d)   (eqs. 10, 13)
grad-h       Omega_i = 1 - dh/drho sum_j m_j dW_ij/dh_i                        (eq. 27)
momentum     dv_i/dt = -sum_j m_j [P_i/(Omega_i rho_i^2) grad W_ij(h_i)
                                   + P_j/(Omega_j rho_j^2) grad W_ij(h_j)]   (eq. 35)
energy       du_i/dt = P_i/(Omega_i rho_i^2) sum_j m_j v_ij . grad W_ij(h_i)   (eq. 36)

Other symmetrisations (as Owen's and Swegle's codes allowed, seed proceedings):
"standard" (P_i/rho_i^2 + P_j/rho_j^2) and "owen" (P_i + P_j)/(rho_i rho_j),
both with the mean kernel gradient; energy equations chosen so total energy is
conserved pair by pair.  "difference": Monaghan & Morris's pressure-difference form
dv_i/dt = -sum_j m_j (P_j - P_i)/(rho_i rho_j) grad W_ij, du_i/dt = P_i/rho_i^2 sum_j
m_j v_ij . grad W_ij (mean gradient): blind to a uniform background pressure, so
stable under tension, but it conserves neither momentum nor energy exactly.

Fixed smoothing (fixed_h): rho_i = sum_j m_j W(r_ij, h_i) at the stored h, Omega = 1
(the dispersion analyses of the seed proceedings assume constant h).

Artificial viscosity (Monaghan 1997, signal velocity form) for approaching
pairs, w_ij = v_ij . r_ij / |r_ij| < 0:
    v_sig = (c_i + c_j)/2 - 2 w_ij      (beta = 2 alpha)
    Pi_ij = -alpha_ij v_sig w_ij / rho_ij,  alpha_ij = (alpha_i + alpha_j)/2 * (f_i + f_j)/2
with f the Balsara (1995) factor (1 when the switch is off).  Artificial
conductivity (Price 2008): du_i/dt += sum_j m_j alpha_u v_u (u_i - u_j) F_ij / rho_ij,
v_u = sqrt(|P_i - P_j| / rho_ij) (or the approach speed, or their mean: pair_terms.pxd),
F_ij = mean of dW/dr; alpha_u a constant, or each particle's own (the pair's mean) when
the conductivity switch evolves it.  The switch reads the Laplacian of u from the density
pass (Brookshaw 1985): lap u_i = 2/rho_i sum_j m_j (u_i - u_j) (dW/dr)(h_i) / r_ij.

Conservative smoothing (Hicks, Swegle & Attaway, seed proceedings; Guenther et al. 1994),
in rate form over every pair, approaching or not:
    dv_i/dt += sum_j m_j k_ij (v_j - v_i),   du_i/dt += sum_j m_j [k_ij |v_ij|^2 / 2 + k'_ij (u_j - u_i)]
    k_ij = c_v v_ij^sig W_ij / (h_ij rho_ij),  v^sig = (c_i + c_j)/2 + |v_ij|,  W_ij the mean kernel
(k' with c_u): per step (dt = C h / v_sig, v_sig ~ 2 c) a fraction ~ c C / 2 x sum_j m_j W_ij /
rho_ij ~ 0.1 c (M4, eta = 1.2, C = 0.3; the sum excludes the particle itself, ~0.7) of each
particle's difference from its neighbours' mean, exchanged pair-wise, so momentum and total
energy (the momentum smoothing's kinetic-energy loss is heat) are conserved exactly.
Hicks's "full-blown" 0.25 per step is c ~ 2.4.  Not for comoving runs (canonical momenta).  Specific volume is not smoothed:
the summation density has no separate volume to smooth.

Artificial stress (Monaghan 2000, J. Comput. Phys. 159, 290, the fluid form): the
pressure term of the momentum equation gains R_ij f_ij^n, R_ij = R_i + R_j,
R_i = eps |P_i| / rho_i^2 where P_i < 0 (else 0), f_ij = W(r_ij) / W(dp) with dp the
mean particle spacing, h / eta (so f counts how much closer than the mean spacing a pair
is; n = 4): a short-range repulsion that acts only in tension and only on pairs closer
than the lattice spacing, where the tensile instability clumps them.  Energy gets the
same term, so the pair still conserves energy.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int64_t, int32_t, uint8_t
from libc.math cimport sqrt, fabs, pow
from libc.stdlib cimport malloc, free
from posix.stdlib cimport posix_memalign

from treesph.hydro.kernels cimport kernel_f, kernel_norm, kernel_pair, kernel_support
from treesph.hydro.pair_terms cimport conduction_signal, physical_approach, signal_velocity, viscous_pressure
from treesph.hydro.smoothing cimport h_step, pow_int
from treesph.tree.hot cimport min_image

cnp.import_array()

from treesph.hydro.kernel_table import KERNEL_IDS as KERNELS
SYMMETRISATIONS = {"variational": 0, "standard": 1, "owen": 2, "difference": 3}


def support_factor(str kernel):
    """Support radius in units of h."""
    return kernel_support(KERNELS[kernel])


def evaluate_kernel(str kernel, int dim, q, double h=1.0):
    """W(q h, h) and dW/dr for an array of q (tests, plots)."""
    cdef int kind = KERNELS[kernel]
    cdef double[::1] qq = np.ascontiguousarray(q, dtype=np.float64).ravel()
    w = np.empty(qq.shape[0])
    dw = np.empty(qq.shape[0])
    cdef double[::1] wv = w
    cdef double[::1] dwv = dw
    cdef double f, df, norm = kernel_norm(kind, dim) / h ** dim
    cdef Py_ssize_t k
    for k in range(qq.shape[0]):
        kernel_f(kind, dim, qq[k], &f, &df)
        wv[k] = norm * f
        dwv[k] = norm * df / h
    return w, dw


def ideal_gas_eos(const double[::1] rho, const double[::1] u, double[::1] pressure, double[::1] sound_speed,
                  const uint8_t[::1] mask, bint where, double gamma):
    """P = (gamma - 1) rho u and c = sqrt(gamma (gamma - 1) max(u, 0)) (eos.IdealGas, the same
    arithmetic) of the particles with mask == where, in one pass: after each drift the inactive
    particles' predictions need it, and numpy would gather and scatter N-long masked copies."""
    cdef Py_ssize_t n = rho.shape[0], i
    cdef double gm1 = gamma - 1.0, gg = gamma * (gamma - 1.0)
    if u.shape[0] != n or pressure.shape[0] != n or sound_speed.shape[0] != n or mask.shape[0] != n:
        raise ValueError("ideal_gas_eos: rho, u, pressure, sound_speed and mask must have the same length")
    with nogil:
        for i in range(n):
            if (mask[i] != 0) == where:
                pressure[i] = gm1 * rho[i] * u[i]
                # (as np.maximum: a NaN u stays NaN, for the run's NaN check to name)
                sound_speed[i] = sqrt(gg * (0.0 if u[i] < 0.0 else u[i]))


def density(const double[:, ::1] pos, const double[:, ::1] vel, const double[::1] mass,
            double[::1] h, const uint8_t[::1] active, const int64_t[::1] offsets, const int32_t[::1] index,
            const double[::1] list_radius, const double[::1] box, int dim, str kernel, double eta,
            double tolerance, int max_iterations,
            double[::1] rho, double[::1] omega, double[::1] div_v, double[:, ::1] curl_v,
            double[::1] neighbours, uint8_t[::1] converged, bint fixed_h=False,
            const double[::1] u=None, const double[::1] alpha=None, double[::1] laplace_u=None,
            double[::1] alpha_neighbour_max=None):
    """Solve h_i = eta (m_i/rho_i)^(1/d) with rho_i by summation, for active, unconverged i.

    Newton-Raphson on f(h) = rho_sum(h) - m (eta/h)^d, with bisection inside
    the bracket whenever a Newton step leaves it.  A particle whose support
    R h outgrows its neighbour list (`list_radius`) stops with converged = 0
    and is handed back for a longer list; converged = 1 when |dh|/h < tolerance.
    Then rho, Omega, div v, curl v (when curl_v is given: the Balsara factor's input)
    and the neighbour count at the final h, and, when
    laplace_u is given (the conductivity switch), the Laplacian of u and the largest alpha
    among the neighbours and itself (the switch's viscous limiter).
    Returns the number of particles that need a longer list.
    """
    cdef bint want_curl = curl_v is not None
    cdef int kind = KERNELS[kernel]
    cdef double R = kernel_support(kind)
    cdef double sigma = kernel_norm(kind, dim)
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int64_t k, j
    cdef int it
    cdef double hi, lo, hh, Hs, H2, rs, drs, hnew, dx, dy, dz, r2, r, q, f, df, w, dwdh
    cdef double inv_h, inv_hd, norm_d, fac, dvx, dvy, dvz, gx, gy, gz, dv, cx, cy, cz, count
    cdef double Lx = box[0], Ly = box[1], Lz = box[2]
    cdef int64_t need_longer = 0
    cdef bint done
    cdef bint switches = laplace_u is not None
    cdef double lap, amax
    if switches and (u is None or alpha is None or alpha_neighbour_max is None):
        raise ValueError("the conductivity switch's density pass needs u, alpha, laplace_u and alpha_neighbour_max")
    # the separations of a list's pairs within its radius, computed once per particle: the h
    # iteration then evaluates kernels only, and the velocity gradients wait for the final h
    # (the same sums as one pass per iteration, to round-off: the iteration also adds the exact
    # zeros of pairs beyond the support, and the compiler may vectorise the buffer's loop)
    cdef int64_t longest = 0, nb, b
    for i in range(n):
        if active[i] and not converged[i] and offsets[i + 1] - offsets[i] > longest:
            longest = offsets[i + 1] - offsets[i]
    # each column 64-byte aligned (posix_memalign, a stride of whole cache lines): the vectorised
    # sums over a column then start aligned whatever the list lengths, so their order of summation
    # -- and the round-off -- does not depend on where malloc put the buffer or on how long the
    # longest list of this call was (streamed chunks give the same results as whole lists)
    cdef int64_t stride = (longest + 8) & ~(<int64_t>7)
    cdef void* block = NULL
    cdef double* sep = NULL
    if posix_memalign(&block, 64, 5 * stride * sizeof(double)) == 0:
        sep = <double*>block
    cdef int64_t* pair = <int64_t*>malloc((longest + 1) * sizeof(int64_t))
    if sep == NULL or pair == NULL:
        free(sep)
        free(pair)
        raise MemoryError("SPH density: out of memory for a neighbour list's separations")
    cdef double* sep_x = sep
    cdef double* sep_y = sep + stride
    cdef double* sep_z = sep + 2 * stride
    cdef double* sep_r2 = sep + 3 * stride
    cdef double* sep_m = sep + 4 * stride
    cdef double L2
    with nogil:
        for i in range(n):
            if not active[i] or converged[i]:
                continue
            L2 = list_radius[i] * list_radius[i]
            nb = 0
            for k in range(offsets[i], offsets[i + 1]):
                j = index[k]
                dx = min_image(pos[i, 0] - pos[j, 0], Lx)
                dy = min_image(pos[i, 1] - pos[j, 1], Ly)
                dz = min_image(pos[i, 2] - pos[j, 2], Lz)
                r2 = dx * dx + dy * dy + dz * dz
                # beyond the list radius no h of this round reaches (R h <= list_radius)
                if r2 >= L2:
                    continue
                sep_x[nb] = dx
                sep_y[nb] = dy
                sep_z[nb] = dz
                sep_r2[nb] = r2
                sep_m[nb] = mass[j]
                pair[nb] = j
                nb += 1
            hh = h[i]
            lo = 0.0
            hi = 1e300
            done = False
            for it in range(max_iterations):
                Hs = R * hh
                if Hs > list_radius[i]:
                    break
                # every sum at this h; if the Newton step from it is below the
                # tolerance, h and these sums are kept together (Price 2012, sec. 2.3)
                H2 = Hs * Hs
                inv_h = 1.0 / hh
                inv_hd = pow_int(inv_h, dim)
                kernel_f(kind, dim, 0.0, &f, &df)
                rs = mass[i] * sigma * inv_hd * f
                drs = -mass[i] * sigma * inv_hd * inv_h * dim * f
                for b in range(nb):
                    # no test against the support: the kernel is 0 beyond it (a branch here
                    # would mispredict for a third of the list)
                    r = sqrt(sep_r2[b])
                    q = r * inv_h
                    kernel_pair(kind, dim, q, &f, &df)
                    rs += sep_m[b] * sigma * inv_hd * f
                    # dW/dh = -(sigma / h^(d+1)) (d f + q df/dq)
                    drs -= sep_m[b] * sigma * inv_hd * inv_h * (dim * f + q * df)
                if fixed_h:
                    done = True
                    break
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
            # the velocity gradients (and the switch's sums) at the final h
            H2 = (R * hh) * (R * hh)
            inv_h = 1.0 / hh
            inv_hd = pow_int(inv_h, dim)
            dv = 0.0
            cx = 0.0
            cy = 0.0
            cz = 0.0
            count = 0.0
            lap = 0.0
            amax = 0.0
            for b in range(nb):
                if sep_r2[b] >= H2:
                    continue
                count += 1.0
                r = sqrt(sep_r2[b])
                if r > 0.0:
                    j = pair[b]
                    kernel_pair(kind, dim, r * inv_h, &f, &df)
                    # grad_i W = (x_ij / r) dW/dr, dW/dr = sigma df / h^(d+1)
                    fac = sep_m[b] * sigma * inv_hd * inv_h * df / r
                    gx = fac * sep_x[b]
                    gy = fac * sep_y[b]
                    gz = fac * sep_z[b]
                    dvx = vel[i, 0] - vel[j, 0]
                    dvy = vel[i, 1] - vel[j, 1]
                    dvz = vel[i, 2] - vel[j, 2]
                    dv += dvx * gx + dvy * gy + dvz * gz
                    cx += dvy * gz - dvz * gy
                    cy += dvz * gx - dvx * gz
                    cz += dvx * gy - dvy * gx
                    if switches:
                        lap += fac * (u[i] - u[j])
                        if alpha[j] > amax:
                            amax = alpha[j]
            converged[i] = 1
            rho[i] = rs
            omega[i] = 1.0 if fixed_h else 1.0 + hh / (dim * rs) * drs
            # div v = -1/(Omega rho) sum m_j v_ij . grad_i W_ij(h_i)  (Price 2012, eq. 47)
            div_v[i] = -dv / (omega[i] * rs)
            # curl v = +1/(Omega rho) sum m_j v_ij x grad_i W_ij(h_i): the antisymmetric
            # part of the same gradient estimate, d_a v_b = -1/(Omega rho) sum m_j v_ij,b d_a W
            if want_curl:              # only the Balsara factor reads it
                curl_v[i, 0] = cx / (omega[i] * rs)
                curl_v[i, 1] = cy / (omega[i] * rs)
                curl_v[i, 2] = cz / (omega[i] * rs)
            neighbours[i] = count
            if switches:
                laplace_u[i] = 2.0 * lap / rs
                alpha_neighbour_max[i] = amax if amax > alpha[i] else alpha[i]
    free(sep)
    free(pair)
    return need_longer


def forces(const double[:, ::1] pos, const double[:, ::1] vel, const double[::1] mass,
           const double[::1] h, const double[::1] rho, const double[::1] omega, const double[::1] pressure,
           const double[::1] sound_speed, const double[::1] u, const double[::1] alpha,
           const double[::1] balsara, const uint8_t[::1] active, const int64_t[::1] offsets,
           const int32_t[::1] index, const double[::1] box, int dim, str kernel, str symmetrisation,
           double alpha_u, double[:, ::1] acc, double[::1] du_dt, double[::1] v_signal,
           double scale_factor=1.0, double hubble=0.0, double smooth_momentum=0.0, double smooth_energy=0.0,
           double stress_epsilon=0.0, double stress_exponent=4.0, double eta=1.2,
           const double[::1] alpha_u_particle=None, int conduction_mode=0):
    """Hydrodynamic accelerations, du/dt and the largest signal velocity of each active particle.

    Pairs with |r_ij| < max(R h_i, R h_j) contribute; the neighbour lists must
    hold them (symmetric search).  balsara None: no Balsara factor (1 for every
    pair).  The hydrodynamic acceleration is added to acc
    (zero it first; gravity may be there already); du_dt and v_signal are
    overwritten.  Active particles only.

    Comoving runs (scale_factor a, hubble H): positions and densities comoving,
    `vel` the canonical momenta p = a^2 dx/dt, pressures P = (gamma-1) rho u
    with comoving rho.  The pressure force needs no factor of a (it is then the
    physical (1/rho) grad P per unit comoving length, the kick dp/dt); the
    pressure work takes the comoving velocity p/a^2; the viscosity sees the
    physical approach speed w = (p_ij . e)/a + H a r_ij (Hubble flow included,
    as GADGET-2 does) and its heating and the conductivity get 1/a (physical
    gradient over physical density).  a = 1, H = 0 is the Newtonian case.

    Conductivity: alpha_u constant, or alpha_u_particle (each particle's, the conductivity
    switch); conduction_mode picks the signal speed (pair_terms.conduction_signal).
    """
    # no Balsara factor (no switch reads it): 1 for every pair
    cdef const double* bal = &balsara[0] if balsara is not None and balsara.shape[0] > 0 else NULL
    cdef int kind = KERNELS[kernel]
    cdef int form = SYMMETRISATIONS[symmetrisation]
    cdef double R = kernel_support(kind)
    cdef double sigma = kernel_norm(kind, dim)
    cdef Py_ssize_t n = pos.shape[0], i
    cdef int64_t k, j
    cdef double Lx = box[0], Ly = box[1], Lz = box[2]
    cdef double Hi, Hj, dx, dy, dz, r2, r, inv_r, q, f, df, dWi, dWj, dWbar, ex, ey, ez
    cdef double vx, vy, vz, w, pi_term, pj_term, fpair, de, ax, ay, az, du, vsig_max, vs
    cdef double rho_bar, visc, vsig_u, hmax, inv_hi, inv_hj, Hmax, w_phys
    cdef double stress_j, grad_i, half_w_i
    cdef double Wbar, kappa, v2, smooth_x, smooth_y, smooth_z, fbar, f_dp, f_dp_inv, stress_i, stress_ij
    cdef bint smoothing = smooth_momentum > 0.0 or smooth_energy > 0.0
    cdef bint stress = stress_epsilon > 0.0
    kernel_f(kind, dim, 1.0 / eta, &f_dp, &df)
    f_dp_inv = 1.0 / f_dp if f_dp > 0.0 else 0.0
    cdef double inv_a = 1.0 / scale_factor, inv_a2 = 1.0 / (scale_factor * scale_factor)
    cdef double hubble_a = hubble * scale_factor
    cdef bint cond_switch = alpha_u_particle is not None
    cdef bint conduct = alpha_u > 0.0 or cond_switch
    cdef double alpha_u_ij = alpha_u
    with nogil:
        for i in range(n):
            if not active[i]:
                continue
            Hi = R * h[i]
            inv_hi = 1.0 / h[i]
            # i's factors of dW/dr and W (sigma / h^(d+1), sigma / (2 h^d)), once per particle
            grad_i = sigma * pow_int(inv_hi, dim) * inv_hi
            half_w_i = 0.5 * sigma * pow_int(inv_hi, dim)
            ax = 0.0
            ay = 0.0
            az = 0.0
            du = 0.0
            smooth_x = 0.0
            smooth_y = 0.0
            smooth_z = 0.0
            vsig_max = 0.0
            pi_term = pressure[i] / (omega[i] * rho[i] * rho[i])
            stress_i = stress_epsilon * fabs(pressure[i]) / (rho[i] * rho[i]) if pressure[i] < 0.0 else 0.0
            for k in range(offsets[i], offsets[i + 1]):
                j = index[k]
                if j == i:
                    continue
                Hj = R * h[j]
                dx = min_image(pos[i, 0] - pos[j, 0], Lx)
                dy = min_image(pos[i, 1] - pos[j, 1], Ly)
                dz = min_image(pos[i, 2] - pos[j, 2], Lz)
                r2 = dx * dx + dy * dy + dz * dz
                Hmax = Hi if Hi > Hj else Hj
                if r2 >= Hmax * Hmax or r2 == 0.0:
                    continue
                r = sqrt(r2)
                inv_r = 1.0 / r
                ex = dx * inv_r
                ey = dy * inv_r
                ez = dz * inv_r
                dWi = 0.0
                Wbar = 0.0
                fbar = 0.0
                if r < Hi:
                    kernel_pair(kind, dim, r * inv_hi, &f, &df)
                    dWi = grad_i * df
                    Wbar = half_w_i * f
                    fbar = 0.5 * f
                dWj = 0.0
                if r < Hj:
                    inv_hj = 1.0 / h[j]
                    kernel_pair(kind, dim, r * inv_hj, &f, &df)
                    dWj = sigma * pow_int(inv_hj, dim) * inv_hj * df
                    Wbar += 0.5 * sigma * pow_int(inv_hj, dim) * f
                    fbar += 0.5 * f
                dWbar = 0.5 * (dWi + dWj)
                vx = vel[i, 0] - vel[j, 0]
                vy = vel[i, 1] - vel[j, 1]
                vz = vel[i, 2] - vel[j, 2]
                w = vx * ex + vy * ey + vz * ez
                # pressure: fpair multiplies e_ij (acc += -m_j fpair e), de adds to du/dt
                if form == 0:
                    pj_term = pressure[j] / (omega[j] * rho[j] * rho[j])
                    fpair = pi_term * dWi + pj_term * dWj
                    de = pi_term * w * dWi * inv_a2
                elif form == 1:
                    pj_term = pressure[i] / (rho[i] * rho[i]) + pressure[j] / (rho[j] * rho[j])
                    fpair = pj_term * dWbar
                    de = 0.5 * pj_term * w * dWbar * inv_a2
                elif form == 2:
                    pj_term = (pressure[i] + pressure[j]) / (rho[i] * rho[j])
                    fpair = pj_term * dWbar
                    de = 0.5 * pj_term * w * dWbar * inv_a2
                else:
                    fpair = (pressure[j] - pressure[i]) / (rho[i] * rho[j]) * dWbar
                    de = pressure[i] / (rho[i] * rho[i]) * w * dWbar * inv_a2
                if stress:
                    stress_j = stress_epsilon * fabs(pressure[j]) / (rho[j] * rho[j]) if pressure[j] < 0.0 else 0.0
                    stress_ij = (stress_i + stress_j) * pow(fbar * f_dp_inv, stress_exponent)
                    fpair += stress_ij * dWbar
                    de += 0.5 * stress_ij * w * dWbar * inv_a2
                w_phys = physical_approach(w, inv_a, hubble_a, r)
                vs = signal_velocity(sound_speed[i], sound_speed[j], w_phys)
                if vs > vsig_max:
                    vsig_max = vs
                rho_bar = 0.5 * (rho[i] + rho[j])
                if w_phys < 0.0:
                    visc = viscous_pressure(alpha[i], alpha[j], bal[i] if bal != NULL else 1.0,
                                            bal[j] if bal != NULL else 1.0, sound_speed[i],
                                            sound_speed[j], w_phys, rho_bar)
                    fpair += visc * dWbar
                    de += 0.5 * visc * w_phys * dWbar * inv_a
                if conduct:
                    if cond_switch:
                        alpha_u_ij = 0.5 * (alpha_u_particle[i] + alpha_u_particle[j])
                    vsig_u = conduction_signal(conduction_mode, pressure[i], pressure[j], rho_bar, w_phys)
                    de += alpha_u_ij * vsig_u * (u[i] - u[j]) * dWbar / rho_bar * inv_a
                if smoothing:
                    v2 = vx * vx + vy * vy + vz * vz
                    kappa = ((0.5 * (sound_speed[i] + sound_speed[j]) + sqrt(v2)) * Wbar
                             / (0.5 * (h[i] + h[j]) * rho_bar))
                    smooth_x -= mass[j] * smooth_momentum * kappa * vx
                    smooth_y -= mass[j] * smooth_momentum * kappa * vy
                    smooth_z -= mass[j] * smooth_momentum * kappa * vz
                    de += 0.5 * smooth_momentum * kappa * v2 + smooth_energy * kappa * (u[j] - u[i])
                ax -= mass[j] * fpair * ex
                ay -= mass[j] * fpair * ey
                az -= mass[j] * fpair * ez
                du += mass[j] * de
            # added: the caller zeroes acc, and gravity may have added its part already
            acc[i, 0] += ax + smooth_x
            acc[i, 1] += ay + smooth_y
            acc[i, 2] += az + smooth_z
            du_dt[i] = du
            if vsig_max == 0.0:
                vsig_max = 2.0 * sound_speed[i]
            v_signal[i] = vsig_max
