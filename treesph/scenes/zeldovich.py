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
from treesph.scenes.lattice import cubic_rows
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


def white_noise(fft, seed):
    """Unit Gaussian noise on the rank's planes of the grid: plane i drawn from the i-th stream
    spawned from `seed`, so a plane's numbers do not depend on which rank draws them."""
    n, dim = fft.n, fft.dim
    noise = np.empty(fft.real_shape)
    for k, plane in enumerate(range(*fft.planes)):
        noise[k] = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(plane,))).normal(
            size=(n,) * (dim - 1))
    return noise


class RandomField:
    """A Gaussian random field with P(k) ~ k^slope on the n^d lattice of a periodic box, made by
    a distributed FFT (`treesph.parallel.fft.SlabFFT`, collective): each rank holds the field on
    its planes of the lattice's first axis, the same numbers on any rank count.  The density
    contrast delta(k) = k^(slope / 2) W(k) of white noise W; the displacement Psi(k) = i k / k^2
    delta(k) (Zeldovich 1970: delta = -div Psi), scaled so that rms(delta) = delta_rms on the
    unshifted (gas) lattice: one amplitude for both species, the dark matter's interleaved lattice
    sampling the same field half a spacing off."""

    def __init__(self, n, dim, box_length, slope, delta_rms, seed, comm=None):
        from treesph.parallel.fft import SlabFFT

        self.fft = SlabFFT(n, dim, comm)
        self.spacing = box_length / n
        self.k = self.fft.wavenumbers(self.spacing)
        self.k2 = sum(g * g for g in self.k)
        with np.errstate(divide="ignore"):
            amplitude = np.where(self.k2 > 0, self.k2 ** (0.25 * slope), 0.0)     # sqrt(P) = k^(n/2)
        self.delta_k = self.fft.forward(white_noise(self.fft, seed)) * amplitude
        # the normalisation from the field on the gas lattice, its planes summed in a fixed order
        # (that field is kept: the gas lattice's delta is this one, scaled)
        self._unshifted_delta = delta = self.fft.inverse(self.delta_k * self._phase(0.0))
        count = float(n ** dim)
        mean = float(np.sum(self.fft.plane_sums(delta))) / count
        std = np.sqrt(float(np.sum(self.fft.plane_sums((delta - mean) ** 2))) / count)
        self.scale = delta_rms / std if std > 0 else 0.0

    def _phase(self, shift):
        # the lattice points sit at (i + 0.5 + shift) spacing: a phase per mode
        return np.exp(1j * sum(g * (0.5 + shift) * self.spacing for g in self.k))

    def on_lattice(self, shift):
        """(Psi (N_rank, d), delta (N_rank,)) at the rank's lattice points (i + 0.5 + shift)
        spacing, in the lattice's C order."""
        delta_k = self.delta_k * self._phase(shift)
        with np.errstate(divide="ignore", invalid="ignore"):
            psi = [self.fft.inverse(np.where(self.k2 > 0, 1j * g / self.k2, 0.0) * delta_k).ravel()
                   for g in self.k]
        delta = self._unshifted_delta if shift == 0.0 else self.fft.inverse(delta_k)
        return np.stack(psi, axis=1) * self.scale, delta.ravel() * self.scale


def particle_count(scene):
    """At most this many particles: a lattice of gas and one of dark matter."""
    return 2 * scene["initial_conditions"]["n_per_axis"] ** scene["scene"]["dimension"]


#: the generator builds a rank's share itself (build(scene, share=(rank, size))): plane waves are a
#: function of each lattice point, so a rank makes its own rows; a random field is made by a
#: distributed FFT (collective: build gets the run's communicator, BUILD_TAKES_COMM), each rank
#: holding the planes of the lattices' first axis it transforms
DISTRIBUTED = True
BUILD_TAKES_COMM = True


def build(scene, share=(0, 1), comm=None):
    """The rank's particles for share = (rank, size): rows [N rank / size, N (rank + 1) / size) of
    the particles (the gas lattice, then the dark matter's) for plane waves; for a random field
    (collective over comm, whose rank and size `share` must be) the rows of the rank's planes
    [n rank / size, n (rank + 1) / size) of the first axis, of each lattice.  Either way the
    shares of any rank count together are the serial set, bit for bit, IDs included."""
    from treesph.parallel.comm import communicator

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
    field = None
    if ic["delta_rms"] > 0:
        comm = communicator(comm)
        comm.check_share(share, "zeldovich.build: a random field")
        field = RandomField(n, dim, L, ic["spectrum_slope"], ic["delta_rms"], ic["seed"], comm)
        growth_rate = float(growth_factor(background, a0)[1][0])     # f = dln D / dln a
        plane = per_species // n
        rows = [(k * per_species + field.fft.planes[0] * plane, k * per_species + field.fft.planes[1] * plane)
                for k in range(len(species))]
    else:
        start, stop = lattice_share(total, *share)
        rows = [(max(start, k * per_species), min(stop, (k + 1) * per_species)) for k in range(len(species))]
    blocks, ids = [], []
    for k, (ptype, fraction, shift) in enumerate(species):
        spacing = L / n
        first, last = rows[k][0] - k * per_species, rows[k][1] - k * per_species
        # the field's transforms are collective: every rank makes them, with or without planes
        psi, delta = field.on_lattice(shift) if field is not None else (None, None)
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
        if field is not None:
            x += psi
            p += a0 * a0 * hubble * growth_rate * psi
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
        ids.append(np.arange(rows[k][0], rows[k][1]))
    if blocks:
        particles = ParticleSet.from_fields({name: np.concatenate([getattr(b, name) for b in blocks])
                                             for name in blocks[0].fields()}, dim)
        particles.ids[:] = np.concatenate(ids)
    else:                                  # a share of no rows (more ranks than particles)
        particles = ParticleSet(0, dim)
    info = {"pancake": pancake, "a_start": a0, "temperature": ic["temperature"], "rho_bar": rho_bar,
            "hubble0": units.H0}
    return particles, box, info
