"""Pure N-body initial conditions (collisionless particles, PartType1; no hydro, no neighbours).

model = "plummer"  Plummer's (1911) sphere of `n_particles` equal masses in Hénon units
                   (G = M = 1, E = -1/4; scale length a = 3 pi / 16), positions from its
                   cumulative mass M(r) = r^3 / (r^2 + a^2)^(3/2) cut at `cutoff` a,
                   speeds by von Neumann rejection from the isotropic distribution function
                   (Aarseth, Hénon & Wielen 1974), centre of mass at rest at the origin.
model = "triple"   a hierarchical triple: an inner binary (masses m1, m2, semi-major axis
                   `inner_a`, eccentricity `inner_e`) at its pericentre, orbited by m3 on an
                   outer orbit (`outer_a`, `outer_e`, `outer_inclination` in degrees) about
                   the binary's centre of mass, also from its pericentre; G from [gravity].
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.particles import DARK_MATTER, ParticleSet
from treesph.scenes.lattice import share as lattice_share

PARAMETERS = {
    "model": Field("str", "plummer", allowed=["plummer", "triple"],
                   doc="a Plummer sphere (Henon units) or a hierarchical triple"),
    "n_particles": Field("int", 256, minimum=2, doc="plummer: number of particles"),
    "seed": Field("int", 1, minimum=0, doc="plummer: random seed"),
    "cutoff": Field("float", 10.0, above=1.0, doc="plummer: outermost radius, in scale lengths"),
    "masses": Field("list", [1.0, 1.0, 1.0], items=Field("float", above=0.0), length=3,
                    doc="triple: m1, m2 (inner binary), m3"),
    "inner_a": Field("float", 0.1, above=0.0, doc="triple: semi-major axis of the inner binary"),
    "inner_e": Field("float", 0.0, minimum=0.0, maximum=0.99, doc="triple: its eccentricity"),
    "outer_a": Field("float", 1.0, above=0.0, doc="triple: semi-major axis of the outer orbit"),
    "outer_e": Field("float", 0.0, minimum=0.0, maximum=0.99, doc="triple: its eccentricity"),
    "outer_inclination": Field("float", 0.0, doc="triple: degrees between the two orbital planes"),
}

PLUMMER_SCALE = 3.0 * np.pi / 16.0      # Hénon units: virial radius 1


def check(scene):
    if scene["scene"]["dimension"] != 3:
        raise SceneError(f"initial_conditions = 'nbody' is 3D, got scene.dimension = {scene['scene']['dimension']}")
    if scene["physics"]["hydro"] != "none":
        raise SceneError(f"initial_conditions = 'nbody' has no gas: physics.hydro must be 'none', got "
                         f"{scene['physics']['hydro']!r}")
    if scene["physics"]["gravity"] not in ("tree", "direct", "none"):
        raise SceneError(f"initial_conditions = 'nbody' needs physics.gravity = 'tree', 'direct' or 'none' "
                         f"(test particles in an external potential), got {scene['physics']['gravity']!r}")
    ic = scene["initial_conditions"]
    if ic["model"] == "triple":
        m = ic["masses"]
        if len(m) != 3 or not all(isinstance(x, (int, float)) and x > 0 for x in m):
            raise SceneError(f"initial_conditions.masses = {m!r} must be three positive numbers")
        if not ic["outer_a"] * (1.0 - ic["outer_e"]) > 2.0 * ic["inner_a"] * (1.0 + ic["inner_e"]):
            raise SceneError(f"initial_conditions.outer_a = {ic['outer_a']}: the outer pericentre must lie "
                             f"beyond twice the inner apocentre ({2 * ic['inner_a'] * (1 + ic['inner_e']):g}) "
                             "for a hierarchical triple")


#: bodies per random stream of a Plummer sphere: chunk k draws from its own stream (the seed's
#: k-th spawned child), so any rank makes any chunk alone, whatever the rank count
PLUMMER_CHUNK = 4096


def _plummer_chunk(k, n, seed, cutoff):
    """Positions and velocities of bodies [k C, min((k + 1) C, n)) (C = PLUMMER_CHUNK), before the
    centre-of-mass shift."""
    count = min(PLUMMER_CHUNK, n - k * PLUMMER_CHUNK)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
    a = PLUMMER_SCALE
    m_cut = cutoff ** 3 / (cutoff ** 2 + 1.0) ** 1.5
    x = rng.random(count) * m_cut
    r = a / np.sqrt(x ** (-2.0 / 3.0) - 1.0)
    pos = r[:, None] * _isotropic(rng, count)
    # escape speed sqrt(2 |phi|), phi = -1 / sqrt(r^2 + a^2); q = v / v_esc from g(q) = q^2 (1 - q^2)^(7/2)
    v_esc = np.sqrt(2.0) * (r ** 2 + a ** 2) ** -0.25
    q = np.empty(count)
    todo = np.arange(count)
    while todo.size:
        trial = rng.random(todo.size)
        accept = rng.random(todo.size) * 0.1 < trial ** 2 * (1.0 - trial ** 2) ** 3.5
        q[todo[accept]] = trial[accept]
        todo = todo[~accept]
    vel = (q * v_esc)[:, None] * _isotropic(rng, count)
    return pos, vel


def plummer(n, seed, cutoff, share=(0, 1)):
    """(pos, vel, mass) of a Plummer sphere in Hénon units: bodies [n rank / size, n (rank + 1) /
    size) for share = (rank, size).  The centre of mass and its velocity are summed chunk by chunk
    over the whole sphere (every rank draws every chunk once, holding one at a time), so the shares
    of any rank count together are the serial sphere, bit for bit."""
    first, last = lattice_share(n, *share)
    mass = 1.0 / n
    moment, momentum = np.zeros(3), np.zeros(3)
    pos_parts, vel_parts = [], []
    for k in range((n + PLUMMER_CHUNK - 1) // PLUMMER_CHUNK):
        pos, vel = _plummer_chunk(k, n, seed, cutoff)
        moment += mass * pos.sum(axis=0)
        momentum += mass * vel.sum(axis=0)
        a, b = max(first - k * PLUMMER_CHUNK, 0), min(last - k * PLUMMER_CHUNK, len(pos))
        if a < b:
            pos_parts.append(pos[a:b])
            vel_parts.append(vel[a:b])
    pos = np.concatenate(pos_parts) if pos_parts else np.zeros((0, 3))
    vel = np.concatenate(vel_parts) if vel_parts else np.zeros((0, 3))
    return pos - moment, vel - momentum, np.full(len(pos), mass)


def _isotropic(rng, n):
    z = rng.uniform(-1.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    s = np.sqrt(1.0 - z ** 2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def kepler_pericentre(total_mass, a, e, G):
    """Relative position and velocity of a two-body orbit at pericentre, in the x-y plane."""
    r_p = a * (1.0 - e)
    v_p = np.sqrt(G * total_mass * (1.0 + e) / r_p)
    return np.array([r_p, 0.0, 0.0]), np.array([0.0, v_p, 0.0])


def triple(masses, inner_a, inner_e, outer_a, outer_e, inclination_deg, G):
    m1, m2, m3 = masses
    r_in, v_in = kepler_pericentre(m1 + m2, inner_a, inner_e, G)
    r_out, v_out = kepler_pericentre(m1 + m2 + m3, outer_a, outer_e, G)
    inc = np.radians(inclination_deg)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(inc), -np.sin(inc)], [0.0, np.sin(inc), np.cos(inc)]])
    r_out, v_out = rot @ r_out, rot @ v_out
    mb = m1 + m2
    pos = np.array([-m2 / mb * r_in, m1 / mb * r_in, np.zeros(3)])
    vel = np.array([-m2 / mb * v_in, m1 / mb * v_in, np.zeros(3)])
    pos[:2] -= m3 / (mb + m3) * r_out
    vel[:2] -= m3 / (mb + m3) * v_out
    pos[2] = mb / (mb + m3) * r_out
    vel[2] = mb / (mb + m3) * v_out
    return pos, vel, np.array([m1, m2, m3], dtype=np.float64)


def particle_count(scene):
    """How many bodies build() makes."""
    ic = scene["initial_conditions"]
    return ic["n_particles"] if ic["model"] == "plummer" else 3


#: the generator builds a rank's share itself (build(scene, share=(rank, size))); a triple is three
#: bodies, made whole and cut
DISTRIBUTED = True


def build(scene, share=(0, 1)):
    ic = scene["initial_conditions"]
    if ic["model"] == "plummer":
        pos, vel, mass = plummer(ic["n_particles"], ic["seed"], ic["cutoff"], share)
        first = lattice_share(ic["n_particles"], *share)[0]
        info = {"model": "plummer", "crossing_time": 2.0 * np.sqrt(2.0)}
    else:
        G = scene["gravity"]["G"]
        pos, vel, mass = triple([float(x) for x in ic["masses"]], ic["inner_a"], ic["inner_e"], ic["outer_a"],
                                ic["outer_e"], ic["outer_inclination"], G)
        m = mass
        info = {"model": "triple",
                "inner_period": 2.0 * np.pi * np.sqrt(ic["inner_a"] ** 3 / (G * (m[0] + m[1]))),
                "outer_period": 2.0 * np.pi * np.sqrt(ic["outer_a"] ** 3 / (G * m.sum()))}
        rows = slice(*lattice_share(3, *share))
        pos, vel, mass, first = pos[rows], vel[rows], mass[rows], rows.start
    p = ParticleSet(len(mass), 3)
    p.ptype[:] = DARK_MATTER
    p.pos[:] = pos
    p.vel[:] = vel
    p.mass[:] = mass
    p.ids[:] = np.arange(first, first + len(mass))
    return p, np.full(3, np.inf), info
