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
  BalsaraFactor, SignalVelocity, NumberOfNeighbours, Potential (with
  self-gravity), TimeBin, StepBegin, StepEnd.  ``PartType1`` (dark matter):
  the same without the gas's fields.  ASPH and tensor SPH add SmoothingTensor (N x d x d,
  the ellipsoid of support radii R h M^(-1/2): its eigenvectors are the
  kernel's axes, its eigenvalues the support along them), SmoothingMetric
  (N x 3 x 3, the unimodular metric M itself) and VelocityGradient (N x 3 x 3,
  dv_a/dx_b, which the suppressed viscosity reads), for exact restarts.  The switches add
  what they evolve: ConductivityAlpha (conductivity.switch) and
  TreesphVelocityDivergencePrevious (the Cullen & Dehnen switch's last div v).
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
from collections.abc import Mapping

import h5py
import numpy as np

from treesph.io.units import attributes as dataset_units
from treesph.io.units import code_unit
from treesph.parallel.comm import block_share


def seconds_per_gyr():
    """GADGET's Time_GYR attribute's unit: astropy's gigayear (Julian years) in seconds."""
    import astropy.units as u

    return u.Gyr.to(u.s)


#: the format's vocabulary: dataset name -> ParticleSet field, for every type.  Which of them a
#: snapshot holds is decided by the physics of the run: each component of the step loop names
#: the datasets it owns (the integrator: positions, velocities, masses, IDs, accelerations and
#: the time-step bookkeeping; self-gravity: Potential; the hydro driver: the gas's state), so a
#: scene writes (and a restart needs) only what it models.
DATASETS = {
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
    "TreesphWork": "work",             # the cost of the last force evaluation: the domains balance it
    "TreesphVelocityHalf": "vel_half",  # checkpoints only: the open steps' mid-step velocities
    "TreesphEnergyHalf": "u_half",      # and internal energies
    "TreesphTreeKey": "tree_key",       # serial checkpoints: each particle's key at the tree's last build
    "SmoothingMetric": "shape",        # asph/tensor only: the unimodular metric M (N x 3 x 3)
    "VelocityGradient": "velocity_gradient",   # asph/tensor only: dv_a/dx_b (N x 3 x 3)
    "ConductivityAlpha": "alpha_u",    # conductivity.switch only: each particle's alpha_u
    "TreesphVelocityDivergencePrevious": "div_v_previous",   # cullen_dehnen only: div v at the last step end
    "TreesphGravityAccelerationNorm": "acc_grav_norm",   # gravity.criterion = "sw" only: the last |a_grav|
}

#: what the integrator owns, for every particle type
CORE_DATASETS = ("Coordinates", "Velocities", "Masses", "ParticleIDs", "Acceleration", "TimeBin", "StepBegin",
                 "StepEnd", "TreesphWork")

#: what a checkpoint between outputs adds: the state of the steps still open
CHECKPOINT_DATASETS = ("TreesphVelocityHalf", "TreesphEnergyHalf")

#: datasets only some runs write (a restart without them starts those fields afresh)
OPTIONAL_DATASETS = ("SmoothingMetric", "VelocityGradient", "TreesphWork", "TreesphTreeKey",
                     "TreesphGravityAccelerationNorm") + CHECKPOINT_DATASETS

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


def smoothing_tensor(metric, support_radius, dim):
    """(N, d, d) ellipsoid of support radii R h M^(-1/2), whose eigenvalues are the kernel's
    semi-axes (SmoothingLength times the identity for an isotropic kernel); metric (N, 9)."""
    blocks = np.asarray(metric).reshape(-1, 3, 3)[:, :dim, :dim]
    mu, vec = np.linalg.eigh(blocks)
    axes = support_radius[:, None] / np.sqrt(mu)
    return np.einsum("nij,nj,nkj->nik", vec, axes, vec)


#: equations of state of an ideal gas, whose temperature is mu m_p P / (k_B rho)
IDEAL_GAS_EOS = ("ideal", "isothermal", "polytropic")


def physical_units(scene):
    """Whether the scene's code units are physical ones (solar, geometric, cosmological, or custom
    units that differ from the cgs default); only then is a gas temperature worth writing."""
    units = scene.get("units", {})
    if units.get("system", "custom") != "custom" or scene.get("cosmology", {}).get("enabled", False):
        return True
    return any(float(units.get(key, 1.0)) != 1.0 for key in ("length_in_cm", "mass_in_g", "velocity_in_cm_per_s"))


def gas_temperature(scene, particles, rows):
    """Kelvin of the gas rows, T = mu m_p P / (k_B rho) (the ideal-gas law with the scene's
    hydro.mean_molecular_weight), or None when the scene has no physical units or its equation of
    state is not an ideal gas's."""
    hydro = scene.get("hydro", {})
    if (not physical_units(scene) or hydro.get("eos", "ideal") not in IDEAL_GAS_EOS
            or not {"u", "pressure", "rho"} <= set(particles.names)):
        return None
    from astropy import constants

    if hydro.get("eos", "ideal") == "ideal":
        specific = (float(hydro["gamma"]) - 1.0) * particles.u[rows]      # P / rho = (gamma - 1) u
    else:
        rho = particles.rho[rows]
        specific = np.divide(particles.pressure[rows], rho, out=np.zeros_like(rho), where=rho > 0)
    velocity = float(scene["units"]["velocity_in_cm_per_s"])
    return (float(hydro["mean_molecular_weight"]) * constants.m_p.cgs.value * specific * velocity ** 2
            / constants.k_B.cgs.value)


def bounding_box(particles, support, groups):
    """(2, 3) lower and upper corners holding every particle of this file (the gas with its
    kernel's support) and the one-row groups: what yt needs to image a run without a periodic box."""
    pos = particles.pos
    if pos.shape[0] == 0:
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    else:
        reach = np.zeros(pos.shape[0])
        if support is not None and "h" in particles.names:
            reach = np.where(particles.ptype == 0, support * particles.h, 0.0)
        lo = (pos - reach[:, None]).min(axis=0)
        hi = (pos + reach[:, None]).max(axis=0)
    for record in groups.values():
        if "Coordinates" in record:
            point = np.asarray(record["Coordinates"], dtype=np.float64).reshape(3)
            lo, hi = np.minimum(lo, point), np.maximum(hi, point)
    return np.array([lo, hi])


def write_snapshot(path, particles, *, time, scene, units, periods, state, datasets=None, support=None,
                   cosmology=None, groups=None, part=None, rename=True):
    """Write `particles` (a ParticleSet) to `path` atomically.

    part: None (a whole snapshot in one file), or (index, number of files, the whole snapshot's
    NumPart_Total) for one file of a multi-file set (GADGET's convention: each file holds its own
    particles, NumPart_ThisFile; every file carries the same Header and Parameters).  rename: False
    leaves the file under its temporary name (returned) for the caller to rename when every part of
    the set is written (`finish_snapshot`).

    datasets: {particle type: dataset names} (default: every dataset of DATASETS whose field the
    particles hold, for gas and dark matter alike); support: kernel support in units of h (gas
    then also gets SmoothingLength = support h, the GADGET/yt convention, and SmoothingTensor
    with anisotropic kernels), None without hydrodynamics; periods: (d,) box lengths, inf on
    open axes; state: integrator attributes (written to the Header as treesph_*) that a
    restart needs; cosmology: None, or a dict with a, omega0, omega_lambda, hubble_param,
    age_gyr for a comoving run (GADGET's conventions: Time = a, comoving coordinates,
    velocities sqrt(a) dx/dt = p / a^(3/2) for canonical momenta p; treesph keeps p itself in
    TreesphMomentum for restarts).  Gas of a scene with physical units also gets Temperature in
    kelvin (`gas_temperature`), and every dataset its unit attributes (treesph/io/units.py).
    groups: {particle
    type: record} one-row groups of particles that are not in the set, e.g. the black hole of
    an external potential as PartType5 (Coordinates, Velocities, Masses, BH_Mass,
    AccretedMass, AccretedParticles, ParticleIDs).
    """
    path = pathlib.Path(path)
    tmp = temporary_name(path)
    order = np.argsort(particles.ids, kind="stable")
    ptype = particles.ptype[order]
    dim = particles.dim
    length, mass, velocity = units["length_in_cm"], units["mass_in_g"], units["velocity_in_cm_per_s"]
    finite = periods[np.isfinite(periods)]
    if datasets is None:
        every = [d for d, field in DATASETS.items() if field in particles.names]
        datasets = {0: every, 1: every}
    groups = groups or {}
    types = [(kind, order[ptype == kind], datasets.get(kind, ())) for kind in (0, 1)]
    comoving = cosmology is not None

    def write(name, values):
        # every dataset says what it measures and in which unit (treesph/io/units.py)
        created = group.create_dataset(name, data=values)
        for key, value in dataset_units(name, dim, units, comoving).items():
            created.attrs[key] = value

    with h5py.File(tmp, "w") as f:
        header = f.create_group("Header")
        counts = np.zeros(6, dtype=np.int64)
        for kind, rows, _ in types:
            counts[kind] = rows.size
        for kind in groups:
            counts[kind] = 1
        header.attrs["NumPart_ThisFile"] = counts.astype(np.int32)
        total = counts if part is None else np.asarray(part[2], dtype=np.int64)
        header.attrs["NumPart_Total"] = (total % 2 ** 32).astype(np.uint32)
        header.attrs["NumPart_Total_HighWord"] = (total // 2 ** 32).astype(np.uint32)
        header.attrs["MassTable"] = np.zeros(6)
        header.attrs["BoxSize"] = float(finite.max()) if finite.size else 0.0
        header.attrs["NumFilesPerSnapshot"] = 1 if part is None else int(part[1])
        for flag in ("Flag_Sfr", "Flag_Cooling", "Flag_StellarAge", "Flag_Metals", "Flag_Feedback"):
            header.attrs[flag] = 0
        header.attrs["Flag_DoublePrecision"] = 1
        header.attrs["Dimension"] = dim
        if cosmology is None:
            header.attrs["Time"] = float(time)
            header.attrs["Redshift"] = 0.0
            header.attrs["Time_GYR"] = float(time) * (length / velocity) / seconds_per_gyr()
        else:
            a = float(cosmology["a"])
            header.attrs["Time"] = a
            header.attrs["Redshift"] = 1.0 / a - 1.0
            header.attrs["Omega0"] = float(cosmology["omega0"])
            header.attrs["OmegaLambda"] = float(cosmology["omega_lambda"])
            header.attrs["HubbleParam"] = float(cosmology["hubble_param"])
            header.attrs["Time_GYR"] = float(cosmology["age_gyr"])
        header.attrs["Code"] = np.bytes_(b"treesph")
        box = np.zeros(3)
        box[:dim] = np.where(np.isfinite(periods), periods, 0.0)
        header.attrs["BoxLengths"] = box
        header.attrs["treesph_bounding_box"] = bounding_box(particles, support, groups)
        for key, value in state.items():
            header.attrs[f"treesph_{key}"] = value
        for kind, rows, names in types:
            if rows.size == 0:
                continue
            group = f.create_group(f"PartType{kind}")
            for dataset in names:
                field = DATASETS[dataset]
                if field not in particles.names:
                    continue
                values = getattr(particles, field)[rows]
                if field in ("shape", "velocity_gradient"):
                    values = values.reshape(-1, 3, 3)
                if dataset == "Velocities" and cosmology is not None:
                    write("TreesphMomentum", values)
                    values = values / float(cosmology["a"]) ** 1.5
                write(dataset, values)
            if kind == 0 and support is not None:
                write("SmoothingLength", support * particles.h[rows])
                if "shape" in particles.names:
                    write("SmoothingTensor", smoothing_tensor(particles.shape[rows], support * particles.h[rows], dim))
                temperature = gas_temperature(scene, particles, rows)
                if temperature is not None:
                    write("Temperature", temperature)
        for kind, record in groups.items():
            group = f.create_group(f"PartType{kind}")
            for name, value in record.items():
                value = np.asarray(value)
                write(name, value.reshape((1,) + value.shape))
        params = f.create_group("Parameters")
        for key, value in _flatten(scene).items():
            params.attrs[key] = _attr(value)
        params.attrs["scene_json"] = np.bytes_(json.dumps(scene).encode())
        params.attrs["UnitLength_in_cm"] = float(length)
        params.attrs["UnitMass_in_g"] = float(mass)
        params.attrs["UnitVelocity_in_cm_per_s"] = float(velocity)
        # pynbody reads the time of a run with a Parameters group from there
        params.attrs["Time_GYR"] = header.attrs["Time_GYR"]
        if cosmology is not None:
            for key in ("Omega0", "OmegaLambda", "HubbleParam"):
                params.attrs[key] = header.attrs[key]
            params.attrs["ComovingIntegrationOn"] = 1     # GADGET-3/4's flag
    if not rename:
        return tmp
    _durable_replace(tmp, path)
    return path


def temporary_name(path):
    """Where a snapshot is written before it is renamed to `path`."""
    path = pathlib.Path(path)
    return path.with_name("." + path.name + ".tmp")


def finish_snapshot(path):
    """Rename a snapshot written with rename=False to its name (durably)."""
    _durable_replace(temporary_name(path), pathlib.Path(path))


def _durable_replace(tmp, path):
    """Rename a finished file over its final name so that a crash of the node, not only of the
    process, leaves either the old state or the whole new file: the data reach the disk (fsync)
    before the rename, and the directory entry after it."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:                 # a directory that cannot be opened (some network file systems)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)



class _Columns(Mapping):
    """A particle type's datasets, the whole set across parts, each read from the files when it is
    first asked for (numpy, code units)."""

    def __init__(self, snapshot, kind):
        self._snapshot, self._kind, self._read = snapshot, kind, {}

    @property
    def complete(self):
        return len(self._read) == len(self._snapshot.datasets[self._kind])

    def __getitem__(self, name):
        if name not in self._read:
            if name not in self._snapshot.datasets[self._kind]:
                raise KeyError(name)
            rows = sum(self._snapshot._rows[self._kind])
            self._read.update(self._snapshot._read_rows(self._kind, 0, rows, [name]))
            if name not in self._read:                # no rows at all, as before: no dataset
                raise KeyError(name)
        return self._read[name]

    def __iter__(self):
        return iter(self._snapshot.datasets[self._kind])

    def __len__(self):
        return len(self._snapshot.datasets[self._kind])

class Snapshot:
    """A snapshot read back (one file or every part of a multi-file set): `.header`, `.scene`,
    `.units` (the run's code units as astropy Quantities in cgs), `.time`, the gas fields, dark
    matter (`raw_dark_matter`), the black hole (`black_hole`), and `particles()` as a ParticleSet.

    ``snap.gas["Density"]`` etc. are astropy Quantities in the run's code units: the numbers are
    the stored ones, the unit is the code unit as a scaled cgs unit (``.to("g/cm3")``,
    ``.to(u.R_sun)`` convert); ``snap.raw`` holds the plain numpy arrays.
    """

    def __init__(self, path):
        import astropy.units as u

        self.path = str(path)
        parts = snapshot_parts(path)
        if not parts[0].is_file():
            raise FileNotFoundError(f"snapshot {self.path} does not exist")
        #: the files of this snapshot (one, or every part of a multi-file set)
        self.parts = parts
        try:
            with h5py.File(parts[0], "r") as f:
                if "Header" not in f:
                    raise ValueError(f"{parts[0]} is not a snapshot: it has no Header group")
                self.header = {k: _decode(v) for k, v in f["Header"].attrs.items()}
                if "Parameters" not in f or "scene_json" not in f["Parameters"].attrs:
                    raise ValueError(f"{parts[0]} was not written by treesph: it has no Parameters/scene_json "
                                     "(the scene a restart and the readers need)")
                params = f["Parameters"].attrs
                try:
                    self.scene = json.loads(_decode(params["scene_json"]))
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{parts[0]}: its Parameters/scene_json is corrupt ({exc})") from None
                missing = [k for k in ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")
                           if k not in params]
                if missing:
                    raise ValueError(f"{parts[0]}: Parameters lacks {', '.join(missing)}")
                self.unit_values = {k: float(params[k]) for k in
                                    ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")}
        except OSError as exc:
            raise ValueError(f"{parts[0]} cannot be read as HDF5: {exc}") from None
        # what each part holds: rows per type and the datasets (read lazily: a restart's rank
        # reads only its own rows, `particle_fields(rank, size)`); the black hole's one row now
        self._rows = {0: [], 1: []}
        self.datasets = {0: [], 1: []}
        black_hole = {}
        for part in parts:
            with h5py.File(part, "r") as f:
                for kind in (0, 1):
                    group = f.get(f"PartType{kind}")
                    self._rows[kind].append(len(group["ParticleIDs"]) if group is not None and
                                            "ParticleIDs" in group else 0)
                    if group is not None:
                        self.datasets[kind] += [name for name in group if name not in self.datasets[kind]]
                if "PartType5" in f:
                    for name in f["PartType5"]:
                        black_hole.setdefault(name, []).append(f["PartType5"][name][...])
        self._loaded = {}
        #: the black hole of an [external] potential (PartType5, one row), or {}
        self.black_hole = {name: np.concatenate(values) for name, values in black_hole.items()}
        self.dim = int(self.header["Dimension"])
        L = self.unit_values["UnitLength_in_cm"] * u.cm
        M = self.unit_values["UnitMass_in_g"] * u.g
        V = self.unit_values["UnitVelocity_in_cm_per_s"] * u.cm / u.s
        T = (L / V).to(u.s)
        self.units = {"length": L, "mass": M, "velocity": V, "time": T}
        #: each dataset's code unit (an astropy unit: the code unit as a scaled cgs unit, e.g.
        #: "6.957e+10 cm" in solar units), from the same table the writer uses (treesph/io/units.py)
        self.field_units = {}
        unit_values = {"length_in_cm": L.value, "mass_in_g": M.value, "velocity_in_cm_per_s": V.value}
        for name in set(self.datasets[0]) | set(self.datasets[1]) | set(self.black_hole):
            unit = code_unit(name, self.dim, unit_values, comoving=self.cosmological)
            if unit is not None:
                self.field_units[name] = unit
        self.time = self.header["Time"] * T

    def _read_rows(self, kind, start, stop, names=None):
        """The datasets `names` (default: every one) of particle type `kind`, rows [start, stop) of
        the whole set (across parts), read from the files (only the parts and rows asked for)."""
        names = self.datasets[kind] if names is None else names
        out = {name: [] for name in names}
        first = 0
        for part, count in zip(self.parts, self._rows[kind]):
            a, b = max(start, first), min(stop, first + count)
            if a < b:
                with h5py.File(part, "r") as f:
                    group = f[f"PartType{kind}"]
                    for name in names:
                        out[name].append(group[name][a - first:b - first])
            first += count
        return {name: np.concatenate(chunks) for name, chunks in out.items() if chunks}

    def _whole(self, kind):
        if kind not in self._loaded:
            self._loaded[kind] = _Columns(self, kind)
        return self._loaded[kind]

    @property
    def raw(self):
        """Gas datasets (numpy, code units), the whole set; each dataset is read on first use (a
        picture of 10^6 particles needs three of its twenty)."""
        return self._whole(0)

    @property
    def raw_dark_matter(self):
        return self._whole(1)

    @property
    def gas(self):
        """Gas datasets as astropy Quantities in the run's code units (see the class)."""
        return {name: values * self.field_units[name] if name in self.field_units else values
                for name, values in self.raw.items()}

    @property
    def n(self):
        """Gas particles (dark matter: n_dark_matter)."""
        return sum(self._rows[0])

    def gas_rows(self, start, stop, names=None):
        """The gas datasets `names` (default: every one), rows [start, stop) of the whole set across
        parts, read alone from the files (a rank's share of a cached star)."""
        return self._read_rows(0, start, stop, names)

    @property
    def n_dark_matter(self):
        return sum(self._rows[1])

    @property
    def cosmological(self):
        return "HubbleParam" in self.header

    def positions(self):
        """Coordinates (N, d) in code units, without the padding columns."""
        return self.raw["Coordinates"][:, :self.dim]

    def particle_fields(self, rank=0, size=1):
        """Gas and dark matter as one dict of ParticleSet fields in code units (gas first, each
        type in file order, sorted by ID within each file; `ptype` tells them apart), or the
        `rank`-th of `size` blocks of rows of each type (what a rank of a restart reads, and all it
        reads).  Velocities are the canonical momenta a comoving run integrates (TreesphMomentum),
        not GADGET's sqrt(a) dx/dt."""
        blocks = []
        for kind in (0, 1):
            count = sum(self._rows[kind])
            if count == 0:
                continue
            rows = slice(*block_share(count, rank, size))
            if kind in self._loaded and self._loaded[kind].complete:   # read whole already: slice it
                columns = {name: values[rows] for name, values in self._loaded[kind].items()}
            else:
                columns = self._read_rows(kind, rows.start, rows.stop)
            fields = {field: columns["TreesphMomentum" if dataset == "Velocities" and "TreesphMomentum" in columns
                                     else dataset] for dataset, field in DATASETS.items() if dataset in columns}
            for name in ("shape", "velocity_gradient"):
                if name in fields:
                    fields[name] = np.asarray(fields[name]).reshape(-1, 9)
            fields["ptype"] = np.full(rows.stop - rows.start, kind, dtype=np.int8)
            blocks.append(fields)
        return _merge_blocks(blocks)

    def particles(self):
        """Every gas and dark-matter particle as a ParticleSet (code units; see `particle_fields`)."""
        from treesph.particles import ParticleSet

        return ParticleSet.from_fields(self.particle_fields(), self.dim)


def _merge_blocks(blocks):
    """One field dict from per-type dicts (fields a type lacks are zero)."""
    names = set().union(*blocks)
    out = {}
    for name in names:
        parts = []
        for b in blocks:
            n = len(b["ids"])
            if name in b:
                parts.append(np.asarray(b[name]))
            else:
                template = next(x[name] for x in blocks if name in x)
                parts.append(np.zeros((n,) + np.asarray(template).shape[1:], dtype=np.asarray(template).dtype))
        out[name] = np.concatenate(parts)
    return out


def snapshot_parts(path):
    """The files of a snapshot: [path], or for a multi-file GADGET snapshot (snapshot_NNNN.R.hdf5,
    Header/NumFilesPerSnapshot files) every part in order; any part's name may be given."""
    path = pathlib.Path(path)
    stem = path.name[:-len(".hdf5")] if path.name.endswith(".hdf5") else path.name
    if not path.exists() and path.with_name(f"{stem}.0.hdf5").exists():
        # the base name of a multi-file set (snapshot_0003.hdf5 for snapshot_0003.0.hdf5, ...)
        path = path.with_name(f"{stem}.0.hdf5")
        stem = f"{stem}.0"
    base, _, number = stem.rpartition(".")
    if base and number.isdigit():
        # a name like x.1.hdf5 is part of a set only if its header says so (NumFilesPerSnapshot > 1)
        try:
            with h5py.File(path, "r") as f:
                n = int(f["Header"].attrs["NumFilesPerSnapshot"]) if "Header" in f else 1
        except OSError:
            return [path]
        if n <= 1:
            return [path]
        parts = [path.with_name(f"{base}.{k}.hdf5") for k in range(n)]
        missing = [str(p) for p in parts if not p.exists()]
        if missing:
            raise FileNotFoundError(f"multi-file snapshot {path}: missing part(s) {', '.join(missing)}")
        return parts
    return [path]


def series(directory, prefix="snapshot"):
    """The snapshots of a run directory in order, one path per snapshot (a single file, or the
    first part of a multi-file set: what `load` and yt open)."""
    import re

    pattern = re.compile(rf"{re.escape(prefix)}_(\d{{4,}})(\.(\d+))?\.hdf5$")
    found = {}
    for path in pathlib.Path(directory).glob(f"{prefix}_*.hdf5"):
        match = pattern.match(path.name)
        if match and match.group(3) in (None, "0"):
            found[int(match.group(1))] = path
    return [found[k] for k in sorted(found)]


def _decode(value):
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    return value


def load(path):
    """Read a treesph snapshot; fields as astropy Quantities (see `Snapshot`)."""
    return Snapshot(path)


def load_yt(path):
    """Open a treesph snapshot with yt: what ``yt.load`` gives (treesph's frontend,
    `treesph.io.yt_frontend`, with the run's units), made directly, so that it works without the
    entry point too, and from the base name of a multi-file set (``snapshot_0003.hdf5`` for
    ``snapshot_0003.0.hdf5``, ...)."""
    from treesph.io.yt_frontend import TreesphDataset

    return TreesphDataset(str(snapshot_parts(path)[0]))
