"""The Evrard collapse: the 1D spherical Lagrangian reference (treesph.exact.evrard) against exact
free fall, and the 3D scene (runs/evrard_3d.toml) against the reference."""
import pathlib

import numpy as np
import pytest
from scipy.optimize import brentq

from treesph import Simulation
from treesph.exact.evrard import EvrardReference

ROOT = pathlib.Path(__file__).resolve().parents[1]


def cycloid_radius(t, r0=1.0, enclosed=1.0):
    """A cold shell's radius in free fall from rest at r0 about a fixed mass: r = r0 cos^2(eta),
    t = sqrt(r0^3 / 2 G m) (eta + sin eta cos eta)."""
    scale = np.sqrt(r0 ** 3 / (2.0 * enclosed))
    eta = brentq(lambda e: scale * (e + np.sin(e) * np.cos(e)) - t, 0.0, 0.5 * np.pi)
    return r0 * np.cos(eta) ** 2


def test_the_reference_falls_freely_when_cold():
    # with (almost) no pressure every shell follows its own cycloid: the outer edge (m = 1 inside)
    # and the mid shell (m(<r0) = r0^2); measured agreement 1e-6
    ref = EvrardReference(300, u0=1e-9)
    mid = 150
    r0 = ref.edges[mid]
    ref.run([0.6])
    assert ref.edges[-1] == pytest.approx(cycloid_radius(0.6), rel=1e-4)
    assert ref.edges[mid] == pytest.approx(cycloid_radius(0.6, r0, r0 ** 2), rel=1e-4)


@pytest.fixture(scope="module")
def reference():
    coarse = EvrardReference(200).run([0.8, 2.0])
    fine = EvrardReference(400).run([0.8, 2.0])
    return coarse, fine


def test_the_reference_conserves_energy_and_converges(reference):
    (coarse, coarse_history), (fine, history) = reference
    total = history[:, 1:].sum(1)
    # exact initial energies: W = -2/3 G M^2 / R, U = 0.05; measured |dE/E| 4e-5 through the bounce
    assert history[0, 3] == pytest.approx(-2.0 / 3.0, rel=2e-3)
    assert np.max(np.abs(total - total[0])) / abs(total[0]) < 3e-4
    # the bounce: the thermal energy peaks near t = 1.07 at ~1.75 (2000 shells); halving the
    # shells moves the peak by 0.8% and the t = 0.8 density beyond the core by ~1%
    peak = int(np.argmax(history[:, 2]))
    assert 1.0 < history[peak, 0] < 1.15 and 1.6 < history[peak, 2] < 1.9
    assert np.max(coarse_history[:, 2]) == pytest.approx(history[peak, 2], rel=0.02)
    r = np.array([0.05, 0.1, 0.3, 0.6])
    rho_coarse = np.interp(r, coarse[0.8]["r"], coarse[0.8]["rho"])
    rho_fine = np.interp(r, fine[0.8]["r"], fine[0.8]["rho"])
    assert np.max(np.abs(rho_coarse / rho_fine - 1.0)) < 0.05


@pytest.fixture(scope="module")
def collapse(tmp_path_factory, glass_cache):
    out = tmp_path_factory.mktemp("evrard")
    sim = Simulation.from_scene(ROOT / "runs" / "evrard_3d.toml", quiet=True,
                                initial_conditions={"n_particles": 2000, "glass_cache": str(glass_cache)},
                                gravity={"softening": 0.034},
                                run={"output_dir": str(out / "run"), "end_time": 1.2, "output_interval": 0.1})
    sim.run()
    return sim, out / "run"


def test_the_3d_collapse_holds_its_energy_and_follows_the_reference(collapse, reference):
    from treesph.io import load

    sim, out = collapse
    # total energy through the bounce (issue 16: 1%); measured 1.4e-3 to t = 1.2 at 2000 particles (alpha = 1, as shipped)
    assert abs(sim.conservation()[0]) < 1e-2
    snap = load(out / "snapshot_0005.hdf5").raw
    m = np.asarray(snap["Masses"])
    r = np.sort(np.linalg.norm(np.asarray(snap["Coordinates"]), axis=1))
    # half-mass and 90% radii at t = 0.5 against the 1D run's Lagrangian radii: measured +0.2% and
    # +2.2% here (the SPH edge lags: its density is underestimated there)
    ref = EvrardReference(400)
    ref.run([0.5])
    enclosed = np.cumsum(ref.dm)
    for fraction, tolerance in ((0.5, 0.01), (0.9, 0.04)):
        measured = r[int(fraction * len(r))]
        assert measured == pytest.approx(np.interp(fraction * m.sum(), enclosed, ref.edges[1:]), rel=tolerance)
    # the thermal energy at t = 1.2, just after the bounce, against the 1D run's 1.41: measured
    # 1.23 at 2000 particles (the central infall is resolution-limited at this N: see the page)
    _, (_, history) = reference
    expected = np.interp(1.2, history[:, 0], history[:, 2])
    p = sim.particles
    assert 0.6 * expected < np.sum(p.mass * p.u) < 1.1 * expected


@pytest.mark.parametrize("sets,message", [
    (["scene.dimension=2"], r"initial_conditions = 'evrard' is 3D"),
    (["physics.gravity=none"], r"physics.gravity = 'none' leaves a sphere that only expands"),
    (["initial_conditions.arrangement=hexagonal"], r"arrangement"),
    (["physics.hydro=asph"], r"physics.hydro = 'asph' is not supported yet"),
])
def test_bad_evrard_scenes_are_refused(sets, message):
    from treesph.config import SceneError, load_scene

    with pytest.raises(SceneError, match=message):
        load_scene(ROOT / "runs" / "evrard_3d.toml", sets=sets)
