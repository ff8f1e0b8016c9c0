"""A cold gas stream through pericentre about a point mass (no self-gravity): the encounters'
failure case for viscosity switches (Nixon, Coughlin et al. 2026, arXiv:2605.20327).

The particles start on confocal, coaxial parabolas about the hole (external.kind = "point_mass",
mass M), pericentre distances q in q0 (1 -/+ width / 2) across the stream, and spread along it in
time of pericentre passage; a 2D run in the orbital plane.  Coaxial confocal parabolas never cross
(r = 2q / (1 + cos nu) scales with q at every true anomaly), so the ballistic flow is smooth and
shock-free: the stream narrows towards pericentre and widens after it, while along its length it
is stretched as it falls in and compressed as it climbs out, so div v changes sign there.  The exact
flow is adiabatic: every particle keeps its entropy, so any entropy an artificial viscosity adds
is numerical.  The stream is cold (`mach` = bulk speed / sound speed at the start) but not
pressureless: its free edges expand at the sound speed, which spreads the pericentres (0.029 to
0.046 q0 over the run without viscosity) and the orbital energies a little (3e-4 G M / q0), so
the orbit spreads a viscosity causes are read against the inviscid run's (`stream_measures`).

Parabola (Barker's equation, G M = mu, p = 2 q): D = tan(nu / 2), t - t_peri = sqrt(2 q^3 / mu)
(D + D^3 / 3), r = q (1 + D^2), v_r = sqrt(mu / p) sin nu, v_t = sqrt(mu / p) (1 + cos nu).
A 3D stream is not offered: orbits of different inclination meet at the line of nodes, where the
real flow shocks (the nozzle), so its exact solution is not adiabatic.
"""
import numpy as np

from treesph.particles import ParticleSet
from treesph.scenes.lattice import share as lattice_share
from treesph.schema import Field, SceneError

PARAMETERS = {
    "pericentre": Field("float", 1.0, above=0.0, doc="q0, the central parabola's pericentre distance"),
    "width": Field("float", 0.1, above=0.0, maximum=1.0, doc="the pericentres span q0 (1 -/+ width / 2)"),
    "start_radius": Field("float", 10.0, above=1.0, doc="the stream's centre starts at this r / q0, falling in"),
    "length": Field("float", 1.0, above=0.0, doc="the stream's length at the start, in time of pericentre "
                                                  "passage, as a fraction of the centre's time to pericentre"),
    "n_across": Field("int", 12, minimum=2, doc="parabolas across the stream"),
    "mach": Field("float", 100.0, above=1.0, doc="the centre's speed over the sound speed at the start (cold)"),
    "density": Field("float", 1.0, above=0.0, doc="the stream's mean density at the start (sets the masses)"),
}


def check(scene):
    if scene["scene"]["dimension"] != 2:
        raise SceneError(f"initial_conditions = 'stream' is a 2D scene (in the orbital plane), got scene.dimension "
                         f"= {scene['scene']['dimension']}: a 3D stream's orbits meet at the line of nodes, "
                         "where the exact flow shocks")
    if scene["external"]["kind"] != "point_mass":
        raise SceneError(f"initial_conditions = 'stream' needs external.kind = 'point_mass' (the hole the "
                         f"stream passes), got {scene['external']['kind']!r}")
    if scene["physics"]["boundary"] != "open" or scene["physics"]["gravity"] != "none":
        raise SceneError("initial_conditions = 'stream' needs physics.boundary = 'open' and physics.gravity = "
                         f"'none' (no self-gravity), got {scene['physics']['boundary']!r}, "
                         f"{scene['physics']['gravity']!r}")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'stream' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")
    if any(scene["external"]["position"]):
        raise SceneError(f"initial_conditions = 'stream' puts the hole at the origin: external.position = "
                         f"{scene['external']['position']} must be [0, 0, 0]")


def barker_anomaly(time, q, mu):
    """D = tan(nu / 2) at `time` after pericentre on the parabola of pericentre q (Cardano's root
    of D^3 + 3 D = 3 M, M = time / sqrt(2 q^3 / mu))."""
    m = time / np.sqrt(2.0 * q ** 3 / mu)
    root = np.sqrt(2.25 * m * m + 1.0)
    return np.cbrt(1.5 * m + root) + np.cbrt(1.5 * m - root)


def parabolic_state(time, q, mu):
    """(positions (n, 2), velocities (n, 2)) at `time` after pericentre on parabolas of pericentre
    q (pericentre on +x, motion anticlockwise)."""
    d = barker_anomaly(time, q, mu)
    r = q * (1.0 + d * d)
    cos_nu, sin_nu = (1.0 - d * d) / (1.0 + d * d), 2.0 * d / (1.0 + d * d)
    speed = np.sqrt(mu / (2.0 * q))
    v_r, v_t = speed * sin_nu, speed * (1.0 + cos_nu)
    pos = np.stack([r * cos_nu, r * sin_nu], axis=1)
    vel = np.stack([v_r * cos_nu - v_t * sin_nu, v_r * sin_nu + v_t * cos_nu], axis=1)
    return pos, vel


def start_time(ic, mu):
    """The central parabola's time of the stream's centre at the start (< 0: before pericentre)."""
    q0 = ic["pericentre"]
    d = -np.sqrt(ic["start_radius"] - 1.0)          # r = q0 (1 + D^2), falling in: D < 0
    return float(np.sqrt(2.0 * q0 ** 3 / mu) * (d + d ** 3 / 3.0))


def _layout(ic, mu):
    """Rows of the stream: the pericentre of each parabola, the start time and step along it,
    the count along it, and the spacing across it."""
    q0 = ic["pericentre"]
    across = ic["n_across"]
    q = q0 * (1.0 + ic["width"] * ((np.arange(across) + 0.5) / across - 0.5))
    t0 = start_time(ic, mu)
    spacing = across_spacing(ic, mu)
    _, vel = parabolic_state(np.array([t0]), np.array([q0]), mu)
    dt = spacing / float(np.linalg.norm(vel))       # the same spacing along the stream
    span = ic["length"] * abs(t0)
    along = max(2, int(round(span / dt)))
    return q, t0, dt, along, spacing


def across_spacing(ic, mu):
    """The distance between neighbouring parabolas at the stream's centre at the start, normal to
    the flow: their radial separation r dq / q times the sine of the flow's angle to the radius,
    v_t / v (the infall is nearly radial far out, so this is much less than r dq / q)."""
    q0 = ic["pericentre"]
    r0 = q0 * ic["start_radius"]
    _, vel = parabolic_state(np.array([start_time(ic, mu)]), np.array([q0]), mu)
    tangential = np.sqrt(2.0 * mu * q0) / r0                 # h / r
    return r0 * ic["width"] / ic["n_across"] * tangential / float(np.linalg.norm(vel))


def particle_count(scene):
    ic = scene["initial_conditions"]
    return ic["n_across"] * _layout(ic, scene["gravity"]["G"] * scene["external"]["mass"])[3]


#: the generator builds a rank's share itself (build(scene, share=(rank, size))): each particle is a
#: function of its row of the (parabola, time) lattice
DISTRIBUTED = True


def _rows(q, t0, dt, along, rows):
    """(time after pericentre, pericentre) of the lattice rows `rows` (parabola-major order):
    alternate parabolas shifted by half a time step (the shear of the infall turns that into a
    small offset in space: the rows are nearly aligned)."""
    across, k = np.divmod(rows, along)
    times = t0 + ((k - 0.5 * (along - 1)) + 0.5 * (across % 2)) * dt
    return times, q[across]


def build(scene, share=(0, 1)):
    """Rows [N rank / size, N (rank + 1) / size) of the stream for share = (rank, size): the
    shares of any rank count together are the serial stream, bit for bit."""
    ic = scene["initial_conditions"]
    mu = scene["gravity"]["G"] * scene["external"]["mass"]
    q, t0, dt, along, spacing = _layout(ic, mu)
    total = len(q) * along
    start, stop = lattice_share(total, *share)
    pos, vel = parabolic_state(*_rows(q, t0, dt, along, np.arange(start, stop)), mu)
    # the sound speed from the whole stream's mean speed, summed parabola by parabola in a fixed
    # order (every rank the same number, without holding the stream)
    speed = 0.0
    for i in range(len(q)):
        _, row_vel = parabolic_state(*_rows(q, t0, dt, along, np.arange(i * along, (i + 1) * along)), mu)
        speed += float(np.linalg.norm(row_vel, axis=1).sum())
    sound = speed / total / ic["mach"]
    mass = ic["density"] * spacing ** 2             # one lattice cell at the mean density
    gamma = scene["hydro"]["gamma"]
    p = ParticleSet(stop - start, 2)
    p.pos[:, :2] = pos
    p.vel[:, :2] = vel
    p.mass[:] = mass
    p.rho[:] = ic["density"]
    p.u[:] = sound ** 2 / (gamma * (gamma - 1.0))
    p.h[:] = scene["hydro"]["eta"] * spacing
    p.ids[:] = np.arange(start, stop)
    info = {"pericentre_passage": -t0, "mu": mu}
    return p, np.full(2, np.inf), info


def orbital_elements(pos, vel, mu):
    """(specific orbital energy, pericentre distance) of each particle about the hole."""
    r = np.linalg.norm(pos[:, :2], axis=1)
    energy = 0.5 * np.einsum("ij,ij->i", vel[:, :2], vel[:, :2]) - mu / r
    h = pos[:, 0] * vel[:, 1] - pos[:, 1] * vel[:, 0]
    # r_p = p / (1 + e), p = h^2 / mu, e = sqrt(1 + 2 energy h^2 / mu^2)
    e = np.sqrt(np.maximum(1.0 + 2.0 * energy * h * h / mu ** 2, 0.0))
    return energy, h * h / mu / (1.0 + e)


def entropy(u, rho, gamma):
    """The entropic function A = P / rho^gamma = (gamma - 1) u rho^(1 - gamma) of an ideal gas."""
    return (gamma - 1.0) * u * rho ** (1.0 - gamma)


def stream_measures(pos, vel, mass, u, rho, entropy0, mu, q0, gamma):
    """What the numerical dissipation did: the mass-weighted mean and the largest relative entropy
    gain (P / rho^gamma against each particle's own at the start; exact 0), and the rms spread of
    the specific orbital energy in mu / q0 (exact 0: every orbit is parabolic), the fan that
    spreads the debris."""
    gain = entropy(u, rho, gamma) / entropy0 - 1.0
    energy, _ = orbital_elements(pos, vel, mu)
    return {"entropy_gain": float(np.sum(mass * gain) / mass.sum()), "entropy_gain_max": float(gain.max()),
            "energy_spread": float(np.sqrt(np.sum(mass * energy ** 2) / mass.sum()) / (mu / q0))}
