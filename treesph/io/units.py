"""What each snapshot dataset measures, written on the dataset so that readers need no helper.

Every dataset carries the attributes of the OWLS/EAGLE convention that pynbody's GADGET reader
parses (``VarDescription`` naming the unit as a product of U_L, U_M, U_V, and [K];
``CGSConversionFactor``; ``aexp-scale-exponent`` and ``h-scale-exponent``), plus the plain exponents
of length, mass and time (``treesph_unit_exponents``) and a sentence saying what the values are.

The code units are those of the scene (``Parameters/UnitLength_in_cm``, ``UnitMass_in_g``,
``UnitVelocity_in_cm_per_s``); time is length / velocity.  Comoving runs follow GADGET's
conventions: lengths are comoving and h-scaled (kpc/h-like), masses h-scaled, velocities are
sqrt(a) dx/dt, the internal energy and the temperature are physical.
"""
import numpy as np

#: dataset -> (length, mass, time) exponents in code units, or a function of the dimension d
#: (densities are mass per length^d); () for a dimensionless number
DIMENSIONS = {
    "Coordinates": (1, 0, 0),
    "Velocities": (1, 0, -1),
    "Masses": (0, 1, 0),
    "ParticleIDs": (),
    "InternalEnergy": (2, 0, -2),
    "Density": lambda d: (-d, 1, 0),
    "Pressure": lambda d: (2 - d, 1, -2),
    "SmoothingLength": (1, 0, 0),
    "SmoothingLengthH": (1, 0, 0),
    "SmoothingTensor": (1, 0, 0),
    "SmoothingMetric": (),
    "Acceleration": (1, 0, -2),
    "InternalEnergyRate": (2, 0, -3),
    "GradHTerm": (),
    "SoundSpeed": (1, 0, -1),
    "SignalVelocity": (1, 0, -1),
    "VelocityDivergence": (0, 0, -1),
    "VelocityCurl": (0, 0, -1),
    "VelocityGradient": (0, 0, -1),
    "TreesphVelocityDivergencePrevious": (0, 0, -1),
    "ViscosityAlpha": (),
    "BalsaraFactor": (),
    "ConductivityAlpha": (),
    "NumberOfNeighbours": (),
    "Potential": (2, 0, -2),
    "TimeBin": (),
    "StepBegin": (),                # ticks of the integer clock (Header treesph_tick: time per tick)
    "StepEnd": (),
    "TreesphWork": (),
    "TreesphVelocityHalf": (1, 0, -1),
    "TreesphEnergyHalf": (2, 0, -2),
    "TreesphTreeKey": (),
    "TreesphMomentum": (1, 0, -1),
    # the black hole (PartType5)
    "BH_Mass": (0, 1, 0),
    "BH_Spin": (),
    "BH_SpinAxis": (),
    "AccretedMass": (0, 1, 0),
    "AccretedParticles": (),
    "AccretedEnergy": (2, 1, -2),
    "AccretedAngularMomentum": (2, 1, -1),
}

#: comoving runs: dataset -> (a, h) exponents that turn the stored value into a physical one
#: (GADGET's h-scaled comoving units; densities and pressures, (M/h) / (L/h)^d in d dimensions
#: times a physical u, a function of d); datasets not named here are code values of the comoving
#: integration and get no unit attributes (a reader would take them for physical values)
COMOVING_FACTORS = {
    "Coordinates": (1.0, -1.0),
    "SmoothingLength": (1.0, -1.0),
    "SmoothingLengthH": (1.0, -1.0),
    "SmoothingTensor": (1.0, -1.0),
    "Masses": (0.0, -1.0),
    "Velocities": (0.5, 0.0),
    "Density": lambda d: (-float(d), d - 1.0),
    "Pressure": lambda d: (-float(d), d - 1.0),
    "InternalEnergy": (0.0, 0.0),
    "Temperature": (0.0, 0.0),
}


def _lookup(table, name, dim):
    """A table's entry for `name` (a function of the dimension called with it), or None."""
    entry = table.get(name)
    return entry(dim) if callable(entry) else entry


def comoving_factors(name, dim):
    """(a, h) exponents of dataset `name` in a comoving run, or None for a comoving code value."""
    return _lookup(COMOVING_FACTORS, name, dim)

_WHAT = {
    "Coordinates": "positions (N x 3; axes beyond the scene's dimension are zero)",
    "Velocities": "velocities",
    "Masses": "particle masses",
    "ParticleIDs": "particle identifiers",
    "InternalEnergy": "specific internal energy",
    "Density": "SPH density (mass per length^d in d dimensions)",
    "Pressure": "pressure",
    "SmoothingLength": "kernel support radius R h",
    "SmoothingLengthH": "smoothing length h (Price 2012 convention: support R h)",
    "Temperature": "temperature mu m_p P / (k_B rho), mu = hydro.mean_molecular_weight",
    "StepBegin": "start of the particle's time step in ticks of the integer clock (Header treesph_tick)",
    "StepEnd": "end of the particle's time step in ticks of the integer clock (Header treesph_tick)",
}


def dimensions(name, dim):
    """(length, mass, time) exponents of dataset `name` in a `dim`-dimensional run, or None when
    the dataset is not in the table."""
    return _lookup(DIMENSIONS, name, dim)


def attributes(name, dim, units, comoving=False):
    """The unit attributes of dataset `name`: {attribute: value} (empty for a dataset the table
    does not know).  units: the scene's units (length_in_cm, mass_in_g, velocity_in_cm_per_s)."""
    if name == "Temperature":
        exponents, factor, words = None, 1.0, "[K]"
    else:
        exponents = dimensions(name, dim)
        if exponents is None:
            return {}
        factor, words = _describe(exponents, units)
    a_exp, h_exp = 0.0, 0.0
    if comoving and exponents:
        factors = comoving_factors(name, dim)
        if factors is None:
            return {}
        a_exp, h_exp = factors
    what = _WHAT.get(name, name)
    out = {
        "VarDescription": np.bytes_(f"{what}: {words}".encode()),
        "CGSConversionFactor": float(factor),
        "aexp-scale-exponent": float(a_exp),
        "h-scale-exponent": float(h_exp),
    }
    if exponents is not None:
        out["treesph_unit_exponents"] = np.asarray(exponents if exponents else (0, 0, 0), dtype=np.float64)
    return out


def _describe(exponents, units):
    """The cgs factor of a unit with these (length, mass, time) exponents and its description in
    pynbody's VarDescription words (U_L, U_M, U_V)."""
    if not exponents:
        return 1.0, "dimensionless"
    length, mass, velocity = units["length_in_cm"], units["mass_in_g"], units["velocity_in_cm_per_s"]
    time = length / velocity
    factor = length ** exponents[0] * mass ** exponents[1] * time ** exponents[2]
    # pynbody's words: U_L, U_M and U_V (a time is U_L U_V^-1; its U_T is not set from GADGET files)
    words = _product(("U_L", "U_M", "U_V"), (exponents[0] + exponents[2], exponents[1], -exponents[2]))
    return factor, f"{words} [{_product(('cm', 'g', 's'), exponents)}]"


def _product(symbols, powers):
    """'U_L^-3 U_M' from symbols and integer powers (power 1 bare, power 0 left out)."""
    return " ".join(symbol if power == 1 else f"{symbol}^{power:d}" for symbol, power in zip(symbols, powers)
                    if power != 0)


def code_unit(name, dim, units, comoving=False):
    """Dataset `name`'s code unit as an astropy unit (a scaled cgs unit; K for Temperature), or
    None for a plain number (IDs, bins, counts), a dataset the table does not know, or, in a
    comoving run, a value that is not physical (astropy has no a or h: lengths, masses, densities
    stay plain h-scaled comoving numbers there; the internal energy and temperature are physical)."""
    import astropy.units as u

    if name == "Temperature":
        return u.K
    if comoving and comoving_factors(name, dim) != (0.0, 0.0):
        return None
    exponents = dimensions(name, dim)
    if not exponents:
        return None
    factor, _ = _describe(exponents, units)
    return u.CompositeUnit(factor, [u.cm, u.g, u.s], list(exponents))
