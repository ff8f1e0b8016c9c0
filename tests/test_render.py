"""Pictures of the gas (treesph.render): the pixel integration against brute force and scipy, mass
conservation, periodic images, yt's ProjectionPlot of the same snapshot, and the CLI."""
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from treesph.hydro.sph import evaluate_kernel, support_factor
from treesph.io import load
from treesph.render import pixels
from treesph.render.image import EXACT_BELOW, make_image
from treesph.render.tables import cumulative_table, radial_table
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_particle_deposits_its_mass_whatever_its_size(rng):
    """Kernels from 1/50 of a pixel to 32 pixels across (integrated from the cumulative table), all
    inside the image: the pixel shares telescope to the whole mass (round-off), none falls between
    pixel centres."""
    n, pixel, nx = 2000, 0.01, 200
    x = rng.uniform(0.5, 1.5, n)
    y = rng.uniform(0.5, 1.5, n)
    support = 10.0 ** rng.uniform(np.log10(pixel / 100.0), np.log10(15.9 * pixel), n)
    mass = rng.uniform(0.5, 1.5, n)
    for kernel, dim in (("m4", 3), ("wendland_c2", 3), ("m6", 2)):
        image = np.zeros((nx, nx))
        pixels.deposit(x, y, support, mass, cumulative_table(kernel, dim), radial_table(kernel, dim), 0.0, 0.0, pixel, image)
        assert image.sum() * pixel ** 2 == pytest.approx(mass.sum(), rel=1e-12)


KERNELS = ["m4", "m6", "wendland_c2", "wendland_c4", "wendland_c6", "m4_tailored"]


def _worst_mass_error(kernel, dim, radii, offsets=np.linspace(0.0, 0.5, 6)):
    """The largest |mass - 1| of one unit-mass kernel sampled by deposit, over the radii (pixels)
    and sub-pixel positions (a quarter pixel suffices: the lattice's symmetry)."""
    worst = 0.0
    for radius in radii:
        nx = 2 * int(radius) + 8
        for ox in offsets:
            for oy in offsets:
                image = np.zeros((nx, nx))
                pixels.deposit(np.array([nx / 2 + ox]), np.array([nx / 2 + oy]), np.array([radius]), np.array([1.0]),
                               cumulative_table(kernel, dim), radial_table(kernel, dim), 0.0, 0.0, 1.0, image,
                               EXACT_BELOW[dim])
                worst = max(worst, abs(image.sum() - 1.0))
    return worst


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("kernel", KERNELS)
def test_a_sampled_kernel_deposits_its_mass_at_any_radius_and_offset(kernel, dim):
    """Kernels from the sampling threshold (16 pixels in radius for a projection, 32 in 2D) to 8
    pixels beyond it in steps of half a pixel, and at 48, are sampled at the pixel centres and scaled
    by their analytic integral: each one's mass is right to 1e-6 (the issue's bound) at every
    sub-pixel position.  Measured: at most 6.2e-7 (Wendland C6, the radial table's kinks)."""
    start = EXACT_BELOW[dim]
    radii = list(np.arange(start, start + 8.01, 0.5)) + [48.0]
    assert _worst_mass_error(kernel, dim, radii) < 1e-6


def test_a_2d_kernel_needs_the_higher_threshold():
    """Why 2D kernels are integrated over the pixels up to 32 pixels in radius: sampled at 16-24
    they would err by up to 3.2e-6 of their mass (the tailored M4; the 2D kernels are not smoothed
    by a projection), over the issue's 1e-6."""
    radii = np.arange(16.0, 24.01, 0.5)
    worst = 0.0
    for radius in radii:
        for ox in np.linspace(0.0, 0.5, 6):
            for oy in np.linspace(0.0, 0.5, 6):
                image = np.zeros((60, 60))
                pixels.deposit(np.array([30.0 + ox]), np.array([30.0 + oy]), np.array([radius]), np.array([1.0]),
                               cumulative_table("m4_tailored", 2), radial_table("m4_tailored", 2), 0.0, 0.0, 1.0,
                               image, 16.0)
                worst = max(worst, abs(image.sum() - 1.0))
    assert worst > 1e-6


@pytest.mark.parametrize("kernel, dim", [("m4", 3), ("wendland_c2", 3), ("m6", 2), ("wendland_c2", 2)])
def test_a_kernel_drawn_on_a_coarser_level_keeps_its_weight(kernel, dim):
    """Kernels from the sampling threshold to four times it, at sub-pixel offsets, in a 320^2 image:
    on a coarser level of the pyramid (where one may be only half the threshold in radius, its
    lattice sum off by up to 4e-5) the residual goes to the centre pixel and the prolongation keeps
    the mass, so each deposits its weight to round-off.  And each image is the one sampled on the
    image's own pixels (max_level = 0) to within the prolongation's error: measured at most 3.4e-3
    (M4), 7.4e-3 (Wendland C2, whose centre is only C2) of the peak, at the peak."""
    exact_below = EXACT_BELOW[dim]
    tables = cumulative_table(kernel, dim), radial_table(kernel, dim)
    worst_mass = worst_pixel = 0.0
    smallest_difference = np.inf
    for radius in np.arange(exact_below, 4 * exact_below + 0.1, exact_below / 4):
        for offset in np.linspace(0.0, 1.0, 5):
            args = (np.array([160.3 + offset]), np.array([159.9 + offset / 3]), np.array([radius]), np.array([1.0]),
                    *tables, 0.0, 0.0, 1.0)
            pyramid, whole = np.zeros((320, 320)), np.zeros((320, 320))
            pixels.deposit(*args, pyramid, exact_below)
            pixels.deposit(*args, whole, exact_below, 0)
            worst_mass = max(worst_mass, abs(pyramid.sum() - 1.0))
            worst_pixel = max(worst_pixel, np.abs(pyramid - whole).max() / whole.max())
            smallest_difference = min(smallest_difference, np.abs(pyramid - whole).max() / whole.max())
    assert worst_mass < 1e-12
    assert worst_pixel < 1e-2
    assert smallest_difference > 1e-9        # every one of them was drawn on a coarser level


def test_a_crowd_drawn_on_the_pyramid_is_the_crowd_sampled_whole(rng):
    """400 kernels 16 to 128 pixels in radius, many cut by the image's edges, on a 512^2 image: the
    pyramid against sampling every kernel on the image's pixels.  Where kernels overlap the
    prolongation's error (fourth order in the coarse pixel over the image's own scale) is smaller
    than an isolated peak's: measured median 2.3e-4, at most 2.1e-3 of the peak (M4)."""
    n = 400
    x, y = rng.uniform(0.0, 512.0, n), rng.uniform(0.0, 512.0, n)
    radius, mass = rng.uniform(16.0, 128.0, n), rng.uniform(0.5, 1.5, n)
    tables = cumulative_table("m4", 3), radial_table("m4", 3)
    pyramid, whole = np.zeros((512, 512)), np.zeros((512, 512))
    pixels.deposit(x, y, radius, mass, *tables, 0.0, 0.0, 1.0, pyramid)
    pixels.deposit(x, y, radius, mass, *tables, 0.0, 0.0, 1.0, whole, 16.0, 0)
    assert np.median(np.abs(pyramid / whole - 1.0)) < 5e-4
    assert np.abs(pyramid - whole).max() < 4e-3 * whole.max()
    # the mass inside the image: the same to the kernels' cut shares
    assert pyramid.sum() == pytest.approx(whole.sum(), rel=1e-4)


def test_a_sampled_kernel_is_its_profile_at_every_pixel_centre():
    """One kernel 20.3 pixels in radius at an arbitrary sub-pixel position: every pixel of the image
    (the support circle's chords and the pixels around them) is the radial table at that pixel's
    centre times the analytic scale, brute force in numpy; none missed or counted twice."""
    radius, x0, y0, nx = 20.3, 30.37, 29.81, 64
    profile = radial_table("m4", 3)
    image = np.zeros((nx, nx))
    pixels.deposit(np.array([x0]), np.array([y0]), np.array([radius]), np.array([2.0]), cumulative_table("m4", 3),
                   profile, 0.0, 0.0, 1.0, image)
    centres = np.arange(nx) + 0.5
    s2 = ((centres[None, :] - x0) ** 2 + (centres[:, None] - y0) ** 2) / radius ** 2
    m = len(profile) - 1
    index = np.minimum((s2 * m).astype(int), m - 1)
    fraction = s2 * m - index
    expected = np.where(s2 < 1.0, (1.0 - fraction) * profile[index] + fraction * profile[np.minimum(index + 1, m)],
                        0.0) * 2.0 / radius ** 2
    assert np.allclose(image, expected, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("support", [0.03, 0.3])
def test_a_kernel_cut_by_the_image_edge_keeps_its_share(support):
    """A particle centred on the image's corner puts exactly a quarter of its mass inside (the
    kernel's symmetry): 3 pixels in radius (integrated from the table, to round-off) and 30
    (sampled at the pixel centres: to the 1e-6 of its analytic normalisation)."""
    image = np.zeros((40, 40))
    pixels.deposit(np.array([0.0]), np.array([0.0]), np.array([support]), np.array([2.0]),
                   cumulative_table("m4", 3), radial_table("m4", 3), 0.0, 0.0, 0.01, image)
    assert image.sum() * 1e-4 == pytest.approx(0.5, rel=1e-9 if support < 0.16 else 1e-6)


def test_a_kernel_far_larger_than_the_image_is_its_column():
    """A zoom into one kernel 2000 pixels in radius: only the inside pixels are evaluated, each the
    line-of-sight integral through its centre (scipy's quad)."""
    from scipy.integrate import quad

    h, pixel = 10.0, 0.01         # M4: support 20 = 2000 pixels
    image = np.zeros((8, 8))
    pixels.deposit(np.array([0.0]), np.array([0.0]), np.array([2.0 * h]), np.array([1.0]),
                   cumulative_table("m4", 3), radial_table("m4", 3), -0.04, -0.04, pixel, image)
    centres = -0.04 + (np.arange(8) + 0.5) * pixel
    for i in range(8):
        for j in range(8):
            r = np.hypot(centres[i], centres[j])
            column = 2.0 * quad(lambda z: evaluate_kernel("m4", 3, np.array([np.hypot(r, z) / h]), h)[0][0], 0.0,
                                np.sqrt(4.0 * h * h - r * r), points=[np.sqrt(max(h * h - r * r, 0.0))],
                                epsabs=1e-16)[0]
            assert image[i, j] == pytest.approx(column, rel=1e-6)


@pytest.mark.parametrize("kernel", ["m4", "wendland_c2", "m6"])
@pytest.mark.parametrize("exact_below", [16.0, 1000.0])
def test_a_resolved_kernel_is_its_line_of_sight_integral(kernel, exact_below):
    """A kernel 100 pixels in radius: each pixel equals the 3D kernel integrated along the line of
    sight through its centre by scipy's quad, whether sampled at the pixel centres (the way such a
    kernel is drawn) or integrated over the pixels from the cumulative table (the way small ones
    are, forced here: the table's interpolation error peaks at such sizes)."""
    from scipy.integrate import quad

    R, h = support_factor(kernel), 0.5
    H, pixel = R * h, 0.01
    nx = int(round(2 * H / pixel)) + 2
    image = np.zeros((nx, nx))
    pixels.deposit(np.array([0.0]), np.array([0.0]), np.array([H]), np.array([1.0]),
                   cumulative_table(kernel, 3), radial_table(kernel, 3), -nx * pixel / 2, -nx * pixel / 2, pixel, image,
                   exact_below=exact_below)
    centres = -nx * pixel / 2 + (np.arange(nx) + 0.5) * pixel
    samples = np.linspace(0, nx - 1, 12).astype(int)
    for i in samples:
        for j in samples:
            r = np.hypot(centres[i], centres[j])
            if r >= H:
                continue
            column = 2.0 * quad(lambda z: evaluate_kernel(kernel, 3, np.array([np.hypot(r, z) / h]), h)[0][0],
                                0.0, np.sqrt(H * H - r * r), epsabs=1e-13)[0]
            # measured: 1e-4 of the peak sampled, 4e-4 from the table (its c^2 / 8p error at p = 0.01)
            assert image[i, j] == pytest.approx(column, abs=(2e-4 if exact_below < 100 else 1e-3) * image.max())


def test_a_2d_particle_is_its_kernel():
    R, h, pixel = support_factor("wendland_c2"), 0.4, 0.01
    H = R * h
    nx = int(round(2 * H / pixel)) + 2
    image = np.zeros((nx, nx))
    pixels.deposit(np.array([0.0]), np.array([0.0]), np.array([H]), np.array([3.0]),
                   cumulative_table("wendland_c2", 2), radial_table("wendland_c2", 2), -nx * pixel / 2, -nx * pixel / 2,
                   pixel, image)
    centres = -nx * pixel / 2 + (np.arange(nx) + 0.5) * pixel
    r = np.hypot(centres[:, None], centres[None, :])
    expected = 3.0 * evaluate_kernel("wendland_c2", 2, (r / h).ravel(), h)[0].reshape(r.shape)
    assert np.abs(image - expected).max() < 3e-4 * expected.max()


def test_a_slice_is_the_sph_sum_at_the_pixel_centres(rng):
    n = 300
    pos = rng.uniform(0.0, 1.0, (n, 3))
    h = rng.uniform(0.05, 0.15, n)
    mass = rng.uniform(0.5, 1.5, n)
    nx, pixel, z0 = 32, 1.0 / 32, 0.47
    image = np.zeros((nx, nx))
    pixels.sample_slice(pos[:, 0].copy(), pos[:, 1].copy(), pos[:, 2].copy(), h, mass, "m4", z0, 0.0, 0.0,
                        pixel, image)
    centres = (np.arange(nx) + 0.5) * pixel
    gx, gy = np.meshgrid(centres, centres)       # image[row = y, column = x]
    points = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z0)])
    r = np.linalg.norm(points[:, None, :] - pos[None, :, :], axis=2)
    w = evaluate_kernel("m4", 3, (r / h[None, :]).ravel())[0].reshape(r.shape) / h[None, :] ** 3
    assert np.allclose(image.ravel(), (w * mass[None, :]).sum(axis=1), rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def sedov(tmp_path_factory):
    out = tmp_path_factory.mktemp("render_sedov")
    Simulation.from_scene(ROOT / "runs" / "sedov_3d.toml", quiet=True, initial_conditions={"n_per_axis": 12},
                          run={"output_dir": str(out), "end_time": 0.02, "output_interval": 0.01}).run()
    return out


def test_a_periodic_box_is_drawn_with_all_its_mass(sedov):
    snap = load(sedov / "snapshot_0002.hdf5")
    image = make_image(snap, "density", "z", pixels_x=96)
    assert image.extent == pytest.approx((0.0, 1.0, 0.0, 1.0))
    # the kernels reaching across the box's faces come back through the opposite ones; these are
    # about 20 pixels in radius, sampled, on a lattice aligned with the pixels (so their 1e-7-level
    # normalisation errors add up instead of cancelling): the issue asks for 1e-6
    assert image.mass_inside == pytest.approx(snap.raw["Masses"].sum(), rel=1e-6)
    # the blast at the centre has swept its gas into a shell: the centre's column is below the mean
    assert image.values[48, 48] < 0.9 * image.values.mean()


def test_a_slice_through_a_periodic_face_wraps_the_line_of_sight(sedov):
    """A slice at the box's face z = 0 is the SPH sum at the pixel centres over every particle's
    nearest periodic image in x, y and z (brute force), and the same plane as z = 1."""
    snap = load(sedov / "snapshot_0002.hdf5")
    image = make_image(snap, "density", "z", slice_at=0.0, pixels_x=24)
    assert np.allclose(image.values, make_image(snap, "density", "z", slice_at=1.0, pixels_x=24).values, rtol=1e-12)
    raw = snap.raw
    pos, mass = raw["Coordinates"], raw["Masses"]
    h = raw["SmoothingLength"] / support_factor(snap.scene["hydro"]["kernel"])
    centres = (np.arange(24) + 0.5) / 24
    gx, gy = np.meshgrid(centres, centres)
    points = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    d = points[:, None, :] - pos[None, :, :]
    d -= np.round(d)                                  # the unit box's nearest images
    r = np.linalg.norm(d, axis=2)
    w = evaluate_kernel(snap.scene["hydro"]["kernel"], 3, (r / h[None, :]).ravel())[0].reshape(r.shape)
    expected = (w / h[None, :] ** 3 * mass[None, :]).sum(axis=1).reshape(24, 24)
    assert np.allclose(image.values, expected, rtol=1e-10, atol=1e-12 * expected.max())
    # without the wrap the face would lose the half of its kernels beyond it
    assert expected.min() > 0.9 * expected.mean()


def test_the_projection_agrees_with_yts(sedov):
    """yt's ProjectionPlot of the same snapshot (plain yt.load: treesph's frontend gives it the
    units and the kernel); yt samples each pixel's centre, treesph integrates over the pixel."""
    import yt

    yt.set_log_level(40)
    path = sedov / "snapshot_0002.hdf5"
    snap = load(path)
    mine = make_image(snap, "density", "z", pixels_x=128)
    ds = yt.load(str(path))
    plot = yt.ProjectionPlot(ds, "z", ("gas", "density"), buff_size=(128, 128))
    theirs = np.asarray(plot.frb["gas", "density"].to("g/cm**2"))
    ours = mine.values * (1.0 * mine.unit).to("g / cm2").value
    assert ours.sum() / 128 ** 2 == pytest.approx(snap.raw["Masses"].sum(), rel=1e-6)
    # measured here: yt's total 1e-5 off the particles'; pixels: median 3e-4, 99th percentile 4e-3
    assert theirs.sum() / 128 ** 2 == pytest.approx(snap.raw["Masses"].sum(), rel=1e-4)
    difference = np.abs(theirs / ours - 1.0)
    assert np.median(difference) < 2e-3 and np.percentile(difference, 99) < 2e-2, np.percentile(difference, [50, 99])


def test_render_and_movie_from_the_command_line(sedov, tmp_path):
    from PIL import Image as PILImage

    run = [sys.executable, "-m", "treesph"]
    out = tmp_path / "blast.png"
    done = subprocess.run(run + ["render", str(sedov / "snapshot_0002.hdf5"), "--out", str(out), "--pixels", "64",
                                 "--quantity", "velocity", "--slice", "0.5", "--projection", "x"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert PILImage.open(out).size[0] > 100
    done = subprocess.run(run + ["movie", str(sedov), "--out", str(tmp_path / "movie"), "--pixels", "32"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert PILImage.open(tmp_path / "movie" / "density_z.gif").n_frames == 3
    bad = subprocess.run(run + ["render", str(sedov / "snapshot_0002.hdf5"), "--region", "1", "0", "0", "1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "needs xmin < xmax" in bad.stderr


def test_a_1d_run_has_no_image(tmp_path):
    Simulation.from_scene(ROOT / "runs" / "sod_1d.toml", quiet=True, initial_conditions={"n_left": 50},
                          run={"output_dir": str(tmp_path), "end_time": 0.01, "output_interval": 0.01}).run()
    with pytest.raises(ValueError, match="a 1D run has no image"):
        make_image(load(tmp_path / "snapshot_0001.hdf5"))
