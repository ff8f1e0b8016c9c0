"""Gravity in a periodic box: the d-dimensional periodic solution of Poisson's equation.

grad^2 phi = 4 pi G (rho - rho_bar), rho the mass per d-volume (in 1D and 2D
a particle is a sheet or a rod: its "mass" is per unit area or length), so a
plane wave in 1D, 2D or 3D collapses as the Zeldovich solution says.

* 1D ("sheets"): exact, O(N log N).  The periodic Green's function is
  2 pi G (|x| - x^2 / L) (its second derivative is 4 pi G (delta - 1/L)), so
  a_i = -2 pi G sum_j m_j (sign x_ij - 2 x_ij / L), x_ij the minimum image;
  the sums come from prefix sums over the sorted, doubled ring of sheets.
* 2D and 3D ("pm"): particle-mesh with cloud-in-cell assignment and
  interpolation, the continuum Green's function -4 pi G / k^2 deconvolved by
  the CIC window twice, spectral gradients (numpy.fft); by default one mesh
  cell per mean particle spacing (a power of two).  Forces are smooth below
  about two mesh cells: resolution, not accuracy, is what the mesh limits
  (a plane wave's force to 1e-4 in the median on a lattice).

Under MPI each rank assigns its particles to the whole mesh, the mesh is
summed over ranks, and every rank transforms it (a replicated mesh: simple,
and cheap for the mesh sizes a rank's memory holds).
"""
import math

import numpy as np

from treesph.gravity.mesh import cic_deposit, cic_interpolate


class PeriodicGravity:
    def __init__(self, dim, box, G, mesh=None, comm=None):
        self.dim = dim
        self.box = np.asarray(box, dtype=np.float64)[:dim]
        self.G = float(G)
        self.comm = comm
        self.mesh = None
        #: the CIC window is divided out this many times (assignment and interpolation: 2)
        self.deconvolve = 2
        if dim > 1:
            self.mesh = np.array([int(mesh)] * dim) if mesh else None

    def _mesh_size(self, n_total):
        """Default mesh: one cell per particle spacing (a finer mesh resolves the particles'
        discreteness, and deconvolving it amplifies that noise)."""
        if self.mesh is not None:
            return self.mesh
        per_axis = int(round(n_total ** (1.0 / self.dim)))
        size = 8
        while size < per_axis:
            size *= 2
        return np.array([size] * self.dim)

    def accelerations(self, pos3, mass):
        """(n, 3) accelerations and (n,) potentials of this rank's particles (comoving, G given)."""
        n_total = len(mass) if self.comm is None else self.comm.allreduce(len(mass))
        if self.dim == 1:
            return self._sheets(pos3, mass)
        return self._pm(pos3, mass, self._mesh_size(n_total))

    # -- 1D: exact sheets -------------------------------------------------------------
    def _sheets(self, pos3, mass):
        L = self.box[0]
        x_local = np.mod(pos3[:, 0], L)
        if self.comm is not None:
            from treesph.parallel.mpi import allgather

            x_all = allgather(self.comm, x_local)
            m_all = allgather(self.comm, np.asarray(mass, dtype=np.float64))
        else:
            x_all, m_all = x_local, np.asarray(mass, dtype=np.float64)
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
    def _pm(self, pos3, mass, ngrid):
        dim = self.dim
        spacing = self.box / ngrid
        wrapped = pos3.copy()
        for a in range(dim):
            wrapped[:, a] = np.mod(wrapped[:, a], self.box[a])
        rho = cic_deposit(wrapped, np.asarray(mass, dtype=np.float64), dim, list(ngrid) + [1] * (3 - dim),
                          list(spacing) + [1.0] * (3 - dim))
        if self.comm is not None:
            from treesph.parallel.mpi import allreduce

            rho = allreduce(self.comm, rho)
        shape = tuple(ngrid)
        rho = rho.reshape(shape)
        delta_k = np.fft.rfftn(rho - rho.mean())
        ks = [2.0 * math.pi * np.fft.fftfreq(ngrid[a], d=spacing[a]) for a in range(dim - 1)]
        ks.append(2.0 * math.pi * np.fft.rfftfreq(ngrid[-1], d=spacing[-1]))
        grids = np.meshgrid(*ks, indexing="ij")
        k2 = sum(g * g for g in grids)
        # CIC window per axis: sinc^2(k h / 2); assignment and interpolation each apply it once
        window = np.ones_like(k2)
        for a in range(dim):
            x = 0.5 * grids[a] * spacing[a]
            window *= np.where(x == 0, 1.0, (np.sin(x) / np.where(x == 0, 1.0, x)) ** 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            green = np.where(k2 > 0, -4.0 * math.pi * self.G / k2, 0.0) / window ** self.deconvolve
        phi_k = green * delta_k
        acc = np.zeros((len(mass), 3))
        for a in range(dim):
            field = np.fft.irfftn(-1j * grids[a] * phi_k, s=shape).reshape(list(ngrid) + [1] * (3 - dim))
            acc[:, a] = cic_interpolate(np.ascontiguousarray(field), wrapped, dim, list(spacing) + [1.0] * (3 - dim))
        phi = np.fft.irfftn(phi_k, s=shape).reshape(list(ngrid) + [1] * (3 - dim))
        pot = cic_interpolate(np.ascontiguousarray(phi), wrapped, dim, list(spacing) + [1.0] * (3 - dim))
        return acc, pot
