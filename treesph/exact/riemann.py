"""Exact solution of the Riemann problem for an ideal gas (Toro 2009, "Riemann Solvers
and Numerical Methods for Fluid Dynamics", chapter 4).

`solve(left, right, gamma)` finds the star-region pressure and velocity by
Newton-Raphson on Toro's pressure function (eqs. 4.5-4.9); `sample` evaluates
density, velocity and pressure at x/t (section 4.5).
"""
import numpy as np


def _f(p, rho, pk, ck, gamma):
    """Toro's f_K(p) and its derivative (eqs. 4.6, 4.7, 4.37)."""
    if p > pk:  # shock
        a = 2.0 / ((gamma + 1.0) * rho)
        b = (gamma - 1.0) / (gamma + 1.0) * pk
        sq = np.sqrt(a / (p + b))
        return (p - pk) * sq, sq * (1.0 - 0.5 * (p - pk) / (b + p))
    # rarefaction
    ratio = p / pk
    f = 2.0 * ck / (gamma - 1.0) * (ratio ** ((gamma - 1.0) / (2.0 * gamma)) - 1.0)
    df = 1.0 / (rho * ck) * ratio ** (-(gamma + 1.0) / (2.0 * gamma))
    return f, df


def solve(left, right, gamma, tolerance=1e-14):
    """Star pressure and velocity for states (rho, u, p)."""
    rl, ul, pl = left
    rr, ur, pr = right
    cl = np.sqrt(gamma * pl / rl)
    cr = np.sqrt(gamma * pr / rr)
    if 2.0 / (gamma - 1.0) * (cl + cr) <= ur - ul:
        raise ValueError("the initial states generate vacuum; not handled")
    # two-rarefaction guess (Toro eq. 4.46), robust for all of Toro's tests
    z = (gamma - 1.0) / (2.0 * gamma)
    p = ((cl + cr - 0.5 * (gamma - 1.0) * (ur - ul)) / (cl / pl ** z + cr / pr ** z)) ** (1.0 / z)
    for _ in range(100):
        fl, dfl = _f(p, rl, pl, cl, gamma)
        fr, dfr = _f(p, rr, pr, cr, gamma)
        step = (fl + fr + ur - ul) / (dfl + dfr)
        p_new = max(p - step, 1e-14 * p)
        if abs(p_new - p) <= tolerance * 0.5 * (p_new + p):
            p = p_new
            break
        p = p_new
    fl, _ = _f(p, rl, pl, cl, gamma)
    fr, _ = _f(p, rr, pr, cr, gamma)
    u = 0.5 * (ul + ur) + 0.5 * (fr - fl)
    return p, u


def sample(xi, left, right, gamma):
    """(rho, u, p) at similarity coordinates xi = (x - x0) / t (arrays)."""
    rl, ul, pl = left
    rr, ur, pr = right
    ps, us = solve(left, right, gamma)
    g = gamma
    cl = np.sqrt(g * pl / rl)
    cr = np.sqrt(g * pr / rr)
    xi = np.asarray(xi, dtype=np.float64)
    rho = np.empty_like(xi)
    u = np.empty_like(xi)
    p = np.empty_like(xi)
    gm = (g - 1.0) / (g + 1.0)
    # left of the contact
    lm = xi <= us
    if ps > pl:  # left shock
        rho_sl = rl * (ps / pl + gm) / (gm * ps / pl + 1.0)
        s_l = ul - cl * np.sqrt((g + 1.0) / (2.0 * g) * ps / pl + (g - 1.0) / (2.0 * g))
        pre = lm & (xi < s_l)
        star = lm & ~pre
        rho[pre], u[pre], p[pre] = rl, ul, pl
        rho[star], u[star], p[star] = rho_sl, us, ps
    else:  # left rarefaction
        rho_sl = rl * (ps / pl) ** (1.0 / g)
        c_sl = cl * (ps / pl) ** ((g - 1.0) / (2.0 * g))
        head, tail = ul - cl, us - c_sl
        pre = lm & (xi < head)
        fan = lm & (xi >= head) & (xi < tail)
        star = lm & (xi >= tail)
        rho[pre], u[pre], p[pre] = rl, ul, pl
        k = 2.0 / (g + 1.0) + gm / cl * (ul - xi[fan])
        rho[fan] = rl * k ** (2.0 / (g - 1.0))
        u[fan] = 2.0 / (g + 1.0) * (cl + 0.5 * (g - 1.0) * ul + xi[fan])
        p[fan] = pl * k ** (2.0 * g / (g - 1.0))
        rho[star], u[star], p[star] = rho_sl, us, ps
    rm = ~lm
    if ps > pr:  # right shock
        rho_sr = rr * (ps / pr + gm) / (gm * ps / pr + 1.0)
        s_r = ur + cr * np.sqrt((g + 1.0) / (2.0 * g) * ps / pr + (g - 1.0) / (2.0 * g))
        pre = rm & (xi > s_r)
        star = rm & ~pre
        rho[pre], u[pre], p[pre] = rr, ur, pr
        rho[star], u[star], p[star] = rho_sr, us, ps
    else:  # right rarefaction
        rho_sr = rr * (ps / pr) ** (1.0 / g)
        c_sr = cr * (ps / pr) ** ((g - 1.0) / (2.0 * g))
        head, tail = ur + cr, us + c_sr
        pre = rm & (xi > head)
        fan = rm & (xi <= head) & (xi > tail)
        star = rm & (xi <= tail)
        rho[pre], u[pre], p[pre] = rr, ur, pr
        k = 2.0 / (g + 1.0) - gm / cr * (ur - xi[fan])
        rho[fan] = rr * k ** (2.0 / (g - 1.0))
        u[fan] = 2.0 / (g + 1.0) * (-cr + 0.5 * (g - 1.0) * ur + xi[fan])
        p[fan] = pr * k ** (2.0 * g / (g - 1.0))
        rho[star], u[star], p[star] = rho_sr, us, ps
    return rho, u, p


def shocktube_profile(x, t, interface, left, right, gamma, period=None):
    """(rho, u, p, e) of a periodic shock tube with interfaces at `interface` and 0 (= period).

    For x in the middle of the box the solution is the Riemann fan of the
    interface at `interface`; near the edges, that of the mirror interface at 0.
    """
    x = np.asarray(x, dtype=np.float64)
    rho, u, p = sample((x - interface) / t, left, right, gamma)
    if period is not None:
        edge = np.abs(x - interface) > 0.5 * interface
        xe = np.where(x < interface, x, x - period)
        r2, u2, p2 = sample(xe[edge] / t, right, left, gamma)
        rho[edge], u[edge], p[edge] = r2, u2, p2
    return rho, u, p, p / ((gamma - 1.0) * rho)
