"""Tidal disruptions at low resolution: the orbit against REBOUND, a full disruption at beta = 3,
a distant passage at beta = 0.3 (gamma = 5/3)."""
import pathlib

import numpy as np
import pytest

from treesph.config import SceneError, load_scene
from treesph.io import load
from treesph.scenes import tde
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cache(star_cache, seed_star_glass):
    seed_star_glass(star_cache, ROOT / "runs" / "star_stability.toml")      # the stability bench's star too
    return star_cache


def encounter(tmp_path, cache, beta, start, end, interval, *sets):
    return Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True,
                                 sets=["initial_conditions.n_particles=500", f"initial_conditions.beta={beta}",
                                       f"initial_conditions.start_distance={start}", f"initial_conditions.star_cache={cache}",
                                       "initial_conditions.relax_time=4.0", f"run.end_time={end}",
                                       f"run.output_interval={interval}", *sets],
                                 run={"output_dir": str(tmp_path)})


def test_orbit_placement_matches_rebound():
    import rebound

    GM, r_p = 1e6, 100.0
    pos, vel, t_peri = tde.orbit_state(GM, r_p, 1.0, 300.0)
    assert np.linalg.norm(pos) == pytest.approx(300.0)
    assert 0.5 * vel @ vel - GM / 300.0 == pytest.approx(0.0, abs=1e-9 * GM / 300.0)     # parabolic
    sim = rebound.Simulation()
    sim.integrator = "ias15"
    sim.add(m=GM)
    sim.add(m=0.0, x=pos[0], y=pos[1], z=pos[2], vx=vel[0], vy=vel[1], vz=vel[2])
    sim.integrate(t_peri, exact_finish_time=1)
    q = sim.particles[1]
    # Barker's equation puts pericentre (r_p, 0) at t_peri
    assert np.hypot(q.x - r_p, q.y) < 1e-8 * r_p
    pos, vel, t_e = tde.orbit_state(GM, r_p, 0.5, 250.0)
    sim = rebound.Simulation()
    sim.add(m=GM)
    sim.add(m=0.0, x=pos[0], y=pos[1], vx=vel[0], vy=vel[1])
    sim.integrate(t_e, exact_finish_time=1)
    assert np.hypot(sim.particles[1].x - r_p, sim.particles[1].y) < 1e-8 * r_p


def test_centre_of_mass_follows_rebound_before_pericentre(tmp_path, cache):
    import rebound

    sim = encounter(tmp_path, cache, 1.0, 3.0, 3.0, 0.5)
    p = sim.particles
    x0 = np.sum(p.mass[:, None] * p.pos, axis=0) / p.mass.sum()
    v0 = np.sum(p.mass[:, None] * p.vel, axis=0) / p.mass.sum()
    reb = rebound.Simulation()
    reb.integrator = "ias15"
    reb.add(m=1e6)
    reb.add(m=0.0, x=x0[0], y=x0[1], z=x0[2], vx=v0[0], vy=v0[1], vz=v0[2])
    sim.run()
    worst = 0.0
    for k in range(1, 7):       # t = 0.5 ... 3.0, pericentre at 3.33
        snap = load(tmp_path / f"snapshot_{k:04d}.hdf5")
        m, x = snap.raw["Masses"], snap.raw["Coordinates"]
        com = np.sum(m[:, None] * x, axis=0) / m.sum()
        reb.integrate(float(snap.header["Time"]), exact_finish_time=1)
        q = reb.particles[1]
        worst = max(worst, np.linalg.norm(com - [q.x, q.y, q.z]) / np.linalg.norm(com))
    # tidal forces on an extended star move its centre of mass off the point-mass orbit at
    # order (R/r)^2; measured 1.4e-7 of the distance at t = 0.5 growing to 6.4e-6 at 0.9 t_peri
    assert worst < 5e-5, worst


def test_full_disruption_at_beta_3(tmp_path, cache):
    sim = encounter(tmp_path, cache, 3.0, 3.0, 6.0, 1.0, "integrator.orbit_factor=0.003").run()
    snap = load(tmp_path / "snapshot_0006.hdf5")
    bound, _, _ = tde.remnant(snap)
    m = snap.raw["Masses"]
    eps = tde.orbital_energies(snap)
    # the star is gone: its peak density fell 150x (1.25 -> 0.0084 at 2.7 t_dyn after pericentre);
    # what the bound-set iteration still finds (14% at 500 particles) is a loose, marginally
    # self-bound piece of the stream, not a star; about half the debris is bound to the hole
    assert snap.raw["Density"].max() < 0.02 * load(tmp_path / "snapshot_0000.hdf5").raw["Density"].max()
    assert m[bound].sum() / m.sum() < 0.25
    core, _, _ = tde.surviving_core(snap, load(tmp_path / "snapshot_0000.hdf5").raw["Density"].max())
    assert not core
    assert m[eps < 0].sum() / m.sum() == pytest.approx(0.5, abs=0.1)
    assert sim.info["pericentre"] == pytest.approx(100.0 / 3.0)


def test_distant_passage_at_beta_0_3_leaves_the_star(tmp_path, cache):
    sim = encounter(tmp_path, cache, 0.3, 5.0, 10.0, 1.0).run()
    assert sim.info["pericentre_time"] < 8.0
    snap = load(tmp_path / "snapshot_0010.hdf5")
    core, bound_fraction, _ = tde.surviving_core(snap, load(tmp_path / "snapshot_0000.hdf5").raw["Density"].max())
    assert core and bound_fraction > 0.95


def test_tde_scene_errors_name_the_key():
    with pytest.raises(SceneError, match="external.kind"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["external.kind=none"])
    with pytest.raises(SceneError, match="start_distance = 2.0 r_t must lie outside the pericentre"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["initial_conditions.beta=0.3", "initial_conditions.start_distance=2.0"])
    with pytest.raises(SceneError, match="hydro.eos"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["hydro.eos=isothermal"])
    with pytest.raises(SceneError, match="units.system = 'solar' has G = 1"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["gravity.G=2.0"])
    with pytest.raises(SceneError, match="initial_conditions.beta = 0.0 must be > 0"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["initial_conditions.beta=0.0"])
    # r_t = 100 R_sun, accretion radius 10: beta = 12 puts the pericentre at 8.3 R_sun, inside it
    with pytest.raises(SceneError, match=r"pericentre r_t / beta = 8.333 lies inside external.accretion_radius"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["initial_conditions.beta=12.0"])
    # a 1e8 M_sun hole: r_t = 464 R_sun, r_s = 2 G M / c^2 = 424 R_sun; beta = 1.2 dives inside r_s
    with pytest.raises(SceneError, match="inside the hole's Schwarzschild radius"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["external.kind=paczynski_wiita", "external.mass=1e8",
                                                     "external.accretion_radius=0.0", "initial_conditions.beta=1.2"])
    with pytest.raises(SceneError, match="initial_conditions.n_particles = 1,000,000,000,000: the run needs about"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["initial_conditions.n_particles=1000000000000"])
    with pytest.raises(SceneError, match="integrator.orbit = 'kepler' needs external.kind = 'point_mass'"):
        load_scene(ROOT / "runs" / "tde.toml", sets=["external.kind=paczynski_wiita", "integrator.orbit=kepler"])


def test_anisotropic_hydro_is_refused_for_stars():
    from treesph.config import SceneError

    for scene in ("tde.toml", "star_relax.toml"):
        with pytest.raises(SceneError, match="physics.hydro = 'asph' is not supported"):
            Simulation.from_scene(ROOT / "runs" / scene, sets=["physics.hydro=asph"], quiet=True)


def star_beside_a_distant_hole(tmp_path, cache, conserve):
    """A 500-particle star on individual steps, the Kepler split about a 1e-3 hole 1e4 radii away:
    the hole's field barely acts (its impulse is G M_hole M t / r^2 = 1e-11 t), so the star's
    momentum is what its own forces conserve."""
    return Simulation.from_scene(ROOT / "runs" / "star_stability.toml", quiet=True, sets=[
        "initial_conditions.n_particles=500", f"initial_conditions.star_cache={cache}",
        "external.kind=point_mass", "external.mass=1e-3", "external.position=[1e4, 0, 0]",
        "integrator.orbit=kepler", f"integrator.conserve_momentum={str(conserve).lower()}",
        "run.end_time=3.0", "run.output_interval=1.0"], run={"output_dir": str(tmp_path / str(conserve))})


def test_the_kepler_split_removes_the_asynchronous_impulse(tmp_path, cache):
    """With individual steps a pair's two impulses are applied at different times; the bookkeeping
    removes their net sum at each synchronisation, so the momentum at outputs is exact."""
    drift = {}
    for conserve in (True, False):
        sim = star_beside_a_distant_hole(tmp_path, cache, conserve)
        sim.initialise()
        p0 = sim.total_momentum().copy()
        sim.run()
        assert len(np.unique(sim.particles.bin)) > 1          # individual steps did happen
        expected = 1e-3 * sim.particles.mass.sum() * 3.0 / 1e8   # the hole's pull, along +x
        drift[conserve] = np.linalg.norm(sim.total_momentum() - p0 - [expected, 0.0, 0.0])
    # measured 6.7e-7 without the bookkeeping and 4e-19 with it (the star's momentum scale ~0.5)
    assert drift[True] < 1e-12, drift
    assert drift[False] > 1e-8, drift


def test_a_kepler_split_checkpoint_resumes_bit_for_bit(tmp_path, cache):
    """A checkpoint between outputs carries the open impulse of the bookkeeping: the resumed run
    equals the straight run in every field."""
    straight = star_beside_a_distant_hole(tmp_path / "a", cache, True).run()
    sim = star_beside_a_distant_hole(tmp_path / "b", cache, True)
    sim.run(until=1.37)
    assert np.any(sim.stepper.impulse != 0.0)
    sim.stop_request = "SIGTERM"
    sim.run()
    Simulation.from_snapshot(sim.checkpoint_path, quiet=True).run()
    a = load(tmp_path / "a" / "True" / "snapshot_0003.hdf5").raw
    b = load(tmp_path / "b" / "True" / "snapshot_0003.hdf5").raw
    assert straight.time == pytest.approx(3.0)
    assert [name for name in a if not np.array_equal(a[name], b[name])] == []


def test_the_relaxed_star_has_no_merged_pairs(tmp_path, cache):
    """A softening far below h lets close pairs bind by gravity under the pressure's reach, and the
    damped relaxation merges them into coincident particles (a softening of 0.01 left 16% of a
    2000-particle star so).  Nearest neighbours of the relaxed star by scipy's k-d tree."""
    from scipy.spatial import cKDTree

    sim = encounter(tmp_path, cache, 1.0, 3.0, 0.1, 0.1)
    p = sim.particles
    nearest = cKDTree(p.pos).query(p.pos, 2)[0][:, 1]
    # the closest pair lies at a good fraction of h: measured 0.34 h at 500 particles with the shipped
    # softening (gravity.softening_per_h = 0.7), 8e-5 h with softening = 0.01
    assert (nearest / p.h).min() > 0.2, (nearest / p.h).min()


def test_self_bound_iteration_on_a_whole_and_a_dispersed_star(tmp_path, cache):
    """The remnant iteration finds the relaxed star whole, and nothing of the same star blown apart
    by hand (every particle sent outwards at twice its escape speed from the centre); against the
    potential by direct summation."""
    from treesph.gravity import direct_gravity

    sim = encounter(tmp_path, cache, 1.0, 3.0, 0.1, 0.1)
    p, G, eps = sim.particles, sim.scene["gravity"]["G"], sim.scene["gravity"]["softening"]
    _, phi = direct_gravity(p.pos, p.mass, softening=eps, G=G)
    bound, centre, _ = tde.remnant_of(p.pos, p.vel, p.mass, phi, eps, G)
    assert p.mass[bound].sum() / p.mass.sum() >= 0.99
    assert np.linalg.norm(centre - np.average(p.pos, axis=0, weights=p.mass)) < 1e-3
    com = np.average(p.pos, axis=0, weights=p.mass)
    outward = (p.pos - com) / np.linalg.norm(p.pos - com, axis=1)[:, None]
    speed = 2.0 * np.sqrt(-2.0 * phi)
    bound, centre, _ = tde.remnant_of(p.pos, p.vel + speed[:, None] * outward, p.mass, phi, eps, G)
    assert not bound.any() and centre is None


def test_a_wide_passage_conserves_energy(tmp_path, cache):
    """A relaxed star on a parabolic orbit with beta = 0.1 (pericentre 10 r_t = 1000, passage time
    sqrt(r_p^3 / G M) = 32) from 12 r_t to a passage time beyond pericentre, the Kepler split on
    individual steps: energy to 1e-3 of |E0| (the star's binding energy dominates E0); measured
    1.8e-5 over 55 time units at 500 particles."""
    t_peri = tde.orbit_state(1e6, 1000.0, 1.0, 1200.0)[2]
    end = float(5.0 * np.ceil((t_peri + 32.0) / 5.0))
    sim = encounter(tmp_path, cache, 0.1, 12.0, end, 5.0)
    worst = 0.0
    for t in np.arange(5.0, end + 1.0, 5.0):
        sim.run(until=float(t))
        worst = max(worst, abs(sim.conservation()[0]))
    assert len(np.unique(sim.particles.bin)) > 1
    assert worst < 1e-3, worst


def test_remnant_convergence_judges_the_last_ten_dynamical_times():
    # the beta scan stops a run when its self-bound remnant changes by < 1% of the star per 10 t_dyn
    slow = [(float(t), 0.6 - 0.0005 * t) for t in range(31)]        # 0.5% per 10 t_dyn: converged
    final, change, converged = tde.remnant_convergence(slow, 1.0)
    assert converged and final == pytest.approx(0.585) and change == pytest.approx(-0.005)
    fast = [(float(t), 0.6 - 0.002 * t) for t in range(31)]         # 2% per 10 t_dyn: still shrinking
    assert not tde.remnant_convergence(fast, 1.0)[2]
    # the window is in dynamical times: with t_dyn = 2 the last 20 time units count
    assert tde.remnant_convergence(slow, 2.0)[1] == pytest.approx(-0.01)
    assert tde.remnant_convergence(fast[:5], 1.0)[1:] == (None, False)   # shorter than one window: no trend
