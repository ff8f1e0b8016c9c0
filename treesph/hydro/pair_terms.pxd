# Pair terms shared by the isotropic (sph.pyx) and ellipsoidal (asph.pyx) force loops: the
# approach speed, the signal velocity, the artificial viscosity and the conductivity speed.
# One definition, so the two schemes cannot drift apart (inlined: no call in the pair loop).
from libc.math cimport sqrt, fabs


cdef inline double physical_approach(double w, double inv_a, double hubble_a, double r) noexcept nogil:
    """The physical approach speed of a pair from the comoving w = v_ij . e_ij of canonical
    momenta: w / a + H a r (the Hubble flow included, as GADGET-2 does); w itself when a = 1, H = 0."""
    return w * inv_a + hubble_a * r


cdef inline double signal_velocity(double c_i, double c_j, double w_phys) noexcept nogil:
    """Monaghan (1997): v_sig = c_i + c_j - 3 min(w, 0), beta = 2 alpha (the Courant speed)."""
    return c_i + c_j - 3.0 * (w_phys if w_phys < 0.0 else 0.0)


cdef inline double viscous_pressure(double alpha_i, double alpha_j, double balsara_i, double balsara_j,
                                    double c_i, double c_j, double w_phys, double rho_bar) noexcept nogil:
    """Pi_ij = -alpha_ij v_sig w_ij / rho_ij of an approaching pair (w_phys < 0), with
    v_sig = (c_i + c_j)/2 - 2 w (Monaghan 1997) and alpha_ij = mean alpha x mean Balsara factor."""
    cdef double alpha_ij = 0.25 * (alpha_i + alpha_j) * (balsara_i + balsara_j)
    return -alpha_ij * (0.5 * (c_i + c_j) - 2.0 * w_phys) * w_phys / rho_bar


cdef inline double conduction_speed(double pressure_i, double pressure_j, double rho_bar) noexcept nogil:
    """Price (2008): the conductivity's signal speed v_u = sqrt(|P_i - P_j| / rho_ij)."""
    return sqrt(fabs(pressure_i - pressure_j) / rho_bar)


cdef inline double conduction_signal(int mode, double pressure_i, double pressure_j, double rho_bar,
                                     double w_phys) noexcept nogil:
    """The conductivity's signal speed by mode: 0 Price (2008) sqrt(|P_i - P_j| / rho_ij); 1 the
    approach speed |v_ij . e_ij| (Wadsley et al. 2008; Price et al. 2018 for self-gravitating gas:
    zero in gas at rest, so a hydrostatic pressure gradient conducts nothing); 2 the mean of the
    two (Borrow et al. 2022, SPHENIX)."""
    if mode == 1:
        return fabs(w_phys)
    if mode == 2:
        return 0.5 * (sqrt(fabs(pressure_i - pressure_j) / rho_bar) + fabs(w_phys))
    return sqrt(fabs(pressure_i - pressure_j) / rho_bar)
