"""Exact solutions the scenes are measured against, and the error norms.

`exact_profiles(scene, positions, t)` gives the exact density, velocity (along
x for shock tubes, radial otherwise), pressure and internal energy at the
particles of any scene that has an exact solution.
"""
import numpy as np


def exact_profiles(scene, positions, t):
    """(coordinate, {"rho", "v", "P", "u": exact values}) at `positions` (N, d) and time t."""
    from treesph.exact import noh, riemann
    from treesph.exact.sedov import SedovSolution

    name = scene["scene"]["initial_conditions"]
    ic = scene["initial_conditions"]
    gamma = scene["hydro"]["gamma"]
    dim = scene["scene"]["dimension"]
    positions = np.asarray(positions, dtype=np.float64)
    if name == "shocktube":
        x = positions[:, 0]
        left = (ic["left_density"], ic["left_velocity"], ic["left_pressure"])
        right = (ic["right_density"], ic["right_velocity"], ic["right_pressure"])
        rho, v, p, e = riemann.shocktube_profile(x, t, 0.5 * ic["x_length"], left, right, gamma,
                                                 period=ic["x_length"])
        return x, {"rho": rho, "v": v, "P": p, "u": e}
    if name == "sedov":
        centre = 0.5 * ic["box_length"]
        r = np.linalg.norm(positions - centre, axis=1)
        rho, v, p, e = SedovSolution(gamma, dim).profile(r, ic["energy"], ic["density"], t)
        return r, {"rho": rho, "v": v, "P": p, "u": e}
    if name == "noh":
        r = np.linalg.norm(positions, axis=1)
        rho, v, p, e = noh.profile(r, t, gamma, dim, ic["density"], ic["inflow_speed"])
        return r, {"rho": rho, "v": v, "P": p, "u": e}
    raise ValueError(f"no exact solution for initial_conditions = {name!r}")


def simulated_profiles(scene, positions, velocities, density, pressure, energy):
    """The simulation's values in the same form: velocity along x or radial."""
    name = scene["scene"]["initial_conditions"]
    if name == "shocktube":
        v = velocities[:, 0]
    else:
        centre = 0.5 * scene["initial_conditions"]["box_length"] if name == "sedov" else 0.0
        d = positions - centre
        r = np.linalg.norm(d, axis=1)
        v = np.einsum("ij,ij->i", velocities, d) / np.where(r > 0, r, 1.0)
    return {"rho": density, "v": v, "P": pressure, "u": energy}


def shocktube_l1(sim, half_width=0.5):
    """L1 errors of rho, v, P and u of a shock-tube run against the exact Riemann solution, over
    |x - interface| < half_width (the rarefaction, contact and shock at the times the scenes
    run to).  `sim`: a Simulation of the 'shocktube' scene."""
    from treesph.exact.norms import norms

    p = sim.particles
    pos = p.pos[:, :1]
    x, exact = exact_profiles(sim.scene, pos, sim.time)
    mine = simulated_profiles(sim.scene, pos, p.vel[:, :1], p.rho, p.pressure, p.u)
    window = np.abs(x - sim.info["interface"]) < half_width
    return {name: norms(mine[name][window], exact[name][window])["L1"] for name in exact}
