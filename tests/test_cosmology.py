"""Comoving integration and Zeldovich pancakes against the exact solutions."""
import pathlib

import h5py
import numpy as np
import pytest

from treesph.config import SceneError, load_scene
from treesph.exact.zeldovich import PlaneWaves, multistream_region, shock_fronts, snapshot_errors
from treesph.integrate.cosmology import (CosmologicalTimeline, G_CODE, growth_factor, make_background,
                                         mean_matter_density, temperature)
from treesph.io import load
from treesph.scenes.lattice import cubic
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"
A_CAUSTIC = 1.0 / 250.0          # Owen et al.'s pancakes: caustic at z = 249
Z_09 = 1.0 / (0.9 * A_CAUSTIC) - 1.0


def run(scene, out, **overrides):
    overrides.setdefault("run", {})["output_dir"] = str(out)
    return Simulation.from_scene(RUNS / scene, quiet=True, **overrides).run()


def compare(snap):
    """Errors against the Zeldovich solution per species (treesph.exact.zeldovich.snapshot_errors)."""
    return snapshot_errors(snap)


# -- the background, the factors, the exact solution ----------------------------------------------
def test_drift_and_kick_factors_against_quadrature():
    from scipy.integrate import quad

    for section in ({"model": "eds", "hubble": 0.5, "omega_matter": 1.0, "omega_lambda": 0.0},
                    {"model": "lcdm", "hubble": 0.7, "omega_matter": 0.3, "omega_lambda": 0.6},
                    {"model": "Planck18", "hubble": 0.7, "omega_matter": 0.3, "omega_lambda": 0.7}):
        bg = make_background(section)
        for alpha in (1.0, 0.5, 2.0):
            tl = CosmologicalTimeline(bg, 0.01, 1.0, alpha)
            t1, t2 = tl.tau_of_a(0.02), tl.tau_of_a(0.7)
            H = lambda a: 100.0 * bg.efunc(1 / a - 1)
            for got, power in ((tl.drift(t1, t2), 3), (tl.kick_gravity(t1, t2), 2), (tl.kick_hydro(t1, t2), 1)):
                exact = quad(lambda a: 1.0 / (a ** power * H(a)), 0.02, 0.7, epsabs=0, epsrel=1e-12)[0]
                assert got == pytest.approx(exact, rel=1e-6), (section["model"], alpha, power)
            assert float(tl.a(tl.tau_of_a(0.3))) == pytest.approx(0.3, rel=1e-14)
    # Einstein-de Sitter in closed form: int dt / a^2 = 2 (a1^-1/2 - a2^-1/2) / H0
    tl = CosmologicalTimeline(make_background({"model": "eds", "hubble": 1.0, "omega_matter": 1.0,
                                               "omega_lambda": 0.0}), 0.001, 0.005)
    assert tl.drift(0.0, tl.tau_of_a(0.005)) == pytest.approx(2 * (0.001 ** -0.5 - 0.005 ** -0.5) / 100, rel=1e-8)


def test_growth_factor():
    from scipy.integrate import quad

    eds = make_background({"model": "eds", "hubble": 1.0, "omega_matter": 1.0, "omega_lambda": 0.0})
    d, f = growth_factor(eds, [0.01, 0.5, 1.0])
    assert np.allclose(d, [0.01, 0.5, 1.0], rtol=1e-6) and np.allclose(f, 1.0, rtol=1e-5)
    lcdm = make_background({"model": "flat_lcdm", "hubble": 0.7, "omega_matter": 0.3, "omega_lambda": 0.7})
    d, f = growth_factor(lcdm, [1.0])
    E = lambda a: lcdm.efunc(1 / a - 1)
    exact = 2.5 * 0.3 * E(1.0) * quad(lambda a: 1.0 / (a * E(a)) ** 3, 0, 1.0)[0]
    assert d[0] == pytest.approx(exact, rel=1e-6)
    assert d[0] == pytest.approx(0.779, abs=2e-3)           # the textbook D(z=0) / a for Om = 0.3
    assert f[0] == pytest.approx(0.3 ** 0.55, rel=0.01)      # f ~ Om^0.55 (Linder 2005)


def test_plane_wave_against_the_reference_formula():
    # REFERENCE.md (Springel 2010 eqs. 127-130): x = q - F sin(kq)/k, F = (1+z_c)/(1+z),
    # v = -H0 (1+z_c) (1+z)^-1/2 sin(kq)/k, rho = rho_bar / (1 - F cos kq)
    bg = make_background({"model": "eds", "hubble": 1.0, "omega_matter": 1.0, "omega_lambda": 0.0})
    L, zc = 64.0, 1.0
    pw = PlaneWaves(bg, [L], [([1], zc, 0.0)])
    q = np.linspace(0, L, 101)[:, None]
    k = 2 * np.pi / L
    for z in (100.0, 10.0, 2.0):
        a = 1 / (1 + z)
        F = (1 + zc) / (1 + z)
        H = 100.0 * a ** -1.5
        assert np.allclose(pw.positions(q, a)[:, 0], q[:, 0] - F * np.sin(k * q[:, 0]) / k, atol=1e-9 * L)
        v = -100.0 * (1 + zc) * (1 + z) ** -0.5 * np.sin(k * q[:, 0]) / k
        assert np.allclose(pw.peculiar_velocity(q, a, H)[:, 0], v, atol=1e-7 * np.abs(v).max())
        assert np.allclose(pw.overdensity(q, a), 1 / (1 - F * np.cos(k * q[:, 0])), rtol=1e-7)


def test_temperature_units():
    # 1 (km/s)^2 per unit mass at gamma = 5/3, mu = 1: T = (2/3) m_p 1e10 / k_B = 80.8 K
    assert temperature(1.0, 5.0 / 3.0) == pytest.approx(2.0 / 3.0 * 1.67262192e-24 * 1e10 / 1.380649e-16, rel=1e-6)
    # rho_crit = 2.775e11 h^2 Msun / Mpc^3 = 27.75 code units
    eds = make_background({"model": "eds", "hubble": 0.5, "omega_matter": 1.0, "omega_lambda": 0.0})
    assert mean_matter_density(eds) == pytest.approx(27.754, rel=1e-3)
    assert G_CODE == pytest.approx(43.0092, rel=1e-4)


# -- pancakes before the caustic ----------------------------------------------------------------
@pytest.fixture(scope="module")
def pancake_1d(tmp_path_factory):
    out = tmp_path_factory.mktemp("pancake_1d")
    run("pancake_1d.toml", out, cosmology={"z_end": Z_09, "outputs": 1})
    return load(out / "snapshot_0001.hdf5")


def test_pancake_1d_matches_zeldovich(pancake_1d):
    assert pancake_1d.header["Time"] / A_CAUSTIC == pytest.approx(0.9, rel=1e-12)
    e = compare(pancake_1d)
    gas, dm = e["gas"], e["dark matter"]
    # measured (256 + 256 sheets): positions 2.4e-5 (gas), 2e-7 (DM) wavelengths
    assert gas["position"].max() < 1e-3 and dm["position"].max() < 1e-3
    assert dm["velocity"].max() < 1e-3 and gas["velocity"][gas["away"]].max() < 1e-3
    # density contrast (up to 10 at the forming pancake): measured 0.8% at the worst particle
    assert gas["density"].max() < 0.02
    # adiabatic where the flow diverges: measured 0.18%
    assert gas["temperature"][gas["away"]].max() < 0.02


def test_pancake_1d_in_other_units(tmp_path, pancake_1d):
    # kpc/h and m/s instead of Mpc/h and km/s: the same run, scaled
    run("pancake_1d.toml", tmp_path, cosmology={"z_end": Z_09, "outputs": 1, "length_unit": "kpc",
                                                "velocity_unit": "m/s", "mass_unit": "1e10 Msun"},
        initial_conditions={"box_length": 5.0e6})
    other = load(tmp_path / "snapshot_0001.hdf5")
    a, b = compare(pancake_1d), compare(other)
    for name in ("gas", "dark matter"):
        assert np.allclose(b[name]["s"], 1e3 * a[name]["s"], rtol=0, atol=1e-9 * 5e6)
        assert np.allclose(b[name]["v"], 1e3 * a[name]["v"], rtol=1e-9, atol=1e-9 * np.abs(b[name]["v"]).max())
    assert np.allclose(b["gas"]["T"], a["gas"]["T"], rtol=1e-9)
    # the snapshot's unit lengths are the run's: 1 kpc and 1 m/s in cgs
    assert other.units["length"].to("cm").value == pytest.approx(3.0856775814913673e21, rel=1e-12)
    assert other.units["velocity"].to("cm/s").value == pytest.approx(100.0, rel=1e-12)


@pytest.mark.parametrize("alpha", [0.5, 2.0])
def test_pancake_1d_in_other_powers_of_a(tmp_path, alpha, pancake_1d):
    run("pancake_1d.toml", tmp_path, cosmology={"z_end": Z_09, "outputs": 1, "alpha": alpha},
        initial_conditions={"n_per_axis": 128})
    e = compare(load(tmp_path / "snapshot_0001.hdf5"))
    assert e["dark matter"]["position"].max() < 1e-3 and e["gas"]["position"].max() < 1e-3
    assert e["gas"]["temperature"][e["gas"]["away"]].max() < 0.02


def test_pancake_1d_in_lambda_cdm(tmp_path):
    # a flat LCDM background (the growth factor from astropy's E(z)): caustic at z = 1, from z = 50
    run("pancake_1d.toml", tmp_path, initial_conditions={"n_per_axis": 128, "box_length": 64.0,
                                                         "waves": [{"mode": [1], "z_caustic": 1.0}],
                                                         "temperature": 100.0},
        cosmology={"model": "flat_lcdm", "hubble": 0.7, "omega_matter": 0.3, "omega_baryon": 0.05,
                   "z_start": 50.0, "z_end": 1.3, "outputs": 1})
    e = compare(load(tmp_path / "snapshot_0001.hdf5"))
    assert e["dark matter"]["position"].max() < 1e-3 and e["gas"]["position"].max() < 1e-3
    assert e["gas"]["temperature"][e["gas"]["away"]].max() < 0.02


@pytest.fixture(scope="module")
def pancake_2d(tmp_path_factory):
    out = tmp_path_factory.mktemp("pancake_2d")
    run("pancake_2d.toml", out, cosmology={"z_end": Z_09, "outputs": 1})
    return load(out / "snapshot_0001.hdf5")


def test_pancake_2d_matches_zeldovich(pancake_2d):
    e = compare(pancake_2d)
    gas, dm = e["gas"], e["dark matter"]
    # measured (64^2 + 64^2, TreePM): DM 2.7e-5 wavelengths; gas 8.7e-4 overall, where an isotropic
    # kernel cannot follow the 10:1 compression (the motivation of ASPH)
    assert dm["position"].max() < 1e-3 and dm["velocity"].max() < 3e-3
    assert gas["position"][gas["away"]].max() < 1e-3 and gas["velocity"][gas["away"]].max() < 1e-3
    # measured 1.2% and 0.9%
    assert gas["density"][gas["away"]].max() < 0.02
    assert gas["temperature"][gas["away"]].max() < 0.02


def test_pancake_2d_tilted(tmp_path):
    run("pancake_2d_tilted.toml", tmp_path, cosmology={"z_end": Z_09, "outputs": 1})
    e = compare(load(tmp_path / "snapshot_0001.hdf5"))
    gas, dm = e["gas"], e["dark matter"]
    # k = (2, 1) across the lattice: measured DM 2e-4 wavelengths, gas away from the pancake 1.4% in T
    assert dm["position"].max() < 1e-3
    assert gas["temperature"][gas["away"]].max() < 0.02


# -- after the caustic --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def post_caustic(tmp_path_factory):
    out = tmp_path_factory.mktemp("post")
    run("pancake_1d.toml", out)          # to a = 5 a_i = 1.25 a_c (Owen et al.'s end)
    return [load(out / f"snapshot_{i:04d}.hdf5") for i in (7, 8)]


def test_pancake_1d_after_the_caustic(post_caustic):
    fronts = []
    for snap in post_caustic:
        assert snap.header["Time"] > A_CAUSTIC
        e = compare(snap)
        gas, dm = e["gas"], e["dark matter"]
        L = snap.scene["initial_conditions"]["box_length"]
        spacing = L / snap.scene["initial_conditions"]["n_per_axis"]
        # two accretion shocks, symmetric about the plane
        left, right = shock_fronts(gas["s"], gas["entropy"])
        assert left is not None and right is not None and left < 0 < right
        assert abs(left + right) < 1e-6 * L
        fronts.append(right)
        # dark matter streams have crossed: three or more streams through the plane
        q = (dm["q"][:, 0] + L / 2) % L - L / 2          # Lagrangian distance from the plane
        region = multistream_region(q, dm["s"])
        assert region is not None and region[2] >= 3
        # outside the multistream region (and beyond the shocks, for the gas) nothing has changed
        # the mass on either side of a sheet: the Zeldovich solution still holds there
        outside = np.abs(q) > max(abs(region[0]), abs(region[1])) + 2 * spacing
        assert outside.sum() > 10 and dm["position"][outside].max() < 1e-3     # measured 3e-7
        beyond = np.abs(gas["s"]) > right + 3 * spacing
        assert gas["position"][beyond].max() < 1e-3                            # measured 2e-6
    # the shocks move outward (measured 33.3 -> 70.1 Mpc/h between a = 1.125 and 1.25 a_c)
    assert fronts[1] > fronts[0]


# -- an unperturbed universe stays put ------------------------------------------------------------
@pytest.mark.parametrize("dim,n", [(1, 64), (2, 16), (3, 8)])
def test_unperturbed_lattice_stays_static(tmp_path, dim, n):
    scene = {1: "pancake_1d.toml", 2: "pancake_2d.toml", 3: "pancake_3d.toml"}[dim]
    sim = run(scene, tmp_path, initial_conditions={"n_per_axis": n, "waves": []},
              cosmology={"outputs": 1})
    snap = load(tmp_path / "snapshot_0001.hdf5")
    L = snap.scene["initial_conditions"]["box_length"]
    e = compare(snap)
    assert "gas" in e and ("dark matter" in e) == (dim < 3)    # SWIFT's 3D pancake is pure baryons
    for name in [s for s in ("gas", "dark matter") if s in e]:
        # round-off: measured below 1e-12 of the spacing (positions), 1e-9 km/s (velocities)
        assert e[name]["position"].max() * e["wavelength"] < 1e-9 * L / n, name
        assert np.abs(e[name]["v"]).max() < 1e-6, name
    a0, a = 1 / (1 + snap.scene["cosmology"]["z_start"]), snap.header["Time"]
    t_i = snap.scene["initial_conditions"]["temperature"]
    # exactly adiabatic: T = T_i (a_i / a)^2
    assert np.allclose(e["gas"]["T"], t_i * (a0 / a) ** 2, rtol=1e-10)
    assert sim.step_number > 0


# -- random fields, snapshots, bad scenes ----------------------------------------------------------
def test_random_field_spectrum_and_a_short_run(tmp_path):
    from treesph.scenes import zeldovich

    scene = load_scene(RUNS / "hdm_2d.toml", overrides={"initial_conditions": {"n_per_axis": 64}})
    particles, box, info = zeldovich.build(scene)
    gas = particles.ptype == 0
    q = cubic([64, 64], [box[0] / 64] * 2, [0.0, 0.0])
    order = np.argsort(particles.ids[gas])
    psi = (particles.pos[gas][order, :2] - q + box[0] / 2) % box[0] - box[0] / 2
    # delta = -div psi on the lattice, by FFT: its power follows k^n with n = -4
    field = [np.fft.fftn(psi[:, a].reshape(64, 64)) for a in range(2)]
    kx = 2 * np.pi * np.fft.fftfreq(64, d=box[0] / 64)
    kgrid = np.meshgrid(kx, kx, indexing="ij")
    delta_k = -1j * (kgrid[0] * field[0] + kgrid[1] * field[1])
    kmag = np.hypot(*kgrid)
    bins = np.geomspace(kx[1], kx[1] * 16, 9)
    which = np.digitize(kmag.ravel(), bins)
    power = np.array([np.mean(np.abs(delta_k.ravel()[which == b]) ** 2) for b in range(1, len(bins))])
    centres = np.sqrt(bins[1:] * bins[:-1])
    slope = np.polyfit(np.log(centres), np.log(power), 1)[0]
    assert slope == pytest.approx(-4.0, abs=0.4)
    delta = np.real(np.fft.ifftn(delta_k))
    assert delta.std() == pytest.approx(scene["initial_conditions"]["delta_rms"], rel=0.05)
    sim = run("hdm_2d.toml", tmp_path, initial_conditions={"n_per_axis": 32}, cosmology={"z_end": 900.0,
                                                                                         "outputs": 1})
    assert sim.step_number > 0 and np.isfinite(sim.particles.pos).all()


def test_cosmological_snapshot_header_and_readers(pancake_2d):
    h = pancake_2d.header
    assert h["Time"] == pytest.approx(0.9 * A_CAUSTIC) and h["Redshift"] == pytest.approx(Z_09)
    assert h["Omega0"] == 1.0 and h["OmegaLambda"] == 0.0 and h["HubbleParam"] == 0.5
    gas = pancake_2d.raw
    a = h["Time"]
    # GADGET's velocity convention: sqrt(a) dx/dt = p / a^1.5
    assert np.allclose(gas["Velocities"], gas["TreesphMomentum"] / a ** 1.5, rtol=1e-12)
    yt = pytest.importorskip("yt")
    # plain yt.load: treesph's frontend reads the units and ComovingIntegrationOn (yt's GADGET reader
    # alone would take an Omega_Lambda = 0 run for z = 0, in kpc)
    ds = yt.load(str(pancake_2d.path))
    assert ds.cosmological_simulation and ds.current_redshift == pytest.approx(Z_09, rel=1e-10)
    assert float(ds.domain_width[1].to("Mpccm/h")) == pytest.approx(5000.0, rel=1e-8)   # yt's pc: 1.7e-10 off
    order = np.argsort(np.asarray(ds.r["PartType0", "ParticleIDs"]))
    v_yt = ds.r["PartType0", "particle_velocity_y"].to("km/s").v[order]
    by_id = np.argsort(gas["ParticleIDs"])
    assert np.allclose(v_yt, gas["TreesphMomentum"][by_id, 1] / a, rtol=1e-6, atol=1e-9 * np.abs(v_yt).max())
    # GADGET's comoving conventions on the datasets (2D: (M/h) / (L/h)^2 = a^-2 h^1 physical), and
    # no unit claimed for a comoving code value
    with h5py.File(pancake_2d.path) as f:
        density, coordinates = f["PartType0/Density"].attrs, f["PartType0/Coordinates"].attrs
        assert (density["aexp-scale-exponent"], density["h-scale-exponent"]) == (-2.0, 1.0)
        assert (coordinates["aexp-scale-exponent"], coordinates["h-scale-exponent"]) == (1.0, -1.0)
        assert "VarDescription" not in f["PartType0/Acceleration"].attrs
    assert "Density" not in pancake_2d.field_units and pancake_2d.field_units["Temperature"] == "K"
    pynbody = pytest.importorskip("pynbody")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")      # units inferred from the file: no warning
        sim = pynbody.load(str(pancake_2d.path))
        assert sim.properties["a"] == pytest.approx(0.9 * A_CAUSTIC) and sim.properties["h"] == 0.5
        assert sim.properties["omegaM0"] == 1.0
        # comoving Mpc/h (the code length unit) and the gas temperature in K, as yt reads them
        order = np.argsort(np.asarray(sim.gas["iord"]))
        assert np.allclose(sim.gas["pos"].in_units("Mpc a h**-1")[order], gas["Coordinates"][by_id],
                           rtol=1e-6, atol=1e-9)
        t_yt = ds.r["PartType0", "temperature"].to("K").v[np.argsort(np.asarray(ds.r["PartType0", "ParticleIDs"]))]
        assert np.allclose(sim.gas["temp"].in_units("K")[order], t_yt, rtol=1e-10)


def test_swiftsimio_reads_a_comoving_export(pancake_2d, tmp_path):
    """A comoving pancake exported for swiftsimio: the redshift, the cosmology (h, Omega_m), and the
    positions comoving in h-free Mpc (SWIFT's convention: the stored Mpc/h divided by h), physical
    after swiftsimio's a^1; the temperature physical."""
    import shutil
    import warnings

    from astropy import units as u

    from treesph.io.swift import export_swift

    sw = pytest.importorskip("swiftsimio")
    copy = tmp_path / "snapshot_0001.hdf5"
    shutil.copyfile(pancake_2d.path, copy)
    snap = load(copy)
    a, h = snap.header["Time"], snap.header["HubbleParam"]
    out = export_swift(snap.path)
    assert out.name == "snapshot_0001.swift.hdf5" and out.parent == tmp_path
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        data = sw.load(str(out))
        assert data.metadata.z == pytest.approx(1.0 / a - 1.0, rel=1e-12)
        assert data.metadata.scale_factor == pytest.approx(a, rel=1e-12)
        assert data.metadata.cosmology.h == pytest.approx(h, rel=1e-5) and data.metadata.cosmology.Om0 == 1.0
        order = np.argsort(np.asarray(data.gas.particle_ids))
        by_id = np.argsort(snap.raw["ParticleIDs"])
        comoving = np.asarray(data.gas.coordinates.to("Mpc"))[order]
        assert data.gas.coordinates.comoving
        assert np.allclose(comoving, snap.raw["Coordinates"][by_id] / h, rtol=1e-5)   # 5 figures of Mpc
        physical = np.asarray(data.gas.coordinates.to_physical().to("Mpc"))[order]
        assert np.allclose(physical, comoving * a, rtol=1e-12)
        assert np.allclose(np.asarray(data.gas.temperatures.to("K"))[order], snap.raw["Temperature"][by_id],
                           rtol=1e-12)
        # masses (M/h stored: divided by h), 2D densities ((M/h) / (L/h)^2: times h), comoving at
        # a^-2; velocities sqrt(a) dx/dt stored: physical a dx/dt after swiftsimio's a^0.5
        mass_unit = snap.units["mass"].to(u.Msun).value
        assert np.allclose(np.asarray(data.gas.masses.to("Msun"))[order], snap.raw["Masses"][by_id] / h * mass_unit,
                           rtol=2e-5)
        density = snap.raw["Density"][by_id] * h * mass_unit        # M_sun per comoving Mpc^2
        assert np.allclose(np.asarray(data.gas.densities.to("Msun/Mpc**2"))[order], density, rtol=2e-5)
        assert np.allclose(np.asarray(data.gas.densities.to_physical().to("Msun/Mpc**2"))[order], density / a ** 2,
                           rtol=2e-5)
        velocity = np.asarray(data.gas.velocities.to_physical().to("km/s"))[order]
        assert np.allclose(velocity, snap.raw["Velocities"][by_id] * np.sqrt(a), rtol=2e-5,
                           atol=1e-9 * np.abs(velocity).max())
        assert np.allclose(np.asarray(data.metadata.boxsize.to("Mpc"))[:2], snap.header["BoxLengths"][:2] / h,
                           rtol=1e-5)
        # the cosmic time of an Einstein-de Sitter universe, 2 / (3 H0) a^1.5
        hubble = 100.0 * h * u.km / u.s / u.Mpc
        age = (2.0 / (3.0 * hubble) * a ** 1.5).to(u.Gyr).value
        assert float(data.metadata.time.to("Gyr")) == pytest.approx(age, rel=1e-4)


@pytest.mark.parametrize("edit,message", [
    ({"cosmology": {"enabled": False}}, r"needs cosmology.enabled = true"),
    ({"initial_conditions": {"waves": [{"mode": [1, 0], "z_caustic": 1.0}]}}, r"waves\[0\].mode = \[1, 0\]: 1 integers"),
    ({"initial_conditions": {"waves": [{"mode": [1], "z_caustic": 2000.0}]}}, r"z_caustic = 2000.0 must be below"),
    ({"initial_conditions": {"waves": [{"mode": [1]}]}}, r"waves\[0\] = .*each wave is"),
    ({"cosmology": {"omega_baryon": 1.5}}, r"omega_baryon = 1.5 exceeds cosmology.omega_matter"),
    ({"cosmology": {"omega_matter": 0.6}}, r"'eds' has omega_matter = 1"),
    ({"cosmology": {"model": "open"}}, r"cosmology.model = 'open' is not allowed"),
    ({"physics": {"gravity": "tree"}}, r"physics.gravity = 'tree'"),
    ({"hydro": {"eos": "isothermal"}}, r"the gas is adiabatic, hydro.eos = 'ideal'"),
    ({"cosmology": {"length_unit": "km/s"}}, r"cosmology.length_unit = 'km/s' is not an astropy unit of length"),
    ({"cosmology": {"mass_unit": "parsec"}}, r"cosmology.mass_unit = 'parsec' is not an astropy unit of mass"),
])
def test_bad_cosmological_scenes(edit, message):
    with pytest.raises(SceneError, match=message):
        load_scene(RUNS / "pancake_1d.toml", overrides=edit)


def test_a_comoving_snapshot_is_drawn_in_its_own_units(pancake_2d, tmp_path):
    """treesph render of the pancake: the periodic box's whole mass, and no physical unit claimed
    for h-scaled comoving code values (the colour bar says so)."""
    pytest.importorskip("matplotlib")
    from treesph.render.figure import draw
    from treesph.render.image import make_image

    image = make_image(pancake_2d, "density", pixels_x=64)
    assert image.unit is None and "comoving code units" in image.what
    assert image.mass_inside == pytest.approx(pancake_2d.raw["Masses"].sum(), rel=1e-12)
    draw(image, tmp_path / "pancake.png")
    assert (tmp_path / "pancake.png").stat().st_size > 1000
    assert make_image(pancake_2d, "temperature", pixels_x=16).unit == "K"
