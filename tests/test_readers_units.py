"""yt, pynbody and treesph.load read a snapshot's physical units from the file itself, with no
helper: the star of the encounter scene (solar units) and a comoving pancake (Mpc/h).

References are independent of the reading path: the Lane-Emden polytrope (treesph.exact) and
astropy's constants for the temperature; the stored code values times the code units from the
scene for masses and lengths."""
import pathlib
import warnings

import h5py
import numpy as np
import pytest
from astropy import constants, units as u

from treesph.exact.lane_emden import Polytrope
from treesph.io import load
from treesph.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def star_snapshot(tmp_path_factory, star_cache):
    """t = 0 of the README's main job (runs/tde.toml as shipped: 2000 particles, its own relaxation,
    about 15 s from the suite's glass)."""
    out = tmp_path_factory.mktemp("tde_units")
    sim = Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True,
                                sets=[f"initial_conditions.star_cache={star_cache}", "run.end_time=0.1",
                                      "run.output_interval=0.1"],
                                run={"output_dir": str(out / "run")})
    sim.run()
    return out / "run" / "snapshot_0000.hdf5", sim.scene


def polytrope_temperature(scene, rho_code):
    """T = mu m_p K rho^(gamma - 1) / k_B for the scene's polytrope: K from Lane-Emden, everything
    in cgs through astropy (not through the snapshot's attributes)."""
    ic, hydro = scene["initial_conditions"], scene["hydro"]
    star = Polytrope(ic["polytropic_index"], ic["star_mass"], ic["star_radius"])
    gamma = hydro["gamma"]
    K = star.pressure(0.0) / star.density(0.0) ** gamma
    velocity = (np.sqrt(constants.G * u.M_sun / u.R_sun)).to(u.cm / u.s).value   # solar code velocity
    return hydro["mean_molecular_weight"] * constants.m_p.cgs.value * K * rho_code ** (gamma - 1.0) * velocity ** 2 \
        / constants.k_B.cgs.value, star, K, velocity


def central_temperature(scene):
    _, star, K, velocity = polytrope_temperature(scene, 1.0)
    return (scene["hydro"]["mean_molecular_weight"] * constants.m_p.cgs.value * star.pressure(0.0) / star.density(0.0)
            * velocity ** 2 / constants.k_B.cgs.value)


def smoothed_central_temperature(scene, raw, particle):
    """The polytrope's temperature at its central density averaged by the kernel of `particle`
    (Lane-Emden and a quadrature, not the particles' own densities): the exact profile's centre as
    an SPH kernel of that smoothing length sees it."""
    star = polytrope_temperature(scene, 1.0)[1]
    density = star.kernel_averaged_density(scene["hydro"]["kernel"], raw["SmoothingLengthH"][particle])
    return polytrope_temperature(scene, density)[0]


def test_plain_yt_load_gives_solar_units_and_the_polytropes_temperature(star_snapshot):
    import yt

    yt.set_log_level(40)
    path, scene = star_snapshot
    raw = load(path).raw
    ds = yt.load(str(path))                     # no unit_base, no helper
    assert type(ds).__name__ == "TreesphDataset"
    ad = ds.all_data()
    # yt's solar mass is 3e-6 above astropy's (IAU 2015 nominal GM_sun / G), which defines the units
    assert float(ad["PartType0", "Masses"].sum().to("Msun")) == pytest.approx(1.0, rel=1e-5)
    assert float(ad["PartType5", "Masses"][0].to("Msun")) == pytest.approx(1e6, rel=1e-5)
    assert float(ad["PartType0", "Masses"].sum().to("g")) == pytest.approx(u.M_sun.to(u.g), rel=1e-12)
    ids = np.asarray(ad["PartType0", "ParticleIDs"])
    assert np.array_equal(ids, raw["ParticleIDs"])
    # in cm: yt's Rsun is the older 6.955e10 cm, astropy's (the scene's) the IAU nominal 6.957e10 cm
    assert np.allclose(ad["PartType0", "Coordinates"].to("cm").value, raw["Coordinates"] * u.R_sun.to(u.cm),
                       rtol=1e-12, atol=1e-12)
    temperature = ad["gas", "temperature"].to("K").value
    expected = polytrope_temperature(scene, raw["Density"])[0]
    # every particle at the polytrope's entropy: the unit chain u -> T to round-off
    assert np.allclose(temperature, expected, rtol=1e-9)
    # the centre: the hottest particle against the exact 7.7e6 K (mu = 0.62), not 37 K.  At the
    # main job's 2000 particles the relaxed SPH star's centre is -5.7% cooler (its central density
    # 8.5% low: the kernel's average of the profile accounts for -1.6% of the temperature, the rest
    # is the softened, resolution-limited equilibrium); -1.7% at 2e4 (docs/validation/stars.md)
    hottest = int(np.argmax(temperature))
    assert temperature[hottest] == pytest.approx(central_temperature(scene), rel=0.07)
    # and it is cooler than the polytrope's centre as its own kernel sees it (the equilibrium's
    # deficit comes on top of the kernel's averaging)
    assert temperature[hottest] < smoothed_central_temperature(scene, raw, hottest)
    assert float(ad["PartType0", "SmoothingLength"].to("cm").max()) == pytest.approx(
        raw["SmoothingLength"].max() * u.R_sun.to(u.cm), rel=1e-12)


def test_pynbody_reads_units_and_temperature_without_warnings(star_snapshot):
    import pynbody

    path, scene = star_snapshot
    raw = load(path).raw
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # any warning (units not inferred, ...) fails
        snap = pynbody.load(str(path))
        gas = snap.gas
        assert float(gas["mass"].sum().in_units("g")) == pytest.approx(u.M_sun.to(u.g), rel=1e-12)
        assert np.allclose(gas["pos"].in_units("6.957e10 cm"), raw["Coordinates"], rtol=1e-6)
        assert np.allclose(gas["temp"].in_units("K"), polytrope_temperature(scene, raw["Density"])[0], rtol=1e-9)
        rho_cgs = raw["Density"] * (u.M_sun / u.R_sun ** 3).to(u.g / u.cm ** 3)
        assert np.allclose(gas["rho"].in_units("g cm**-3"), rho_cgs, rtol=1e-6)
        assert float(snap.properties["time"].in_units("s")) == pytest.approx(0.0, abs=1e-12)


def test_treesph_load_returns_the_runs_units(star_snapshot):
    path, _ = star_snapshot
    snap = load(path)
    positions = snap.gas["Coordinates"]
    assert np.array_equal(positions.value, snap.raw["Coordinates"])          # the stored numbers ...
    assert np.allclose(positions.to(u.R_sun).value, snap.raw["Coordinates"], rtol=1e-12)   # ... in R_sun
    assert float(snap.gas["Masses"].sum().to(u.M_sun).value) == pytest.approx(1.0, rel=1e-12)
    assert snap.gas["Temperature"].unit == u.K
    assert snap.gas["ParticleIDs"].dtype.kind in "iu"                      # numbers stay plain arrays
    assert float((snap.black_hole["BH_Mass"] * snap.field_units["BH_Mass"]).to(u.M_sun).value[0]) == pytest.approx(1e6)
    with h5py.File(path) as f:
        density = f["PartType0/Density"].attrs
        assert density["VarDescription"].decode().endswith("U_L^-3 U_M [cm^-3 g]")
        assert density["CGSConversionFactor"] == pytest.approx((u.M_sun / u.R_sun ** 3).to(u.g / u.cm ** 3), rel=1e-12)


def test_a_scene_without_physical_units_writes_no_temperature(tmp_path):
    sim = Simulation.from_scene(ROOT / "runs" / "sod_1d.toml", quiet=True, initial_conditions={"n_left": 50},
                                run={"output_dir": str(tmp_path), "end_time": 0.01, "output_interval": 0.01})
    sim.run()
    with h5py.File(tmp_path / "snapshot_0001.hdf5") as f:
        assert "Temperature" not in f["PartType0"]
        assert f["PartType0/InternalEnergy"].attrs["CGSConversionFactor"] == 1.0


def test_the_tde_analysis_charts_in_physical_units_next_to_the_run(tmp_path, star_cache):
    """`python analysis/tde.py OUTDIR` on the main job (500 particles, past pericentre) writes its
    json and chart into OUTDIR/analysis (two runs' charts no longer overwrite each other), with the
    fallback peak in days and M_sun/yr and the Eddington rate: checked against the solar time unit
    sqrt(R_sun^3 / (G M_sun)) from astropy and against L_Edd = 1.26e38 erg/s per M_sun (the
    textbook figure, Frank, King & Raine) with efficiency 0.1."""
    import json
    import subprocess
    import sys

    out = tmp_path / "tde"
    Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True,
                          sets=["initial_conditions.n_particles=500", "initial_conditions.relax_time=4.0",
                                f"initial_conditions.star_cache={star_cache}", "run.end_time=5.0",
                                "run.output_interval=1.0"],
                          run={"output_dir": str(out)}).run()
    subprocess.run([sys.executable, str(ROOT / "analysis" / "tde.py"), str(out)], check=True, capture_output=True,
                   cwd=tmp_path)
    assert (out / "analysis" / "tde.png").stat().st_size > 10_000
    result = json.loads((out / "analysis" / "tde.json").read_text())
    time_unit = np.sqrt(constants.R_sun ** 3 / (constants.G * constants.M_sun)).to(u.day).value
    assert result["fallback_peak_days"] == pytest.approx(result["fallback_peak_time"] * time_unit, rel=1e-9)
    rate_unit = (constants.M_sun / (time_unit * u.day)).to(u.M_sun / u.yr).value
    assert result["fallback_peak_msun_per_yr"] == pytest.approx(result["fallback_peak_rate"] * rate_unit, rel=1e-9)
    eddington = (1.26e38 * u.erg / u.s * 1e6 / (0.1 * constants.c ** 2)).to(u.M_sun / u.yr).value
    assert result["eddington_msun_per_yr"] == pytest.approx(eddington, rel=0.01)
    # a 1 M_sun star torn apart by a 10^6 M_sun hole feeds it far above Eddington at the peak
    # (about 1 M_sun/yr, tens of days after pericentre: Rees 1988)
    assert 10 < result["fallback_peak_msun_per_yr"] / result["eddington_msun_per_yr"] < 1000
    assert 10 < result["fallback_peak_days"] < 200


def test_swiftsimio_reads_the_swift_export(star_snapshot, tmp_path):
    """`treesph export SNAPSHOT --swift` writes SWIFT's layout (a separate file: swiftsimio's /Units
    group would hide the units from pynbody's GADGET reader); swiftsimio.load reads it with no
    warning: the star's mass 1 M_sun and the hole's 1e6 M_sun (in grams against astropy's M_sun),
    positions in R_sun, the temperatures, SWIFT's smoothing length H / gamma_K with Dehnen & Aly's
    gamma_K (Table 1: 1.936492 for the Wendland C2 kernel in 3D), and swiftsimio's own SPH
    projection holding the mass."""
    import subprocess
    import sys

    sw = pytest.importorskip("swiftsimio")
    from swiftsimio.visualisation.projection import project_gas

    from treesph.io.swift import kernel_gamma

    path, scene = star_snapshot
    out = tmp_path / "star.swift.hdf5"
    res = subprocess.run([sys.executable, "-m", "treesph", "export", str(path), "--swift", "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    again = subprocess.run([sys.executable, "-m", "treesph", "export", str(path), "--swift", "--out", str(out)],
                           capture_output=True, text=True)
    assert again.returncode == 2 and "does not overwrite" in again.stderr
    raw = load(path).raw
    # swiftsimio rounds each code unit to 5 significant figures of the nearest unyt unit (its
    # find_nearest_base_unit: R_sun becomes 109.2 R_earth, 2e-5 long; 1593.0 s becomes 1592.9 s),
    # and its M_sun is 3e-6 heavier than astropy's (IAU 2015): hence rel = 5e-5 against astropy
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        data = sw.load(str(out))
        order = np.argsort(np.asarray(data.gas.particle_ids))
        by_id = np.argsort(raw["ParticleIDs"])
        assert float(data.gas.masses.sum().to("g")) == pytest.approx(constants.M_sun.cgs.value, rel=5e-5)
        assert float(data.black_holes.subgrid_masses[0].to("Msun")) == pytest.approx(1e6, rel=1e-12)
        assert float(data.black_holes.subgrid_masses[0].to("g")) == pytest.approx(1e6 * constants.M_sun.cgs.value,
                                                                                  rel=5e-5)
        positions = np.asarray(data.gas.coordinates.to("cm"))[order]
        assert np.allclose(positions, raw["Coordinates"][by_id] * constants.R_sun.cgs.value, rtol=5e-5)
        assert np.allclose(np.asarray(data.gas.temperatures.to("K"))[order], raw["Temperature"][by_id], rtol=1e-12)
        assert kernel_gamma("wendland_c2", 3) == pytest.approx(1.936492, abs=1e-6)
        assert kernel_gamma("m4", 3) == pytest.approx(1.825742, abs=1e-6)
        support = np.asarray(data.gas.smoothing_lengths.to("cm"))[order] * kernel_gamma(scene["hydro"]["kernel"], 3)
        assert np.allclose(support, raw["SmoothingLength"][by_id] * constants.R_sun.cgs.value, rtol=5e-5)
        assert data.metadata.gas_gamma == pytest.approx(5.0 / 3.0)
        # swiftsimio's projection (pixel centres, its Wendland C2) of the open run, a region holding it
        x = data.gas.coordinates
        reach = 2.0 * data.gas.smoothing_lengths.max() * 2.0
        lo, hi = x.min(axis=0) - reach, x.max(axis=0) + reach
        side = max(hi[0] - lo[0], hi[1] - lo[1])
        image = project_gas(data, resolution=256, project="masses", periodic=False, parallel=False,
                            region=sw.cosmo_array([lo[0], lo[0] + side, lo[1], lo[1] + side]))
        assert float((image.sum() * (side / 256) ** 2).to("Msun")) == pytest.approx(1.0, rel=1e-4)


def test_yt_keeps_a_periodic_box_that_is_not_a_cube_periodic(tmp_path):
    """The 3D Sod tube (a periodic 2 x 0.5 x 0.5 box): plain yt.load gives the box's true domain
    and keeps it periodic, so yt's ProjectionPlot along the tube's long axis wraps the kernels that
    cross its faces and holds the gas mass (to yt's own 1e-5; measured -8.6% with periodicity
    off, yt's default for a dataset given a domain)."""
    yt = pytest.importorskip("yt")
    yt.set_log_level(40)
    Simulation.from_scene(ROOT / "runs" / "sod_3d.toml", quiet=True,
                          initial_conditions={"n_left": 24, "transverse_left": 12},
                          run={"output_dir": str(tmp_path), "end_time": 0.02, "output_interval": 0.02}).run()
    path = tmp_path / "snapshot_0001.hdf5"
    snap = load(path)
    ds = yt.load(str(path))
    assert ds.periodicity == (True, True, True)
    assert np.allclose(ds.domain_right_edge.to("code_length").v, snap.header["BoxLengths"], rtol=1e-12)
    total = float(snap.gas["Masses"].sum().to("g").value)
    for axis in ("x", "z"):
        plot = yt.ProjectionPlot(ds, axis, ("gas", "density"), buff_size=(64, 64))
        image = np.asarray(plot.frb["gas", "density"].to("g/cm**2"))
        left, right, bottom, top = (float(b.to("cm")) for b in plot.frb.bounds)
        assert image.sum() * (right - left) * (top - bottom) / 64 ** 2 == pytest.approx(total, rel=1e-4), axis
