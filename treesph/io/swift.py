"""A snapshot rewritten in SWIFT's layout, for swiftsimio (unyt arrays, its SPH visualisation).

One file cannot serve both families of readers: swiftsimio needs a ``/Units`` group holding only
SWIFT's unit names, and pynbody's GADGET reader, finding a ``/Units`` group, looks there for GADGET's
names and falls back to its default units.  So treesph's snapshots stay GADGET-like (yt, pynbody,
treesph.load read them) and `export_swift` writes a second file in SWIFT's conventions:

* ``/Units`` and ``/InternalCodeUnits``: the run's code units in cgs (U_M, U_L, U_t; U_I = U_T = 1);
  every dataset carries SWIFT's attributes (``U_M exponent`` ..., ``a-scale exponent``, the
  conversion factors to cgs, a description), from the same table the snapshot writer uses
  (`treesph.io.units`).
* SWIFT's names: ``InternalEnergies``, ``Densities``, ``Pressures``, ``Temperatures``,
  ``SmoothingLengths``; the black hole's ``DynamicalMasses`` and ``SubgridMasses``.
* SWIFT's smoothing length: SmoothingLengths = H / gamma_K, H the kernel's support and gamma_K = H /
  (2 sigma) (Dehnen & Aly 2012, eq. 4 and Table 1; sigma^2 the kernel's variance along one axis),
  computed here for the run's kernel and dimension: 1.825742 for the cubic spline in 3D.
* SWIFT is h-free: a comoving run's h-scaled values (lengths in Mpc/h, ...) are written in Mpc etc.
  (times h to the dataset's h-scale exponent); the a-scale exponents stay, so swiftsimio's
  comoving arrays and ``.to_physical()`` are right.  ``/Cosmology`` holds H0 (internal units), h,
  the Omegas, the redshift and the scale factor; ``Header/Time`` is the cosmic time.
* Internal bookkeeping (``Treesph*``, the integer clock, time bins) and comoving code values with no
  physical unit are left out.
"""
import os
import pathlib

import h5py
import numpy as np

from treesph.io import units as unit_table

#: treesph dataset -> SWIFT's name (the rest keep theirs)
SWIFT_NAMES = {
    "InternalEnergy": "InternalEnergies",
    "Density": "Densities",
    "Pressure": "Pressures",
    "Temperature": "Temperatures",
    "SmoothingLength": "SmoothingLengths",
    "Potential": "Potentials",
    "Acceleration": "Accelerations",
    "SoundSpeed": "SoundSpeeds",
    "SignalVelocity": "SignalVelocities",
    "VelocityDivergence": "VelocityDivergences",
    "ViscosityAlpha": "ViscosityParameters",
}
#: the black hole's (PartType5) names in SWIFT
BLACK_HOLE_NAMES = {"Masses": "DynamicalMasses", "BH_Mass": "SubgridMasses", "BH_Spin": "Spins",
                    "AccretedMass": "TotalAccretedMasses", "AccretedParticles": "NumberOfSwallows"}
#: treesph datasets a SWIFT file leaves out: the integer clock, bookkeeping, the smoothing
#: length in treesph's own convention (SmoothingLengths replaces it)
#: (and the ASPH tensor, whose convention SWIFT has no counterpart for)
LEFT_OUT = {"StepBegin", "StepEnd", "TimeBin", "SmoothingLengthH", "SmoothingMetric", "SmoothingTensor", "GradHTerm"}


def kernel_gamma(kernel, dim, samples=200001):
    """Dehnen & Aly's gamma_K = H / (2 sigma) of a treesph kernel in `dim` dimensions: SWIFT's
    smoothing length is the support H over it (sigma^2: the kernel's variance along one axis)."""
    from treesph.hydro.sph import evaluate_kernel, support_factor

    support = support_factor(kernel)
    r = np.linspace(0.0, support, samples)
    w = evaluate_kernel(kernel, dim, r, 1.0)[0] * r ** (dim - 1)
    moment = np.trapezoid(w * r * r, r) / np.trapezoid(w, r)       # <r^2> over the kernel
    return float(support / (2.0 * np.sqrt(moment / dim)))


def _swift_attributes(name, dim, code_units, comoving, a, what):
    """SWIFT's attributes of dataset `name` (None when it has no physical unit: left out), and the
    factor that makes its stored value h-free."""
    base = unit_table.attributes(name, dim, code_units, comoving=comoving)
    if not base:
        return None, 1.0
    if name == "Temperature":
        length, mass, time, temperature = 0.0, 0.0, 0.0, 1.0
    else:
        length, mass, time = (float(e) for e in base["treesph_unit_exponents"])
        temperature = 0.0
    a_exp, h_exp = float(base["aexp-scale-exponent"]), float(base["h-scale-exponent"])
    factor = float(base["CGSConversionFactor"])
    attrs = {
        "U_M exponent": [mass], "U_L exponent": [length], "U_t exponent": [time], "U_I exponent": [0.0],
        "U_T exponent": [temperature], "a-scale exponent": [a_exp], "h-scale exponent": [0.0],
        "Conversion factor to CGS (not including cosmological corrections)": [factor],
        "Conversion factor to physical CGS (including cosmological corrections)": [factor * a ** a_exp],
        "Description": np.bytes_(what.encode()),
        "Value stored as physical": [1 if (not comoving or a_exp == 0.0) else 0],
        "Property can be converted to comoving": [1],
    }
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in attrs.items()}, h_exp


def export_swift(path, out=None):
    """Write snapshot `path` (one file or a multi-file set's base name) in SWIFT's layout to `out`
    (default: beside it, ``<name>.swift.hdf5``), atomically (written under a temporary name, synced,
    then linked to its own); returns the path written.  Refuses to overwrite an existing file."""
    from treesph.io.snapshot import Snapshot

    snap = Snapshot(path)
    source = pathlib.Path(snap.parts[0])
    out = pathlib.Path(out) if out is not None else source.with_name(
        f"{source.name.split('.')[0]}.swift.hdf5")
    if out.exists():
        raise FileExistsError(f"{out} exists: treesph export does not overwrite a file (remove it, or give --out)")
    scene, header, dim = snap.scene, snap.header, snap.dim
    comoving = snap.cosmological
    a = float(header["Time"]) if comoving else 1.0
    h = float(header["HubbleParam"]) if comoving else 1.0
    code_units = {"length_in_cm": snap.unit_values["UnitLength_in_cm"], "mass_in_g": snap.unit_values["UnitMass_in_g"],
                  "velocity_in_cm_per_s": snap.unit_values["UnitVelocity_in_cm_per_s"]}
    time_unit = code_units["length_in_cm"] / code_units["velocity_in_cm_per_s"]
    kernel = scene["hydro"]["kernel"]
    gamma_k = kernel_gamma(kernel, dim)
    groups = {0: snap.raw, 1: snap.raw_dark_matter if snap.n_dark_matter else {}, 5: snap.black_hole}
    counts = [0] * 7
    for kind, fields in groups.items():
        counts[kind] = len(fields["ParticleIDs"]) if "ParticleIDs" in fields else 0
    staged = out.with_name(f".{out.name}.partial")
    try:
        with h5py.File(staged, "w") as f:
            _write_header(f, snap, counts, comoving, a, h, time_unit, code_units, gamma_k)
            for kind, fields in groups.items():
                if not counts[kind]:
                    continue
                group = f.create_group(f"PartType{kind}")
                names = BLACK_HOLE_NAMES if kind == 5 else {}
                for name, values in fields.items():
                    if name in LEFT_OUT or name.startswith("Treesph"):
                        continue
                    what = unit_table._WHAT.get(name, name)
                    if name == "SmoothingLength":
                        what = (f"SWIFT's smoothing length: the kernel's support over gamma_K = {gamma_k:.6f} "
                                f"({kernel}, {dim}D; Dehnen & Aly 2012)")
                    attrs, h_exp = _swift_attributes(name, dim, code_units, comoving, a, what)
                    if attrs is None:      # unknown to the unit table, or a comoving code value
                        continue
                    data = np.asarray(values)
                    if data.dtype.kind == "f":
                        data = data * h ** h_exp
                        if name == "SmoothingLength":
                            data = data / gamma_k
                    target = names.get(name, SWIFT_NAMES.get(name, name))
                    dataset = group.create_dataset(target, data=data)
                    for key, value in attrs.items():
                        dataset.attrs[key] = value
                if kind == 5 and "BH_Mass" not in fields and "Masses" in fields:
                    group["SubgridMasses"] = group["DynamicalMasses"]
        descriptor = os.open(staged, os.O_RDONLY)
        try:
            os.fsync(descriptor)              # on disk before it takes the final name
        finally:
            os.close(descriptor)
        # a hard link refuses an existing name atomically (a rename would replace it)
        try:
            os.link(staged, out)
        except FileExistsError:
            raise FileExistsError(f"{out} appeared while the export was written: left as it is") from None
        except OSError:                       # a file system without hard links
            if out.exists():
                raise FileExistsError(f"{out} appeared while the export was written: left as it is") from None
            os.replace(staged, out)
    finally:
        staged.unlink(missing_ok=True)
    return out


def _write_header(f, snap, counts, comoving, a, h, time_unit, code_units, gamma_k):
    from treesph.io.snapshot import seconds_per_gyr

    scene, header, dim = snap.scene, snap.header, snap.dim
    lengths = np.asarray(header.get("BoxLengths", np.full(3, float(header.get("BoxSize", 0.0)))), dtype=np.float64)
    if not np.any(lengths > 0):
        # an open run has no box: the size of every part's bounding box together (swiftsimio's
        # pictures then need a region)
        boxes = []
        for part in snap.parts:
            with h5py.File(part, "r") as g:
                boxes.append(np.asarray(g["Header"].attrs["treesph_bounding_box"], dtype=np.float64))
        lengths = np.max([b[1] for b in boxes], axis=0) - np.min([b[0] for b in boxes], axis=0)
    lengths = np.where(lengths > 0, lengths, 1.0) * h ** (-1.0 if comoving else 0.0)
    if comoving:
        seconds = float(header["Time_GYR"]) * seconds_per_gyr()
        time = seconds / time_unit
    else:
        time = float(header["Time"])
    head = f.create_group("Header")
    head.attrs["BoxSize"] = lengths
    head.attrs["Dimension"] = np.asarray([dim], dtype=np.int32)
    head.attrs["NumPart_ThisFile"] = np.asarray(counts, dtype=np.int64)
    head.attrs["NumPart_Total"] = np.asarray(counts, dtype=np.int64)
    head.attrs["NumPart_Total_HighWord"] = np.zeros(7, dtype=np.int64)
    head.attrs["MassTable"] = np.zeros(7)
    head.attrs["NumFilesPerSnapshot"] = np.asarray([1], dtype=np.int32)
    head.attrs["Time"] = np.asarray([time])
    head.attrs["Scale-factor"] = np.asarray([a])
    head.attrs["Redshift"] = np.asarray([1.0 / a - 1.0])
    head.attrs["Flag_Entropy_ICs"] = np.asarray([0], dtype=np.int32)
    head.attrs["RunName"] = np.bytes_(scene["scene"]["name"].encode())
    head.attrs["OutputType"] = np.bytes_(b"FullVolume")
    head.attrs["Code"] = np.bytes_(b"treesph")
    for group_name in ("Units", "InternalCodeUnits"):
        group = f.create_group(group_name)
        group.attrs["Unit mass in cgs (U_M)"] = np.asarray([code_units["mass_in_g"]])
        group.attrs["Unit length in cgs (U_L)"] = np.asarray([code_units["length_in_cm"]])
        group.attrs["Unit time in cgs (U_t)"] = np.asarray([time_unit])
        group.attrs["Unit current in cgs (U_I)"] = np.asarray([1.0])
        group.attrs["Unit temperature in cgs (U_T)"] = np.asarray([1.0])
    cosmology = f.create_group("Cosmology")
    cosmology.attrs["Cosmological run"] = np.asarray([1 if comoving else 0], dtype=np.int32)
    if comoving:
        from astropy import units as u

        c = scene["cosmology"]
        hubble = (100.0 * h * u.km / u.s / u.Mpc).to(1 / u.s).value * time_unit
        for key, value in (("H0 [internal units]", hubble), ("h", h), ("Omega_m", c["omega_matter"]),
                           ("Omega_lambda", c["omega_lambda"]), ("Omega_b", c["omega_baryon"]), ("Omega_r", 0.0),
                           ("Omega_k", 1.0 - c["omega_matter"] - c["omega_lambda"]), ("w_0", -1.0), ("w_a", 0.0),
                           ("Redshift", 1.0 / a - 1.0), ("Scale-factor", a)):
            cosmology.attrs[key] = np.asarray([float(value)])
    hydro = f.create_group("HydroScheme")
    hydro.attrs["Scheme"] = np.bytes_(f"treesph {scene['physics']['hydro'].upper()}".encode())
    hydro.attrs["Kernel function"] = np.bytes_(scene["hydro"]["kernel"].encode())
    hydro.attrs["Kernel gamma"] = np.asarray([gamma_k])
    hydro.attrs["Dimension"] = np.asarray([dim], dtype=np.int32)
    if "gamma" in scene["hydro"]:
        hydro.attrs["Adiabatic index"] = np.asarray([float(scene["hydro"]["gamma"])])
    code = f.create_group("Code")
    code.attrs["Code"] = np.bytes_(b"treesph")
    code.attrs["Source snapshot"] = np.bytes_(str(snap.parts[0]).encode())
