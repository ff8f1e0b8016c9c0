"""The Zeldovich (1970) solution of a plane wave, exact in 1D until shell crossing.

A particle at Lagrangian position q moves to (comoving)

    x = q - (D(a) / D(a_c)) (k / k^2) sin(k . q),

D the linear growth factor, a_c the caustic (shell crossing where
k . q = 0 mod 2 pi).  Its canonical momentum is p = a^2 dx/dt
= -a^2 H f (D/D_c) (k / k^2) sin(k . q) (f = dlnD/dlna), its density
rho = rho_bar / (1 - (D/D_c) cos(k . q)), and an adiabatic gas that started at
T_i at a_i (mean density) has T = T_i (a_i / a)^2 (rho / rho_bar)^(2/3)
(Springel 2010, eqs. 127-130, with D = a in Einstein-de Sitter).  Several
waves (the triaxial case) add their displacements.
"""
import numpy as np

from treesph.integrate.cosmology import growth_factor


class PlaneWaves:
    def __init__(self, background, box, waves):
        """box: (d,) comoving lengths; waves: list of (integer mode vector n, z_caustic, phase)."""
        self.background = background
        self.box = np.asarray(box, dtype=np.float64)
        self.k = [2.0 * np.pi * np.asarray(n, dtype=np.float64) / self.box for n, _, _ in waves]
        self.a_caustic = [1.0 / (1.0 + zc) for _, zc, _ in waves]
        self.phase = [ph for _, _, ph in waves]
        self.d_caustic = [float(growth_factor(background, ac)[0][0]) for ac in self.a_caustic]

    def growth(self, a):
        d, f = growth_factor(self.background, a)
        return float(d[0]), float(f[0])

    def displacement(self, q, a):
        """x - q (N, d) and the amplitudes D/D_c of each wave."""
        d, _ = self.growth(a)
        psi = np.zeros_like(q)
        for k, dc, ph in zip(self.k, self.d_caustic, self.phase):
            psi -= (d / dc) * np.outer(np.sin(q @ k + ph), k / (k @ k))
        return psi

    def positions(self, q, a):
        return q + self.displacement(q, a)

    def momenta(self, q, a, hubble):
        """Canonical momenta p = a^2 dx/dt (hubble: H(a) in code units)."""
        _, f = self.growth(a)
        return a * a * hubble * f * self.displacement(q, a)

    def peculiar_velocity(self, q, a, hubble):
        """v = a dx/dt."""
        return self.momenta(q, a, hubble) / a

    def overdensity(self, q, a):
        """rho / rho_bar at the particles: 1 / det(dx/dq)."""
        d, _ = self.growth(a)
        dim = q.shape[1]
        jac = np.tile(np.eye(dim), (len(q), 1, 1))
        for k, dc, ph in zip(self.k, self.d_caustic, self.phase):
            c = np.cos(q @ k + ph)
            jac -= (d / dc) * c[:, None, None] * np.outer(k, k)[None] / (k @ k)
        return 1.0 / np.linalg.det(jac)

    def temperature(self, q, a, a_start, t_start):
        return t_start * (a_start / a) ** 2 * self.overdensity(q, a) ** (2.0 / 3.0)

    def diverging(self, q, a, margin=0.0):
        """Particles (of the first wave) whose physical flow still expands, H + (1/a) dv/dx > 0, by
        more than `margin` in the wave's phase k.q: away from the forming pancake, where a gas
        stays adiabatic.  With v = a dx/dt: H [1 - f x cos / (1 - x cos)], x = D/D_c, so the
        flow converges where cos(k.q) > 1 / ((1 + f) x)."""
        if not self.k:
            return np.ones(len(q), dtype=bool)
        d, f = self.growth(a)
        x = d / self.d_caustic[0]
        phase = np.angle(np.exp(1j * (q @ self.k[0] + self.phase[0])))
        threshold = 1.0 / ((1.0 + f) * x)
        if threshold >= 1.0:
            edge = 0.0
        else:
            edge = float(np.arccos(threshold))
        return np.abs(phase) > edge + margin


def shock_fronts(s, entropy, jump=1e3, drop=1e-3):
    """The two accretion shocks of a pancake: (left, right) positions along the wave.

    s: (N,) distance from the pancake's plane in (-lambda/2, lambda/2];
    entropy: P / rho^gamma (any constant units).  Shocks exist when the highest
    entropy exceeds the median far from the pancake (|s| > lambda/4) by
    `jump`; the fronts are the outermost particles on either side whose
    entropy is within `drop` of the highest (ahead of them, an artificial
    viscosity's pre-heating of the converging flow rises far less).  Returns
    (None, None) without shocks."""
    s = np.asarray(s, dtype=np.float64)
    entropy = np.asarray(entropy, dtype=np.float64)
    far = np.abs(s) > 0.5 * np.abs(s).max()
    peak = entropy.max()
    if not peak > jump * np.median(entropy[far]):
        return None, None
    hot = entropy > drop * peak
    left = float(s[hot & (s <= 0)].min()) if np.any(hot & (s <= 0)) else None
    right = float(s[hot & (s >= 0)].max()) if np.any(hot & (s >= 0)) else None
    return left, right


def multistream_region(q, s):
    """The Lagrangian interval of a 1D flow that has crossed: the sheets whose order along the
    wave differs from their Lagrangian order, as (q_min, q_max, streams at s = 0) or None.

    q: (N,) Lagrangian coordinates (a monotone sequence after sorting), s: (N,) positions
    along the wave, both relative to the pancake's plane."""
    order = np.argsort(q)
    q, s = np.asarray(q)[order], np.asarray(s)[order]
    # unwrap the positions about the Lagrangian ones: a sheet at the far edge may sit on either side
    span = q.max() - q.min() + (q[1] - q[0] if len(q) > 1 else 0.0)
    s = q + ((s - q + 0.5 * span) % span - 0.5 * span)
    rank_by_position = np.empty(len(s), dtype=np.int64)
    rank_by_position[np.argsort(s, kind="stable")] = np.arange(len(s))
    crossed = rank_by_position != np.arange(len(s))
    if not crossed.any():
        return None
    # streams through the plane s = 0: sign changes of s along q
    streams = int(np.count_nonzero(np.diff(np.sign(s)) != 0))
    return float(q[crossed].min()), float(q[crossed].max()), streams


def snapshot_errors(snap, margin_spacings=3.0):
    """A pancake snapshot against the Zeldovich solution of its own scene, per species.

    Each species ("gas", "dark matter") gets, in particle-ID order: q (Lagrangian
    lattice), s and s_exact (distance from the pancake's plane along the first
    wave), v and v_exact (peculiar velocity along it), position (|x - x_exact|
    in wavelengths) and velocity (|v - v_exact| over the largest |v_exact|).
    The gas also gets rho and rho_exact (over the mean), T and T_exact (K),
    density and temperature (relative errors) and `away`: whose physical flow
    still diverges by `margin_spacings` particle spacings in the wave's phase
    (a kernel's reach from where viscosity can act)."""
    from treesph.integrate.cosmology import CodeUnits, CosmologicalTimeline, make_background
    from treesph.scenes.lattice import cubic

    scene = snap.scene
    ic, cosmo = scene["initial_conditions"], scene["cosmology"]
    dim, a = snap.dim, float(snap.header["Time"])
    L, n = ic["box_length"], ic["n_per_axis"]
    background = make_background(cosmo)
    pancake = PlaneWaves(background, [L] * dim, [(w["mode"], w["z_caustic"], w.get("phase", 0.0))
                                                 for w in ic["waves"]])
    a0 = 1.0 / (1.0 + cosmo["z_start"])
    timeline = CosmologicalTimeline(background, a0, a, cosmo["alpha"], units=CodeUnits.from_scene(cosmo))
    hubble = timeline.hubble(timeline.tau_of_a(a))
    k = pancake.k[0] if pancake.k else 2.0 * np.pi / L * np.eye(dim)[0]    # no wave: the box along x
    khat = k / np.linalg.norm(k)
    wavelength = 2.0 * np.pi / np.linalg.norm(k)
    wrap = lambda s: (s + 0.5 * wavelength) % wavelength - 0.5 * wavelength   # noqa: E731
    shift = {"gas": 0.0, "dark matter": 0.5 if ic.get("dark_matter_lattice", "interleaved") == "interleaved"
             else 0.0}
    out = {"a": a, "a_over_ac": a / pancake.a_caustic[0] if pancake.k else None, "wavelength": wavelength,
           "pancake": pancake}
    for name, raw in (("gas", snap.raw), ("dark matter", snap.raw_dark_matter)):
        if not raw:
            continue
        order = np.argsort(raw["ParticleIDs"])
        q = cubic([n] * dim, [L / n] * dim, [shift[name] * L / n] * dim)
        x = np.asarray(raw["Coordinates"])[order, :dim]
        x_exact = pancake.positions(q, a)
        dx = (x - x_exact + 0.5 * L) % L - 0.5 * L
        v = np.asarray(raw["TreesphMomentum"])[order, :dim] / a
        v_exact = pancake.peculiar_velocity(q, a, hubble)
        e = {"q": q, "s": wrap(x @ khat), "s_exact": wrap(x_exact @ khat), "v": v @ khat, "v_exact": v_exact @ khat,
             "position": np.linalg.norm(dx, axis=1) / wavelength,
             "velocity": np.linalg.norm(v - v_exact, axis=1) / max(np.abs(v_exact).max(), 1e-300)}
        if name == "gas":
            rho = np.asarray(raw["Density"])[order] / (np.asarray(raw["Masses"]).sum() / L ** dim)
            T = np.asarray(raw["Temperature"])[order]
            with np.errstate(invalid="ignore"):
                rho_exact = pancake.overdensity(q, a)
                T_exact = pancake.temperature(q, a, a0, ic["temperature"])
            e.update(rho=rho, rho_exact=rho_exact, T=T, T_exact=T_exact,
                     density=np.abs(rho / rho_exact - 1.0), temperature=np.abs(T / T_exact - 1.0),
                     away=pancake.diverging(q, a, margin=margin_spacings * np.linalg.norm(k) * L / n),
                     entropy=np.asarray(raw["Pressure"])[order]
                     / np.asarray(raw["Density"])[order] ** scene["hydro"]["gamma"])
        out[name] = e
    return out
