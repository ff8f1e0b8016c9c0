"""The Evrard (1988) collapse: a cold, self-gravitating gas sphere falling in on itself, bouncing
and shocking: the standard 3D test of SPH with self-gravity (Evrard 1988; Hernquist & Katz 1989;
Steinmetz & Mueller 1993; Springel 2005 sec. 6.2).

Mass M, radius R, density rho = M / (2 pi R^2 r) (so m(<r) = M (r / R)^2), at rest, specific
internal energy u = thermal_energy G M / R (0.05: thermal energy 7.5% of the binding energy
|W| = 2 G M^2 / 3R), gamma = 5/3 (hydro.gamma).  Equal-mass particles: the innermost points of a
tiled SPH glass (default), or the cubic lattice or uniform random points inside the unit sphere,
stretch-mapped onto the profile (r = R sqrt(enclosed fraction)).  The free-fall time of the
outer edge is (pi / 2) sqrt(R^3 / 2 G M) = 1.11; the core bounces at t ~ 1 (the thermal energy
peaks at t = 1.07 in the 1D reference) and the energies change little after t ~ 1.5 (1D: thermal
0.75 +- 0.04 from t = 1.5 to 3).  The reference is a converged 1D spherical Lagrangian solution
(`treesph.exact.evrard`).
"""
import numpy as np

from treesph.exact.evrard import evrard_density
from treesph.schema import Field, SceneError
from treesph.scenes import glass
from treesph.scenes.lattice import gas
from treesph.scenes.ball import stretched_ball_share

PARAMETERS = {
    "mass": Field("float", 1.0, above=0.0, doc="M"),
    "radius": Field("float", 1.0, above=0.0, doc="R"),
    "thermal_energy": Field("float", 0.05, above=0.0, doc="the initial specific internal energy, in G M / R"),
    "n_particles": Field("int", 10000, minimum=100,
                         doc="random, glass: exactly this many; lattice: about this many"),
    "arrangement": Field("str", "glass", allowed=["glass", "lattice", "random"],
                         doc="the points stretch-mapped onto the profile: a cached SPH glass (made under "
                             "glass_cache on first use), the cubic lattice, or uniform random points"),
    "seed": Field("int", 1, minimum=0, doc="random: the generator's seed; glass: the tiling's offset"),
    "glass_cache": Field("str", "out/glass", doc="arrangement = 'glass': where the glasses are kept"),
}


def check(scene):
    if scene["physics"]["hydro"] != "sph":
        raise SceneError(f"initial_conditions = 'evrard' with physics.hydro = {scene['physics']['hydro']!r} is not "
                         "supported yet (ASPH and tensor SPH are untested on a self-gravitating collapse); use "
                         "physics.hydro = 'sph'")
    if scene["scene"]["dimension"] != 3:
        raise SceneError(f"initial_conditions = 'evrard' is 3D, got scene.dimension = {scene['scene']['dimension']}")
    if scene["physics"]["boundary"] != "open":
        raise SceneError(f"initial_conditions = 'evrard' needs physics.boundary = 'open', got "
                         f"{scene['physics']['boundary']!r}")
    if scene["physics"]["gravity"] == "none":
        raise SceneError("initial_conditions = 'evrard' is a self-gravitating collapse: physics.gravity = 'none' "
                         "leaves a sphere that only expands; use 'tree' (or 'direct')")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'evrard' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")


def particle_count(scene):
    return scene["initial_conditions"]["n_particles"]


def _glass_path(scene, claim, comm=None):
    ic = scene["initial_conditions"]
    return glass.glass_file(scene["hydro"], glass.glass_side(ic["n_particles"]), ic["glass_cache"], comm,
                            claim=claim)


def prepare(scene, comm):
    """Make (or find) the glass on all ranks before the build reads it (collective)."""
    if scene["initial_conditions"]["arrangement"] == "glass":
        _glass_path(scene, True, comm)


#: the generator builds a rank's share itself: the sphere's points are ranked by radius
#: collectively (`treesph.scenes.ball`: build gets the run's communicator, BUILD_TAKES_COMM)
DISTRIBUTED = True
BUILD_TAKES_COMM = True


def build(scene, share=(0, 1), comm=None):
    ic = scene["initial_conditions"]
    mass, radius, G = ic["mass"], ic["radius"], scene["gravity"]["G"]
    unit = glass.load_glass(_glass_path(scene, False)) if ic["arrangement"] == "glass" else None
    pos, r, first, total = stretched_ball_share(ic["n_particles"], ic["arrangement"], ic["seed"],
                                                lambda fraction: radius * np.sqrt(fraction), unit, share, comm)
    u = ic["thermal_energy"] * G * mass / radius
    particles = gas(pos, mass / total, evrard_density(r, mass, radius), u, 3, scene["hydro"]["eta"])
    particles.ids[:] = np.arange(first, first + particles.n)       # the radial ranks
    # the free-fall time of the edge (pi / 2) sqrt(R^3 / 2 G M)
    info = {"free_fall_time": 0.5 * np.pi * np.sqrt(radius ** 3 / (2.0 * G * mass)),
            "binding_energy": 2.0 * G * mass ** 2 / (3.0 * radius)}
    return particles, np.full(3, np.inf), info

