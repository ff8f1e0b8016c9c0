"""ASPH (Owen et al. 1998) and tensor SPH (Benz, seed proceedings): anisotropic kernels.

Both schemes share the ellipsoidal kernel of asph.pyx: a scalar h_i set by
the density iteration exactly as in SPH (so the neighbour count stays what
eta says) and a unimodular metric M_i (det 1) for the ellipsoid's shape.
They differ in how the shape evolves once a particle's step ends:

asph    Owen et al. (1998, sec. 2.2): the first-order deformation of the
        ellipsoid by the velocity gradient over the step, M <- (I - V dx)^T M
        (I - V dx) (dx: the comoving drift factor, dt outside cosmology), then a
        relaxation toward the shape whose normalised neighbour directions
        are isotropic, M_target = M S M (S the neighbour moment; its fixed
        point is G S G ~ I), at the rate `asph.relaxation` per signal
        crossing of h: eps = min(1, relaxation dt v_signal / (a h)).
tensor  Benz's tensor SPH as the seed describes it: diagonalise the
        strain-rate tensor, stretch the axes in its frame by exp(lambda dt)
        (exact for a steady strain), rotate back, then rotate by the spin
        (the Jaumann-like terms): M <- F^-T M F^-1, F = R(omega dt) U.
        No relaxation: the ellipsoid follows the flow alone.

Then det M = 1 again (the volume is the density's business) and the axis
ratio is held at or above `asph.axis_ratio_min` (Owen's 0.01).  The metric's
eigen-decomposition gives `stretch`, the longest semi-axis over h, which sets
the neighbour-list radius R h stretch (bound by the largest axis in the tree,
exact ellipsoid test in the loops).
"""

import numpy as np

from treesph.hydro import asph
from treesph.hydro.scheme import SPHScheme
from treesph.particles import GAS, IDENTITY9


def _blocks(flat, dim):
    """(n, 9) row-major 3 x 3 -> (n, d, d) copies of the leading blocks."""
    return flat.reshape(-1, 3, 3)[:, :dim, :dim].copy()


def _flat(blocks):
    n, d = blocks.shape[0], blocks.shape[1]
    out = np.tile(IDENTITY9, (n, 1)).reshape(n, 3, 3)
    out[:, :d, :d] = blocks
    return out.reshape(n, 9)


def regularise(metric, dim, axis_ratio_min):
    """Symmetrise, clip the axis ratio, normalise to det 1; returns (metric, stretch).

    metric: (n, d, d).  The semi-axes scale as mu^(-1/2) for the eigenvalues mu,
    so the ratio limit is mu_max / mu_min <= axis_ratio_min^-2."""
    metric = 0.5 * (metric + np.swapaxes(metric, 1, 2))
    mu, vec = np.linalg.eigh(metric)
    mu_max = np.maximum(mu[:, -1:], 1e-300)
    mu = np.clip(mu, mu_max * axis_ratio_min ** 2, None)
    mu = mu / np.exp(np.mean(np.log(mu), axis=1, keepdims=True))     # det = 1
    metric = np.einsum("nij,nj,nkj->nik", vec, mu, vec)
    return metric, 1.0 / np.sqrt(mu[:, 0])


def _rotation(omega, dt, dim):
    """exp(Omega dt) for the antisymmetric spin tensors Omega (n, d, d) (Rodrigues in 3D)."""
    n = omega.shape[0]
    if dim == 1:
        return np.ones((n, 1, 1))
    if dim == 2:
        angle = omega[:, 1, 0] * dt
        c, s = np.cos(angle), np.sin(angle)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    axis = np.stack([omega[:, 2, 1], omega[:, 0, 2], omega[:, 1, 0]], -1) * dt[:, None]
    angle = np.linalg.norm(axis, axis=1)
    safe = np.where(angle > 0, angle, 1.0)
    k = axis / safe[:, None]
    kx = np.zeros((n, 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx -= np.swapaxes(kx, 1, 2)
    s, c = np.sin(angle)[:, None, None], (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3)[None] + s * kx + c * kx @ kx


def owen_step(metric, grad, moment, drift, eps):
    """ASPH shape update (see the module docstring); all (n, d, d) but drift, eps (n,)."""
    # (I - V dx)^T M (I - V dx): first order in dx like M - (V^T M + M V) dx, and never indefinite
    step = np.eye(metric.shape[1])[None] - grad * drift[:, None, None]
    deformed = np.swapaxes(step, 1, 2) @ metric @ step
    target = metric @ moment @ metric
    det = np.abs(np.linalg.det(target))
    d = metric.shape[1]
    ok = det > 0
    target[ok] /= det[ok, None, None] ** (1.0 / d)
    target[~ok] = metric[~ok]
    # both are det ~ 1 metrics: a linear blend keeps them symmetric positive definite
    return (1.0 - eps[:, None, None]) * deformed + eps[:, None, None] * target


def benz_step(metric, grad, drift):
    """Tensor-SPH shape update (see the module docstring)."""
    dim = metric.shape[1]
    strain = 0.5 * (grad + np.swapaxes(grad, 1, 2))
    spin = 0.5 * (grad - np.swapaxes(grad, 1, 2))
    lam, axes = np.linalg.eigh(strain)
    # U^-1 = Q exp(-lambda dt) Q^T: the inverse stretch in the strain's principal frame
    inverse_stretch = np.einsum("nij,nj,nkj->nik", axes, np.exp(-lam * drift[:, None]), axes)
    rot = _rotation(spin, drift, dim)
    inner = inverse_stretch @ metric @ inverse_stretch
    return rot @ inner @ np.swapaxes(rot, 1, 2)


class ASPHScheme(SPHScheme):
    """`hydro = "asph"` (Owen) or `"tensor"` (Benz): SPHScheme's interface with the ellipsoidal loops."""

    shape_fields = ("shape", "velocity_gradient", "moment", "stretch")

    def __init__(self, scene, box3, name="asph"):
        super().__init__(scene, box3)
        self.name = name
        opts = scene["asph"]
        self.axis_ratio_min = opts["axis_ratio_min"]
        self.relaxation = opts["relaxation"]
        visc = scene["viscosity"]
        self.suppressed = visc["suppressed"]
        self.closing_momentum = visc["closing_momentum"]
        self.closing_energy = visc["closing_energy"]
        self.density_fields = ("shape", "stretch")
        self.density_results = ("velocity_gradient", "moment")
        self.force_fields = ("shape", "velocity_gradient") if self.suppressed else ("shape",)
        self._balsara_fields()

    def attach(self, p):
        super().attach(p)
        for name in self.shape_fields:
            p.enable(name)
        # a restart brings the metric but not the stretch derived from it
        mu = np.linalg.eigvalsh(_blocks(p.shape, self.dim)) if p.n else np.ones((0, 1))
        p.stretch[:] = 1.0 / np.sqrt(np.where(mu[:, 0] > 0, mu[:, 0], 1.0))

    def list_radius(self, p):
        return self.support * p.h * p.stretch * (1.0 + self.margin)

    def axis_extent(self, p, index):
        """The support ellipsoid r^T M r = (R h)^2 reaches R h sqrt((M^-1)_aa) along axis a."""
        metric = p.shape[index].reshape(-1, 3, 3)
        inverse = np.linalg.inv(metric)
        return (self.support * p.h[index])[:, None] * np.sqrt(np.einsum("kaa->ka", inverse))

    def grow_lists(self, p, act, list_radius, converged):
        self.list_rebuilds += 1
        grow = act.astype(bool) & (converged == 0)
        list_radius[grow] = np.maximum(list_radius[grow],
                                       self.support * p.h[grow] * p.stretch[grow] * (1.0 + self.margin))

    def density_pass(self, p, act, offsets, index, list_radius, converged):
        return asph.density(p.pos, p.vel, p.mass, p.h, p.shape, p.stretch, act, offsets, index,
                            list_radius, self.box3, self.dim, self.kernel, self.eta, self.tolerance,
                            self.max_iterations, p.rho, p.omega, p.div_v, self._curl(p), p.neighbours, converged,
                            p.velocity_gradient, p.moment)

    def force_pass(self, p, act, offsets, index):
        asph.forces(p.pos, p.vel, p.mass, p.h, p.shape, p.rho, p.omega, p.pressure, p.sound_speed, p.u, p.alpha,
                    self._balsara(p), act, offsets, index, self.box3, self.dim, self.kernel, self.symmetrisation,
                    self.alpha_u, p.acc, p.du_dt, p.v_signal, self.scale_factor, self.hubble, self.suppressed,
                    p.velocity_gradient if self.suppressed else None, self.closing_momentum, self.closing_energy)

    def end_step(self, p, active, dt, drift):
        """Evolve the shapes of the gas particles whose steps just ended.

        dt: (n_active,) physical durations; drift: (n_active,) the comoving drift
        factors int dt / a^2 (dt outside cosmology), by which the gradient of the
        canonical momenta deforms comoving lengths."""
        super().end_step(p, active, dt, drift)
        if self.dim == 1:
            return
        rows = np.flatnonzero(active)
        dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), rows.shape)
        drift = np.broadcast_to(np.asarray(drift, dtype=np.float64), rows.shape)
        keep = p.ptype[rows] == GAS
        rows, dt, drift = rows[keep], dt[keep], drift[keep]
        if rows.size == 0:
            return
        d = self.dim
        metric = _blocks(p.shape[rows], d)
        grad = _blocks(p.velocity_gradient[rows], d)
        if self.name == "tensor":
            metric = benz_step(metric, grad, drift)
        else:
            rate = p.v_signal[rows] / (self.scale_factor * p.h[rows])
            eps = np.minimum(1.0, self.relaxation * dt * rate)
            metric = owen_step(metric, grad, _blocks(p.moment[rows], d), drift, eps)
        metric, stretch = regularise(metric, d, self.axis_ratio_min)
        p.shape[rows] = _flat(metric)
        p.stretch[rows] = stretch

