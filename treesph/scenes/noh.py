"""Noh's (1987) implosion: cold gas streaming radially inward at unit speed.

Particles of a cell-centred cubic lattice inside radius `radius` (1D: the
segment [-radius, radius]) at uniform density, velocity -v0 r/|r|, and a tiny
pressure.  Open boundaries: the inflowing gas is pressureless, so no wave
comes in from the edge.  An accretion shock moves out at (gamma-1)/2 v0
(R = t/3 for gamma = 5/3) with post-shock density rho0 ((gamma+1)/(gamma-1))^d.
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.scenes.lattice import cubic, gas

PARAMETERS = {
    "n_across": Field("int", 40, minimum=4, doc="lattice points across the diameter"),
    "radius": Field("float", 1.0, above=0.0, doc="radius of the gas disc or sphere"),
    "density": Field("float", 1.0, above=0.0, doc="initial density"),
    "inflow_speed": Field("float", 1.0, above=0.0, doc="radial infall speed"),
    "pressure": Field("float", 1e-6, above=0.0, doc="initial (cold) pressure"),
}


def check(scene):
    if scene["physics"]["boundary"] != "open":
        raise SceneError("initial_conditions = 'noh' needs physics.boundary = 'open'")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'noh' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")


def particle_count(scene):
    """At most this many particles (the lattice points of the cube around the sphere or disc)."""
    return scene["initial_conditions"]["n_across"] ** scene["scene"]["dimension"]


def build(scene):
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    gamma = scene["hydro"]["gamma"]
    n, R = ic["n_across"], ic["radius"]
    dx = 2.0 * R / n
    pos = cubic([n] * dim, [dx] * dim, [-R] * dim)
    r = np.linalg.norm(pos, axis=1)
    keep = r < R
    pos, r = pos[keep], r[keep]
    velocity = -ic["inflow_speed"] * pos / r[:, None]
    mass = ic["density"] * dx ** dim
    u = ic["pressure"] / ((gamma - 1.0) * ic["density"])
    particles = gas(pos, mass, ic["density"], u, dim, scene["hydro"]["eta"], velocity)
    info = {"density": ic["density"], "inflow_speed": ic["inflow_speed"], "gamma": gamma, "radius": R}
    return particles, np.full(dim, np.inf), info
