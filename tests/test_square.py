"""The square test (runs/square_2d.toml): its initial state, its shape measure, and what
conductivity buys at the contact."""
import pathlib

import numpy as np
import pytest

from treesph import Simulation
from treesph.scenes.square import inside, squareness

ROOT = pathlib.Path(__file__).resolve().parents[1]


def square(out, n, **sections):
    return Simulation.from_scene(ROOT / "runs" / "square_2d.toml", quiet=True, initial_conditions={"n_across": n},
                                 run={"output_dir": str(out)}, **sections)


def test_the_square_starts_in_equilibrium_and_square(tmp_path):
    sim = square(tmp_path, 32)
    sim.initialise()
    p = sim.particles
    count = sim.info["square_particles"]
    assert count == 32 ** 2 and p.n == count + 32 ** 2 * 3 // 4
    assert np.all(p.mass == p.mass[0])
    assert squareness(p.ids, p.pos, count) == pytest.approx(1.0, abs=0.01)
    # SPH density of each side away from the contact (two smoothing lengths) is its lattice's, up
    # to the kernel's own bias (Wendland C4 on a square lattice: +0.3%, the same on both sides),
    # so the contrast and the pressure balance hold
    d = np.abs(p.pos[:, :2] - 0.5).max(axis=1)
    core, far = d < 0.25 - 2 * p.h.max(), d > 0.25 + 2 * p.h.max()
    assert np.allclose(p.rho[core], 4.0, rtol=5e-3) and np.allclose(p.rho[far], 1.0, rtol=5e-3)
    assert np.mean(p.rho[core]) / np.mean(p.rho[far]) == pytest.approx(4.0, rel=1e-4)
    assert np.allclose(p.pressure[core | far], 2.5, rtol=5e-3)


def test_squareness_knows_a_disc_and_a_moving_square():
    rng = np.random.default_rng(3)
    grid = (np.stack(np.meshgrid(np.arange(64), np.arange(64), indexing="ij"), axis=-1).reshape(-1, 2) + 0.5) / 128
    box = grid + 0.25                                      # the square's lattice
    ids = np.arange(len(box))
    assert squareness(ids, box, len(box)) == pytest.approx(1.0, abs=0.01)
    r, phi = np.sqrt(rng.uniform(size=20000)) * 0.282, rng.uniform(0, 2 * np.pi, 20000)
    disc = 0.5 + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    assert abs(squareness(np.arange(len(disc)), disc, len(disc))) < 0.03
    # carried across the periodic edge at velocity 1 for t = 0.6: still the square about x = 1.1
    moved = box.copy()
    moved[:, 0] = np.mod(moved[:, 0] + 0.6, 1.0)
    assert squareness(ids, moved, len(box), time=0.6, velocity=1.0) == pytest.approx(1.0, abs=0.01)
    assert inside(moved, 0.6, 1.0).all()


def test_conductivity_keeps_the_square(tmp_path):
    """32 across, t = 0.5: the contact's pressure blip rounds the square; conductivity smooths it.
    Measured squareness 0.25 with alpha = 1 alone, 0.57 with alpha_u = 1, 0.42 with the shipped
    Cullen-Dehnen + conductivity switch (at 64 across: 0.54, 0.75, 0.68)."""
    def shape(**sections):
        sim = square(tmp_path / str(len(list(tmp_path.iterdir()))), 32, **sections)
        sim.run(until=0.5)
        return squareness(sim.particles.ids, sim.particles.pos, sim.info["square_particles"])

    plain = shape(viscosity={"alpha": 1.0, "switch": "none"}, conductivity={"alpha": 0.0, "switch": "none"})
    conducting = shape(viscosity={"alpha": 1.0, "switch": "none"}, conductivity={"alpha": 1.0, "switch": "none"})
    shipped = shape()
    assert plain < 0.4 and conducting > 0.5 and conducting > plain + 0.2
    assert plain < shipped < conducting


@pytest.mark.parametrize("sets,message", [
    (["initial_conditions.n_across=30"], r"n_across must be a multiple of 4"),
    (["initial_conditions.density_contrast=2"], r"n_across sqrt\(contrast\) / 2 a whole number"),
    (["scene.dimension=3"], r"'square' is 2D and periodic"),
])
def test_bad_squares_are_refused(sets, message):
    from treesph.config import SceneError, load_scene

    with pytest.raises(SceneError, match=message):
        load_scene(ROOT / "runs" / "square_2d.toml", sets=sets)
