"""A polytropic star: a cubic lattice in a sphere, stretch-mapped onto the Lane-Emden profile.

Equal-mass particles: the lattice points inside the unit sphere, each moved
radially so the mass fraction it enclosed in the uniform sphere, (r0/R)^3, is
the polytrope's enclosed mass fraction at its new radius (Herant 1994's
stretch map); internal energy from the polytrope's pressure, u = K rho^(1/n) /
(gamma - 1) with the gas's own hydro.gamma, which need not be 1 + 1/n: an
n = 3 structure evolved with gamma = 5/3 is the usual proxy for a
main-sequence star (as in Guillochon & Ramirez-Ruiz 2013's "4/3 polytrope"),
whereas a gamma = 4/3 gas star has zero total energy and is only neutrally
stable; at rest at the origin.  A lattice is not hydrostatic SPH: run it with [relaxation] on
(velocity damping until E_kin / |E_grav| falls below the stop ratio) and start
encounters from the relaxed snapshot (`initial_conditions = "snapshot"`).
"""
import numpy as np

from treesph.config import Field, SceneError
from treesph.exact.lane_emden import Polytrope
from treesph.scenes.lattice import cubic, gas

PARAMETERS = {
    "polytropic_index": Field("float", 1.5, minimum=0.0, maximum=4.9),
    "mass": Field("float", 1.0, above=0.0, doc="code units (solar masses with units.system = 'solar')"),
    "radius": Field("float", 1.0, above=0.0),
    "n_particles": Field("int", 4000, minimum=100, doc="about this many particles (lattice points in the sphere)"),
}


def check(scene):
    ic = scene["initial_conditions"]
    if scene["scene"]["dimension"] != 3:
        raise SceneError(f"initial_conditions = 'star' is 3D, got scene.dimension = {scene['scene']['dimension']}")
    if scene["physics"]["boundary"] != "open":
        raise SceneError(f"initial_conditions = 'star' needs physics.boundary = 'open', got "
                         f"{scene['physics']['boundary']!r}")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'star' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")
    if ic["polytropic_index"] <= 0.0:
        raise SceneError(f"initial_conditions.polytropic_index = {ic['polytropic_index']}: a gas star needs n > 0")


def build(scene):
    ic = scene["initial_conditions"]
    star = Polytrope(ic["polytropic_index"], ic["mass"], ic["radius"], scene["gravity"]["G"])
    # lattice spacing for ~n points in the unit sphere: (4 pi / 3) / dx^3 = n
    dx = (4.0 * np.pi / 3.0 / ic["n_particles"]) ** (1.0 / 3.0)
    m = int(np.ceil(2.0 / dx)) + 2
    pos = cubic([m] * 3, [dx] * 3, [-0.5 * m * dx] * 3)
    r0 = np.linalg.norm(pos, axis=1)
    pos, r0 = pos[r0 < 1.0], r0[r0 < 1.0]
    n = len(pos)
    # enclosed fraction of a point at r0 in the uniform sphere: rank-based, so the outermost point
    # sits just inside the surface rather than on it
    order = np.argsort(r0, kind="stable")
    fraction = np.empty(n)
    fraction[order] = (np.arange(n) + 0.5) / n
    r = star.radius_of_mass(fraction)
    with np.errstate(invalid="ignore", divide="ignore"):
        pos = np.where(r0[:, None] > 0, pos * (r / r0)[:, None], 0.0)
    rho = star.density(r)
    u = star.K * rho ** (1.0 / star.n) / (scene["hydro"]["gamma"] - 1.0)
    particles = gas(pos, star.mass / n, rho, u, 3, scene["hydro"]["eta"])
    info = {"polytrope": star, "dynamical_time": star.dynamical_time, "central_density": star.rho_c}
    return particles, np.full(3, np.inf), info
