"""A tidal disruption: a relaxed polytropic star on a parabolic (or elliptic) orbit about a
black hole, the [external] potential of the scene (Benz & Fulbright's and Sponholz's scene).

The star is the last snapshot of a relaxation run of the 'star' scene with this
scene's hydro, gravity and viscosity settings (the stretch-mapped glass, or random points,
relaxed by velocity damping, e-folding time 0.3 t_dyn, at fixed entropy, until
E_kin / |E_grav| < `relax_stop_ratio` or `relax_time` dynamical times), cached
under `star_cache` by its parameters, so a beta scan relaxes once.  Its centre
of mass is placed analytically on the orbit of pericentre r_p = r_t / beta,
r_t = R_* (M_bh / M_*)^(1/3), at distance `start_distance` r_t on the way in:
r = p / (1 + e cos f), p = r_p (1 + e), v = sqrt(G M_bh / p) (-sin f, e + cos f)
(the hole is fixed, so the orbit is about G M_bh alone).  info["pericentre_time"]
is when the centre of mass would reach pericentre (Barker's equation for e = 1,
Kepler's for e < 1).  About a Kerr hole the centre is placed on the geodesic of that
pericentre and `inclination_deg` to the hole's equator, found at pericentre and carried
backwards in time to the start distance (its coordinate time is the pericentre time), and
the debris energies are the geodesics' c^2 (E - 1).
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.exact.lane_emden import Polytrope
from treesph.scenes import star

PARAMETERS = {
    "polytropic_index": Field("float", 1.5, minimum=0.0, maximum=4.9, doc="the star's structure, as in 'star'"),
    "star_mass": Field("float", 1.0, above=0.0, doc="code units (solar masses with units.system = 'solar')"),
    "star_radius": Field("float", 1.0, above=0.0, doc="code units (solar radii with units.system = 'solar')"),
    "n_particles": Field("int", 2000, minimum=100, doc="particles of the (relaxed, cached) star"),
    "beta": Field("float", 1.0, above=0.0, doc="penetration factor r_t / r_p"),
    "eccentricity": Field("float", 1.0, minimum=0.0, maximum=1.0, doc="of the orbit about the hole (1: parabolic)"),
    "start_distance": Field("float", 3.0, above=1.0, doc="initial distance of the star's centre, in r_t"),
    "inclination_deg": Field("float", 0.0, minimum=0.0, maximum=180.0,
                             doc="kerr: the orbit's inclination to the hole's equator (0 prograde, 180 retrograde)"),
    **star.RELAXATION_PARAMETERS,
}


#: the holes whose orbits are a Hamiltonian flow in the drift: the star is placed on that orbit
RELATIVISTIC = ("kerr", "tejeda_rosswog")


def check(scene):
    star.refuse_anisotropic_hydro(scene)
    if scene["scene"]["dimension"] != 3:
        raise SceneError(f"initial_conditions = 'tde' is 3D, got scene.dimension = {scene['scene']['dimension']}")
    if scene["external"]["kind"] == "none":
        raise SceneError("initial_conditions = 'tde' needs a black hole: set external.kind = 'point_mass', "
                         "'paczynski_wiita', 'tejeda_rosswog' or 'kerr' and external.mass")
    if scene["physics"]["gravity"] != "tree" or scene["physics"]["hydro"] == "none":
        raise SceneError(f"initial_conditions = 'tde' needs physics.gravity = 'tree' and hydro, got "
                         f"{scene['physics']['gravity']!r}, {scene['physics']['hydro']!r}")
    ic = scene["initial_conditions"]
    if ic["polytropic_index"] <= 0.0 or scene["hydro"]["eos"] != "ideal":
        raise SceneError(f"initial_conditions = 'tde' needs initial_conditions.polytropic_index > 0 (got "
                         f"{ic['polytropic_index']}) and hydro.eos = 'ideal' (got {scene['hydro']['eos']!r})")
    from treesph.resources import check_memory

    check_memory(ic["n_particles"], "initial_conditions.n_particles")
    if not ic["start_distance"] * ic["beta"] > 1.0:
        raise SceneError(f"initial_conditions.start_distance = {ic['start_distance']} r_t must lie outside the "
                         f"pericentre r_t / beta = {1.0 / ic['beta']:.4g} r_t")
    e = ic["eccentricity"]
    r_t = ic["star_radius"] * (scene["external"]["mass"] / ic["star_mass"]) ** (1.0 / 3.0)
    r_p = r_t / ic["beta"]
    ext = scene["external"]
    if ext["accretion_radius"] > 0.0 and r_p <= ext["accretion_radius"]:
        raise SceneError(f"initial_conditions.beta = {ic['beta']}: the pericentre r_t / beta = {r_p:.4g} lies inside "
                         f"external.accretion_radius = {ext['accretion_radius']:g}; allowed: beta < "
                         f"{r_t / ext['accretion_radius']:.4g}, or a smaller accretion radius")
    if ext["kind"] == "paczynski_wiita":
        from astropy.constants import c

        r_s = 2.0 * scene["gravity"]["G"] * ext["mass"] / (float(c.cgs.value) / scene["units"]["velocity_in_cm_per_s"]) ** 2
        if r_p <= r_s:
            raise SceneError(f"initial_conditions.beta = {ic['beta']}: the pericentre {r_p:.4g} lies inside the "
                             f"hole's Schwarzschild radius r_s = {r_s:.4g}; allowed: beta < {r_t / r_s:.4g}")
    if e < 1.0:
        apo = r_p * (1.0 + e) / (1.0 - e)
        if ic["start_distance"] * r_t > apo:
            raise SceneError(f"initial_conditions.start_distance = {ic['start_distance']} r_t lies beyond the "
                             f"orbit's apocentre ({apo / r_t:.3g} r_t)")
    if ext["kind"] != "kerr" and ic["inclination_deg"] != 0.0:
        raise SceneError(f"initial_conditions.inclination_deg = {ic['inclination_deg']} is measured from a spinning "
                         f"hole's equator; a {ext['kind']!r} hole does not spin: it needs external.kind = 'kerr'")
    if ext["kind"] in RELATIVISTIC:
        from treesph.gravity.external import make_external

        hole = make_external(scene)
        r_p_geo = r_p / hole.length
        if r_p_geo <= hole.horizon:
            raise SceneError(f"initial_conditions.beta = {ic['beta']}: the pericentre {r_p_geo:.4g} G M / c^2 lies "
                             f"inside the hole's capture radius {hole.horizon:.4g} ({ext['kind']})")
        try:
            relativistic_orbit(scene, hole)
        except ValueError as exc:
            raise SceneError(f"initial_conditions.beta = {ic['beta']}, inclination_deg = {ic['inclination_deg']}: "
                             f"{exc}") from None
    star.resolve_softening(scene, ic["polytropic_index"], ic["star_mass"], ic["star_radius"], ic["n_particles"])


def relativistic_orbit(scene, hole):
    """The star's centre on the Kerr geodesic (or the Tejeda-Rosswog orbit) of pericentre r_t / beta
    (eccentricity e, inclination to the hole's equator) at start_distance r_t on the way in: (pos, vel, time to pericentre) in
    code units (kerr_orbits.incoming_state: the periapsis state carried backwards in time)."""
    from treesph.gravity.kerr import coordinate_velocity
    from treesph.gravity.kerr_orbits import incoming_state

    ic = scene["initial_conditions"]
    r_t = ic["star_radius"] * (scene["external"]["mass"] / ic["star_mass"]) ** (1.0 / 3.0)
    r_p, e = r_t / ic["beta"] / hole.length, ic["eccentricity"]
    x, mom, t = incoming_state(r_p * (1.0 + e), e, ic["inclination_deg"], hole.spin,
                               ic["start_distance"] * r_t / hole.length, model=hole.flow_model)
    pos, vel = hole.from_hole(x[None], coordinate_velocity(x[None], mom[None], hole.spin, model=hole.flow_model))
    return pos[0], vel[0], float(t * hole.gm / hole.c ** 3)


def relaxed_star(scene, comm=None, claim=True):
    """Path of this encounter's relaxed star (relaxed and cached on first use; collective with comm;
    claim = False: the path alone)."""
    ic = scene["initial_conditions"]
    return star.relaxed_star(scene, ic["polytropic_index"], ic["star_mass"], ic["star_radius"], ic["n_particles"],
                             ic["relax_time"], ic["relax_stop_ratio"], ic["star_cache"], method=ic["relax_method"],
                             timestep=ic["relax_timestep"], comm=comm, claim=claim, start=ic["relax_start"],
                             entropy=ic["relax_entropy"])


def orbit_state(GM, r_p, e, r0):
    """Position, velocity (in the orbital plane x-y) at distance r0 on the way in, and the time
    to pericentre."""
    p = r_p * (1.0 + e)
    cos_f = (p / r0 - 1.0) / e if e > 0 else 1.0
    f = -np.arccos(np.clip(cos_f, -1.0, 1.0))
    pos = r0 * np.array([np.cos(f), np.sin(f), 0.0])
    vel = np.sqrt(GM / p) * np.array([-np.sin(f), e + np.cos(f), 0.0])
    if e == 1.0:
        D = np.tan(0.5 * abs(f))
        t_peri = 0.5 * np.sqrt(p ** 3 / GM) * (D + D ** 3 / 3.0)
    else:
        a = r_p / (1.0 - e)
        E = 2.0 * np.arctan(np.sqrt((1.0 - e) / (1.0 + e)) * np.tan(0.5 * abs(f)))
        t_peri = np.sqrt(a ** 3 / GM) * (E - e * np.sin(E))
    return pos, vel, float(t_peri)


def prepare(scene, comm):
    """Relax (and cache) the star before the build reads it: a run on all ranks (collective)."""
    relaxed_star(scene, comm)


#: the generator builds a rank's share itself: each rank reads its rows of the cached star
DISTRIBUTED = True


def build(scene, share=(0, 1)):
    ic = scene["initial_conditions"]
    p = star.load_relaxed(relaxed_star(scene, claim=False), share)
    M_bh = scene["external"]["mass"]
    G = scene["gravity"]["G"]
    r_t = ic["star_radius"] * (M_bh / ic["star_mass"]) ** (1.0 / 3.0)
    r_p = r_t / ic["beta"]
    if scene["external"]["kind"] in RELATIVISTIC:
        from treesph.gravity.external import make_external

        pos, vel, t_peri = relativistic_orbit(scene, make_external(scene))   # includes the hole's position
        pos = pos - np.asarray(scene["external"]["position"], dtype=np.float64)
    else:
        pos, vel, t_peri = orbit_state(G * M_bh, r_p, ic["eccentricity"], ic["start_distance"] * r_t)
    p.pos += pos + np.asarray(scene["external"]["position"], dtype=np.float64)
    p.vel += vel
    polytrope = Polytrope(ic["polytropic_index"], ic["star_mass"], ic["star_radius"], G)
    info = {"tidal_radius": r_t, "pericentre": r_p, "pericentre_time": t_peri, "polytrope": polytrope,
            "dynamical_time": polytrope.dynamical_time, "orbit_start": (pos, vel),
            "energy_spread": G * M_bh * ic["star_radius"] / r_t ** 2, "relaxed_star": str(relaxed_star(scene, claim=False))}
    return p, np.full(3, np.inf), info


# -- diagnostics of a snapshot ----------------------------------------------------------------
def remnant(snap, iterations=50):
    """The self-bound remnant of the star in a snapshot: mask, centre of mass and velocity
    (see `remnant_of`)."""
    g = snap.raw
    x, v, m, phi = (np.asarray(g[k], dtype=np.float64) for k in ("Coordinates", "Velocities", "Masses", "Potential"))
    gravity = snap.scene["gravity"]
    return remnant_of(x, v, m, phi, gravity["softening"], gravity["G"], iterations)


def remnant_of(x, v, m, phi, softening, G, iterations=50):
    """The self-bound set, the field's standard iteration: a particle is bound when 1/2 |v - v_c|^2
    + phi_bound < 0, phi_bound the potential of the currently bound particles alone (the tree with
    the others' masses set to zero, so particles may rejoin), v_c their mean velocity; starts from
    the full self-gravity potential phi.  Thermal energy is left out (as Guillochon & Ramirez-Ruiz
    2013 and Mainetti et al. 2017 do for the remnant).  Returns (mask, centre of mass, velocity)."""
    from treesph.tree.api import Tree

    bound = np.ones(len(m), dtype=bool)
    for _ in range(iterations):
        if not bound.any():
            break
        vc = np.sum(m[bound, None] * v[bound], axis=0) / m[bound].sum()
        new = 0.5 * np.einsum("ij,ij->i", v - vc, v - vc) + phi < 0.0
        if np.array_equal(new, bound):
            break
        bound = new
        if bound.any():
            _, phi = Tree(x, m * bound).gravity(theta=0.5, softening=softening, G=G)
    if not bound.any():
        return bound, None, None
    xc = np.sum(m[bound, None] * x[bound], axis=0) / m[bound].sum()
    vc = np.sum(m[bound, None] * v[bound], axis=0) / m[bound].sum()
    return bound, xc, vc


def remnant_history(outdir, after=None):
    """[(t, self-bound fraction of the star's mass)] over a run's snapshots (only those later than
    `after`: a run that was continued adds its new snapshots to the history it has)."""
    from treesph.io import load
    from treesph.io.snapshot import series

    out = []
    for path in series(outdir):
        snap = load(path)
        if after is not None and float(snap.header["Time"]) <= after:
            continue
        bound, _, _ = remnant(snap)
        m = np.asarray(snap.raw["Masses"])
        out.append((float(snap.header["Time"]), float(m[bound].sum() / m.sum())))
    return out


#: the remnant has converged when its mass changes by less than this fraction of the star's per
#: CONVERGENCE_WINDOW dynamical times
CONVERGENCE_CHANGE, CONVERGENCE_WINDOW = 0.01, 10.0


def remnant_convergence(history, t_dyn):
    """(final bound fraction, its change over the last CONVERGENCE_WINDOW t_dyn or None, converged)."""
    t_end, final = history[-1]
    earlier = [f for t, f in history if t <= t_end - CONVERGENCE_WINDOW * t_dyn]
    if not earlier:
        return final, None, False
    change = final - earlier[-1]
    return final, change, abs(change) < CONVERGENCE_CHANGE


def summary(sim):
    """The line a finished encounter prints: the self-bound remnant and whether it has converged."""
    history = remnant_history(sim.output_dir)
    final, change, converged = remnant_convergence(history, float(sim.info.get("dynamical_time", 1.0)))
    trend = ("no snapshot 10 t_dyn earlier to judge convergence" if change is None else
             f"{change:+.3f} over the last {CONVERGENCE_WINDOW:g} t_dyn: "
             + ("converged" if converged else f"not converged (|change| >= {CONVERGENCE_CHANGE:g})"))
    return (f"self-bound remnant at t = {history[-1][0]:.4g}: {final:.3f} of the star's mass "
            f"(Delta M / M = {1.0 - final:.3f}); {trend}")


def orbital_energies(snap):
    """Specific orbital energy of every gas particle about the hole, eps = v^2/2 - G M / r
    (the hole's velocity is zero: it is fixed); about a Kerr hole the geodesic's c^2 (E - 1), about
    a Tejeda-Rosswog hole its Hamiltonian H."""
    g = snap.raw
    scene = snap.scene
    if scene["external"]["kind"] in RELATIVISTIC:
        from treesph.gravity.external import make_external

        return make_external(scene).specific_energy(np.asarray(g["Coordinates"]), np.asarray(g["Velocities"]))
    bh = snap.black_hole
    GM = scene["gravity"]["G"] * float(np.asarray(bh["BH_Mass"]).ravel()[0])
    d = np.asarray(g["Coordinates"]) - np.asarray(bh["Coordinates"]).reshape(3)
    r = np.linalg.norm(d, axis=1)
    v = np.asarray(g["Velocities"])
    return 0.5 * np.einsum("ij,ij->i", v, v) - GM / r


def debris_orbits(snap):
    """Per gas particle of the snapshot, its orbit about the hole: (specific energy, radial period,
    periapsis advance per radial period, nodal precession per radial period), code units and
    radians, nan for unbound particles.  About a Kerr or Tejeda-Rosswog hole from the orbit's
    fundamental frequencies (`KerrHole.debris_orbits`); about a point mass Kepler's
    2 pi G M (-2 eps)^(-3/2), no precession (a Paczynski-Wiita hole gets the same Keplerian
    estimate: its own orbits precess)."""
    eps = orbital_energies(snap)
    scene = snap.scene
    g = snap.raw
    if scene["external"]["kind"] in RELATIVISTIC:
        from treesph.gravity.external import make_external

        period, apsidal, nodal = make_external(scene).debris_orbits(np.asarray(g["Coordinates"]),
                                                                   np.asarray(g["Velocities"]))
        return eps, period, apsidal, nodal
    GM = scene["gravity"]["G"] * float(np.asarray(snap.black_hole["BH_Mass"]).ravel()[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        period = np.where(eps < 0, 2.0 * np.pi * GM * np.abs(2.0 * eps) ** -1.5, np.nan)
    zero = np.where(eps < 0, 0.0, np.nan)
    return eps, period, zero, zero.copy()


def fallback_rate(period, mass, bins=60):
    """Mdot(t) of the bound debris: a particle of radial period T (nan or inf: unbound) returns to
    pericentre T after the star's passage (the frozen-in approximation: every orbit counted from
    pericentre).  Returns (t, Mdot) at the bin centres."""
    bound = np.isfinite(period) & (period > 0)
    t = period[bound]
    edges = np.geomspace(t.min(), t.max(), bins + 1)
    counts, _ = np.histogram(t, bins=edges, weights=mass[bound])
    centres = np.sqrt(edges[1:] * edges[:-1])
    return centres, counts / np.diff(edges)


#: a remnant is a star only while its peak density is at least this fraction of the star's
#: initial central density (measured 10 time units after pericentre at 1000 particles: surviving
#: cores keep >= 4%, marginally self-bound stream pieces <= 1.5%)
CORE_DENSITY_FRACTION = 0.02


def surviving_core(snap, initial_central_density, fraction=CORE_DENSITY_FRACTION):
    """(core survives, remnant mass fraction, the bound set's peak density over the initial one)."""
    bound, _, _ = remnant(snap)
    m = np.asarray(snap.raw["Masses"])
    peak = float(np.asarray(snap.raw["Density"])[bound].max()) if bound.any() else 0.0
    ratio = peak / initial_central_density
    return ratio >= fraction, float(m[bound].sum() / m.sum()), ratio
