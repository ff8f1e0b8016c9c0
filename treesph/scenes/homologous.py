"""A uniform gas sphere in homologous motion, v = H r (H < 0 collapses, H > 0 expands): a
shock-free flow in which every pair of particles approaches (or recedes) at the linear rate,
so any entropy an artificial viscosity adds is spurious (Benz's "fix artificial viscosity
to remove heating in homologous flows", seed proceedings).

Exact solution inside the sphere, away from the surface rarefaction: rho(t) = rho_0
(1 + H t)^-3, v = H r / (1 + H t), and each particle's entropy P / rho^gamma constant.
Particles on a cubic lattice inside the sphere (or uniform random points), equal masses,
pressure `pressure` (cold against the flow by default: c_s / |H R| = 0.1).
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.scenes.lattice import gas, kept_rows

PARAMETERS = {
    "radius": Field("float", 1.0, above=0.0, doc="the sphere's initial radius"),
    "density": Field("float", 1.0, above=0.0, doc="its uniform initial density"),
    "pressure": Field("float", 6e-3, above=0.0, doc="6e-3: c_s = 0.1 for gamma = 5/3, rho = 1"),
    "hubble_rate": Field("float", -1.0, doc="H of v = H r: < 0 collapses (to a point at t = -1/H), > 0 expands"),
    "n_across": Field("int", 20, minimum=4, doc="lattice points across the diameter"),
}


def check(scene):
    if scene["physics"]["boundary"] != "open":
        raise SceneError(f"initial_conditions = 'homologous' needs physics.boundary = 'open', got "
                         f"{scene['physics']['boundary']!r}")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'homologous' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")
    ic = scene["initial_conditions"]
    if ic["hubble_rate"] < 0 and not scene["run"]["end_time"] < -1.0 / ic["hubble_rate"]:
        raise SceneError(f"run.end_time = {scene['run']['end_time']} must end before the collapse at "
                         f"t = -1 / initial_conditions.hubble_rate = {-1.0 / ic['hubble_rate']:.4g}")


def particle_count(scene):
    """At most this many particles (the lattice points of the cube around the sphere)."""
    return scene["initial_conditions"]["n_across"] ** scene["scene"]["dimension"]


#: the generator builds a rank's share itself (build(scene, share=(rank, size)))
DISTRIBUTED = True


def build(scene, share=(0, 1)):
    """The share = (rank, size) of the lattice points inside the sphere, in the lattice's order
    (every share of every rank count together is the same set, bit for bit).  info["initial_radius"]
    is the share's own, indexed by ID - info["first_id"]."""
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    n = ic["n_across"]
    dx = 2.0 * ic["radius"] / n
    pos, first, _ = kept_rows([n] * dim, [dx] * dim, [-ic["radius"]] * dim,
                              lambda q: np.linalg.norm(q, axis=1) < ic["radius"], share)
    gamma = scene["hydro"]["gamma"]
    u = ic["pressure"] / ((gamma - 1.0) * ic["density"])
    particles = gas(pos, ic["density"] * dx ** dim, ic["density"], u, dim, scene["hydro"]["eta"],
                    velocity=ic["hubble_rate"] * pos)
    particles.ids[:] = np.arange(first, first + len(pos))
    info = {"initial_radius": np.linalg.norm(pos, axis=1), "first_id": first,
            "entropy": ic["pressure"] / ic["density"] ** gamma}
    return particles, np.full(dim, np.inf), info


def density(t, rho0, hubble_rate):
    return rho0 * (1.0 + hubble_rate * t) ** -3.0
