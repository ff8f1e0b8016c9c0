"""Sedov-Taylor point explosion in 2D or 3D (1D allowed: a planar blast).

A cell-centred cubic lattice of `n_per_axis`^d particles fills the box
[0, box_length)^d (periodic, or an isolated cube with physics.boundary =
"open") at uniform density with a tiny ambient pressure; the
blast energy is deposited as internal energy in the particles around the box
centre, weighted by the M4 kernel of the lattice's smoothing length (a
standard smooth start; the total is exactly `energy`).
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.scenes.lattice import cubic, cubic_rows, gas
from treesph.scenes.lattice import share as lattice_share

PARAMETERS = {
    "n_per_axis": Field("int", 32, minimum=8, doc="lattice particles per axis"),
    "box_length": Field("float", 1.0, above=0.0, doc="side of the (periodic or isolated) box"),
    "density": Field("float", 1.0, above=0.0, doc="ambient density"),
    "ambient_pressure": Field("float", 1e-6, above=0.0, doc="ambient pressure (cold: the blast is strong)"),
    "energy": Field("float", 1.0, above=0.0, doc="blast energy, deposited at the centre"),
    "injection_smoothing": Field("float", 1.0, above=0.0,
                                 doc="energy spread over the M4 kernel of this many lattice smoothing lengths"),
}


def check(scene):
    # periodic: the classic test; open: an isolated cube (used with self-gravity, which
    # treesph has for open boundaries only) -- its edge barely moves by the usual end time
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'sedov' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")


def _m4(q):
    w = np.where(q < 1.0, 1.0 - 1.5 * q ** 2 + 0.75 * q ** 3, 0.25 * np.clip(2.0 - q, 0.0, None) ** 3)
    return np.where(q < 2.0, w, 0.0)


def particle_count(scene):
    """How many particles build() makes (the memory check runs before it)."""
    return scene["initial_conditions"]["n_per_axis"] ** scene["scene"]["dimension"]


#: the generator builds a rank's share itself (build(scene, share=(rank, size))): no rank holds the whole set
DISTRIBUTED = True


def injection_weights(pos, centre, h0):
    """The M4 kernel weight of each point about the centre (zero beyond 2 h0)."""
    return _m4(np.linalg.norm(pos - centre, axis=1) / h0)


def build(scene, share=(0, 1)):
    """Particles [N rank / size, N (rank + 1) / size) of the lattice for share = (rank, size); every
    share of every rank count together is the same set, bit for bit."""
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    gamma = scene["hydro"]["gamma"]
    n, L = ic["n_per_axis"], ic["box_length"]
    dx = L / n
    start, stop = lattice_share(n ** dim, *share)
    pos = cubic_rows([n] * dim, [dx] * dim, [0.0] * dim, start, stop)
    mass = ic["density"] * dx ** dim
    u_ambient = ic["ambient_pressure"] / ((gamma - 1.0) * ic["density"])
    centre = np.full(dim, 0.5 * L)
    h0 = scene["hydro"]["eta"] * dx * ic["injection_smoothing"]
    # the weights' sum from the lattice points inside the kernel's support only (a small block,
    # the same on every rank), so the energy is exact whatever the rank count
    lo = max(int(np.floor((0.5 * L - 2.0 * h0) / dx - 0.5)), 0)
    hi = min(int(np.ceil((0.5 * L + 2.0 * h0) / dx - 0.5)) + 1, n)
    block = cubic([hi - lo] * dim, [dx] * dim, [lo * dx] * dim)
    block_weight = injection_weights(block, centre, h0)
    weight = injection_weights(pos, centre, h0)
    u = u_ambient + ic["energy"] * weight / (mass * block_weight.sum())
    particles = gas(pos, mass, ic["density"], u, dim, scene["hydro"]["eta"])
    particles.ids[:] = np.arange(start, stop)
    info = {"centre": centre, "energy": ic["energy"], "density": ic["density"], "gamma": gamma,
            "injected_particles": int(np.count_nonzero(block_weight))}
    return particles, np.full(dim, L), info
