"""treesph's gravity and block-step leapfrog against REBOUND IAS15 on pure N-body scenes."""
import pathlib

import numpy as np
import pytest

from treesph.config import SceneError, load_scene
from treesph.exact.nbody_reference import compare
from treesph.scenes.nbody import plummer, triple
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_triple_agrees_with_rebound(tmp_path):
    # 1.6 orbits of the inner binary (e = 0.5), unsoftened, direct summation, block steps
    r = compare(ROOT / "runs" / "triple_nbody.toml", ["integrator.acceleration_factor=0.001"], samples=4,
                end=0.9069 / 4, outdir=str(tmp_path))
    diff = [x["position_difference"] for x in r["rows"]]
    # measured: <= 2.2e-7 of the outer semi-major axis; treesph's energy error 4.4e-7, REBOUND's 5e-16
    assert max(diff) < 1e-6, diff
    assert r["agree_1e-6_until"] == pytest.approx(0.9069 / 4)
    assert max(abs(x["energy_treesph"]) for x in r["rows"]) < 2e-6
    assert max(abs(x["energy_rebound"]) for x in r["rows"]) < 1e-12


@pytest.mark.parametrize("gravity", ["direct", "tree"])
def test_plummer_agrees_with_rebound(tmp_path, gravity):
    sets = [f"physics.gravity={gravity}", "initial_conditions.n_particles=64", "integrator.acceleration_factor=0.0005"]
    r = compare(ROOT / "runs" / "plummer_nbody.toml", sets, samples=2, end=0.0884, outdir=str(tmp_path))
    diff = [x["position_difference"] for x in r["rows"]]
    # a thirtieth of a crossing time, 64 unsoftened bodies (tree at theta = 0.2)
    assert max(diff) < 1e-6, diff
    assert max(abs(x["energy_treesph"]) for x in r["rows"]) < 1e-6


def test_initial_conditions_are_what_they_claim():
    pos, vel, mass = plummer(20000, 3, 10.0)
    # Hénon units: total mass 1, virial radius 1 (E = -1/4 up to the cut-off and sampling)
    r = np.sort(np.linalg.norm(pos, axis=1))
    a = 3 * np.pi / 16
    half = a / np.sqrt(0.5 ** (-2 / 3) - 1)         # half-mass radius of Plummer's sphere
    assert mass.sum() == pytest.approx(1.0)
    assert np.median(r) == pytest.approx(half, rel=0.03)
    kinetic = 0.5 * np.sum(mass * np.einsum("ij,ij->i", vel, vel))
    assert kinetic == pytest.approx(0.25, rel=0.03)
    assert np.abs(np.sum(mass[:, None] * vel, axis=0)).max() < 1e-14
    pos, vel, m = triple([1.0, 2.0, 0.5], 0.1, 0.3, 1.5, 0.1, 20.0, 1.0)
    # the inner pair at pericentre of its own orbit: separation a (1 - e), relative speed from vis viva
    sep = np.linalg.norm(pos[1] - pos[0])
    assert sep == pytest.approx(0.07)
    assert np.linalg.norm(vel[1] - vel[0]) ** 2 == pytest.approx(3.0 * (2 / 0.07 - 1 / 0.1))
    assert np.allclose(np.sum(m[:, None] * pos, axis=0), 0.0, atol=1e-15)
    assert np.allclose(np.sum(m[:, None] * vel, axis=0), 0.0, atol=1e-15)


def test_nbody_scenes_reject_what_they_cannot_run():
    with pytest.raises(SceneError, match="physics.hydro must be 'none'"):
        load_scene(ROOT / "runs" / "plummer_nbody.toml", sets=["physics.hydro=sph"])
    with pytest.raises(SceneError, match="outer pericentre"):
        load_scene(ROOT / "runs" / "triple_nbody.toml", sets=["initial_conditions.outer_a=0.2"])
    with pytest.raises(SceneError, match="initial_conditions.masses"):
        load_scene(ROOT / "runs" / "triple_nbody.toml", sets=["initial_conditions.masses=[1.0, -1.0, 1.0]"])


def test_plummer_has_no_neighbour_search(tmp_path):
    sim = Simulation.from_scene(ROOT / "runs" / "plummer_nbody.toml", quiet=True,
                                initial_conditions={"n_particles": 64},
                                run={"output_dir": str(tmp_path), "end_time": 0.05, "output_interval": 0.05}).run()
    assert sim.timings["hydro"] == 0.0
    assert sim.step_number > 0
