"""Polytropic stars: the Lane-Emden solution, the stretch-mapped star and its relaxation."""
import pathlib

import numpy as np
import pytest

from treesph.exact.lane_emden import Polytrope, solve
from treesph.schema import SceneError
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("n,xi1,omega", [(1.5, 3.65375, 2.71406), (3.0, 6.89685, 2.01824),
                                         (1.0, np.pi, np.pi), (0.0, np.sqrt(6.0), 2 * np.sqrt(6.0))])
def test_lane_emden_surface(n, xi1, omega):
    xi, theta, dtheta = solve(n)
    # tables (Chandrasekhar 1939) to their 6 digits; n = 0 and 1 are exact (sqrt 6, pi)
    tol = 1e-8 if n in (0.0, 1.0) else 5e-6
    assert xi[-1] == pytest.approx(xi1, abs=tol * xi1)
    assert -xi[-1] ** 2 * dtheta[-1] == pytest.approx(omega, rel=2e-5 if tol > 1e-8 else 1e-7)


def test_lane_emden_against_scipy():
    from scipy.integrate import solve_ivp

    n = 1.5
    xi, theta, _ = solve(n)
    x0 = 1e-4
    ref = solve_ivp(lambda x, y: [y[1], -np.clip(y[0], 0, None) ** n - 2 * y[1] / x], (x0, 3.6),
                    [1 - x0 ** 2 / 6, -x0 / 3], rtol=1e-12, atol=1e-14, dense_output=True)
    grid = np.linspace(0.5, 3.6, 20)
    assert np.abs(np.interp(grid, xi, theta) - ref.sol(grid)[0]).max() < 1e-7


def test_polytrope_mass_and_hydrostatic_balance():
    star = Polytrope(3.0, 2.0, 1.5, G=1.0)
    r = np.linspace(0, star.radius, 20001)
    mass = np.trapezoid(4 * np.pi * r ** 2 * star.density(r), r)
    assert mass == pytest.approx(2.0, rel=1e-5)
    # dP/dr = -G M(r) rho / r^2 inside
    for x in (0.2, 0.5, 0.8):
        rr, dr = x * star.radius, 1e-5
        dPdr = (star.pressure(rr + dr) - star.pressure(rr - dr)) / (2 * dr)
        assert dPdr == pytest.approx(-star.G * star.enclosed_mass(rr) * star.density(rr) / rr ** 2, rel=1e-3)


def test_stretch_mapped_star_follows_lane_emden(tmp_path):
    # the lattice start: its SPH density is a smooth measure of the map (a random start's is 20%
    # high from the noise until it relaxes)
    sim = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True, run={"output_dir": str(tmp_path)},
                                sets=["initial_conditions.n_particles=2000", "initial_conditions.start=lattice"])
    sim.initialise()
    p, star = sim.particles, sim.info["polytrope"]
    r = np.linalg.norm(p.pos, axis=1)
    order = np.argsort(r)
    fraction = (np.arange(p.n) + 0.5) / p.n
    # the map is exact: the k-th particle out encloses (k + 1/2) / N of the mass
    assert np.abs(star.enclosed_mass(r[order]) / star.mass - fraction).max() < 1e-12
    random = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True,
                                   run={"output_dir": str(tmp_path / "random")},
                                   sets=["initial_conditions.n_particles=1500"]).particles
    assert random.n == 1500
    r_random = np.sort(np.linalg.norm(random.pos, axis=1))
    assert np.abs(star.enclosed_mass(r_random) / star.mass - (np.arange(1500) + 0.5) / 1500).max() < 1e-12
    # SPH's density of the mapped lattice, 10-80% of the mass: measured median 0.988, range 0.886-1.071
    ratio = p.rho[order] / star.density(r[order])
    middle = (fraction > 0.1) & (fraction < 0.8)
    assert np.median(ratio[middle]) == pytest.approx(1.0, abs=0.03)
    assert 0.8 < ratio[middle].min() and ratio[middle].max() < 1.15
    # gravitational energy against -3/(5 - n) G M^2 / R: measured -0.8504 for -0.8571
    assert 0.5 * np.sum(p.mass * p.potential) == pytest.approx(star.binding_energy, rel=0.02)


def test_relaxation_settles_a_small_star(tmp_path):
    sim = Simulation.from_scene(ROOT / "runs" / "star_relax.toml",
                                sets=["initial_conditions.n_particles=1000", "run.end_time=10.0",
                                      "relaxation.stop_ratio=1e-5"], quiet=True, run={"output_dir": str(tmp_path)})
    sim.run()
    p, star = sim.particles, sim.info["polytrope"]
    # from a random start, E_kin / |E_grav| 1e-3 at 1 t_dyn, ~1e-4 at 10 (1e-6 by 30)
    assert sim.virial_ratio() < 3e-4
    com = np.sum(p.mass[:, None] * p.pos, axis=0) / p.mass.sum()
    r = np.sort(np.linalg.norm(p.pos - com, axis=1))
    fraction = (np.arange(p.n) + 0.5) / p.n
    middle = (fraction > 0.1) & (fraction < 0.9)
    # the relaxed star keeps the polytrope's mass-radius relation over 10-90% of its mass: measured
    # 6.1% at most with 1000 particles, at the inner end, where the softening (0.7 of the central h)
    # widens the core (virial ratio 8.6e-6 at t = 10)
    assert np.abs(r[middle] / star.radius_of_mass(fraction[middle]) - 1.0).max() < 0.08
    # fixed-entropy relaxation: every particle keeps the polytrope's K (n = 1.5, gamma = 5/3:
    # A = K for all), u = K rho^(2/3) / (2/3) at its SPH density
    assert np.abs(p.u / (star.K * p.rho ** (2.0 / 3.0) / (2.0 / 3.0)) - 1.0).max() < 1e-12
    # the relative Salmon-Warren tolerance's scale is each particle's last |a_grav| (GADGET's OldAcc), not its
    # total acceleration, which pressure nearly cancels in the relaxed star: against direct summation at
    # the end (every particle evaluated there) the scale agrees to the walk's own error, tolerance 1e-3
    # (measured: p99 1.0e-3), while |a| is a small fraction of it (median 0.0073)
    from treesph.gravity.direct import direct_sum
    from treesph.tree.api import SPLINE_SUPPORT_PER_EPS

    g = sim.scene["gravity"]
    exact, _ = direct_sum(p.pos, p.mass, np.full(p.n, SPLINE_SUPPORT_PER_EPS * g["softening"]),
                          np.arange(p.n, dtype=np.int64), g["G"])
    a_grav = np.linalg.norm(exact, axis=1)
    assert np.percentile(np.abs(p.acc_grav_norm / a_grav - 1.0), 99) < 5e-3
    assert np.median(np.linalg.norm(p.acc, axis=1) / a_grav) < 0.1
    # a relaxation restarts (the snapshot's scene carries the resolved damping time), with the scale
    again = Simulation.from_snapshot(tmp_path / "snapshot_0001.hdf5", quiet=True)
    assert again.damping_time == pytest.approx(0.3 * star.dynamical_time)
    assert again.gravity.scale_ready and np.all(again.particles.acc_grav_norm > 0.0)
    # a snapshot written before the scale existed: the restart starts from its |acc|, never from zero
    import shutil

    import h5py

    older = tmp_path / "older"
    older.mkdir()
    shutil.copy(tmp_path / "snapshot_0001.hdf5", older / "snapshot_0001.hdf5")
    with h5py.File(older / "snapshot_0001.hdf5", "a") as f:
        del f["PartType0/TreesphGravityAccelerationNorm"]
    old = Simulation.from_snapshot(older / "snapshot_0001.hdf5", sets=[f"run.output_dir=\"{older}\""], quiet=True)
    q = old.particles
    assert old.gravity.scale_ready and np.all(q.acc_grav_norm > 0.0)
    assert np.allclose(q.acc_grav_norm, np.linalg.norm(q.acc, axis=1), rtol=1e-14, atol=0.0)


def test_shifting_relaxation_moves_particles_from_rest(tmp_path):
    # relaxation.method = "shift": every step starts from rest, so velocities are zero at every
    # output and the residual force measure falls as the particles settle (measured 1.4e-3 at
    # 0.25 t_dyn to 2e-5 at 5 t_dyn with 2000 particles)
    sim = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True, run={"output_dir": str(tmp_path)},
                                sets=["initial_conditions.n_particles=500", "relaxation.method=shift",
                                      "run.end_time=2.0", "run.output_interval=0.25", "relaxation.stop_ratio=1e-12"])
    sim.initialise()
    first = sim.relaxation.shift_ratio(sim)
    sim.run()
    assert np.abs(sim.particles.vel).max() == 0.0
    assert sim.relaxation.shift_ratio(sim) < 0.2 * first


def test_profile_relaxation_holds_the_polytropes_temperature(tmp_path):
    # relaxation.entropy = "profile" (relax-o-matic): every particle's u is the polytrope's u(r) at
    # its distance from the origin, whatever its SPH density, so the relaxed star's temperature
    # profile is the polytrope's; the particles move to where their SPH density balances it
    sim = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True, run={"output_dir": str(tmp_path)},
                                sets=["initial_conditions.n_particles=500", "relaxation.method=shift",
                                      "relaxation.entropy=profile", "run.end_time=0.5", "run.output_interval=0.25",
                                      "relaxation.stop_ratio=1e-12"])
    sim.run()
    p, star = sim.particles, sim.info["polytrope"]
    gamma = sim.scene["hydro"]["gamma"]
    r = np.linalg.norm(p.pos, axis=1)
    exact = star.K * star.density(r) ** (1.0 / star.n) / (gamma - 1.0)
    np.testing.assert_allclose(p.u, exact, rtol=1e-12, atol=1e-14 * exact.max())
    # the entropy that carries it is the one a run from this star keeps: A = (gamma - 1) u / rho^(gamma - 1)
    np.testing.assert_allclose(p.entropy, (gamma - 1.0) * p.u / p.rho ** (gamma - 1.0), rtol=1e-12)
    moved = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True,
                                  sets=["initial_conditions.n_particles=500"]).particles
    assert np.abs(p.pos - moved.pos).max() > 1e-3       # it did relax


def test_profile_relaxation_needs_a_star(tmp_path):
    with pytest.raises(SceneError, match="relaxation.entropy = 'profile'.*'sedov'"):
        Simulation.from_scene(ROOT / "runs" / "sedov_3d.toml", quiet=True,
                              sets=["relaxation.enabled=true", "relaxation.damping_time=1", "relaxation.entropy=profile"])


@pytest.mark.slow     # CI time: 58 s; analysis/star_stability.py measures the drift
def test_relaxed_star_left_alone_is_stable(tmp_path):
    """The issue's check: a relaxed star (as shipped: the stretch-mapped glass, fixed-entropy damping
    for 3 t_dyn) left alone for 10 t_dyn keeps its central density to 2% and its energy to 1e-3.
    Measured with 1000 particles: 0.77% and 8.7e-5 (random points damped for 30 t_dyn: 0.20% and
    5.4e-5; a stretched cubic lattice relaxed for 10 t_dyn at tau = 0.1 t_dyn: -18% and 1.6e-3)."""
    from treesph.scenes.star import central_density

    sim = Simulation.from_scene(ROOT / "runs" / "star_stability.toml", quiet=True,
                                sets=[f"initial_conditions.star_cache={tmp_path / 'stars'}"],
                                run={"output_dir": str(tmp_path / "run")})
    assert sim.damping_time == 0.0 and not sim.hydro.fixed_entropy
    p = sim.particles
    # the relaxed star starts near rest
    kinetic = 0.5 * np.sum(p.mass * np.einsum("ij,ij->i", p.vel, p.vel))
    assert kinetic < 1e-5 * sim.info["polytrope"].binding_energy * -1
    sim.initialise()
    rho0, e0 = central_density(p.pos, p.mass, p.rho), sim.total_energy()
    drift = 0.0
    for t in np.arange(1.0, 10.01, 1.0):
        sim.run(until=t)
        q = sim.particles
        drift = max(drift, abs(central_density(q.pos, q.mass, q.rho) / rho0 - 1.0))
    assert sim.time == pytest.approx(10.0)
    assert drift < 0.02
    assert abs(sim.total_energy() / e0 - 1.0) < 1e-3


def test_relaxed_star_scene_rejects_a_second_relaxation(tmp_path):
    from treesph.config import SceneError

    with pytest.raises(SceneError, match="relaxation.enabled = false"):
        Simulation.from_scene(ROOT / "runs" / "star_stability.toml", quiet=True,
                              sets=["relaxation.enabled=true", f"initial_conditions.star_cache={tmp_path}"])
    with pytest.raises(SceneError, match="needs hydro.eos = 'ideal'"):
        Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True, sets=["hydro.eos=isothermal"])
