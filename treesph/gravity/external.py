"""External potentials: a black hole that is not a particle of the run.

`[external] kind = "point_mass"` is Newton's -G M / r about `position`;
`"paczynski_wiita"` is Paczyński & Wiita's (1980) -G M / (r - r_s), r_s =
2 G M / c^2 (c in code units from astropy and the run's [units]), which puts
the innermost stable circular orbit at 3 r_s as in Schwarzschild's metric.
Particles closer than `accretion_radius` are removed and counted (mass and
number) in the black hole's record, which every snapshot carries as its
PartType5 particle.  Whole-array numpy: one evaluation per active set.

As a component of the step loop it adds its acceleration to the active
particles, limits their steps by the orbit about the hole, contributes its
potential energy, removes what it swallows before each step, and keeps its
record in snapshots (restarts read it back).
"""
import numpy as np

#: the black hole's particle ID in snapshots (no gas or dark matter particle gets it)
BLACK_HOLE_ID = -1


def make_external(scene):
    """The hole of `[external]`: Newtonian or Paczynski-Wiita (this module), Kerr or Tejeda-Rosswog
    (kerr_hole.py: their orbits are in the drift)."""
    if scene["external"]["kind"] == "kerr":
        from treesph.gravity.kerr_hole import KerrHole

        return KerrHole(scene)
    if scene["external"]["kind"] == "tejeda_rosswog":
        from treesph.gravity.kerr_hole import TejedaRosswogHole

        return TejedaRosswogHole(scene)
    return ExternalPotential(scene)


class ExternalPotential:
    timing = "gravity"

    def __init__(self, scene):
        ext = scene["external"]
        self.kind = ext["kind"]
        self.mass = float(ext["mass"])
        self.G = float(scene["gravity"]["G"])
        self.position = np.zeros(3)
        self.position[:len(ext["position"])] = ext["position"]
        self.accretion_radius = float(ext["accretion_radius"])
        units = scene["units"]
        from astropy.constants import c

        self.speed_of_light = float(c.cgs.value) / units["velocity_in_cm_per_s"]
        self.schwarzschild_radius = (2.0 * self.G * self.mass / self.speed_of_light ** 2
                                     if self.kind == "paczynski_wiita" else 0.0)
        #: what has fallen in: mass and particle count (restarts read them from PartType5)
        self.accreted_mass = 0.0
        self.accreted_count = 0
        orbit = scene["integrator"]["orbit"]
        #: the Wisdom-Holman split: the hole's field is in the drift (exact Kepler orbits), not in the kicks
        self.orbit_in_drift = orbit == "kepler" or (orbit == "auto" and self.kind == "point_mass")
        self.kicks = not self.orbit_in_drift
        self.orbit_factor = scene["integrator"]["kepler_orbit_factor" if self.orbit_in_drift else "orbit_factor"]

    @property
    def gm(self):
        """G times the hole's mass, including what it has swallowed."""
        return self.G * (self.mass + self.accreted_mass)

    def field(self, pos3):
        """(n, 3) accelerations and (n,) potentials at positions pos3 (n, 3)."""
        d = np.asarray(pos3, dtype=np.float64) - self.position
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        gm = self.gm          # the hole keeps what it swallows
        with np.errstate(divide="ignore", invalid="ignore"):
            # -d phi/dr = -G M / (r - r_s)^2 along d / r (point mass: r_s = 0)
            gap = r - self.schwarzschild_radius
            acc = -(gm / (gap * gap * r))[:, None] * d
            pot = -gm / gap
        return acc, pot

    def potential_energy(self, pos3, mass):
        return float(np.sum(mass * self.field(pos3)[1])) if len(mass) else 0.0

    def inside(self, pos3):
        """Mask of the particles within the accretion radius (or inside r_s, where PW is singular)."""
        d = np.asarray(pos3, dtype=np.float64) - self.position
        r2 = np.einsum("ij,ij->i", d, d)
        edge = max(self.accretion_radius, self.schwarzschild_radius)
        return r2 < edge * edge if edge > 0.0 else np.zeros(len(r2), dtype=bool)

    def record(self):
        """The black hole as snapshots store it (PartType5)."""
        return {"Coordinates": self.position.copy(), "Velocities": np.zeros(3),
                "Masses": self.mass + self.accreted_mass, "BH_Mass": self.mass + self.accreted_mass,
                "AccretedMass": self.accreted_mass, "AccretedParticles": self.accreted_count,
                "ParticleIDs": BLACK_HOLE_ID}

    # -- the component protocol --------------------------------------------------------------
    def compute(self, state, tree, active):
        if self.orbit_in_drift:
            return                    # the Kepler drift carries the hole's field
        p = state.particles
        acc, _ = self.field(p.pos[active])
        p.acc[active] += acc

    def drift(self, p, dt):
        """The Kepler drift of every particle over dt (time units): positions and mid-step velocities
        along their exact orbits about the hole (treesph/gravity/kepler.pyx)."""
        from treesph.errors import RunError
        from treesph.gravity.kepler import kepler_drift

        failed = kepler_drift(p.pos, p.vel_half, self.position, self.gm, np.full(p.n, float(dt)))
        if failed:
            raise RunError(f"the Kepler drift failed for {failed} particle(s) (one on the hole?)")

    def potential(self, p, active):
        return self.field(p.pos[active])[1]

    def energy(self, p):
        return self.potential_energy(p.pos, p.mass)

    def timestep(self, state, active):
        """The orbit about the hole, dt <= f sqrt(r^3 / G M).  As a kick, leapfrog's energy error is
        ~ (omega dt)^2 of the orbital energy, which dwarfs a star's binding energy near pericentre
        (orbit_factor, 1e-3); in the Kepler split the orbit is exact and f only bounds the split's
        error, the tidal field's change across a kick (kepler_orbit_factor)."""
        d = state.particles.pos[active] - self.position
        r3 = np.einsum("ij,ij->i", d, d) ** 1.5
        return self.orbit_factor * np.sqrt(r3 / self.gm)

    def before_step(self, state):
        """Remove the particles inside the accretion radius (collective); True if any went."""
        p = state.particles
        inside = self.inside(p.pos)
        mass, count = float(p.mass[inside].sum()), int(inside.sum())
        mass, count = state.comm.allreduce(mass), state.comm.allreduce(count)
        if count == 0:
            return False
        self.swallow(state, inside)          # every rank: what else the hole keeps of them
        self.accreted_mass += mass
        self.accreted_count += count
        if inside.any():
            p.replace(p.subset(~inside))
        return True

    def swallow(self, state, inside):
        """Record what the hole keeps of the particles `inside` besides their mass and number
        (collective: called on every rank when any rank swallows; here nothing)."""

    def snapshot_groups(self):
        return {5: self.record()}

    def restore(self, snapshot):
        if snapshot.black_hole:
            self.accreted_mass = float(snapshot.black_hole["AccretedMass"][0])
            self.accreted_count = int(snapshot.black_hole["AccretedParticles"][0])
