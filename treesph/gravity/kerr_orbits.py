"""Kerr orbits in geometric units (G = c = M = 1, spin a along +z): horizon, ISCO, constants of
motion, and the state of a bound geodesic at periapsis from its (p, e, inclination).

States are Cartesian Kerr-Schild positions x^i and covariant momenta p_i per unit rest mass (the
canonical pair of `treesph/gravity/kerr.pyx`).  The constants E = -p_t, L_z = x p_y - y p_x
(the Killing vectors d_t, d_phi) and Carter's Q = p_theta^2 + cos^2 theta (a^2 (1 - E^2) +
L_z^2 / sin^2 theta) (Carter 1968) are the same in Boyer-Lindquist coordinates, which differ from
Kerr-Schild only in t and phi.
"""
import numpy as np


def horizon(a):
    """Outer horizon r_+ = 1 + sqrt(1 - a^2)."""
    return 1.0 + np.sqrt(1.0 - a * a)


def isco(a, prograde=True):
    """Radius of the innermost stable circular equatorial orbit (Bardeen, Press & Teukolsky 1972)."""
    z1 = 1.0 + (1.0 - a * a) ** (1.0 / 3.0) * ((1.0 + a) ** (1.0 / 3.0) + (1.0 - a) ** (1.0 / 3.0))
    z2 = np.sqrt(3.0 * a * a + z1 * z1)
    sign = -1.0 if prograde else 1.0
    return 3.0 + z2 + sign * np.sqrt((3.0 - z1) * (3.0 + z1 + 2.0 * z2))


def spheroidal(pos, a):
    """(r, cos theta) of Cartesian Kerr-Schild positions (n, 3)."""
    x, y, z = np.asarray(pos, dtype=np.float64).T
    b = x * x + y * y + z * z - a * a
    r = np.sqrt(0.5 * b + np.sqrt(0.25 * b * b + a * a * z * z))
    return r, z / r


def metric_pieces(pos, a):
    """f (n,) and l_i (n, 3) of g = eta + f l l."""
    x, y, z = np.asarray(pos, dtype=np.float64).T
    r, _ = spheroidal(pos, a)
    s = r * r + a * a
    f = 2.0 * r ** 3 / (r ** 4 + a * a * z * z)
    l = np.stack([(r * x + a * y) / s, (r * y - a * x) / s, z / r], axis=1)
    return f, l


def energy(pos, mom, a):
    """E = -p_t on the mass shell g^mu_nu p_mu p_nu = -1."""
    f, l = metric_pieces(pos, a)
    L = np.einsum("ij,ij->i", l, mom)
    p2 = np.einsum("ij,ij->i", mom, mom)
    return (-f * L + np.sqrt((1.0 + f) * (p2 + 1.0) - f * L * L)) / (1.0 + f)


def constants(pos, mom, a):
    """(E, L_z, Q) of each state."""
    pos = np.asarray(pos, dtype=np.float64)
    mom = np.asarray(mom, dtype=np.float64)
    E = energy(pos, mom, a)
    Lz = pos[:, 0] * mom[:, 1] - pos[:, 1] * mom[:, 0]
    r, cos_t = spheroidal(pos, a)
    sin_t = np.sqrt(np.maximum(1.0 - cos_t ** 2, 0.0))
    # p_theta = sum_i (d x^i / d theta) p_i at fixed r and Kerr-Schild phi: with
    # x + i y = (r + i a) e^(i phi) sin theta, d(x + i y)/d theta = sqrt(r^2 + a^2) e^(i psi) cos theta,
    # psi the azimuth of (x, y)
    psi = np.arctan2(pos[:, 1], pos[:, 0])
    rho = np.hypot(r, a)
    dx = np.stack([rho * np.cos(psi) * cos_t, rho * np.sin(psi) * cos_t, -r * sin_t], axis=1)
    p_theta = np.einsum("ij,ij->i", dx, mom)
    Q = p_theta ** 2 + cos_t ** 2 * (a * a * (1.0 - E * E) + Lz ** 2 / np.maximum(sin_t ** 2, 1e-300))
    return E, Lz, Q


def radial_potential(r, E, Lz, Q, a):
    """R(r) = [E (r^2 + a^2) - a L_z]^2 - Delta [r^2 + (L_z - a E)^2 + Q] (Boyer-Lindquist)."""
    delta = r * r - 2.0 * r + a * a
    return (E * (r * r + a * a) - a * Lz) ** 2 - delta * (r * r + (Lz - a * E) ** 2 + Q)


def bound_orbit_constants(p, e, inclination_deg, a):
    """(E, L_z, Q) of the bound geodesic with periapsis p / (1 + e) and apoapsis p / (1 - e), its
    inclination iota from cos iota = L_z / sqrt(L_z^2 + Q) (0: prograde equatorial, 180:
    retrograde): R(r_p) = R(r_a) = 0 solved by Newton's method from Schwarzschild's values."""
    if not 0.0 <= e < 1.0:
        raise ValueError(f"eccentricity must be in [0, 1) for a bound orbit, got {e}")
    iota = np.radians(inclination_deg)
    r_p, r_a = p / (1.0 + e), p / (1.0 - e)
    denominator = p - 3.0 - e * e
    if denominator <= 0.0:
        raise ValueError(f"p = {p}, e = {e}: no bound orbit (Schwarzschild needs p > 3 + e^2)")
    E = np.sqrt(((p - 2.0) ** 2 - 4.0 * e * e) / (p * denominator))
    L = p / np.sqrt(denominator)

    def residual(E, L):
        Lz, Q = L * np.cos(iota), (L * np.sin(iota)) ** 2
        if e == 0.0:   # circular: R(r) = R'(r) = 0
            h = 1e-6 * r_p
            return np.array([radial_potential(r_p, E, Lz, Q, a),
                             (radial_potential(r_p + h, E, Lz, Q, a) - radial_potential(r_p - h, E, Lz, Q, a)) / (2 * h)])
        return np.array([radial_potential(r_p, E, Lz, Q, a), radial_potential(r_a, E, Lz, Q, a)])

    for _ in range(100):
        res = residual(E, L)
        dE, dL = 1e-7 * E, 1e-7 * L
        jac = np.column_stack([(residual(E + dE, L) - residual(E - dE, L)) / (2 * dE),
                               (residual(E, L + dL) - residual(E, L - dL)) / (2 * dL)])
        step = np.linalg.solve(jac, -res)
        E, L = E + step[0], L + step[1]
        if abs(step[0]) < 1e-15 * abs(E) and abs(step[1]) < 1e-15 * abs(L):
            break
    if not np.all(np.abs(residual(E, L)) < 1e-9 * max(1.0, r_a ** 4)):
        raise ValueError(f"no bound Kerr geodesic with p = {p}, e = {e}, inclination {inclination_deg} deg, a = {a}")
    return float(E), float(L * np.cos(iota)), float((L * np.sin(iota)) ** 2)


def parabolic_orbit_constants(r_p, inclination_deg, a):
    """(E = 1, L_z, Q) of the marginally bound geodesic with periapsis r_p and inclination iota:
    R(r_p) = 0 for the total angular momentum L (L_z = L cos iota, Q = L^2 sin^2 iota), by
    Newton's method from the Newtonian sqrt(2 r_p); refused if the particle has no turning point
    at r_p on its way in from infinity (r_p inside the marginally bound orbit: it plunges)."""
    iota = np.radians(inclination_deg)

    def R(L, r=r_p):
        return radial_potential(r, 1.0, L * np.cos(iota), (L * np.sin(iota)) ** 2, a)

    L = np.sqrt(2.0 * r_p) * (1.0 + 2.0 / r_p)
    for _ in range(100):
        dL = 1e-7 * L
        slope = (R(L + dL) - R(L - dL)) / (2.0 * dL)
        if slope == 0.0:
            break
        step = -R(L) / slope
        L += step
        if abs(step) < 1e-15 * abs(L):
            break
    radii = r_p * np.geomspace(1.0 + 1e-6, 1e4, 400)
    if not (abs(R(L)) < 1e-8 * r_p ** 4 and L > 0 and np.all(R(L, radii) > 0.0)):
        raise ValueError(f"no parabolic geodesic with periapsis {r_p:.4g} G M / c^2 at inclination "
                         f"{inclination_deg} deg about a = {a}: it lies inside the marginally bound orbit "
                         "(the star would plunge)")
    return 1.0, float(L * np.cos(iota)), float((L * np.sin(iota)) ** 2)


def periapsis_state(p, e, inclination_deg, a):
    """Cartesian Kerr-Schild position and covariant momentum (3,) each of the bound (e < 1) or
    parabolic (e = 1: p = 2 r_p) geodesic at periapsis, crossing the equatorial plane there
    (theta = pi/2, moving to +z), Kerr-Schild phi = 0; and its (E, L_z, Q)."""
    if e == 1.0:
        E, Lz, Q = parabolic_orbit_constants(p / 2.0, inclination_deg, a)
    else:
        E, Lz, Q = bound_orbit_constants(p, e, inclination_deg, a)
    r = p / (1.0 + e)
    delta = r * r - 2.0 * r + a * a
    # Boyer-Lindquist momenta at periapsis: p_r = 0, p_theta = -sqrt(Q) (theta decreasing: z rising)
    p_theta = -np.sqrt(Q)
    # to Kerr-Schild spheroidal (T, r, theta, Phi): dT = dt + 2 r / Delta dr, dPhi = dphi + a / Delta dr
    p_r = 0.0 - (2.0 * r / delta) * (-E) - (a / delta) * Lz
    # spheroidal -> Cartesian: x = (r cos Phi - a sin Phi) sin theta, y = (r sin Phi + a cos Phi) sin theta,
    # z = r cos theta; the rows of the Jacobian are d x / d (r, theta, Phi)
    theta, Phi = 0.5 * np.pi, 0.0
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(Phi), np.cos(Phi)
    jac = np.array([[cp * st, sp * st, ct],                                               # d x / d r
                    [(r * cp - a * sp) * ct, (r * sp + a * cp) * ct, -r * st],           # d x / d theta
                    [(-r * sp - a * cp) * st, (r * cp - a * sp) * st, 0.0]])              # d x / d Phi
    pos = np.array([(r * cp - a * sp) * st, (r * sp + a * cp) * st, r * ct])
    # p_q = J p_cart (rows: dx/dq), so p_cart = J^-1 p_q
    mom = np.linalg.solve(jac, np.array([p_r, p_theta, Lz]))
    return pos, mom, (E, Lz, Q)


def tejeda_rosswog_periapsis_state(p, e):
    """Position and canonical momentum (3,) each at periapsis (on +x, moving to +y) of the orbit of
    Tejeda & Rosswog's (2013) generalised Newtonian Schwarzschild potential with the shape of the
    Schwarzschild geodesic (p, e): the same angular momentum, L^2 = p^2 / (p - 3 - e^2)
    (Cutler, Kennefick & Poisson 1994), and energy H = (E^2 - 1) / 2; G = M = c = 1."""
    if not p > 6.0 + 2.0 * e:
        raise ValueError(f"no stable orbit: p = {p:.4g} G M / c^2 must exceed 6 + 2 e = {6.0 + 2.0 * e:.4g} "
                         "(Schwarzschild's separatrix; inside it the orbit plunges)")
    r = p / (1.0 + e)
    L = p / np.sqrt(p - 3.0 - e * e)
    return np.array([r, 0.0, 0.0]), np.array([0.0, L / r, 0.0])


def incoming_state(p, e, inclination_deg, a, distance, model=None):
    """The geodesic of `periapsis_state` at `distance` on its way in: the periapsis state carried
    backwards in coordinate time (the flow is time-reversible) until r = distance, the last
    interval found by bisection.  Returns (pos, mom, time to periapsis).  model: the flow
    (treesph.gravity.kerr.KERR, the default, or TEJEDA_ROSSWOG: `tejeda_rosswog_periapsis_state`, a = 0)."""
    from treesph.gravity import kerr

    model = kerr.KERR if model is None else model

    def geodesic_drift(pos, mom, a, dt):
        return kerr.geodesic_drift(pos, mom, a, dt, model=model)

    if model == kerr.TEJEDA_ROSSWOG:
        pos, mom = tejeda_rosswog_periapsis_state(p, e)
    else:
        pos, mom, _ = periapsis_state(p, e, inclination_deg, a)
    if distance <= p / (1.0 + e):
        raise ValueError(f"start distance {distance:.4g} lies inside the periapsis {p / (1.0 + e):.4g}")
    state = (pos[None].copy(), mom[None].copy())
    elapsed = 0.0
    while True:
        r = spheroidal(state[0], a)[0][0]
        chunk = 0.05 * r ** 1.5
        trial = (state[0].copy(), state[1].copy())
        geodesic_drift(trial[0], trial[1], a, np.array([-chunk]))
        if spheroidal(trial[0], a)[0][0] >= distance:
            break
        if e < 1.0 and spheroidal(trial[0], a)[0][0] < r:
            raise ValueError(f"start distance {distance:.4g} lies beyond the apoapsis {p / (1.0 - e):.4g}")
        state, elapsed = trial, elapsed + chunk
    lo, hi = 0.0, chunk
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        trial = (state[0].copy(), state[1].copy())
        geodesic_drift(trial[0], trial[1], a, np.array([-mid]))
        if spheroidal(trial[0], a)[0][0] < distance:
            lo = mid
        else:
            hi = mid
    geodesic_drift(state[0], state[1], a, np.array([-hi]))
    return state[0][0], state[1][0], elapsed + hi
