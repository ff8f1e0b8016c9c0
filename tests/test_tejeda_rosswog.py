"""Tejeda & Rosswog's (2013) generalised Newtonian Schwarzschild potential (`external.kind =
"tejeda_rosswog"`): its orbits against the exact Schwarzschild geodesics (Darwin's periapsis
advance, the same orbit shape as treesph's Kerr drift at a = 0), its conserved energy through a
run's kick-drift-kick steps, the innermost stable circular orbit, capture, and the encounter."""
import pathlib

import numpy as np
import pytest
from scipy.special import ellipk

from treesph.config import SceneError, load_scene
from treesph.gravity import kerr_orbits as ko
from treesph.gravity.kerr import KERR, TEJEDA_ROSSWOG, coordinate_velocity, geodesic_drift
from treesph.io import load
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]
TR = ['external.kind="tejeda_rosswog"', "external.spin=0.0", "initial_conditions.inclination_deg=0.0"]


def _next_periapsis(pos, mom, model, step=1.0):
    """(azimuth, radius, time) of the first periapsis after the apoapsis of the orbit through
    (pos, mom): the sign change of x . dx/dt from - to +, to round-off by bisection on the drift
    time (the Kerr-Schild momentum's radial part does not vanish at a turning point)."""
    def radial(state):
        return float(state[0][0] @ coordinate_velocity(state[0], state[1], 0.0, model=model)[0])

    def drifted(state, dt):
        moved = (state[0].copy(), state[1].copy())
        geodesic_drift(moved[0], moved[1], 0.0, np.array([dt]), model=model)
        return moved

    state, elapsed, apoapsis = (pos[None].copy(), mom[None].copy()), 0.0, False
    for _ in range(10 ** 6):
        trial = drifted(state, step)
        if radial(trial) < 0.0:
            apoapsis = True
        elif apoapsis:
            break
        state, elapsed = trial, elapsed + step
    lo, hi = 0.0, step
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radial(drifted(state, mid)) < 0.0 else (lo, mid)
    end = drifted(state, hi)
    x = end[0][0]
    return float(np.arctan2(x[1], x[0]) % (2.0 * np.pi)), float(np.linalg.norm(x)), elapsed + hi


@pytest.mark.parametrize("p, e", [(12.0, 0.5), (8.5, 0.2), (30.0, 0.9)])
def test_the_periapsis_advances_as_schwarzschilds(p, e):
    """Darwin's advance per radial period, 4 sqrt(p / (p - 6 + 2e)) K(4e / (p - 6 + 2e)) - 2 pi
    (Cutler, Kennefick & Poisson 1994; scipy's K), to 1e-9 rad, and the same periapsis as treesph's
    Kerr geodesic at a = 0; the periapsis radius p / (1 + e) kept."""
    x, mom = ko.tejeda_rosswog_periapsis_state(p, e)
    k2 = 4.0 * e / (p - 6.0 + 2.0 * e)
    advance = (4.0 * np.sqrt(p / (p - 6.0 + 2.0 * e)) * ellipk(k2)) % (2.0 * np.pi)
    phi, r, period = _next_periapsis(x, mom, TEJEDA_ROSSWOG)
    assert phi == pytest.approx(advance, abs=1e-9)
    assert r == pytest.approx(p / (1.0 + e), rel=1e-10)
    kx, kmom, _ = ko.periapsis_state(p, e, 0.0, 0.0)
    phi_kerr, _, period_kerr = _next_periapsis(kx, kmom, KERR)
    assert phi == pytest.approx(phi_kerr, abs=1e-8)
    # the time along the orbit is not Schwarzschild's: the radial period differs by a few per cent
    # (measured 538.5 against 522.9 G M / c^3 at p = 12, e = 0.5)
    assert period != pytest.approx(period_kerr, rel=1e-3)


def test_the_marginally_stable_orbit_is_at_six():
    """A circular orbit of angular momentum L = r / sqrt(r - 3) (Schwarzschild's) stays circular at
    r = 6.5 and 8, its radius kept to 1e-9 over ten orbits; the innermost stable circular orbit is
    Schwarzschild's, r = 6: just inside it (5.9) a nudged circular orbit plunges."""
    for r0 in (6.5, 8.0):
        x = np.array([[r0, 0.0, 0.0]])
        mom = np.array([[0.0, 1.0 / np.sqrt(r0 - 3.0), 0.0]])
        period = 2.0 * np.pi * r0 ** 1.5
        radii = []
        for _ in range(40):
            geodesic_drift(x, mom, 0.0, np.array([period / 4.0]), model=TEJEDA_ROSSWOG)
            radii.append(np.linalg.norm(x[0]))
        assert np.max(np.abs(np.array(radii) / r0 - 1.0)) < 1e-9
    x = np.array([[5.9, 0.0, 0.0]])
    mom = np.array([[-1e-4, 1.0 / np.sqrt(5.9 - 3.0), 0.0]])
    geodesic_drift(x, mom, 0.0, np.array([3000.0]), horizon=3.0, model=TEJEDA_ROSSWOG)
    assert np.linalg.norm(x[0]) <= 3.0


def test_a_run_on_the_orbit_keeps_its_energy_and_follows_one_drift(tmp_path):
    """The geodesic scene about a Tejeda-Rosswog hole: the run's kick-drift-kick steps (no other
    force) keep H to 1e-11 and land where one drift of the start over the whole time does."""
    sim = Simulation.from_scene(ROOT / "runs" / "kerr_orbit.toml", quiet=True, run={"output_dir": str(tmp_path)},
                                sets=TR + ["run.end_time=600", "run.output_interval=300"])
    hole = sim.external
    start_pos, start_vel = sim.particles.pos.copy(), sim.particles.vel.copy()
    energy = hole.specific_energy(start_pos, start_vel)[0]
    p, e = sim.scene["initial_conditions"]["p"], sim.scene["initial_conditions"]["eccentricity"]
    assert sim.info["energy"] ** 2 - 1.0 == pytest.approx(2.0 * energy, rel=1e-12)
    assert energy == pytest.approx(0.5 * (((p - 2) ** 2 - 4 * e * e) / (p * (p - 3 - e * e)) - 1.0), rel=1e-12)
    sim.run()
    assert hole.specific_energy(sim.particles.pos, sim.particles.vel)[0] == pytest.approx(energy, rel=1e-11)
    x0, v0 = hole.to_hole(start_pos, start_vel)
    m0 = hole.momentum(x0, v0)
    geodesic_drift(x0, m0, 0.0, np.array([600.0]), model=TEJEDA_ROSSWOG)
    here = hole.to_hole(sim.particles.pos, sim.particles.vel)[0]
    assert np.abs(here - x0).max() < 1e-7 * np.abs(x0).max()
    snap = load(tmp_path / "snapshot_0002.hdf5")
    assert float(snap.header["Time"]) == pytest.approx(600.0)


def test_an_orbit_inside_the_separatrix_and_a_spin_are_refused():
    with pytest.raises(SceneError, match=r"p = 7.*must exceed 6 \+ 2 e"):
        load_scene(ROOT / "runs" / "kerr_orbit.toml", sets=TR + ["initial_conditions.p=7.0"])
    with pytest.raises(SceneError, match=r"external.spin = 0.5 needs external.kind = 'kerr'"):
        load_scene(ROOT / "runs" / "kerr_orbit.toml", sets=TR[:1] + ["external.spin=0.5"])


def test_the_encounter_places_the_star_on_the_tejeda_rosswog_orbit():
    """runs/tde.toml about a Tejeda-Rosswog hole of 1e6 M_sun: the star's centre starts on the
    orbit of pericentre r_t / beta (it returns to that pericentre under the drift), a parabola's
    H = 0, and an inclination (the hole has no spin) is refused."""
    from treesph.gravity.external import make_external
    from treesph.scenes import tde

    scene = load_scene(ROOT / "runs" / "tde.toml", sets=['external.kind="tejeda_rosswog"',
                                                         "initial_conditions.n_particles=100"])
    hole = make_external(scene)
    pos, vel, t_peri = tde.relativistic_orbit(scene, hole)
    assert hole.specific_energy(pos[None], vel[None])[0] == pytest.approx(0.0, abs=1e-12 * hole.c ** 2)
    ic = scene["initial_conditions"]
    r_t = ic["star_radius"] * (scene["external"]["mass"] / ic["star_mass"]) ** (1.0 / 3.0)
    x, v = hole.to_hole(pos[None], vel[None])
    mom = hole.momentum(x, v)
    geodesic_drift(x, mom, 0.0, np.array([t_peri * hole.c ** 3 / hole.gm]), model=TEJEDA_ROSSWOG)
    assert np.linalg.norm(x[0]) * hole.length == pytest.approx(r_t / ic["beta"], rel=1e-8)
    with pytest.raises(SceneError, match="does not spin"):
        load_scene(ROOT / "runs" / "tde.toml", sets=['external.kind="tejeda_rosswog"',
                                                     "initial_conditions.inclination_deg=30"])
