"""Gravity in a periodic box: the d-dimensional periodic solution of Poisson's equation.

grad^2 phi = 4 pi G (rho - rho_bar), rho the mass per d-volume (in 1D and 2D
a particle is a sheet or a rod: its "mass" is per unit area or length), so a
plane wave in 1D, 2D or 3D collapses as the Zeldovich solution says.

* 1D ("sheets"): exact, O(N log N).  The periodic Green's function is
  2 pi G (|x| - x^2 / L) (its second derivative is 4 pi G (delta - 1/L)), so
  a_i = -2 pi G sum_j m_j (sign x_ij - 2 x_ij / L), x_ij the minimum image;
  the sums come from prefix sums over the sorted, doubled ring of sheets.
* 2D and 3D, "treepm" (the default for periodic boxes): the Green's function
  split at r_s (Springel 2005, eqs. 19-21).  The mesh carries
  -4 pi G exp(-k^2 r_s^2) / k^2 (cloud-in-cell assignment and interpolation,
  the CIC window deconvolved twice, spectral gradients with numpy.fft); the
  short-range rest is a tree walk cut at r_cut (treesph.gravity.shortrange).
  r_s = 1.25 mesh cells as GADGET-2, but r_cut = 6 r_s (GADGET's 4.5 r_s
  leaves 1.7% of Newton's force at the cut, a 1e-3-level error in clustered
  fields) and triangular-shaped-cloud assignment interlaced with a half-cell
  shifted mesh (CIC alone aliases at the percent level at k ~ 1/r_s); one mesh
  cell per mean particle spacing (a power of two).  Measured against Ewald
  sums (1000 clustered particles): 99th-percentile force error 2e-4 in 3D,
  4e-4 in 2D; see the README's table.
* 2D and 3D, "pm": the mesh alone, unsplit (no short-range part): forces are
  smoothed below about two mesh cells, and the lattice's own discreteness
  aliases into the force (percent-level errors on an interleaved lattice);
  for comparison and for coarse runs.

The potential follows Ewald's convention: each particle feels its own
periodic images but not itself, and the mean density is subtracted (so a
simple cubic lattice sits at phi = +2.837297 G m / L).

Under MPI each rank assigns its particles to the whole mesh, the mesh is
summed over ranks, and every rank transforms it (a replicated mesh: simple,
and cheap for the mesh sizes a rank's memory holds); the short-range walk
runs over the rank's particles plus halo copies of the other ranks'
particles within r_cut of its groups.
"""
import math

import numpy as np

from treesph.gravity.mesh import deposit, interpolate
from treesph.parallel.comm import communicator


#: split scale in mesh cells (GADGET-2's ASMTH) and cut radius in r_s (GADGET-2's RCUT is 4.5)
DEFAULT_SPLIT_CELLS = 1.25
DEFAULT_CUT = 6.0


def short_range_reach_problem(mesh, cut, split_cells):
    """The TreePM rule (one home for the scene check and the solver's): the short-range walk
    reaches cut * split mesh cells, which must stay below half the mesh so the minimum image of
    every short-range pair is unique.  The message naming the limit, or None."""
    if mesh and not cut * split_cells < 0.5 * int(mesh):
        return (f"the short-range reach gravity.cut * gravity.split = {cut * split_cells:g} mesh cells must be "
                f"below half the mesh ({int(mesh)} / 2); allowed: mesh > {2 * cut * split_cells:g}, or a smaller "
                "cut or split")
    return None


class PeriodicGravity:
    def __init__(self, dim, box, G, mesh=None, comm=None, method="treepm", split_cells=DEFAULT_SPLIT_CELLS,
                 cut=DEFAULT_CUT, criterion="sw", theta=0.5, tolerance=1e-3, softening=0.0, group_size=None,
                 assignment="tsc", interlace=True):
        if assignment not in ("cic", "tsc"):
            raise ValueError(f"assignment must be 'cic' or 'tsc', got {assignment!r}")
        self.assignment, self.interlace = assignment, bool(interlace)
        if method not in ("pm", "treepm"):
            raise ValueError(f"method must be 'pm' or 'treepm', got {method!r}")
        self.dim = dim
        self.box = np.asarray(box, dtype=np.float64)[:dim]
        self.G = float(G)
        self.comm = communicator(comm)
        self.mesh = None
        self.method = method if dim > 1 else "sheets"
        self.split_cells, self.cut = float(split_cells), float(cut)
        self.criterion, self.theta, self.tolerance = criterion, float(theta), float(tolerance)
        self.softening = float(softening)
        self.group_size = group_size
        #: the CIC window is divided out this many times (assignment and interpolation: 2)
        self.deconvolve = 2
        #: interactions per particle of the last short-range walk (load balance)
        self.work = None
        if dim > 1:
            self.mesh = np.array([int(mesh)] * dim) if mesh else None
            problem = short_range_reach_problem(mesh, self.cut, self.split_cells) if self.method == "treepm" else None
            if problem:
                raise ValueError(f"treepm: {problem}")

    def _mesh_size(self, n_total):
        """Default mesh: one cell per particle spacing (a finer mesh resolves the particles'
        discreteness, and deconvolving it amplifies that noise)."""
        if self.mesh is not None:
            return self.mesh
        per_axis = int(round(n_total ** (1.0 / self.dim)))
        size = 8
        # and fine enough that the short-range walk's reach stays below half the box
        while size < per_axis or (self.method == "treepm" and self.cut * self.split_cells >= 0.5 * size):
            size *= 2
        return np.array([size] * self.dim)

    def split_scale(self, n_total):
        """(r_s, r_cut) of the TreePM split for n_total particles (0, 0 without a split)."""
        if self.method != "treepm":
            return 0.0, 0.0
        cell = float(np.max(self.box / self._mesh_size(n_total)))
        r_split = self.split_cells * cell
        return r_split, self.cut * r_split

    def accelerations(self, pos3, mass, *, active=None, ids=None, reference=None):
        """(n, 3) accelerations and (n,) potentials of this rank's particles (comoving, G given).

        active: (n,) bool, the particles that need forces (default all; the mesh
        always takes every particle's mass); ids break ties in the tree order;
        reference: last accelerations (n, 3), or their magnitudes (n, 1), for the
        relative Salmon-Warren tolerance of the short-range walk (None: a Barnes-Hut
        pre-pass)."""
        pos3 = np.asarray(pos3, dtype=np.float64)
        mass = np.asarray(mass, dtype=np.float64)
        n_total = self.comm.allreduce(len(mass))
        if self.dim == 1:
            return self._sheets(pos3, mass)
        r_split, r_cut = self.split_scale(n_total)
        acc, pot = self._pm(pos3, mass, self._mesh_size(n_total), r_split)
        if self.method == "treepm":
            mass_total = self.comm.allreduce(float(mass.sum()))
            short_acc, short_pot = self._short_range(pos3, mass, active, ids, reference, r_split, r_cut, acc)
            acc += short_acc
            pot += short_pot
            # Ewald's convention: no self-interaction (the mesh's Gaussian self-potential), and the
            # background's short-range potential 4 pi G rho_bar r_s^2 (both d = 2 and 3)
            if self.dim == 3:
                self_pot = -self.G * mass / (math.sqrt(math.pi) * r_split)
            else:
                self_pot = self.G * mass * (math.log(4.0 * r_split ** 2) - np.euler_gamma)
            pot += -self_pot + 4.0 * math.pi * self.G * r_split ** 2 * mass_total / float(np.prod(self.box))
        return acc, pot

    # -- 2D, 3D: the short-range tree walk ------------------------------------------------
    def _short_range(self, pos3, mass, active, ids, reference, r_split, r_cut, long_acc):
        from treesph.gravity.shortrange import short_range_gravity
        from treesph.parallel.halos import short_range_halo
        from treesph.tree.api import DEFAULT_GRAVITY_GROUP, DEFAULT_LEAF_SIZE, SPLINE_SUPPORT_PER_EPS
        from treesph.tree.hot import HashedOctTree

        n = len(mass)
        box3 = np.zeros(3)
        box3[:self.dim] = self.box
        size3 = np.ones(3)
        size3[:self.dim] = self.box
        wrapped = pos3.copy()
        wrapped[:, :self.dim] = np.mod(wrapped[:, :self.dim], self.box)
        # np.mod can return L itself for tiny negative inputs: keep keys inside the root
        wrapped[:, :self.dim] = np.where(wrapped[:, :self.dim] >= self.box, 0.0, wrapped[:, :self.dim])
        active = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        ids = np.arange(n) if ids is None else np.asarray(ids)
        support = np.full(n, SPLINE_SUPPORT_PER_EPS * self.softening)
        group = self.group_size or DEFAULT_GRAVITY_GROUP
        ref = None if reference is None else np.asarray(reference, dtype=np.float64).reshape(n, -1)
        # sources: this rank's particles and, under MPI, halo copies of the others' within r_cut
        ghosts = short_range_halo(self.comm, wrapped, mass, support, ids, active, r_cut, self.dim, size3, box3, group)
        n_ghost = len(ghosts["mass"])
        src_pos = np.concatenate([wrapped, ghosts["pos"].reshape(-1, 3)])
        src_mass = np.concatenate([mass, ghosts["mass"]])
        src_support = np.concatenate([support, ghosts["support"]])
        src_ids = np.concatenate([ids, ghosts["ids"]])
        src_active = np.concatenate([active, np.zeros(n_ghost, dtype=bool)])
        src_ref = None if ref is None else np.concatenate([ref, np.zeros((n_ghost, ref.shape[1]))])
        tree = HashedOctTree(np.ascontiguousarray(src_pos), np.ascontiguousarray(src_mass), self.dim, np.zeros(3),
                             size3, box3, DEFAULT_LEAF_SIZE, tiebreak=src_ids)
        order = tree.order
        support_k = np.ascontiguousarray(src_support[order])
        active_k = src_active[order]
        criterion, ref_k = self.criterion, None
        if criterion == "sw":
            if src_ref is None:
                # first force: a Barnes-Hut estimate sets the relative tolerance's scale
                ref_k, _, _ = short_range_gravity(tree, support_k, active_k, self.G, r_split, r_cut, 0.5, "bh",
                                                  0.0, None, group)
                long_all = np.concatenate([long_acc, np.zeros((len(order) - n, 3))])
                ref_k += long_all[order]
            else:
                ref_k = np.zeros((len(order), 3))
                ref_k[:, :src_ref.shape[1]] = src_ref[order]
        acc_k, pot_k, work_k = short_range_gravity(tree, support_k, active_k, self.G, r_split, r_cut, self.theta,
                                                   criterion, self.tolerance, ref_k, group)
        acc = np.zeros((len(order), 3))
        pot = np.zeros(len(order))
        work = np.zeros(len(order))
        acc[order], pot[order], work[order] = acc_k, pot_k, work_k
        self.work = work[:n]
        return acc[:n], pot[:n]

    # -- 1D: exact sheets -------------------------------------------------------------
    def _sheets(self, pos3, mass):
        L = self.box[0]
        x_local = np.mod(pos3[:, 0], L)
        x_all = self.comm.allgather_array(x_local)
        m_all = self.comm.allgather_array(np.asarray(mass, dtype=np.float64))
        order = np.argsort(x_all, kind="stable")
        xs, ms = x_all[order], m_all[order]
        # the ring of sheets, doubled: [x - L, x, x + L] covers every window [x_i - L/2, x_i + L/2]
        ring_x = np.concatenate([xs - L, xs, xs + L])
        ring_m = np.concatenate([ms, ms, ms])
        cm = np.concatenate([[0.0], np.cumsum(ring_m)])
        cmx = np.concatenate([[0.0], np.cumsum(ring_m * ring_x)])
        cmxx = np.concatenate([[0.0], np.cumsum(ring_m * ring_x * ring_x)])
        xi = x_local
        # left: x_j in [x_i - L/2, x_i), right: (x_i, x_i + L/2); coincident sheets exert nothing
        l0 = np.searchsorted(ring_x, xi - 0.5 * L, side="left")
        l1 = np.searchsorted(ring_x, xi, side="left")
        r0 = np.searchsorted(ring_x, xi, side="right")
        r1 = np.searchsorted(ring_x, xi + 0.5 * L, side="left")
        m_left, m_right = cm[l1] - cm[l0], cm[r1] - cm[r0]
        mx_left, mx_right = cmx[l1] - cmx[l0], cmx[r1] - cmx[r0]
        mxx_left, mxx_right = cmxx[l1] - cmxx[l0], cmxx[r1] - cmxx[r0]
        # sum m d and sum m |d| with d = x_i - x_j (positive on the left)
        sum_md = (xi * m_left - mx_left) + (xi * m_right - mx_right)
        sum_mabs = (xi * m_left - mx_left) - (xi * m_right - mx_right)
        sum_md2 = (xi * xi * (m_left + m_right) - 2 * xi * (mx_left + mx_right) + (mxx_left + mxx_right))
        acc = np.zeros((len(xi), 3))
        acc[:, 0] = -2.0 * math.pi * self.G * ((m_left - m_right) - 2.0 * sum_md / L)
        pot = 2.0 * math.pi * self.G * (sum_mabs - sum_md2 / L)
        return acc, pot

    # -- 2D, 3D: particle mesh ----------------------------------------------------------
    def _pm(self, pos3, mass, ngrid, r_split=0.0):
        """Mesh accelerations and potentials: assignment of order self.assignment (CIC or TSC),
        optionally interlaced with a mesh shifted by half a cell on every axis (the average of
        the two cancels the aliases of odd total index, the largest; Hockney & Eastwood 1988,
        sec. 7-8), the window divided out twice, Green's function times exp(-k^2 r_s^2)."""
        dim = self.dim
        spacing = self.box / ngrid
        pad_n = list(ngrid) + [1] * (3 - dim)
        pad_h = list(spacing) + [1.0] * (3 - dim)
        order = 1 if self.assignment == "cic" else 2
        wrapped = pos3.copy()
        for a in range(dim):
            wrapped[:, a] = np.mod(wrapped[:, a], self.box[a])
        mass = np.asarray(mass, dtype=np.float64)
        shifts = [np.zeros(3)]
        if self.interlace:
            shifts.append(np.array(pad_h) * 0.5 * (np.arange(3) < dim))
        shape = tuple(ngrid)
        ks = [2.0 * math.pi * np.fft.fftfreq(ngrid[a], d=spacing[a]) for a in range(dim - 1)]
        ks.append(2.0 * math.pi * np.fft.rfftfreq(ngrid[-1], d=spacing[-1]))
        grids = np.meshgrid(*ks, indexing="ij")
        k2 = sum(g * g for g in grids)
        # assignment window per axis sinc^(order+1)(k h / 2), once for assignment, once for interpolation
        window = np.ones_like(k2)
        for a in range(dim):
            x = 0.5 * grids[a] * spacing[a]
            window *= np.where(x == 0, 1.0, np.sin(x) / np.where(x == 0, 1.0, x)) ** (order + 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            green = np.where(k2 > 0, -4.0 * math.pi * self.G / k2, 0.0) / window ** self.deconvolve
        if r_split > 0.0:
            green *= np.exp(-k2 * r_split * r_split)
        # the Nyquist planes have no well-defined gradient: drop them
        for a in range(dim):
            if ngrid[a] % 2 == 0:
                green[np.isclose(np.abs(grids[a]), math.pi / spacing[a])] = 0.0
        phases = [np.exp(-1j * sum(g * sh[a] for a, g in enumerate(grids))) for sh in shifts]
        rho_k = 0.0
        for sh, ph in zip(shifts, phases):
            rho = deposit(wrapped, mass, dim, pad_n, pad_h, order, tuple(sh))
            rho = self.comm.allreduce_array(rho)
            # a mesh shifted by s samples rho(x + s): its transform times exp(-i k.s) is rho(k)
            rho_k = rho_k + np.fft.rfftn(rho.reshape(shape)) * ph
        phi_k = green * rho_k / len(shifts)
        acc = np.zeros((len(mass), 3))
        pot = np.zeros(len(mass))
        for sh, ph in zip(shifts, phases):
            back = phi_k / ph
            for a in range(dim):
                field = np.fft.irfftn(-1j * grids[a] * back, s=shape, axes=tuple(range(dim))).reshape(pad_n)
                acc[:, a] += interpolate(np.ascontiguousarray(field), wrapped, dim, pad_h, order, tuple(sh))
            phi = np.fft.irfftn(back, s=shape, axes=tuple(range(dim))).reshape(pad_n)
            pot += interpolate(np.ascontiguousarray(phi), wrapped, dim, pad_h, order, tuple(sh))
        return acc / len(shifts), pot / len(shifts)
