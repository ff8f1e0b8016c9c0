"""GADGET-layout HDF5 snapshots.

Layout (what yt's GadgetHDF5Dataset and pynbody's GadgetHDFSnap expect):

* ``Header`` attributes: NumPart_ThisFile, NumPart_Total, NumPart_Total_HighWord,
  MassTable, Time, Redshift, BoxSize, NumFilesPerSnapshot, the Flag_* set,
  Dimension, Time_GYR (pynbody reads the time of a non-cosmological run from
  it), Code (bytes: yt fails on str attributes).
* ``PartType0`` (gas): Coordinates (always N x 3; unused axes zero), Velocities,
  Masses, ParticleIDs, InternalEnergy, Density, SmoothingLength (the kernel's
  support radius, the GADGET/yt convention), Pressure; and treesph's own
  fields, which make every snapshot a restart point: SmoothingLengthH (h of
  the Price 2012 convention, support = R h), Acceleration, InternalEnergyRate,
  GradHTerm, SoundSpeed, VelocityDivergence, VelocityCurl, ViscosityAlpha,
  BalsaraFactor, SignalVelocity, NumberOfNeighbours, Potential, TimeBin,
  StepBegin, StepEnd.
* ``Parameters`` attributes: the whole scene (flattened ``section.key``, and
  as JSON), and the units UnitLength_in_cm, UnitMass_in_g,
  UnitVelocity_in_cm_per_s, as GADGET-4 stores them (no ``Units`` group:
  pynbody and SWIFT's readers give it other meanings; no ``Constants`` group:
  yt would take the file for OWLS).

Files are written under a temporary name and renamed, so a crash never
leaves a truncated snapshot behind.
"""
import json
import os
import pathlib

import h5py
import numpy as np

SECONDS_PER_GYR = 3.15576e16

# PartType0 dataset -> ParticleSet field
GAS_FIELDS = {
    "Coordinates": "pos",
    "Velocities": "vel",
    "Masses": "mass",
    "ParticleIDs": "ids",
    "InternalEnergy": "u",
    "Density": "rho",
    "Pressure": "pressure",
    "SmoothingLengthH": "h",
    "Acceleration": "acc",
    "InternalEnergyRate": "du_dt",
    "GradHTerm": "omega",
    "SoundSpeed": "sound_speed",
    "VelocityDivergence": "div_v",
    "VelocityCurl": "curl_v",
    "ViscosityAlpha": "alpha",
    "BalsaraFactor": "balsara",
    "SignalVelocity": "v_signal",
    "NumberOfNeighbours": "neighbours",
    "Potential": "potential",
    "TimeBin": "bin",
    "StepBegin": "t_begin",
    "StepEnd": "t_end",
}


def _flatten(table, prefix=""):
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _attr(value):
    if isinstance(value, str):
        return np.bytes_(value.encode())
    if isinstance(value, (list, tuple)):
        return np.bytes_(json.dumps(value).encode())
    return value


def write_snapshot(path, particles, *, time, scene, units, support, periods, state):
    """Write `particles` (a ParticleSet) to `path` atomically.

    support: kernel support in units of h; periods: (d,) box lengths, inf on
    open axes; state: integrator attributes (written to the Header as
    treesph_*) that a restart needs.
    """
    path = pathlib.Path(path)
    tmp = path.with_name("." + path.name + ".tmp")
    order = np.argsort(particles.ids, kind="stable")
    n = particles.n
    dim = particles.dim
    length, mass, velocity = units["length_in_cm"], units["mass_in_g"], units["velocity_in_cm_per_s"]
    finite = periods[np.isfinite(periods)]
    with h5py.File(tmp, "w") as f:
        header = f.create_group("Header")
        counts = np.array([n, 0, 0, 0, 0, 0], dtype=np.int64)
        header.attrs["NumPart_ThisFile"] = counts.astype(np.int32)
        header.attrs["NumPart_Total"] = (counts % 2 ** 32).astype(np.uint32)
        header.attrs["NumPart_Total_HighWord"] = (counts // 2 ** 32).astype(np.uint32)
        header.attrs["MassTable"] = np.zeros(6)
        header.attrs["Time"] = float(time)
        header.attrs["Redshift"] = 0.0
        header.attrs["BoxSize"] = float(finite.max()) if finite.size else 0.0
        header.attrs["NumFilesPerSnapshot"] = 1
        for flag in ("Flag_Sfr", "Flag_Cooling", "Flag_StellarAge", "Flag_Metals", "Flag_Feedback"):
            header.attrs[flag] = 0
        header.attrs["Flag_DoublePrecision"] = 1
        header.attrs["Dimension"] = dim
        header.attrs["Time_GYR"] = float(time) * (length / velocity) / SECONDS_PER_GYR
        header.attrs["Code"] = np.bytes_(b"treesph")
        box = np.zeros(3)
        box[:dim] = np.where(np.isfinite(periods), periods, 0.0)
        header.attrs["BoxLengths"] = box
        for key, value in state.items():
            header.attrs[f"treesph_{key}"] = value
        gas = f.create_group("PartType0")
        for dataset, field in GAS_FIELDS.items():
            gas.create_dataset(dataset, data=getattr(particles, field)[order])
        gas.create_dataset("SmoothingLength", data=support * particles.h[order])
        params = f.create_group("Parameters")
        for key, value in _flatten(scene).items():
            params.attrs[key] = _attr(value)
        params.attrs["scene_json"] = np.bytes_(json.dumps(scene).encode())
        params.attrs["UnitLength_in_cm"] = float(length)
        params.attrs["UnitMass_in_g"] = float(mass)
        params.attrs["UnitVelocity_in_cm_per_s"] = float(velocity)
        # pynbody reads the time of a run with a Parameters group from there
        params.attrs["Time_GYR"] = header.attrs["Time_GYR"]
    os.replace(tmp, path)


class Snapshot:
    """A snapshot read back: `.header`, `.scene`, `.units`, `.time` (astropy), and the gas fields.

    ``snap.gas["Density"]`` etc. are astropy Quantities in the run's units;
    ``snap.raw`` holds the plain numpy arrays.
    """

    def __init__(self, path):
        import astropy.units as u

        self.path = str(path)
        parts = snapshot_parts(path)
        with h5py.File(parts[0], "r") as f:
            self.header = {k: _decode(v) for k, v in f["Header"].attrs.items()}
            params = f["Parameters"].attrs
            self.scene = json.loads(_decode(params["scene_json"]))
            self.unit_values = {k: float(params[k]) for k in
                                ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")}
        chunks = {}
        for part in parts:
            with h5py.File(part, "r") as f:
                if "PartType0" not in f:
                    continue
                for name in f["PartType0"]:
                    chunks.setdefault(name, []).append(f["PartType0"][name][...])
        self.raw = {name: np.concatenate(values) for name, values in chunks.items()}
        self.dim = int(self.header["Dimension"])
        L = self.unit_values["UnitLength_in_cm"] * u.cm
        M = self.unit_values["UnitMass_in_g"] * u.g
        V = self.unit_values["UnitVelocity_in_cm_per_s"] * u.cm / u.s
        T = (L / V).to(u.s)
        self.units = {"length": L, "mass": M, "velocity": V, "time": T}
        d = self.dim
        field_units = {
            "Coordinates": L, "Velocities": V, "Masses": M, "InternalEnergy": V ** 2,
            "Density": M / L ** d, "Pressure": M * V ** 2 / L ** d, "SmoothingLength": L,
            "SmoothingLengthH": L, "Acceleration": V / T, "InternalEnergyRate": V ** 2 / T,
            "SoundSpeed": V, "VelocityDivergence": 1 / T, "VelocityCurl": 1 / T, "SignalVelocity": V,
            "Potential": V ** 2,
        }
        self.gas = {}
        for name, values in self.raw.items():
            unit = field_units.get(name)
            self.gas[name] = values * unit if unit is not None else values
        self.time = self.header["Time"] * T

    @property
    def n(self):
        return len(self.raw["ParticleIDs"])

    def positions(self):
        """Coordinates (N, d) in code units, without the padding columns."""
        return self.raw["Coordinates"][:, :self.dim]


def snapshot_parts(path):
    """The files of a snapshot: [path], or for a multi-file GADGET snapshot (snapshot_NNNN.R.hdf5,
    Header/NumFilesPerSnapshot files) every part in order; any part's name may be given."""
    path = pathlib.Path(path)
    stem = path.name[:-len(".hdf5")] if path.name.endswith(".hdf5") else path.name
    base, _, number = stem.rpartition(".")
    if base and number.isdigit():
        with h5py.File(path, "r") as f:
            n = int(f["Header"].attrs["NumFilesPerSnapshot"])
        parts = [path.with_name(f"{base}.{k}.hdf5") for k in range(n)]
        missing = [str(p) for p in parts if not p.exists()]
        if missing:
            raise FileNotFoundError(f"multi-file snapshot {path}: missing part(s) {', '.join(missing)}")
        return parts
    return [path]


def _decode(value):
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    return value


def load(path):
    """Read a treesph snapshot; fields as astropy Quantities (see `Snapshot`)."""
    return Snapshot(path)


def load_yt(path):
    """Open a treesph snapshot with yt, passing the run's units (yt ignores units stored in files)."""
    import yt

    with h5py.File(path, "r") as f:
        params = f["Parameters"].attrs
        unit_base = {"length": (float(params["UnitLength_in_cm"]), "cm"),
                     "mass": (float(params["UnitMass_in_g"]), "g"),
                     "velocity": (float(params["UnitVelocity_in_cm_per_s"]), "cm/s")}
    return yt.load(str(path), unit_base=unit_base)
