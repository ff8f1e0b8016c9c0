"""What a tidal-disruption run produced, from its snapshots alone.

    python analysis/tde.py OUTDIR [--out DIR]      # one run (e.g. treesph run runs/tde.toml); DIR = OUTDIR/analysis
    python analysis/tde.py --scan [--betas ...] [--polytropes 1.5 3] [--n 2000] [--ranks 2]
    python analysis/tde.py --resolution 500 1000 2000 4000
    python analysis/tde.py --relativistic [--betas 1 5] [--n 2000]

For one run: against time, the star's energies in its centre-of-mass frame
(kinetic, gravitational, thermal, total; disruption = the first snapshot where
the total turns positive, as Sponholz defines it), its central density and the
principal axes of its inertia tensor (Sponholz's plots), the self-bound remnant
and the mass bound to the hole; at the last snapshot the debris energy
distribution dM/deps against the frozen-in width Delta E = G M_bh R_* / r_t^2,
and the fallback rate Mdot(t) by two routes: each particle's radial period
(Kepler's third law from its energy about a point mass; about a Kerr or
Tejeda-Rosswog hole the geodesic's 2 pi / Omega_r from its constants of motion,
treesph.gravity.kerr_orbits.fundamental_frequencies), and the bound debris
integrated as test particles until each returns to pericentre (REBOUND's IAS15
about a point mass; the drift's own geodesic integrator about a relativistic
hole); the late-time slope of Mdot against -5/3; the periapsis advance and nodal
precession per orbit of the bound debris (the stream's precession; zero for
Newton's hole).  With --relativistic: the same encounter about Newton's hole and
Kerr holes of spin 0 and 0.9 (prograde, retrograde) at beta = 1 and 5.  With --scan: Delta M / M against beta for each polytrope
(n = 1.5 and n = 3 structures, GRR13's grids unless --betas) from the
self-bound remnant, each run followed until the remnant has converged
(scan_point), against Guillochon & Ramirez-Ruiz (2013)'s fits and critical
beta 0.9 and 1.85 and Mainetti et al. (2017)'s 0.92 and 2.01; both structures
evolve with gamma = 5/3 gas, as theirs (tde_scan.json, .png).
With --resolution: Delta M / M and the dM/deps width at beta = 1 against N and
wall time (tde_resolution.json, .png).  Writes tde.json and tde.png (or tde_scan.*), in days,
R_sun, erg, g/cm^3 and M_sun/yr (with the Eddington rate) when the scene has physical units;
--docs also writes the result to docs/validation/tde.md (the section of the mode run).
"""
import argparse
import json
import os
import pathlib
import time

import numpy as np

from treesph.io import load
from treesph.io.snapshot import series
from treesph.scenes import tde

ROOT = pathlib.Path(__file__).resolve().parents[1]


def star_state(snap):
    """Energies of the gas in its own centre-of-mass frame, central density, inertia axes."""
    g = snap.raw
    m, x, v, u, phi = (np.asarray(g[k], dtype=np.float64)
                       for k in ("Masses", "Coordinates", "Velocities", "InternalEnergy", "Potential"))
    bound, xc, vc = tde.remnant(snap)
    sel = bound if bound.sum() > 0.01 * len(m) else np.ones(len(m), dtype=bool)
    xc = np.sum(m[sel, None] * x[sel], axis=0) / m[sel].sum()
    vc = np.sum(m[sel, None] * v[sel], axis=0) / m[sel].sum()
    kinetic = 0.5 * np.sum(m * np.einsum("ij,ij->i", v - vc, v - vc))
    grav = 0.5 * np.sum(m * phi)
    thermal = np.sum(m * u)
    d = x[sel] - xc
    inertia = np.einsum("n,ni,nj->ij", m[sel], d, d) / m[sel].sum()
    axes = np.sqrt(np.sort(np.linalg.eigvalsh(inertia))[::-1])
    rho = np.sort(np.asarray(g["Density"]))[::-1]
    eps = tde.orbital_energies(snap)
    return {"t": float(snap.header["Time"]), "kinetic": kinetic, "gravitational": grav, "thermal": thermal,
            "total": kinetic + grav + thermal, "central_density": float(np.mean(rho[:max(1, len(rho) // 100)])),
            "axes": axes.tolist(), "remnant_fraction": float(m[bound].sum() / m.sum()),
            "bound_to_hole": float(m[eps < 0].sum() / m.sum()),
            "accreted": float(np.asarray(snap.black_hole["AccretedMass"]).ravel()[0])}


def rebound_returns(snap, samples=200):
    """Times at which REBOUND (IAS15) brings each bound debris particle of `snap` back to
    pericentre: the first sign change of r . v from - to + (apocentre passed), one small
    simulation per particle (a shared one would step everyone at the smallest pericentre's
    pace), sampled on a geometric grid to 1.5x the particle's Keplerian return time."""
    import rebound

    g = snap.raw
    bh = snap.black_hole
    GM = float(np.asarray(bh["BH_Mass"]).ravel()[0]) * snap.scene["gravity"]["G"]
    x0 = np.asarray(bh["Coordinates"]).reshape(3)
    eps = tde.orbital_energies(snap)
    idx = np.flatnonzero(eps < 0)
    returned = np.full(len(idx), np.nan)
    t0 = float(snap.header["Time"])
    for k, i in enumerate(idx):
        r, v = g["Coordinates"][i] - x0, g["Velocities"][i]
        period = 2.0 * np.pi * GM * (-2.0 * eps[i]) ** -1.5
        sim = rebound.Simulation()
        sim.integrator = "ias15"
        sim.add(m=GM)
        sim.add(m=0.0, x=r[0], y=r[1], z=r[2], vx=v[0], vy=v[1], vz=v[2])
        q = sim.particles[1]
        previous, t_prev, apocentre = float(np.dot(r, v)), 0.0, float(np.dot(r, v)) < 0
        for t in np.geomspace(1e-3 * period, 1.5 * period, samples):
            sim.integrate(t, exact_finish_time=1)
            now = q.x * q.vx + q.y * q.vy + q.z * q.vz
            if not apocentre and now < 0:
                apocentre = True
            elif apocentre and previous < 0 <= now:
                returned[k] = t0 + t_prev + previous / (previous - now) * (t - t_prev)
                break
            previous, t_prev = now, t
    return returned, idx


def geodesic_returns(snap, period, samples=200):
    """As rebound_returns, about a Kerr or Tejeda-Rosswog hole: bound debris particles (at most
    `samples`, evenly spaced in index; `period` the radial periods of tde.debris_orbits, nan for
    the unbound) followed along their own orbits by the drift's integrator
    (kerr_orbits.next_crossing) until each is back at periapsis (apoapsis passed first).
    Returns (times, indices of those particles)."""
    from treesph.gravity import kerr_orbits
    from treesph.gravity.external import make_external

    hole = make_external(snap.scene)
    g = snap.raw
    idx = np.flatnonzero(np.isfinite(period))
    idx = idx[np.unique(np.linspace(0, len(idx) - 1, min(samples, len(idx))).astype(int))] if len(idx) else idx
    x, v = hole.to_hole(np.asarray(g["Coordinates"])[idx], np.asarray(g["Velocities"])[idx])
    mom = hole.momentum(x, v)
    time = hole.gm / hole.c ** 3                      # G M / c^3 in code time
    returned = np.full(len(idx), np.nan)
    for k in range(len(idx)):
        try:
            took = kerr_orbits.next_crossing(x[k], mom[k], hole.spin, "periapsis", model=hole.flow_model,
                                             max_time=1.5 * period[idx[k]] / time)[0]
        except ValueError:            # plunged, or not back within 1.5 periods
            continue
        returned[k] = float(snap.header["Time"]) + took * time
    return returned, idx


def energy_error(snap):
    """(E - E0) / |E0| of a snapshot: kinetic + thermal + self-gravity + the hole's potential against the
    energy of t = 0 the run recorded in its header (the star's binding energy dominates E0)."""
    from treesph.gravity.external import ExternalPotential

    g = snap.raw
    m, v, u, phi = (np.asarray(g[k], dtype=np.float64) for k in ("Masses", "Velocities", "InternalEnergy", "Potential"))
    if snap.scene["external"]["kind"] in tde.RELATIVISTIC:
        # about a relativistic hole the orbital part is each particle's conserved c^2 (E - 1) (or H),
        # and what fell in keeps the energy it took with it
        e = np.sum(m * (tde.orbital_energies(snap) + u)) + 0.5 * np.sum(m * phi) + \
            float(np.asarray(snap.black_hole["AccretedEnergy"]).ravel()[0])
    else:
        hole = ExternalPotential(snap.scene)
        hole.accreted_mass = float(np.asarray(snap.black_hole["AccretedMass"]).ravel()[0])
        e = np.sum(m * (0.5 * np.einsum("ij,ij->i", v, v) + u)) + 0.5 * np.sum(m * phi) + \
            hole.potential_energy(np.asarray(g["Coordinates"]), m)
    e0 = float(snap.header["treesph_reference_energy"])
    return float((e - e0) / abs(e0))


def step_lengths(snap):
    """The fraction of the particles on each step length at a snapshot (the steps opened at that
    output, StepEnd - StepBegin ticks)."""
    g = snap.raw
    dt = (np.asarray(g["StepEnd"]) - np.asarray(g["StepBegin"])) * float(snap.header["treesph_tick"])
    values, counts = np.unique(dt, return_counts=True)
    return {f"{v:.3g}": c / len(dt) for v, c in zip(values, counts)}


def one_run(outdir, out):
    snaps = series(outdir)        # one path per snapshot, single or multi-file
    if not snaps:
        raise SystemExit(f"no snapshots in {outdir}")
    first = load(snaps[0])
    scene = first.scene
    ic = scene["initial_conditions"]
    G, M_bh = scene["gravity"]["G"], scene["external"]["mass"]
    r_t = ic["star_radius"] * (M_bh / ic["star_mass"]) ** (1.0 / 3.0)
    _, _, t_peri = tde.orbit_state(G * M_bh, r_t / ic["beta"], ic["eccentricity"], ic["start_distance"] * r_t)
    states, errors, bins = [], [], []
    for path in snaps:                     # one read of each snapshot
        snap = load(path)
        states.append(star_state(snap))
        errors.append(energy_error(snap))
        if t_peri - 2.0 <= states[-1]["t"] <= t_peri + 4.0:    # through pericentre
            bins.append({"t": states[-1]["t"], "steps": step_lengths(snap)})
    disrupted = next((s["t"] for s in states if s["total"] > 0), None)
    last = load(snaps[-1])
    eps, period, apsidal, nodal = tde.debris_orbits(last)
    m = np.asarray(last.raw["Masses"])
    dE = G * M_bh * ic["star_radius"] / r_t ** 2
    spread = float(np.std(eps))
    # fallback: each bound particle's radial period (Kepler's third law from its energy about a point
    # mass, the geodesic's 2 pi / Omega_r about a Kerr hole), counted from pericentre
    t_kep, mdot_kep = tde.fallback_rate(period, m)
    late = t_kep > 3 * t_kep[np.argmax(mdot_kep)]
    slope = float(np.polyfit(np.log(t_kep[late & (mdot_kep > 0)]), np.log(mdot_kep[late & (mdot_kep > 0)]), 1)[0]) \
        if np.count_nonzero(late & (mdot_kep > 0)) > 3 else float("nan")
    # the bound debris as test particles, their actual returns to pericentre: by REBOUND about a
    # point mass, by the drift's own integrator about a relativistic hole
    relativistic = scene["external"]["kind"] in tde.RELATIVISTIC
    t0 = time.perf_counter()
    returned, idx = geodesic_returns(last, period) if relativistic else rebound_returns(last)
    wall_reb = time.perf_counter() - t0
    predicted = t_peri + period[idx]
    ok = np.isfinite(returned)
    agreement = float(np.median(np.abs((returned[ok] - t_peri) / (predicted[ok] - t_peri) - 1.0))) if ok.any() \
        else float("nan")
    bound = np.isfinite(period)
    precession = {k: float(np.degrees(np.median(angle[bound]))) if bound.any() else float("nan")
                  for k, angle in (("apsidal_precession_deg", apsidal), ("nodal_precession_deg", nodal))}
    result = {"run": str(outdir), "beta": ic["beta"], "n": ic["polytropic_index"], "particles": len(m),
              "pericentre_time": t_peri, "disruption_time": disrupted, "states": states,
              "mass_lost": 1.0 - states[-1]["remnant_fraction"], "bound_to_hole": states[-1]["bound_to_hole"],
              "energy_spread": spread, "frozen_in_spread": dE, "spread_over_frozen_in": spread / dE,
              "fallback_slope": slope, "rebound_returned": int(ok.sum()), "rebound_bound": int(len(idx)),
              "rebound_vs_kepler_median": agreement, "wall_rebound_s": wall_reb,
              "returns_by": "the geodesic integrator" if relativistic else "REBOUND", **precession,
              "energy_error": errors[-1],
              "scene": {"beta": ic["beta"], "n": ic["polytropic_index"], "gamma": scene["hydro"]["gamma"],
                        "hole": M_bh, "star_mass": ic["star_mass"], "star_radius": ic["star_radius"]}}
    result["bins"] = bins
    result["max_energy_error"] = max(abs(e) for e in errors)
    result["steps"] = int(last.header["treesph_step"])
    history = [(s["t"], s["remnant_fraction"]) for s in states]
    final, change, converged = tde.remnant_convergence(history, float(np.sqrt(ic["star_radius"] ** 3 / (G * ic["star_mass"]))))
    result.update(remnant_history=history, remnant_change=change, remnant_converged=converged)
    print(f"{outdir}: beta = {ic['beta']}, n = {ic['polytropic_index']}, {len(m)} particles, pericentre at "
          f"t = {t_peri:.3g}; disrupted (E > 0) at t = {disrupted}; Delta M / M = {result['mass_lost']:.3f}, bound to "
          f"the hole {result['bound_to_hole']:.3f}; dM/deps width (std) {spread:.3g} = {spread / dE:.2f} Delta E; "
          f"fallback slope {slope:.2f} (-5/3); {result['returns_by']}'s returns of {ok.sum()}/{len(idx)} bound "
          f"particles agree with their radial periods to {agreement:.2e} (median) in {wall_reb:.1f} s; periapsis "
          f"advance per orbit {precession['apsidal_precession_deg']:.3g} deg, nodal precession "
          f"{precession['nodal_precession_deg']:.3g} deg (medians of the bound debris)", flush=True)
    units = ChartUnits(scene)
    peak = int(np.argmax(mdot_kep))
    result.update(fallback_peak_time=float(t_kep[peak]), fallback_peak_rate=float(mdot_kep[peak]))
    if units.physical:        # (a scene in code units has no days or solar masses to give)
        result.update(fallback_peak_days=float(t_kep[peak] * units.scale("days")),
                      fallback_peak_msun_per_yr=float(mdot_kep[peak] * units.scale("rate")),
                      eddington_msun_per_yr=units.eddington_rate(M_bh))
    if units.physical:
        print(f"fallback peak {result['fallback_peak_msun_per_yr']:.3g} M_sun/yr at {result['fallback_peak_days']:.3g} d "
              f"after pericentre: {result['fallback_peak_msun_per_yr'] / result['eddington_msun_per_yr']:.3g} times the "
              f"Eddington rate ({result['eddington_msun_per_yr']:.3g} M_sun/yr, radiative efficiency {EFFICIENCY})")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "tde.json"), "w") as f:
        json.dump(result, f, indent=1, default=float)
    png = os.path.join(out, "tde.png")
    chart(result, states, units, eps / dE, m, (t_kep, mdot_kep), (returned[ok], m[idx][ok]), png)
    print(f"chart: {png}")
    return result


#: the radiative efficiency of the Eddington accretion rate marked on the fallback chart
EFFICIENCY = 0.1


class ChartUnits:
    """The scene's code units as the units a chart is read in: days (hours for a short run), R_sun,
    erg, g/cm^3, M_sun and M_sun/yr when the scene has physical units, code units otherwise."""

    def __init__(self, scene):
        from astropy import units as u

        from treesph.io.snapshot import physical_units

        self.physical = physical_units(scene)
        values = scene.get("units", {})
        length = float(values.get("length_in_cm", 1.0)) * u.cm
        mass = float(values.get("mass_in_g", 1.0)) * u.g
        velocity = float(values.get("velocity_in_cm_per_s", 1.0)) * u.cm / u.s
        #: quantity -> (code value in the chart's unit, the unit's label)
        self._units = {
            "days": ((length / velocity).to(u.day).value, "[d]"),
            "length": (length.to(u.R_sun).value, "[R$_\\odot$]"),
            "energy": ((mass * velocity ** 2).to(u.erg).value, "[erg]"),
            "density": ((mass / length ** 3).to(u.g / u.cm ** 3).value, "[g cm$^{-3}$]"),
            "rate": ((mass / (length / velocity)).to(u.M_sun / u.yr).value, "[M$_\\odot$ yr$^{-1}$]"),
            "mass": (mass.to(u.M_sun).value, "[M$_\\odot$]"),
        }

    def scale(self, quantity):
        """What one code unit of `quantity` is in the chart's unit (1 in code units)."""
        return self._units[quantity][0] if self.physical else 1.0

    def label(self, quantity):
        return self._units[quantity][1] if self.physical else "[code units]"

    def eddington_rate(self, hole_mass):
        """L_Edd / (efficiency c^2) of a hole of `hole_mass` code masses, in M_sun/yr (nan in code units):
        L_Edd = 4 pi G M m_p c / sigma_T, electron scattering of ionised hydrogen."""
        if not self.physical:
            return float("nan")
        from astropy import constants as const
        from astropy import units as u

        M = hole_mass * self.scale("mass") * u.M_sun
        luminosity = 4.0 * np.pi * const.G * M * const.m_p * const.c / const.sigma_T
        return float((luminosity / (EFFICIENCY * const.c ** 2)).to(u.M_sun / u.yr).value)

    def time_axis(self, t_end):
        """(scale from code time, label) for the time axis of a run ending at `t_end`."""
        if not self.physical:
            return 1.0, "time [code units]"
        if t_end * self.scale("days") < 2.0:
            return self.scale("days") * 24.0, "time [h]"
        return self.scale("days"), "time [d]"


def chart(result, states, units, energy_over_spread, mass, kepler, returns, png):
    """The run's six panels in the scene's physical units: the star's energies, central density and
    principal axes against time, the mass kept and lost, the debris energies and the fallback rate
    with t^-5/3 and the Eddington rate; pericentre marked on every time axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s["t"] for s in states])
    t_scale, t_label = units.time_axis(t[-1])
    tt, peri = t * t_scale, result["pericentre_time"] * t_scale
    fig, ax = plt.subplots(2, 3, figsize=(15, 8.5))

    def pericentre(a):
        a.axvline(peri, color="k", ls=":", lw=0.8)
        a.text(peri, 0.98, " pericentre", transform=a.get_xaxis_transform(), fontsize=7, va="top")
        a.set_xlabel(t_label)
        a.grid(alpha=0.3)

    energy = units.scale("energy")
    for key in ("kinetic", "gravitational", "thermal", "total"):
        ax[0, 0].plot(tt, np.array([s[key] for s in states]) * energy, label=key)
    ax[0, 0].axhline(0.0, color="0.5", lw=0.6)
    ax[0, 0].set_ylabel(f"energy {units.label('energy')}")
    ax[0, 0].set_title("the star's energies in its centre-of-mass frame\n(disrupted when the total turns positive)",
                       fontsize=9)
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].semilogy(tt, np.array([s["central_density"] for s in states]) * units.scale("density"))
    ax[0, 1].set_ylabel(f"central density {units.label('density')}")
    ax[0, 1].set_title("central density (mean of the densest 1%)", fontsize=9)
    axes = np.array([s["axes"] for s in states]) * units.scale("length")
    for k in range(3):
        ax[0, 2].semilogy(tt, axes[:, k], label=f"axis {k + 1}")
    ax[0, 2].set_ylabel(f"principal axis (rms) {units.label('length')}")
    ax[0, 2].set_title("principal axes of the self-bound part's inertia", fontsize=9)
    ax[0, 2].legend(fontsize=8)
    ax[1, 0].plot(tt, [1.0 - s["remnant_fraction"] for s in states], label="ΔM/M (not self-bound)")
    ax[1, 0].plot(tt, [s["bound_to_hole"] for s in states], label="bound to the hole")
    ax[1, 0].set_ylim(0.0, 1.0)
    ax[1, 0].set_ylabel("fraction of the star's mass")
    ax[1, 0].set_title("mass lost by the star and mass bound to the hole", fontsize=9)
    ax[1, 0].legend(fontsize=8)
    for a in (ax[0, 0], ax[0, 1], ax[0, 2], ax[1, 0]):
        pericentre(a)
    # dM/d(eps / Delta E) of all the gas (remnant and debris), in solar masses
    counts, edges = np.histogram(energy_over_spread, bins=60, weights=mass)
    ax[1, 1].stairs(counts / np.diff(edges) * units.scale("mass"), edges)
    for x in (-1.0, 1.0):
        ax[1, 1].axvline(x, color="k", ls=":", lw=0.8)
    ax[1, 1].set_xlabel("specific orbital energy ε / ΔE,  ΔE = G M$_{bh}$ R$_*$ / r$_t^2$ (frozen-in spread)")
    ax[1, 1].set_ylabel(f"dM / d(ε/ΔE) {units.label('mass')}")
    ax[1, 1].set_title("debris energies at the last snapshot (dotted: ±ΔE)", fontsize=9)
    ax[1, 1].grid(alpha=0.3)
    # the fallback rate, days after pericentre; empty bins are left out, not drawn to the axis' bottom
    t_kep, mdot_kep = kepler
    days, rate = t_kep * units.scale("days"), mdot_kep * units.scale("rate")
    filled = rate > 0
    ax[1, 2].loglog(days[filled], rate[filled], label="Kepler's third law from dM/dε")
    back, back_mass = returns
    if back.size > 1:
        since = back - result["pericentre_time"]
        edges = np.geomspace(since.min(), since.max(), 41)
        counts, _ = np.histogram(since, bins=edges, weights=back_mass)
        centres = np.sqrt(edges[1:] * edges[:-1]) * units.scale("days")
        returned_rate = counts / np.diff(edges) * units.scale("rate")
        ax[1, 2].loglog(centres[counts > 0], returned_rate[counts > 0], "o", ms=3,
                        label=f"{result['returns_by']}: returns to pericentre")
    late = filled & (t_kep > 3.0 * t_kep[np.argmax(mdot_kep)])
    if late.any():
        first = np.flatnonzero(late)[0]
        ax[1, 2].loglog(days[late], rate[first] * (days[late] / days[first]) ** (-5.0 / 3.0), "k--", lw=0.8,
                        label="t$^{-5/3}$")
    if units.physical:
        ax[1, 2].axhline(result["eddington_msun_per_yr"], color="C3", ls="-.", lw=0.8,
                         label=f"Eddington rate (η = {EFFICIENCY})")
    ax[1, 2].set_xlabel(f"time since pericentre {units.label('days')}")
    ax[1, 2].set_ylabel(f"fallback rate {units.label('rate')}")
    ax[1, 2].set_title("fallback rate of the bound debris", fontsize=9)
    ax[1, 2].legend(fontsize=8)
    ax[1, 2].grid(alpha=0.3, which="both")
    ic = result["scene"]
    mass, length = units.scale("mass"), units.scale("length")
    sizes = (f"M$_{{bh}}$ = {ic['hole'] * mass:.3g} M$_\\odot$, M$_*$ = {ic['star_mass'] * mass:.3g} M$_\\odot$, "
             f"R$_*$ = {ic['star_radius'] * length:.3g} R$_\\odot$" if units.physical else
             f"M$_{{bh}}$ = {ic['hole']:.3g}, M$_*$ = {ic['star_mass']:.3g}, R$_*$ = {ic['star_radius']:.3g} (code units)")
    fig.suptitle(f"tidal disruption: β = {ic['beta']:g}, polytrope n = {ic['n']:g}, γ = {ic['gamma']:.4g}, "
                 f"{result['particles']} particles; {sizes}  —  {result['run']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


#: what a finished run in `out` must share with the requested one to be reused
REUSE_SECTIONS = ("initial_conditions", "physics", "hydro", "viscosity", "gravity", "integrator", "external")


def reusable(outdir, final, sets):
    """True if `final` exists and its run was made with the scene `sets` asks for now (the same star,
    relaxation and physics): a run made before a change of the code's defaults is run again."""
    from treesph.config import load_scene

    if not final.exists():
        return False
    want = load_scene(ROOT / "runs" / "tde.toml", sets=sets)
    have = load(outdir / "snapshot_0000.hdf5").scene
    for section in REUSE_SECTIONS:
        a, b = dict(want.get(section, {})), dict(have.get(section, {}))
        for table in (a, b):
            table.pop("star_cache", None)
            table.pop("softening", None)          # resolved from softening_per_h when the run starts
        if a != b:
            return False
    return True


#: Guillochon & Ramirez-Ruiz (2013)'s fits of Delta M / M(beta), their appendix: exp[(A + B beta + C beta^2) /
#: (1 + D beta + E beta^2)] for the gamma = 5/3 (n = 1.5) and gamma = 4/3 (n = 3) structures, valid up to their
#: critical beta_d (1 above it; the 5/3 denominator has a pole at beta ~ 0.97), from their smallest simulated
#: beta (0.5 and 0.6; the 4/3 denominator has another pole at 0.54)
GRR13_FITS = {1.5: ((3.1647, -6.3777, 3.1797), (-3.4137, 2.4616), 0.9, 0.5),
              3.0: ((12.996, -31.149, 12.865), (-5.3232, 6.4262), 1.85, 0.6)}
#: Mainetti et al. (2017)'s critical beta (GIZMO, the self-bound mass converged in time)
MAINETTI_BETA_D = {1.5: 0.92, 3.0: 2.01}
#: a scan run goes at least this long after pericentre (ten time units to part the debris, then one
#: convergence window), then CONVERGENCE_WINDOW t_dyn more at a time until the remnant has converged
#: (tde.remnant_convergence), at most SCAN_MAX_AFTER after pericentre
SCAN_MIN_AFTER, SCAN_MAX_AFTER = 10.0 + tde.CONVERGENCE_WINDOW, 50.0
#: the remnant counts as gone (the star fully disrupted) below this fraction of the star's mass
GONE = 0.01
#: issue 14's grids, GRR13's own
SCAN_BETAS = {1.5: [0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 1.0, 1.5],
              3.0: [1.0, 1.2, 1.4, 1.6, 1.8, 1.85, 2.0, 2.5]}


def grr13_mass_lost(index, beta):
    """Delta M / M of Guillochon & Ramirez-Ruiz (2013)'s fit for structure `index` (1.5 or 3) at beta."""
    (a, b, c), (d, e), beta_d, _ = GRR13_FITS[index]
    beta = np.asarray(beta, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        fit = np.exp((a + b * beta + c * beta ** 2) / (1.0 + d * beta + e * beta ** 2))
    return np.where(beta >= beta_d, 1.0, np.minimum(fit, 1.0))


def beta_at(points, level):
    """The smallest beta where Delta M / M, interpolated linearly in beta between (beta, Delta M / M) points,
    reaches `level`; None if no point does, or the first point already does."""
    points = sorted(points)
    for (b0, m0), (b1, m1) in zip(points, points[1:]):
        if m1 >= level > m0:
            return b0 + (level - m0) * (b1 - b0) / (m1 - m0)
    return None


def grr13_beta_at(index, level):
    """Where Guillochon & Ramirez-Ruiz's fit reaches `level` (below their beta_d it rises monotonically)."""
    _, _, beta_d, smallest = GRR13_FITS[index]
    grid = np.linspace(smallest, beta_d, 20001)
    return float(grid[np.argmax(grr13_mass_lost(index, grid) >= level)])


#: besides full disruption (1 - GONE), the beta where Delta M / M = 0.9: GRR13's fit reaches it just below
#: their beta_d, and a finite resolution's leftover clump does not keep a run from it
LEVEL = 0.9


def _tde_run(ranks, sets, outdir, restart=None):
    """One `treesph run` of runs/tde.toml (or a restart of its last snapshot) on `ranks` ranks, quiet."""
    import subprocess
    import sys

    launch = [sys.executable] if ranks == 1 else ["mpiexec", "-n", str(ranks), sys.executable]
    source = ["--restart", str(restart)] if restart else [str(ROOT / "runs" / "tde.toml"), "--out", str(outdir),
                                                          "--overwrite"]
    subprocess.run(launch + ["-m", "treesph", "run", *source, "--quiet"] + [a for k in sets for a in ("--set", k)],
                   cwd=ROOT, check=True)


def scan_point(index, beta, n, out, ranks=1):
    """One encounter of the scan followed until its self-bound remnant has converged: run to SCAN_MIN_AFTER
    after pericentre, then restarted CONVERGENCE_WINDOW t_dyn further at a time until the remnant's mass
    changes by less than CONVERGENCE_CHANGE of the star's per window (or SCAN_MAX_AFTER); a finished point
    of the same scene in `out` is reused (scan_point.json).  Also the retired 2% core criterion ten time
    units after pericentre, for comparison."""
    r_t = 100.0
    t_peri = tde.orbit_state(1e6, r_t / beta, 1.0, 3.0 * r_t)[2]
    t_dyn = 1.0                  # sqrt(R^3 / G M) of the 1 R_sun, 1 M_sun star with G = 1
    # absolute: the runs are launched from the repository's root
    outdir = pathlib.Path(out).resolve() / f"scan_n{index}_b{beta}_N{n}"
    record = outdir / "scan_point.json"
    sets = [f"initial_conditions.polytropic_index={index}", f"hydro.gamma={5.0 / 3.0!r}",
            f"initial_conditions.beta={beta}", f"initial_conditions.n_particles={n}", "run.output_interval=1.0"]
    if record.exists():
        if reusable(outdir, outdir / "snapshot_0000.hdf5", sets):
            return json.loads(record.read_text())
        record.unlink()         # made with another scene: an interrupted rerun must not find it
    t0 = time.perf_counter()
    end = float(np.ceil(t_peri + SCAN_MIN_AFTER))
    _tde_run(ranks, sets + [f"run.end_time={end}"], outdir)
    history = []
    while True:
        history += tde.remnant_history(outdir, after=history[-1][0] if history else None)
        final, change, converged = tde.remnant_convergence(history, t_dyn)
        if converged or final < GONE or end >= t_peri + SCAN_MAX_AFTER:
            break
        end += tde.CONVERGENCE_WINDOW * t_dyn
        _tde_run(ranks, [f"run.end_time={end}"], outdir, restart=series(outdir)[-1])
    wall = time.perf_counter() - t0
    snaps = series(outdir)
    initial = np.asarray(load(snaps[0]).raw["Density"])
    rho_c = float(np.mean(np.sort(initial)[::-1][:10]))
    # the history has one entry per snapshot, in their order
    at = snaps[int(np.argmin([abs(t - (t_peri + 10.0)) for t, _ in history]))]
    core, core_bound, peak = tde.surviving_core(load(at), rho_c)
    row = {"n": index, "beta": beta, "particles": n, "ranks": ranks, "pericentre_time": t_peri,
           "mass_lost": 1.0 - final, "change": change, "converged": bool(converged), "gone": bool(final < GONE),
           "t_end": history[-1][0], "history": history, "core_mass_lost": 1.0 - core_bound if core else 1.0,
           "core": bool(core), "core_peak_density": peak, "grr13": float(grr13_mass_lost(index, beta)),
           "wall_s": wall}
    record.write_text(json.dumps(row, indent=1))
    return row


def trend(row):
    """A scan point's remnant at its run's end: converged, gone, or its change over the last window."""
    if row["converged"] or row["gone"]:
        return "converged" if row["converged"] else "gone"
    return "no window" if row["change"] is None else f"{row['change']:+.3f}"


def scan(betas, polytropes, n, out, ranks=1):
    """Delta M / M(beta) for each structure (gamma = 5/3 gas for both, as Guillochon & Ramirez-Ruiz 2013),
    each point followed in time to convergence (scan_point); the critical beta per structure."""
    rows, critical = [], {}
    for index in polytropes:
        for beta in betas[index] if isinstance(betas, dict) else betas:
            row = scan_point(index, beta, n, out, ranks)
            rows.append(row)
            print(f"n = {index}, beta = {beta}: Delta M / M = {row['mass_lost']:.3f} at t = {row['t_end']:.4g} "
                  f"(change over the last 10 t_dyn: {trend(row)}); GRR13's fit {row['grr13']:.3f}; the 2% core criterion {row['core_mass_lost']:.3f} "
                  f"({row['wall_s']:.0f} s)", flush=True)
        points = [(r["beta"], r["mass_lost"]) for r in rows if r["n"] == index]
        critical[index] = {"full": beta_at(points, 1.0 - GONE), "level": beta_at(points, LEVEL),
                           "grr13_level": grr13_beta_at(index, LEVEL)}
    print(f"critical beta (Delta M / M reaches {1 - GONE:g}, and {LEVEL:g} against GRR13's fit): {critical}  "
          f"(Guillochon & Ramirez-Ruiz 2013: { {k: v[2] for k, v in GRR13_FITS.items()} }; Mainetti et al. 2017: "
          f"{MAINETTI_BETA_D})", flush=True)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "tde_scan.json"), "w") as f:
        json.dump({"rows": rows, "critical_beta": {str(k): v for k, v in critical.items()}}, f, indent=1)
    return rows, critical


def scan_chart(rows, critical, png):
    """Delta M / M against beta per structure, with GRR13's fits and both papers' critical beta."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    indices = sorted({r["n"] for r in rows})
    fig, axes = plt.subplots(1, len(indices), figsize=(5.2 * len(indices), 4.0), squeeze=False)
    for ax, index in zip(axes[0], indices):
        mine = sorted((r for r in rows if r["n"] == index), key=lambda r: r["beta"])
        b = np.array([r["beta"] for r in mine])
        grid = np.linspace(max(min(b.min(), 0.5), GRR13_FITS[index][3]), b.max() * 1.05, 300)
        ax.plot(grid, grr13_mass_lost(index, grid), "k-", lw=1, label="Guillochon & Ramirez-Ruiz (2013) fit")
        done = np.array([r["converged"] or r["gone"] for r in mine])
        m = np.array([r["mass_lost"] for r in mine])
        ax.plot(b[done], m[done], "o", color="C0", label="treesph, converged")
        if (~done).any():
            ax.plot(b[~done], m[~done], "o", mfc="none", color="C0", label="treesph, still changing (lower bound)")
        ax.plot(b, [r["core_mass_lost"] for r in mine], "x", color="C3", ms=5, label="2% core criterion (retired)")
        ax.axvline(MAINETTI_BETA_D[index], color="C2", ls=":", label=f"Mainetti et al. (2017) β_d = "
                   f"{MAINETTI_BETA_D[index]}")
        if critical.get(index, {}).get("full"):
            ax.axvline(critical[index]["full"], color="C0", ls="--", label=f"treesph β_d = {critical[index]['full']:.2f}")
        if critical.get(index, {}).get("level"):
            ax.plot([critical[index]["level"]], [LEVEL], "s", color="C0", mfc="none", ms=9,
                    label=f"treesph ΔM/M = {LEVEL:g} at β = {critical[index]['level']:.2f}")
            ax.plot([critical[index]["grr13_level"]], [LEVEL], "s", color="k", mfc="none", ms=9,
                    label=f"GRR13 fit: at β = {critical[index]['grr13_level']:.2f}")
        ax.set_xlabel("penetration factor β")
        ax.set_ylabel("ΔM/M")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"n = {index} polytrope, γ = 5/3 gas, N = {mine[0]['particles']:,}")
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


#: the holes of the relativistic comparison (issue 15): (label, the scene's --set lines)
HOLES = (("Newton", ['external.kind="point_mass"']),
         ("Kerr a = 0", ['external.kind="kerr"', "external.spin=0.0"]),
         ("Kerr a = 0.9 prograde", ['external.kind="kerr"', "external.spin=0.9", "initial_conditions.inclination_deg=0.0"]),
         ("Kerr a = 0.9 retrograde", ['external.kind="kerr"', "external.spin=0.9",
                                      "initial_conditions.inclination_deg=180.0"]))


#: Sponholz's case: a 1 M_sun star grazing a 1e8 M_sun hole (r_t = 2.19 G M / c^2) on a parabolic
#: prograde orbit; about a = 0 or retrograde the encounter is refused (the star would plunge whole)
SPONHOLZ = (("Sponholz: 10⁸ M☉, a = 0.9 prograde", ['external.kind="kerr"', "external.mass=1e8", "external.spin=0.9",
                                                  "external.accretion_radius=0"]),
            ("Sponholz: 10⁸ M☉, a = 0.99 prograde", ['external.kind="kerr"', "external.mass=1e8", "external.spin=0.99",
                                                   "external.accretion_radius=0"]))


def relativistic_runs(betas, n, out):
    """Run (or reuse) the encounters of runs/tde.toml about each hole of HOLES at each beta and
    Sponholz's two (beta = 1), to 10 time units after pericentre.  Returns [(label, beta, outdir,
    final snapshot, wall s)]."""
    from treesph.simulation import Simulation

    done = []
    cases = [(beta, k, label, hole) for beta in betas for k, (label, hole) in enumerate(HOLES)]
    cases += [(1.0, len(HOLES) + k, label, hole) for k, (label, hole) in enumerate(SPONHOLZ)]
    for beta, k, label, hole in cases:
        mass = 1e8 if "external.mass=1e8" in hole else 1e6
        r_t = 100.0 * (mass / 1e6) ** (1.0 / 3.0)
        t_peri = tde.orbit_state(mass, r_t / beta, 1.0, 3.0 * r_t)[2]
        end = float(np.ceil(t_peri + 10.0))
        outdir = pathlib.Path(out) / f"relativistic_b{beta}_{k}"
        final = outdir / f"snapshot_{int(end):04d}.hdf5"
        record = outdir / "wall_seconds.txt"
        sets = [f"initial_conditions.beta={beta}", f"initial_conditions.n_particles={n}", f"run.end_time={end}",
                "run.output_interval=1.0", f"initial_conditions.star_cache={pathlib.Path(out) / 'stars'}", *hole]
        if not reusable(outdir, final, sets):
            t0 = time.perf_counter()
            Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True, overwrite=True, sets=sets,
                                  run={"output_dir": str(outdir)}).run()
            record.write_text(f"{time.perf_counter() - t0:.3f}\n")
        wall = float(record.read_text()) if record.exists() else float("nan")
        print(f"{label}, beta = {beta}: {outdir} ({wall:.0f} s)", flush=True)
        done.append((label, beta, outdir, final, wall))
    return done


def parabolic_precession(scene, beta):
    """The periapsis advance per orbit (deg) of the star's own orbit, r_p = r_t / beta, taken as the
    e -> 1 limit of the bound geodesic (e = 0.9999) through kerr_orbits.fundamental_frequencies;
    0 about Newton's hole."""
    from treesph.gravity import kerr_orbits
    from treesph.gravity.external import make_external

    if scene["external"]["kind"] != "kerr":
        return 0.0
    hole = make_external(scene)
    ic = scene["initial_conditions"]
    r_p = ic["star_radius"] * (scene["external"]["mass"] / ic["star_mass"]) ** (1.0 / 3.0) / beta / hole.length
    e = 0.9999
    E, Lz, Q = kerr_orbits.bound_orbit_constants(r_p * (1.0 + e), e, ic["inclination_deg"], hole.spin)
    Or, _, Op = kerr_orbits.fundamental_frequencies(E, Lz, Q, hole.spin)
    return float(np.degrees(2.0 * np.pi * (abs(Op[0]) / Or[0] - 1.0)))


def relativistic(betas, n, out):
    """The encounter of runs/tde.toml about each hole of HOLES at each beta: one_run's measurements
    of each (its chart in the run's analysis/), a table, and the debris' column density at the end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from astropy import units as u
    from treesph.render.image import make_image

    runs = relativistic_runs(betas, n, out)
    rows = []
    across = len(HOLES)
    down = -(-len(runs) // across)
    fig, axes = plt.subplots(down, across, figsize=(3.2 * across, 3.2 * down), squeeze=False)
    for ax in axes.ravel()[len(runs):]:
        ax.set_visible(False)
    for (label, beta, outdir, final, wall), ax in zip(runs, axes.ravel()):
        r = one_run(outdir, str(outdir / "analysis"))
        snap = load(final)
        rows.append({"hole": label, "beta": beta, "mass_lost": r["mass_lost"], "bound_to_hole": r["bound_to_hole"],
                     "spread": r["spread_over_frozen_in"], "apsidal": r["apsidal_precession_deg"],
                     "orbit_apsidal": parabolic_precession(snap.scene, beta), "nodal": r["nodal_precession_deg"],
                     "hole_mass": snap.scene["external"]["mass"],
                     "peak_days": r.get("fallback_peak_days", float("nan")),
                     "peak_rate": r.get("fallback_peak_msun_per_yr", float("nan")),
                     "returns": r["rebound_vs_kepler_median"], "returns_by": r["returns_by"],
                     "accreted": r["states"][-1]["accreted"], "wall_s": wall})
        # the debris' own square (the hole lies far outside it: an arrow points to it)
        pos = np.asarray(snap.raw["Coordinates"])[:, :2]
        reach = np.asarray(snap.raw["SmoothingLength"])[:, None]
        low, high = (pos - reach).min(axis=0), (pos + reach).max(axis=0)
        centre, half = 0.5 * (low + high), 0.52 * float(np.max(high - low))
        region = (centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half)
        image = make_image(snap, "density", "z", region=region, pixels_x=256)
        to_cgs = image.unit.to(u.g / u.cm ** 2) if image.unit is not None else 1.0
        column = np.where(image.values > 0, image.values * to_cgs, np.nan)
        units = ChartUnits(snap.scene)
        scale = units.scale("length")
        shown = [v * scale for v in image.extent]
        logs = np.log10(column)
        top = float(np.nanmax(logs))
        drawn = ax.imshow(logs, origin="lower", extent=shown, cmap="inferno", vmin=top - 5.0, vmax=top)
        fig.colorbar(drawn, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
        hole = np.asarray(snap.black_hole["Coordinates"]).reshape(3)[:2] - centre
        toward = hole / np.linalg.norm(hole) * 0.3 * half * scale
        ax.annotate("to the hole", xy=(centre * scale + toward), xytext=(centre * scale), fontsize=6, color="c",
                    arrowprops={"arrowstyle": "->", "color": "c"})
        ax.set_title(f"{label}, β = {beta:g}", fontsize=8)
        ax.set_xlabel(f"x {units.label('length')}", fontsize=7)
        ax.tick_params(labelsize=6)
    hours = units.scale("days") * 24.0 * 10.0
    fig.suptitle(f"log10 column density [g cm$^{{-2}}$] of the debris {hours:.3g} h (10 time units) after pericentre "
                 f"({n} particles)", fontsize=9)
    fig.tight_layout()
    png = pathlib.Path(out) / "tde_relativistic.png"
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")
    with open(pathlib.Path(out) / "tde_relativistic.json", "w") as f:
        json.dump(rows, f, indent=1, default=float)
    return rows, png


def cost(n, end, out):
    """Particle updates and steps of the encounter (runs/tde.toml from t = 0 to `end`) against the
    same kind of relaxed star left alone for the same time (runs/star_stability.toml with the
    encounter's kernel and viscosity), and the encounter's updates per time bin."""
    from treesph.simulation import Simulation

    rows = []
    for label, scene, sets in (
            ("encounter (runs/tde.toml)", "tde.toml", []),
            ("encounter, no momentum bookkeeping", "tde.toml", ["integrator.conserve_momentum=false"]),
            ("the star alone (runs/star_stability.toml)", "star_stability.toml",
             ["hydro.kernel=wendland_c2", "viscosity.balsara=true"])):
        sim = Simulation.from_scene(ROOT / "runs" / scene, quiet=True, overwrite=True,
                                    sets=[f"initial_conditions.n_particles={n}", f"run.end_time={end}",
                                          "run.output_interval=1.0",
                                          f"initial_conditions.star_cache={pathlib.Path(out) / 'stars_cost'}", *sets],
                                    run={"output_dir": str(pathlib.Path(out) / f"cost_{len(rows)}")})
        sim.initialise()
        steps0, t0, worst = sim.step_number, time.perf_counter(), 0.0
        for t in np.arange(1.0, end + 0.5):
            sim.run(until=float(t))
            worst = max(worst, abs(sim.conservation()[0]))
        rows.append({"run": label, "particles": sim.particles.n, "steps": sim.step_number - steps0,
                     "updates": sim.updates, "energy_error": worst, "wall_s": time.perf_counter() - t0})
        print(f"{label}: {rows[-1]['steps']} steps, {rows[-1]['updates']:.3g} updates, {rows[-1]['wall_s']:.1f} s",
              flush=True)
    for row in rows:
        row["ratio"] = row["updates"] / rows[-1]["updates"]
    return rows


def resolution(sizes, out, beta=1.0):
    """Delta M / M and the dM/deps width at beta (n = 1.5) against N and wall time (relaxation included)."""
    from treesph.simulation import Simulation

    rows = []
    t_peri = tde.orbit_state(1e6, 100.0 / beta, 1.0, 300.0)[2]
    end = float(np.ceil(t_peri + 10.0))
    for n in sizes:
        outdir = pathlib.Path(out) / f"resolution_{n}"
        final = outdir / f"snapshot_{int(end):04d}.hdf5"
        t0 = time.perf_counter()
        record = outdir / "wall_seconds.txt"        # a reused run keeps the wall time it took
        sets = [f"initial_conditions.n_particles={n}", f"initial_conditions.beta={beta}", f"run.end_time={end}",
                "run.output_interval=1.0", f"initial_conditions.star_cache={pathlib.Path(out) / 'stars'}"]
        if not reusable(outdir, final, sets):
            Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True, overwrite=True, sets=sets,
                                  run={"output_dir": str(outdir)}).run()
            record.write_text(f"{time.perf_counter() - t0:.3f}\n")
        wall = float(record.read_text()) if record.exists() else float("nan")
        snap = load(final)
        rho_c = float(np.mean(np.sort(load(outdir / "snapshot_0000.hdf5").raw["Density"])[::-1][:10]))
        core, bound_fraction, peak = tde.surviving_core(snap, rho_c)
        ic = snap.scene["initial_conditions"]
        r_t = ic["star_radius"] * (snap.scene["external"]["mass"] / ic["star_mass"]) ** (1 / 3)
        dE = snap.scene["external"]["mass"] * ic["star_radius"] / r_t ** 2
        width = float(np.std(tde.orbital_energies(snap)) / dE)
        rows.append({"n": n, "particles": len(snap.raw["Masses"]), "wall_s": wall,
                     "mass_lost": 1.0 - bound_fraction if core else 1.0, "core_peak_density": peak,
                     "width_over_frozen_in": width})
        print(f"N = {rows[-1]['particles']:6d}: Delta M / M = {rows[-1]['mass_lost']:.3f} (core peak {peak:.3g}), "
              f"dM/deps std {width:.3f} Delta E, {wall:.0f} s", flush=True)
    with open(os.path.join(out, "tde_resolution.json"), "w") as f:
        json.dump(rows, f, indent=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for k, (key, label) in enumerate((("mass_lost", "Delta M / M"), ("width_over_frozen_in", "dM/deps std / Delta E"))):
        ax[k].semilogx([r["wall_s"] for r in rows], [r[key] for r in rows], "o-")
        for r in rows:
            ax[k].annotate(str(r["particles"]), (r["wall_s"], r[key]), fontsize=7)
        ax[k].set_xlabel("wall-clock time [s] (relaxation + encounter), one core")
        ax[k].set_ylabel(label)
        ax[k].grid(alpha=0.3)
    fig.suptitle(f"tidal disruption, n = 1.5, beta = {beta}: resolution study", fontsize=9)
    fig.tight_layout()
    png = os.path.join(out, "tde_resolution.png")
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("outdir", nargs="?")
    parser.add_argument("--scan", action="store_true")
    parser.add_argument("--betas", type=float, nargs="+")
    parser.add_argument("--polytropes", type=float, nargs="+", default=[1.5, 3.0], choices=[1.5, 3.0],
                        help="the structures GRR13 fit (n = 1.5 and 3)")
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--ranks", type=int, default=1, help="--scan: MPI ranks per run (mpiexec)")
    parser.add_argument("--resolution", type=int, nargs="*", help="particle numbers of a beta = 1 resolution study")
    parser.add_argument("--relativistic", action="store_true",
                        help="Newton's hole against Kerr holes (a = 0, 0.9 prograde and retrograde) at --betas (default 1 5)")
    parser.add_argument("--cost", action="store_true",
                        help="updates of the encounter (t = 0..5) against the star left alone (--n, default 2000)")
    parser.add_argument("--out", help="where the json and the chart go (default: OUTDIR/analysis for one run, so "
                        "runs do not overwrite each other's charts; analysis/out for --scan, --resolution, --cost)")
    parser.add_argument("--docs", action="store_true", help="write the result to docs/validation/tde.md")
    args = parser.parse_args()
    if args.out is None:
        args.out = str(pathlib.Path(args.outdir) / "analysis") if args.outdir and not (
            args.cost or args.resolution or args.scan) else str(ROOT / "analysis" / "out")
    if args.relativistic:
        n = 2000 if args.n == 1000 else args.n
        rows, png = relativistic(args.betas or [1.0, 5.0], n, args.out)
        image = ROOT / "docs" / "images" / "tde_relativistic.png"
        if args.docs:
            import shutil

            shutil.copyfile(png, image)
        section = ("Relativistic holes", RELATIVISTIC_TEXT.format(n=n) + _table(rows, [
            ("hole", "hole"), ("beta", "β"), ("mass_lost", "ΔM/M"), ("bound_to_hole", "bound to the hole"),
            ("spread", "dM/dε std / ΔE"), ("apsidal", "periapsis advance [deg] (debris median)"),
            ("orbit_apsidal", "the star's orbit's [deg]"), ("nodal", "nodal precession [deg]"),
            ("peak_days", "fallback peak [d]"), ("peak_rate", "peak [M☉/yr]"), ("returns", "returns vs periods"),
            ("accreted", "swallowed"), ("wall_s", "wall [s]")],
            {"beta": "g", "mass_lost": ".3f", "bound_to_hole": ".3f", "spread": ".3f", "apsidal": ".3g",
             "orbit_apsidal": ".3g", "nodal": ".2g", "peak_days": ".3g", "peak_rate": ".3g", "returns": ".1e",
             "accreted": ".3g", "wall_s": ".0f"}) + "\n![relativistic encounters](../images/tde_relativistic.png)\n")
    elif args.cost:
        n = 2000 if args.n == 1000 else args.n
        rows = cost(n, 5.0, args.out)
        section = ("Cost against the star alone", (
            f"{n} particles from t = 0 to 5 (pericentre at 3.33): the encounter's particle updates against the same "
            "relaxed star left alone for the same time (the issue's target: at most 2.5×), and the largest energy "
            "error |E/E0 − 1| at the outputs (t = 1, 2, ...), with and without the Kepler split's momentum "
            "bookkeeping (`integrator.conserve_momentum`); wall time on one core after the star's relaxation.\n\n"
            + _table(rows, [
                ("run", "run"), ("particles", "particles"), ("steps", "steps"), ("updates", "particle updates"),
                ("ratio", "updates / the star alone's"), ("energy_error", "largest dE/E (abs)"), ("wall_s", "wall [s]")],
                {"updates": ".3g", "ratio": ".2f", "energy_error": ".1e", "wall_s": ".1f"})))
    elif args.resolution:
        rows = resolution(args.resolution, args.out)
        section = ("Resolution study", "β = 1, n = 1.5 (γ = 5/3), 10 time units after pericentre; wall time on one core "
                   "including the star's relaxation:\n\n" + _table(rows, [
                       ("particles", "particles"), ("wall_s", "wall [s]"), ("mass_lost", "ΔM/M"),
                       ("core_peak_density", "bound piece's peak density / star's"),
                       ("width_over_frozen_in", "dM/dε std / ΔE")],
                       {"wall_s": ".0f", "mass_lost": ".2f", "core_peak_density": ".3f", "width_over_frozen_in": ".3f"}))
    elif args.scan:
        betas = {k: args.betas for k in args.polytropes} if args.betas else {k: SCAN_BETAS[k] for k in args.polytropes}
        rows, critical = scan(betas, args.polytropes, args.n, args.out, args.ranks)
        png = scan_chart(rows, critical, os.path.join(args.out, "tde_scan.png"))
        if args.docs:
            import shutil

            shutil.copyfile(png, ROOT / "docs" / "images" / "tde_scan.png")
        def at(value):
            return f"{value:.2f}" if value else "not bracketed"

        brackets = "; ".join(f"n = {k}: {at(v['full'])} (ΔM/M = {LEVEL:g} at β = {at(v['level'])}, GRR13's fit at "
                             f"{v['grr13_level']:.2f})" for k, v in critical.items())
        table_rows = [dict(r, trend=trend(r)) for r in rows]
        section = ("β scan", (
            f"{args.n:,} particles on {'/'.join(str(k) for k in sorted({r['ranks'] for r in rows}))} rank(s) per run, both structures with γ = 5/3 gas (as Guillochon & "
            "Ramirez-Ruiz 2013, GRR13), 1 M☉, 1 R☉, a 10⁶ M☉ hole, parabolic.  ΔM/M = 1 − the self-bound "
            "remnant's mass (`treesph.scenes.tde.remnant_of`: bound by its own potential and the kinetic energy in "
            "its frame, thermal energy left out, as GRR13 and Mainetti et al. 2017) at the run's end: each run goes "
            f"to {SCAN_MIN_AFTER:g} time units (t_dyn) after pericentre and is then restarted "
            f"{tde.CONVERGENCE_WINDOW:g} t_dyn further at a time until the remnant's mass changes by less than "
            f"{tde.CONVERGENCE_CHANGE:.0%} of the star's over the last {tde.CONVERGENCE_WINDOW:g} t_dyn (\"converged\"), "
            f"falls below {GONE:.0%} (\"gone\"), or {SCAN_MAX_AFTER:g} t_dyn after pericentre have passed (the "
            "column then gives the last window's change: a still-shrinking remnant makes ΔM/M a lower bound).  "
            "The retired criterion (a core of peak density ≥ 2% of the star's initial central density ten time "
            "units after pericentre, else ΔM/M = 1) is shown beside it.  Critical β (ΔM/M interpolated in β "
            f"to {1 - GONE:g}): {brackets}; GRR13: 0.9 (n = 1.5) and 1.85 (n = 3); Mainetti et al. (2017): 0.92 "
            "and 2.01.\n\n" + _table(table_rows, [
                ("n", "polytrope n"), ("beta", "β"), ("mass_lost", "ΔM/M"), ("grr13", "GRR13 fit"),
                ("t_end", "at t ="), ("trend", "change, last 10 t_dyn"), ("core_mass_lost", "2% core criterion"),
                ("core_peak_density", "its peak density / star's"), ("wall_s", "wall [s]")],
                {"mass_lost": ".3f", "grr13": ".3f", "t_end": ".3g", "core_mass_lost": ".2f",
                 "core_peak_density": ".3f", "wall_s": ".0f"})
            + "\n![ΔM/M against β](../images/tde_scan.png)\n"))
    elif args.outdir:
        r = one_run(args.outdir, args.out)
        section = ("The main job", (
            f"`{r['run']}`: β = {r['beta']}, n = {r['n']}, {r['particles']} particles, pericentre at t = "
            f"{r['pericentre_time']:.3g}.\n\n" + _table([r], [
                ("disruption_time", "disrupted (E > 0) at t ="), ("mass_lost", "ΔM/M (bound-set iteration)"),
                ("bound_to_hole", "bound to the hole"), ("spread_over_frozen_in", "dM/dε std / ΔE"),
                ("fallback_slope", "fallback late slope (−5/3)"),
                ("rebound_vs_kepler_median", "REBOUND returns vs Kepler (median)"),
                ("energy_error", "final energy error / abs(E0)"), ("remnant_change", "ΔM/M change, last 10 t_dyn")],
                {"disruption_time": ".3g", "mass_lost": ".3f", "bound_to_hole": ".3f",
                 "spread_over_frozen_in": ".3f", "fallback_slope": ".2f", "rebound_vs_kepler_median": ".1e",
                 "energy_error": ".1e", "remnant_change": "+.3f"})
            + f"\nThe run took {r['steps']} steps; the largest |energy error| / |E0| over its snapshots was "
            f"{r['max_energy_error']:.1e}.  The time steps through pericentre (t = {r['pericentre_time']:.3g}): the "
            "fraction of the particles on each step length dt at each output:\n\n" + bins_table(r["bins"])
            + "\nThe self-bound remnant against time (ΔM/M = 1 − the bound fraction; the iteration of "
            "`treesph.scenes.tde.remnant_of`, thermal energy left out):\n\n" + _table(
                [{"t": t, "f": f} for t, f in r["remnant_history"][::2]], [("t", "t"), ("f", "self-bound fraction")],
                {"t": ".3g", "f": ".3f"})))
    else:
        parser.error("give a run's output directory, or --scan")
    if args.docs:
        from report import write_page

        write_page("tde", "Tidal disruption", TDE_INTRO, {section[0]: section[1]})


RELATIVISTIC_TEXT = (
    "The main job's encounter (n = 1.5, γ = 5/3, 1 M☉, 1 R☉, a 10⁶ M☉ hole, parabolic; {n} particles) about "
    "Newton's point mass and Kerr holes of spin 0 and 0.9 (prograde and retrograde equatorial orbits), at β = 1 "
    "(r_p = 47 G M/c²) and β = 5 (9.4 G M/c²), each to 10 time units after pericentre.  Debris energies are the "
    "geodesics' c²(E − 1) about the Kerr holes; each bound particle returns after its radial period (2π/Ω_r of its "
    "geodesic, `kerr_orbits.fundamental_frequencies`, checked against kerrgeopy in `tests/test_kerr_frequencies.py`; "
    "Kepler's law about Newton's hole), and \"returns vs periods\" is the median disagreement with the returns found "
    "by integrating each bound particle on (REBOUND about Newton's hole, the drift's own geodesic integrator about "
    "Kerr's).  The precession angles are per radial period, medians over the bound debris: the periapsis' azimuth "
    "advances by 2π(|Ω_φ|/Ω_r − 1), the orbit's node by 2π(|Ω_φ| − Ω_θ)/Ω_r; \"the star's orbit's\" is the "
    "e → 1 limit of the geodesic through the star's pericentre.  Gafton & Rosswog (2019) state (their abstract; no "
    "table reached here) that relativistic encounters of moderate β give a later and smaller fallback peak and longer "
    "return times than Newtonian ones, and that the spin matters most for deep encounters.  The last rows are "
    "Sponholz's case (the seed's last talk): the same star grazing a 10⁸ M☉ hole on a parabolic prograde orbit "
    "through r_t = 2.19 G M/c²; about a = 0 or on a retrograde orbit that pericentre lies inside the marginally "
    "bound orbit and the encounter is refused (the star would plunge whole: `tests/test_kerr.py`).  Each run's own "
    "chart is in its `analysis/` directory.\n\n")


TDE_INTRO = ("Stars torn apart by a 10⁶ M☉ hole (`runs/tde.toml`, solar units), analysed from their snapshots by "
             "`analysis/tde.py`; each section is written by the mode named in its stamp.  Method: "
             "[tidal disruption](../schemes/external.md#tidal-disruption-initial_conditions-tde-analysistdepy).")


def bins_table(rows):
    lengths = sorted({k for r in rows for k in r["steps"]}, key=float)
    flat = [{"t": r["t"], **{k: r["steps"].get(k, 0.0) for k in lengths}} for r in rows]
    return _table(flat, [("t", "t")] + [(k, f"dt = {k}") for k in lengths],
                  {"t": ".3g", **{k: ".1%" for k in lengths}})


def _table(rows, columns, formats):
    from report import table

    return table(rows, columns, formats)


if __name__ == "__main__":
    main()
