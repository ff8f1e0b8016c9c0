"""Cosmological initial conditions by the Zeldovich approximation: plane waves (Owen et al.'s
pancakes, tilted, SWIFT's 3D pancake, triaxial collapse) and random-phase Gaussian fields
with P(k) ~ k^n (Owen's hot-dark-matter run used n = -4).

Gas and dark matter sit on cell-centred lattices of n_per_axis^d particles;
the dark matter lattice is shifted by half a spacing on every axis
("interleaved", so no particles coincide) or coincides with the gas lattice
("same").  Masses follow omega_baryon and omega_matter (a d-dimensional run's
particles are sheets or rods: mass per unit area or length, so that the
density is the cosmological mean).  Positions and canonical momenta
p = a^2 dx/dt come from the exact plane-wave solution (treesph.exact.zeldovich)
or, for random fields, from the displacement field Psi(k) = i k / k^2 delta(k)
grown linearly; the gas starts at `temperature` (K) at mean density,
adiabatic: T = T_i (rho / rho_bar)^(2/3).
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.exact.zeldovich import PlaneWaves
from treesph.integrate.cosmology import CodeUnits, CosmologicalTimeline, growth_factor, make_background
from treesph.particles import DARK_MATTER, GAS, ParticleSet
from treesph.scenes.lattice import cubic_rows, rows_of
from treesph.scenes.lattice import share as lattice_share

#: a comoving field: cosmology.enabled scenes take it
COMOVING = True

PARAMETERS = {
    "n_per_axis": Field("int", 64, minimum=2, doc="particles per axis of each species"),
    "box_length": Field("float", 10.0, above=0.0, doc="comoving, code units (Mpc/h by default), every axis"),
    "waves": Field("list", [], doc="plane waves: [{mode = [0, 1], z_caustic = 249.0, phase = 0.0}, ...]; "
                                   "none and delta_rms = 0: an unperturbed lattice"),
    "spectrum_slope": Field("float", -4.0, doc="random field: P(k) ~ k^n"),
    "delta_rms": Field("float", 0.0, minimum=0.0, doc="random field: rms density contrast at z_start (0: none)"),
    "seed": Field("int", 1, minimum=0, doc="random field: the generator's seed"),
    "temperature": Field("float", 100.0, above=0.0, doc="gas temperature (K) at z_start, mean density"),
    "dark_matter_lattice": Field("str", "interleaved", allowed=["interleaved", "same"],
                                 doc="dark matter half a spacing off the gas lattice, or on it"),
}


def check(scene):
    if not scene["cosmology"]["enabled"]:
        raise SceneError("initial_conditions = 'zeldovich' needs cosmology.enabled = true")
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    for i, w in enumerate(ic["waves"]):
        if not isinstance(w, dict) or set(w) - {"mode", "z_caustic", "phase"} or "mode" not in w \
                or "z_caustic" not in w:
            raise SceneError(f"initial_conditions.waves[{i}] = {w!r}: each wave is "
                             "{mode = [integers, one per axis], z_caustic = number, phase = number (optional)}")
        if len(w["mode"]) != dim or not all(isinstance(m, int) for m in w["mode"]) or not any(w["mode"]):
            raise SceneError(f"initial_conditions.waves[{i}].mode = {w['mode']!r}: {dim} integers, not all zero")
        if w["z_caustic"] >= scene["cosmology"]["z_start"]:
            raise SceneError(f"initial_conditions.waves[{i}].z_caustic = {w['z_caustic']} must be below "
                             f"cosmology.z_start = {scene['cosmology']['z_start']}")
    if scene["hydro"]["eos"] != "ideal":
        raise SceneError("initial_conditions = 'zeldovich': the gas is adiabatic, hydro.eos = 'ideal'")


def _random_displacement(n, dim, box, slope, delta_rms, seed, shift):
    """Psi (N, d) at lattice points (i + 0.5 + shift) * spacing with rms(div Psi) = delta_rms."""
    rng = np.random.default_rng(seed)
    shape = (n,) * dim
    white = rng.normal(size=shape)
    wk = np.fft.rfftn(white)
    spacing = box / n
    ks = [2 * np.pi * np.fft.fftfreq(n, d=spacing) for _ in range(dim - 1)]
    ks.append(2 * np.pi * np.fft.rfftfreq(n, d=spacing))
    grids = np.meshgrid(*ks, indexing="ij")
    k2 = sum(g * g for g in grids)
    with np.errstate(divide="ignore", invalid="ignore"):
        amp = np.where(k2 > 0, k2 ** (0.25 * slope), 0.0)   # sqrt(P) = k^(n/2)
        delta_k = wk * amp
        # the lattice points sit at (i + 0.5 + shift) spacing: a phase per mode
        phase = np.exp(1j * sum(g * (0.5 + shift) * spacing for g in grids))
        psi = [np.fft.irfftn(np.where(k2 > 0, 1j * g / k2, 0.0) * delta_k * phase, s=shape, axes=tuple(range(dim)))
               for g in grids]
    delta = np.fft.irfftn(delta_k * phase, s=shape, axes=tuple(range(dim)))
    scale = delta_rms / delta.std() if delta.std() > 0 else 0.0
    return np.stack([p.ravel() for p in psi], axis=1) * scale, delta.ravel() * scale


def particle_count(scene):
    """At most this many particles: a lattice of gas and one of dark matter."""
    return 2 * scene["initial_conditions"]["n_per_axis"] ** scene["scene"]["dimension"]


#: the generator builds a rank's share itself (build(scene, share=(rank, size))): plane waves are a
#: function of each lattice point, so a rank makes its own rows; a random field needs the whole
#: grid's FFT and is made whole on every rank and cut (a distributed FFT is not written yet)
DISTRIBUTED = True


def build(scene, share=(0, 1)):
    """Rows [N rank / size, N (rank + 1) / size) of the particles (the gas lattice, then the dark
    matter's) for share = (rank, size): the shares of any rank count together are the serial set,
    bit for bit."""
    ic = scene["initial_conditions"]
    cosmo = scene["cosmology"]
    dim = scene["scene"]["dimension"]
    gamma = scene["hydro"]["gamma"]
    n, L = ic["n_per_axis"], ic["box_length"]
    box = np.full(dim, L)
    background = make_background(cosmo)
    a0 = 1.0 / (1.0 + cosmo["z_start"])
    units = CodeUnits.from_scene(cosmo)
    timeline = CosmologicalTimeline(background, a0, 1.0 / (1.0 + cosmo["z_end"]), cosmo["alpha"], units=units)
    hubble = timeline.hubble(0.0)
    waves = [(w["mode"], w["z_caustic"], w.get("phase", 0.0)) for w in ic["waves"]]
    pancake = PlaneWaves(background, box, waves) if waves else None
    rho_bar = units.mean_matter_density(background)
    volume = L ** dim
    fb = cosmo["omega_baryon"] / cosmo["omega_matter"]
    species = []
    if fb > 0:
        species.append((GAS, fb, 0.0))
    if fb < 1:
        species.append((DARK_MATTER, 1.0 - fb, 0.5 if ic["dark_matter_lattice"] == "interleaved" else 0.0))
    per_species = n ** dim
    total = per_species * len(species)
    random_field = ic["delta_rms"] > 0
    # a random field is made on the whole grid (its FFT), then cut to the share below
    start, stop = (0, total) if random_field else lattice_share(total, *share)
    blocks = []
    for k, (ptype, fraction, shift) in enumerate(species):
        spacing = L / n
        first, last = max(start - k * per_species, 0), min(stop - k * per_species, per_species)
        if last <= first:
            continue
        q = cubic_rows([n] * dim, [spacing] * dim, [shift * spacing] * dim, first, last)
        x = q.copy()
        p = np.zeros_like(q)
        overdensity = np.ones(len(q))
        if pancake is not None:
            x += pancake.displacement(q, a0)
            p += pancake.momenta(q, a0, hubble)
            overdensity = pancake.overdensity(q, a0)
        if ic["delta_rms"] > 0:
            psi, delta = _random_displacement(n, dim, L, ic["spectrum_slope"], ic["delta_rms"], ic["seed"], shift)
            f = float(growth_factor(background, a0)[1][0])
            x += psi
            p += a0 * a0 * hubble * f * psi
            overdensity = overdensity * (1.0 + delta)
        block = ParticleSet(len(q), dim)
        block.ptype[:] = ptype
        block.pos[:, :dim] = np.mod(x, L)
        block.vel[:, :dim] = p
        block.mass[:] = fraction * rho_bar * volume / per_species
        block.rho[:] = fraction * rho_bar * overdensity
        block.h[:] = scene["hydro"]["eta"] * (block.mass / block.rho) ** (1.0 / dim)
        if ptype == GAS:
            block.u[:] = units.internal_energy(ic["temperature"] * overdensity ** (2.0 / 3.0), gamma,
                                           scene["hydro"]["mean_molecular_weight"])
        blocks.append(block)
    if blocks:
        particles = ParticleSet.from_fields({name: np.concatenate([getattr(b, name) for b in blocks])
                                             for name in blocks[0].fields()}, dim)
    else:                                  # a share of no rows (more ranks than particles)
        particles = ParticleSet(0, dim)
    particles.ids[:] = np.arange(start, start + particles.n)
    if random_field:
        particles = rows_of(particles, share)
    info = {"pancake": pancake, "a_start": a0, "temperature": ic["temperature"], "rho_bar": rho_bar,
            "hubble0": units.H0}
    return particles, box, info
