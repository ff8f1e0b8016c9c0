"""The public tree: `Tree(pos, mass, box=None, leaf_size=None)`.

Every result is in the caller's particle order: row i of an output is input
particle i, and neighbour indices are input indices.  Internally particles are
held in Morton-key order (see `Tree.order`).
"""
import numpy as np

from treesph import validate
from treesph.tree.hot import HashedOctTree
from treesph.tree.neighbors import neighbor_search

# Defaults tuned by measurement (one core, this project's benchmark machine):
# gravity on a 1e5 Plummer sphere (SW tolerance 1e-2 and 1e-3, BH theta = 0.6)
# for leaf sizes 8/12/16 x group sizes 32/48/64/96, and neighbours of 1e6
# uniform periodic points (~50 each) for leaf sizes 8/12/16 x groups 16-48.
# Leaf 12 was within noise of the best everywhere and needs 20 bytes per
# particle less than leaf 8 (fewer cells).
#: Most particles in a leaf.
DEFAULT_LEAF_SIZE = 12
#: Most particles sharing one interaction list in the gravity walk.
DEFAULT_GRAVITY_GROUP = 64
#: Most particles sharing one candidate list in the neighbour search.
DEFAULT_NEIGHBOR_GROUP = 32

#: GADGET's spline softening: kernel support h = 2.8 eps for Plummer-equivalent eps.
SPLINE_SUPPORT_PER_EPS = 2.8


def _root_box(pos, periods):
    """Lower corner and edge lengths (3,) of the root cell.

    Periodic axes: [0, L).  Open axes: one common edge (a cube over the open
    axes) slightly larger than the particles' extent, so no particle lies on
    the upper face.
    """
    return root_box_from_extent(pos.min(axis=0), pos.max(axis=0), periods)


def root_box_from_extent(pmin, pmax, periods):
    """The root box from the particles' extent per axis (all ranks' extent in a parallel run)."""
    dim = len(periods)
    lo = np.zeros(3)
    size = np.ones(3)
    open_axes = [a for a in range(dim) if not np.isfinite(periods[a])]
    if open_axes:
        pmin = np.asarray(pmin, dtype=np.float64)[open_axes]
        pmax = np.asarray(pmax, dtype=np.float64)[open_axes]
        extent = float((pmax - pmin).max())
        scale = max(float(np.abs(np.concatenate([pmin, pmax])).max()), extent)
        if extent <= 1e-12 * scale or extent == 0.0:
            extent = max(scale, 1.0) * 1e-6 if scale > 0 else 1.0
        side = extent * (1.0 + 1e-6)
        centre = 0.5 * (pmin + pmax)
        for k, a in enumerate(open_axes):
            lo[a] = centre[k] - 0.5 * side
            size[a] = side
    for a in range(dim):
        if np.isfinite(periods[a]):
            lo[a] = 0.0
            size[a] = periods[a]
    return lo, size


class Tree:
    """Warren-Salmon hashed oct-tree over N particles in d = 1, 2 or 3 dimensions.

    Parameters
    ----------
    pos : (N, d) array_like
        Positions; d is the dimension of the problem.
    mass : (N,) array_like or number
        Masses, >= 0.
    box : None, number or sequence of d lengths
        None: open boundaries.  A number: a periodic cube [0, L)^d.  A sequence:
        the period of each axis, with inf (or None) for an open axis.  Positions
        on periodic axes must lie in [0, L]; wrap them first (``np.mod(pos, L)``).
    leaf_size : int, optional
        Most particles in a leaf (default `DEFAULT_LEAF_SIZE`).  Particles that
        coincide to within the deepest key level share one leaf of any size.
    """

    def __init__(self, pos, mass, box=None, leaf_size=None):
        pos = validate.positions(pos)
        n, dim = pos.shape
        mass = validate.per_particle(mass, n, "mass", minimum=0.0)
        periods = validate.box_lengths(box, dim)
        leaf_size = DEFAULT_LEAF_SIZE if leaf_size is None else validate.positive_int(leaf_size, "leaf_size")
        for a in range(dim):
            L = periods[a]
            if np.isfinite(L):
                outside = (pos[:, a] < 0.0) | (pos[:, a] > L)
                if outside.any():
                    i = int(np.flatnonzero(outside)[0])
                    raise ValueError(f"pos[{i}, {a}] = {pos[i, a]} lies outside the periodic box [0, {L}] "
                                     f"on axis {a}; wrap positions first, e.g. np.mod(pos, box)")
        self.dim = dim
        self.n = n
        self.periods = periods
        lo, size = _root_box(pos, periods)
        pos3 = np.zeros((n, 3))
        pos3[:, :dim] = pos
        box3 = np.zeros(3)
        box3[:dim] = np.where(np.isfinite(periods), periods, 0.0)
        self._hot = HashedOctTree(pos3, mass, dim, lo, size, box3, leaf_size)
        self.leaf_size = leaf_size
        #: interaction counts of the last gravity call: particle-particle, particle-cell,
        #: and per particle (input order), the work measure for load balancing
        self.stats = {}

    # -- structure -----------------------------------------------------------------
    @property
    def periodic(self):
        return bool(np.isfinite(self.periods).any())

    @property
    def order(self):
        """order[s] = input index of the particle at key-order position s."""
        return self._hot.order

    @property
    def n_cells(self):
        return self._hot.n_cells

    @property
    def hot(self):
        """The low-level `HashedOctTree` (cells as arrays, key order)."""
        return self._hot

    def memory_bytes(self):
        """Bytes held by the tree: key-ordered particle copies, cells, hash table, moments."""
        return self._hot.memory_bytes()

    # -- gravity -------------------------------------------------------------------
    def gravity(self, theta=0.5, softening=0.0, *, criterion="bh", tolerance=None, relative=True,
                reference_acceleration=None, G=1.0, group_size=None, mesh=None):
        """Accelerations (N, d) and potentials (N,) by the multipole (monopole + quadrupole) tree walk.

        In a periodic box (every axis periodic) the forces are the periodic solution of
        Poisson's equation with the mean density subtracted (Ewald's convention), by TreePM:
        a mesh for the long range and the same walk, truncated, for the short range
        (`treesph.gravity.periodic.PeriodicGravity`; 1D: exact sheets).  `mesh` sets its
        cells per axis (default: one per mean particle spacing); softening must be one number.

        Parameters
        ----------
        theta : float
            Opening angle of the Barnes-Hut criterion (``criterion="bh"``); 0
            opens every cell and reproduces direct summation.
        softening : float or (N,) array
            Plummer-equivalent softening eps (GADGET's convention); the spline
            kernel has support 2.8 eps and is exactly Newtonian beyond it.  A
            pair uses the larger of its two softenings.  0 is allowed.
        criterion : "bh" or "sw"
            "sw" is the Salmon & Warren (1994) error-bounded criterion: a cell
            is used when the bound on its truncation error is below `tolerance`.
        tolerance : float
            For "sw": relative (fraction of each particle's |a|, the default) or
            absolute (acceleration units, ``relative=False``).
        reference_acceleration : (N, d) array, optional
            |a| that a relative tolerance refers to (e.g. last step's).  If None,
            a preliminary Barnes-Hut walk at theta = 0.7 supplies it.
        G : float
            Gravitational constant in code units.
        """
        validate.choice(criterion, "criterion", {"bh", "sw"})
        G = validate.number(G, "G")
        if self.periodic:
            return self._periodic_gravity(theta, softening, criterion, tolerance, reference_acceleration, G, mesh)
        from treesph.gravity.walk import tree_gravity  # imported on first use: hydro-only runs skip it

        group_size = DEFAULT_GRAVITY_GROUP if group_size is None else validate.positive_int(group_size, "group_size")
        eps = validate.per_particle(softening, self.n, "softening", minimum=0.0)
        support = (SPLINE_SUPPORT_PER_EPS * eps)[self._hot.order]
        ref = None
        if criterion == "bh":
            theta = validate.number(theta, "theta", minimum=0.0)
            tol = 0.0
        else:
            if tolerance is None:
                raise ValueError("criterion='sw' needs tolerance= (relative, or absolute with relative=False)")
            tol = validate.number(tolerance, "tolerance", strictly_positive=True)
            theta = 0.0
            if relative:
                if reference_acceleration is None:
                    ref, _, _, _ = tree_gravity(self._hot, support, G, 0.7, "bh", 0.0, None, group_size)
                else:
                    ra = np.asarray(reference_acceleration, dtype=np.float64)
                    if ra.shape != (self.n, self.dim):
                        raise ValueError(f"reference_acceleration must have shape {(self.n, self.dim)}, got {ra.shape}")
                    ref = np.zeros((self.n, 3))
                    ref[:, :self.dim] = ra[self._hot.order]
        acc_s, pot_s, work_s, (npp, npc, _) = tree_gravity(self._hot, support, G, theta, criterion, tol, ref, group_size)
        order = self._hot.order
        acc = np.empty((self.n, self.dim))
        acc[order] = acc_s[:, :self.dim]
        pot = np.empty(self.n)
        pot[order] = pot_s
        work = np.empty(self.n)
        work[order] = work_s
        self.stats = {"particle_particle": npp, "particle_cell": npc, "work": work}
        return acc, pot

    def _periodic_gravity(self, theta, softening, criterion, tolerance, reference_acceleration, G, mesh):
        from treesph.gravity.periodic import PeriodicGravity

        if not np.isfinite(self.periods).all():
            raise ValueError(f"gravity needs every axis periodic (TreePM) or every axis open (the tree walk); "
                             f"box = {self.periods.tolist()} mixes them")
        if np.ndim(softening) != 0:
            raise ValueError("softening must be one number in a periodic box (the TreePM solver's)")
        softening = validate.number(softening, "softening", minimum=0.0)
        if criterion == "sw" and tolerance is None:
            raise ValueError("criterion='sw' needs tolerance=")
        mesh = None if mesh is None else validate.positive_int(mesh, "mesh", minimum=2)
        solver = PeriodicGravity(self.dim, self.periods, G, mesh, method="treepm", criterion=criterion,
                                 theta=theta, tolerance=tolerance or 0.0, softening=softening)
        hot = self._hot
        pos3 = np.empty_like(hot.pos)
        pos3[hot.order] = hot.pos
        mass = np.empty(self.n)
        mass[hot.order] = hot.mass
        reference = None
        if reference_acceleration is not None:
            reference = np.zeros((self.n, 3))
            reference[:, :self.dim] = np.asarray(reference_acceleration, dtype=np.float64)
        acc, pot = solver.accelerations(pos3, mass, reference=reference)
        self.stats = {"work": solver.work}
        return np.ascontiguousarray(acc[:, :self.dim]), pot

    # -- neighbours ----------------------------------------------------------------
    def neighbors(self, radius, mode="gather", *, group_size=None):
        """Neighbour lists as CSR arrays (offsets (N+1,), index), both int64, input order.

        The neighbours of input particle i are ``index[offsets[i]:offsets[i+1]]``
        (input indices, i itself excluded).

        mode="gather": all j != i with |r_ij| < radius_i.
        mode="symmetric": all j != i with |r_ij| < max(radius_i, radius_j), what
        SPH needs with variable smoothing lengths.
        On periodic axes |r_ij| is the minimum-image distance, so a radius must
        be below half of every period.
        """
        validate.choice(mode, "mode", {"gather", "symmetric"})
        radius = validate.per_particle(radius, self.n, "radius", strictly_positive=True)
        finite = self.periods[np.isfinite(self.periods)]
        if finite.size and radius.max() >= 0.5 * finite.min():
            i = int(np.argmax(radius))
            raise ValueError(f"radius[{i}] = {radius[i]} must be below half the smallest period "
                             f"({0.5 * finite.min()}) so the minimum image is unique")
        group_size = DEFAULT_NEIGHBOR_GROUP if group_size is None else validate.positive_int(group_size, "group_size")
        offsets, index, tests = neighbor_search(self._hot, radius[self._hot.order], mode == "symmetric",
                                                group_size, True)
        self.stats = {"neighbor_tests": tests, "neighbor_pairs": int(index.size)}
        return offsets, index
