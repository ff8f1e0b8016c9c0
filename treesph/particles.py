"""ParticleSet: the particles of a run as a struct of arrays.

Every per-particle quantity is one numpy array (float64 unless stated), all in
the same order.  The simulation keeps that order equal to the tree's key
order, reordering every field together after each tree build, so the pair
loops read memory in the order they walk it; `ids` keeps each particle's
identity.  Vectors are stored with 3 components whatever the dimension
(unused axes are zero), as the tree does.
"""
import numpy as np

# particle types, as GADGET numbers its PartTypeN groups
GAS, DARK_MATTER, BLACK_HOLE = 0, 1, 5

#: name -> (components, dtype); 0 components means a scalar per particle
FIELDS = {
    "ids": (0, np.int64),
    "ptype": (0, np.int8),
    "pos": (3, np.float64),
    "vel": (3, np.float64),          # velocity at the particle's last step boundary
    "vel_half": (3, np.float64),     # mid-step velocity: the drift velocity of the KDK step
    "acc": (3, np.float64),          # dv/dt from hydrodynamics (and gravity, outside cosmology)
    "mass": (0, np.float64),
    "u": (0, np.float64),            # specific internal energy at the last step boundary
    "u_half": (0, np.float64),
    "du_dt": (0, np.float64),
    "h": (0, np.float64),            # smoothing length (Price 2012 convention; support = R h)
    "rho": (0, np.float64),
    "omega": (0, np.float64),        # grad-h correction
    "pressure": (0, np.float64),
    "sound_speed": (0, np.float64),
    "div_v": (0, np.float64),
    "alpha": (0, np.float64),        # artificial viscosity coefficient
    "v_signal": (0, np.float64),
    "neighbours": (0, np.float64),
    "potential": (0, np.float64),
    "work": (0, np.float64),         # cost of the last force evaluation (load balancing)
    "bin": (0, np.int16),            # time-step bin: dt = dt_max / 2**bin
    "t_begin": (0, np.int64),        # step boundaries on the integer timeline
    "t_end": (0, np.int64),
}

#: fields only the schemes that need them switch on (a scene models no more than it needs):
#: ASPH and tensor SPH's kernel shape, a unimodular metric M (3 x 3, row-major, identity on
#: unused axes; q = sqrt(r^T M r) / h), and what its evolution reads from the density pass
OPTIONAL_FIELDS = {
    "acc_grav": (3, np.float64),            # comoving runs: -grad(phi), kicked by int dt / a
    "acc_grav_norm": (0, np.float64),       # relative Salmon-Warren tolerance: the last |a_grav| (GADGET's OldAcc)
    "curl_v": (3, np.float64),              # the Balsara factor's input (Balsara or Cullen-Dehnen viscosity)
    "balsara": (0, np.float64),             # Balsara (1995) |div v| / (|div v| + |curl v| + ...), else 1
    "shape": (9, np.float64),
    "velocity_gradient": (9, np.float64),   # dv_a/dx_b, row-major
    "moment": (9, np.float64),              # the neighbour moment S of treesph/hydro/asph.pyx
    "stretch": (0, np.float64),             # longest semi-axis / h: 1 / sqrt(smallest eigenvalue of M)
    "entropy": (0, np.float64),             # A = P / rho^gamma, held fixed by a fixed-entropy relaxation
    "tree_key": (0, np.uint64),             # a checkpoint's: each particle's key at the tree's last build
    "div_v_previous": (0, np.float64),      # cullen_dehnen: div v at the particle's last step end
    "alpha_u": (0, np.float64),             # the conductivity switch: each particle's alpha_u
    "laplace_u": (0, np.float64),           # ... and what it reads from the density pass
    "alpha_neighbour_max": (0, np.float64),
}
IDENTITY9 = np.eye(3).ravel()


class ParticleSet:
    """The particles of a run.  Attribute access gives the numpy arrays themselves (views)."""

    def __init__(self, n, dim, optional=()):
        if dim not in (1, 2, 3):
            raise ValueError(f"dimension must be 1, 2 or 3, got {dim!r}")
        self.n = int(n)
        self.dim = int(dim)
        self.names = list(FIELDS)
        for name in FIELDS:
            setattr(self, name, self._blank(name))
        for name in optional:
            self.enable(name)

    def _blank(self, name):
        """A field's starting values: zero, except the identities (IDs 0..n-1, Balsara factor and
        grad-h correction 1, the shape the identity, i.e. SPH, its stretch 1)."""
        comp, dtype = FIELDS[name] if name in FIELDS else OPTIONAL_FIELDS[name]
        values = np.zeros((self.n, comp) if comp else (self.n,), dtype=dtype)
        if name == "ids":
            values[:] = np.arange(self.n)
        elif name in ("balsara", "omega", "stretch"):
            values[:] = 1.0
        elif name == "shape":
            values[:] = IDENTITY9
        return values

    def enable(self, name):
        """Switch an optional field on (zero; the shape starts as the identity, i.e. SPH)."""
        if name not in OPTIONAL_FIELDS:
            raise ValueError(f"unknown optional field {name!r}; allowed: {sorted(OPTIONAL_FIELDS)}")
        if name in self.names:
            return
        setattr(self, name, self._blank(name))
        self.names.append(name)

    def disable(self, name):
        """Switch an optional field off (its memory goes)."""
        if name in OPTIONAL_FIELDS and name in self.names:
            self.names.remove(name)
            delattr(self, name)

    def reorder(self, order, permuted=None):
        """Permute every field by `order` (new position k holds old particle order[k]); `permuted`:
        fields already permuted (a tree build's copies), taken as they are instead of permuted again."""
        permuted = permuted or {}
        for name in self.names:
            values = permuted.get(name)
            setattr(self, name, values if values is not None else np.ascontiguousarray(getattr(self, name)[order]))

    def fields(self):
        return {name: getattr(self, name) for name in self.names}

    def release(self):
        """Hand every field over (a dict) and hold none: a tree build that moves particles between
        ranks frees each old field as soon as its new one is made, instead of holding both sets.
        The set is empty until `replace` gives it the new particles."""
        out = self.fields()
        for name in self.names:
            delattr(self, name)
        self.names = []
        self.n = 0
        return out

    @classmethod
    def from_fields(cls, fields, dim, adopt=False):
        """A ParticleSet holding the given arrays (any field not given starts as in a new set;
        optional fields are on when given).  adopt: use the given arrays themselves where their
        shape and dtype fit, instead of copies (the caller hands them over: a tree build's
        reordered fields); nothing is allocated for them."""
        if dim not in (1, 2, 3):
            raise ValueError(f"dimension must be 1, 2 or 3, got {dim!r}")
        p = cls.__new__(cls)
        p.n, p.dim = len(fields["ids"]), int(dim)
        p.names = list(FIELDS) + [name for name in fields if name in OPTIONAL_FIELDS]
        for name in p.names:
            comp, dtype = FIELDS[name] if name in FIELDS else OPTIONAL_FIELDS[name]
            shape = (p.n, comp) if comp else (p.n,)
            values = fields.get(name)
            if values is not None:
                values = np.asarray(values)
                if adopt and values.shape == shape and values.dtype == dtype and values.flags.c_contiguous:
                    setattr(p, name, values)
                    continue
            target = p._blank(name)
            if values is not None:
                target[...] = values.reshape(shape)
            setattr(p, name, target)
        return p

    def replace(self, other):
        """Take `other`'s particles in place (its arrays, count and fields): the run replaces its
        particles this way when a tree build moves them between ranks or accretion removes some,
        so a reference to the set itself never goes stale (its arrays do: hold the set)."""
        for name in self.names:
            if name not in other.names:
                delattr(self, name)
        self.n, self.dim, self.names = other.n, other.dim, list(other.names)
        for name in other.names:
            setattr(self, name, getattr(other, name))

    def subset(self, mask):
        return ParticleSet.from_fields({name: getattr(self, name)[mask] for name in self.names}, self.dim)

    def copy(self):
        other = ParticleSet.__new__(ParticleSet)
        other.n, other.dim, other.names = self.n, self.dim, list(self.names)
        for name in self.names:
            setattr(other, name, getattr(self, name).copy())
        return other

    @property
    def position(self):
        """Positions (N, d) without the padding columns (a view)."""
        return self.pos[:, :self.dim]

    @property
    def velocity(self):
        return self.vel[:, :self.dim]
