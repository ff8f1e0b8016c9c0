"""The cold stream through pericentre (runs/stream_2d.toml): parabolic orbits against REBOUND,
the initial state, and the numerical heating it is built to expose."""
import pathlib

import numpy as np
import pytest

from treesph import Simulation
from treesph.scenes import stream

ROOT = pathlib.Path(__file__).resolve().parents[1]
GAMMA = 5.0 / 3.0


def test_barker_parabolas_agree_with_rebound():
    import rebound

    q = np.array([0.95, 1.0, 1.05])
    pos, vel = stream.parabolic_state(np.full(3, -12.0), q, 1.0)
    later, _ = stream.parabolic_state(np.full(3, 4.0), q, 1.0)
    for k in range(3):
        sim = rebound.Simulation()
        sim.G = 1.0
        sim.add(m=1.0)
        sim.add(m=0.0, x=pos[k, 0], y=pos[k, 1], vx=vel[k, 0], vy=vel[k, 1])
        sim.integrator = "ias15"
        sim.integrate(16.0)
        assert [sim.particles[1].x, sim.particles[1].y] == pytest.approx(list(later[k]), abs=1e-9)
    energy, pericentre = stream.orbital_elements(pos, vel, 1.0)
    assert np.max(np.abs(energy)) < 1e-13 and pericentre == pytest.approx(q, rel=1e-12)


def test_the_stream_starts_parabolic_at_its_density(tmp_path):
    sim = Simulation.from_scene(ROOT / "runs" / "stream_2d.toml", quiet=True, run={"output_dir": str(tmp_path)})
    sim.initialise()
    p = sim.particles
    energy, _ = stream.orbital_elements(p.pos, p.vel, 1.0)
    assert np.max(np.abs(energy)) < 1e-12
    # away from the free edges the SPH density is the requested one (measured median 0.998)
    assert np.median(p.rho) == pytest.approx(1.0, rel=0.03)
    # cold: the sound speed is 1/100 of the infall speed at the start
    sound = np.sqrt(GAMMA * (GAMMA - 1.0) * p.u)
    assert np.median(np.linalg.norm(p.vel, axis=1) / sound) == pytest.approx(100.0, rel=0.1)


def test_viscosity_heats_the_adiabatic_stream():
    """The stability bench's stream case at 6 parabolas across.  Measured at the centre's
    pericentre passage: no viscosity keeps the mean entropy to 4e-4 and the orbits parabolic to
    2e-4 G M / q0 (pressure's share); constant alpha = 1 raises the entropy 48-fold and spreads
    the orbital energies 60 times as far (14-fold at 12 across: docs/validation/stream.md)."""
    from treesph.stability.stream import stream_run

    inviscid = stream_run("no viscosity", 6, samples=2)
    heated = stream_run("alpha=1", 6, samples=2)
    assert abs(inviscid["passage"]["entropy_gain"]) < 2e-3 and abs(inviscid["end"]["entropy_gain"]) < 2e-3
    assert inviscid["passage"]["energy_spread"] < 1e-3
    assert heated["passage"]["entropy_gain"] > 10.0
    assert heated["end"]["energy_spread"] > 10 * inviscid["end"]["energy_spread"]


@pytest.mark.parametrize("sets,message", [
    (["scene.dimension=3"], r"'stream' is a 2D scene"),
    (["external.kind=none"], r"needs external.kind = 'point_mass'"),
    (["physics.gravity=tree"], r"physics.gravity = 'none'"),
])
def test_bad_streams_are_refused(sets, message):
    from treesph.config import SceneError, load_scene

    with pytest.raises(SceneError, match=message):
        load_scene(ROOT / "runs" / "stream_2d.toml", sets=sets)
