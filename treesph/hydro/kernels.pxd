# SPH smoothing kernels W(r, h) = sigma_d / h^d f(q), q = r / h, compact support
# q < R (Price 2012 convention; h = eta (m / rho)^(1/d)).
#
#   m4          cubic spline (Monaghan & Lattanzio 1985), R = 2
#   m6          quintic spline (Schoenberg 1946; Morris 1996), R = 3
#   wendland_c2, wendland_c4, wendland_c6   Wendland (1995) functions in the
#               form of Dehnen & Aly (2012, table 1), R = 2; their polynomials
#               differ between 1D and 2D/3D
#   m4_tailored Monaghan & Morris's "tailor-made" kernel W_1 = A_1 (r/h)^2 W_M4 (seed
#               proceedings, "SPH Masters Negative Stress": W_n = A_n (x/h)^(2n) W_0), R = 2;
#               zero at the origin, it moves the kernel's inflection outward and with it
#               the short-wave tensile instability of the momentum-conserving form
#
# Normalisations sigma_d are exact; tests integrate them numerically.

cdef enum KernelKind:
    KERNEL_M4 = 0
    KERNEL_M6 = 1
    KERNEL_C2 = 2
    KERNEL_C4 = 3
    KERNEL_C6 = 4
    KERNEL_M4T = 5

cdef inline double kernel_support(int kind) noexcept nogil:
    if kind == KERNEL_M6:
        return 3.0
    return 2.0

cdef inline double kernel_norm(int kind, int dim) noexcept nogil:
    cdef double pi = 3.141592653589793
    if kind == KERNEL_M4:
        if dim == 1:
            return 2.0 / 3.0
        if dim == 2:
            return 10.0 / (7.0 * pi)
        return 1.0 / pi
    if kind == KERNEL_M4T:
        # 1 / int q^2 f_M4 dV_d: 2 x 1/4 (1D), 2 pi x 31/140 (2D), 4 pi x 9/40 (3D)
        if dim == 1:
            return 2.0
        if dim == 2:
            return 70.0 / (31.0 * pi)
        return 10.0 / (9.0 * pi)
    if kind == KERNEL_M6:
        if dim == 1:
            return 1.0 / 120.0
        if dim == 2:
            return 7.0 / (478.0 * pi)
        return 1.0 / (120.0 * pi)
    # Wendland, written for support H = 2h: sigma_h = sigma_H / 2^d
    if kind == KERNEL_C2:
        if dim == 1:
            return 5.0 / 8.0
        if dim == 2:
            return 7.0 / (4.0 * pi)
        return 21.0 / (16.0 * pi)
    if kind == KERNEL_C4:
        if dim == 1:
            return 3.0 / 4.0
        if dim == 2:
            return 9.0 / (4.0 * pi)
        return 495.0 / (256.0 * pi)
    if dim == 1:
        return 55.0 / 64.0
    if dim == 2:
        return 39.0 / (14.0 * pi)
    return 1365.0 / (512.0 * pi)

cdef inline void m4_f(double q, double* f, double* df) noexcept nogil:
    """The cubic spline's f(q) and df/dq: both pieces at once, (2 - q)^3 / 4 - (1 - q)^3 with
    each bracket clipped at 0, so no branch on q (a pair loop meets q in random order, and a
    branch on it mispredicts); the ternaries compile to maxsd (libm's fmax would be a call)."""
    cdef double a = 2.0 - q
    cdef double b = 1.0 - q
    a = a if a > 0.0 else 0.0
    b = b if b > 0.0 else 0.0
    f[0] = 0.25 * a * a * a - b * b * b
    df[0] = 3.0 * b * b - 0.75 * a * a

cdef inline void c2_f(double q, double* f, double* df) noexcept nogil:
    """Wendland C2 in 2D and 3D: (1 - q/2)^4 (1 + 2 q), df/dq = -5 q (1 - q/2)^3, the bracket
    clipped at 0 (no branch)."""
    cdef double s = 1.0 - 0.5 * q
    s = s if s > 0.0 else 0.0
    f[0] = s * s * s * s * (1.0 + 2.0 * q)
    df[0] = -5.0 * q * s * s * s

cdef inline void kernel_f(int kind, int dim, double q, double* f, double* df) noexcept nogil:
    """Dimensionless kernel f(q) and its derivative df/dq (zero outside the support), every kind.
    Too long for the C compiler to inline: the pair loops call kernel_pair, which inlines the
    common kernels and calls this for the others."""
    cdef double a, b, c, r, s, s2, s3, s4, s5, s6, s7
    f[0] = 0.0
    df[0] = 0.0
    if kind == KERNEL_M4:
        m4_f(q, f, df)
        return
    if kind == KERNEL_C2 and dim > 1:
        c2_f(q, f, df)
        return
    if kind == KERNEL_M4T:
        m4_f(q, f, df)
        df[0] = 2.0 * q * f[0] + q * q * df[0]
        f[0] = q * q * f[0]
        return
    if kind == KERNEL_M6:
        if q >= 3.0:
            return
        a = 3.0 - q
        f[0] = a * a * a * a * a
        df[0] = -5.0 * a * a * a * a
        if q < 2.0:
            b = 2.0 - q
            f[0] -= 6.0 * b * b * b * b * b
            df[0] += 30.0 * b * b * b * b
            if q < 1.0:
                c = 1.0 - q
                f[0] += 15.0 * c * c * c * c * c
                df[0] -= 75.0 * c * c * c * c
        return
    r = 0.5 * q
    # clipped at 0: every Wendland polynomial below has a factor of s, so it vanishes outside
    # the support without a branch
    s = 1.0 - r
    s = s if s > 0.0 else 0.0
    s2 = s * s
    s3 = s2 * s
    s4 = s2 * s2
    s5 = s4 * s
    s6 = s3 * s3
    s7 = s6 * s
    # derivatives are d/dr, halved for d/dq
    if dim == 1:
        if kind == KERNEL_C2:
            f[0] = s3 * (1.0 + 3.0 * r)
            df[0] = 0.5 * (-12.0 * r * s2)
        elif kind == KERNEL_C4:
            f[0] = s5 * (1.0 + 5.0 * r + 8.0 * r * r)
            df[0] = 0.5 * (-14.0 * r * s4 * (1.0 + 4.0 * r))
        else:
            f[0] = s7 * (1.0 + 7.0 * r + 19.0 * r * r + 21.0 * r * r * r)
            df[0] = 0.5 * (-6.0 * r * s6 * (3.0 + 18.0 * r + 35.0 * r * r))
    else:
        if kind == KERNEL_C2:
            f[0] = s4 * (1.0 + 4.0 * r)
            df[0] = 0.5 * (-20.0 * r * s3)
        elif kind == KERNEL_C4:
            f[0] = s6 * (1.0 + 6.0 * r + 35.0 / 3.0 * r * r)
            df[0] = 0.5 * (-56.0 / 3.0 * r * s5 * (1.0 + 5.0 * r))
        else:
            f[0] = s7 * s * (1.0 + 8.0 * r + 25.0 * r * r + 32.0 * r * r * r)
            df[0] = 0.5 * (-22.0 * r * s7 * (1.0 + 7.0 * r + 16.0 * r * r))

cdef inline void kernel_pair(int kind, int dim, double q, double* f, double* df) noexcept nogil:
    """kernel_f for the pair loops: the cubic spline and Wendland C2 in 2D/3D (the shipped
    scenes' kernels) in a few inlined lines, the others through kernel_f, which is too long
    for the C compiler to inline (measured: a call per pair, 7% of the force loop)."""
    if kind == KERNEL_M4:
        m4_f(q, f, df)
    elif kind == KERNEL_C2 and dim > 1:
        c2_f(q, f, df)
    else:
        kernel_f(kind, dim, q, f, df)
