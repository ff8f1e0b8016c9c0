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
    "acc_grav": (3, np.float64),     # cosmology: -grad(phi), kicked by int dt / a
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
    "curl_v": (3, np.float64),
    "alpha": (0, np.float64),        # artificial viscosity coefficient
    "balsara": (0, np.float64),
    "v_signal": (0, np.float64),
    "neighbours": (0, np.float64),
    "potential": (0, np.float64),
    "work": (0, np.float64),         # cost of the last force evaluation (load balancing)
    "bin": (0, np.int16),            # time-step bin: dt = dt_max / 2**bin
    "t_begin": (0, np.int64),        # step boundaries on the integer timeline
    "t_end": (0, np.int64),
}


class ParticleSet:
    """The particles of a run.  Attribute access gives the numpy arrays themselves (views)."""

    def __init__(self, n, dim):
        if dim not in (1, 2, 3):
            raise ValueError(f"dimension must be 1, 2 or 3, got {dim!r}")
        self.n = int(n)
        self.dim = int(dim)
        for name, (comp, dtype) in FIELDS.items():
            shape = (self.n, comp) if comp else (self.n,)
            setattr(self, name, np.zeros(shape, dtype=dtype))
        self.ids[:] = np.arange(self.n)
        self.balsara[:] = 1.0
        self.omega[:] = 1.0

    def reorder(self, order):
        """Permute every field by `order` (new position k holds old particle order[k])."""
        for name in FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))

    def fields(self):
        return {name: getattr(self, name) for name in FIELDS}

    @classmethod
    def from_fields(cls, fields, dim):
        """A ParticleSet holding the given arrays (any field not given is zero)."""
        n = len(fields["ids"])
        p = cls(n, dim)
        for name, values in fields.items():
            if name in FIELDS:
                getattr(p, name)[...] = np.asarray(values).reshape(getattr(p, name).shape)
        return p

    def subset(self, mask):
        return ParticleSet.from_fields({name: getattr(self, name)[mask] for name in FIELDS}, self.dim)

    def copy(self):
        other = ParticleSet.__new__(ParticleSet)
        other.n, other.dim = self.n, self.dim
        for name in FIELDS:
            setattr(other, name, getattr(self, name).copy())
        return other

    @property
    def position(self):
        """Positions (N, d) without the padding columns (a view)."""
        return self.pos[:, :self.dim]

    @property
    def velocity(self):
        return self.vel[:, :self.dim]
