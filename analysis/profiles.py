"""Profiles of a snapshot against its scene's exact solution, with L1/L2/Linf error norms.

    python analysis/profiles.py out/sod_1d/snapshot_0004.hdf5 [--out profile.png] [--window 0.5]

Shock tubes are plotted along x (the window is |x - interface| < window, the
clean middle of the periodic tube); Sedov and Noh against radius, with the exact
shock radius marked.  The chart goes to OUTDIR/analysis/<snapshot>_profiles.png
(next to the run; --out elsewhere), its axes in the scene's units (code units for
these dimensionless problems), its title the scene's dimension, N, gamma, kernel,
hydro scheme and viscosity.
"""
import argparse
import pathlib

import numpy as np

from treesph.exact import exact_profiles, simulated_profiles
from treesph.exact.norms import table
from treesph.io import load

LABELS = {"rho": "density ρ", "v": "velocity", "P": "pressure P", "u": "specific internal energy u"}
#: each quantity's dimension in the code's length, mass and velocity units
DIMENSIONS = {"rho": (-3, 1, 0), "v": (0, 0, 1), "P": (-3, 1, 2), "u": (0, 0, 2), "length": (1, 0, 0)}


def unit_label(scene, key):
    """'[g cm^-3]'-style label of a quantity in the scene's units, or '[code units]'."""
    from astropy import units as u

    from treesph.io.snapshot import physical_units

    if not physical_units(scene):
        return "[code units]"
    values = scene["units"]
    length, mass, velocity = (float(values[k]) for k in ("length_in_cm", "mass_in_g", "velocity_in_cm_per_s"))
    a, b, c = DIMENSIONS[key]
    unit = (length * u.cm) ** a * (mass * u.g) ** b * (velocity * u.cm / u.s) ** c
    return f"[{unit.cgs.value:.4g} {unit.cgs.unit.to_string()}]"


def shock_radius(scene, t):
    """The exact shock's radius of a Sedov or Noh scene at t (None for a shock tube)."""
    from treesph.exact import noh
    from treesph.exact.sedov import SedovSolution

    name, ic = scene["scene"]["initial_conditions"], scene["initial_conditions"]
    gamma, dim = scene["hydro"]["gamma"], scene["scene"]["dimension"]
    if name == "sedov":
        return float(SedovSolution(gamma, dim).shock_radius(ic["energy"], ic["density"], t))
    if name == "noh":
        return float(noh.shock_radius(t, gamma, ic["inflow_speed"]))
    return None


def title(scene, t, n):
    """The scene's key parameters: what a reader of the chart needs to know the run."""
    hydro, viscosity = scene["hydro"], scene.get("viscosity", {})
    switch = viscosity.get("switch", "none")
    arrangement = scene["initial_conditions"].get("arrangement")
    return (f"{scene['scene']['name']} ({scene['scene']['dimension']}D): t = {t:g}, N = {n}"
            + (f" ({arrangement})" if arrangement else "") + f", γ = {hydro['gamma']:.4g}, "
            f"{scene['physics']['hydro'].upper()}, kernel {hydro['kernel']}, viscosity α = {viscosity.get('alpha', '?')}"
            + (f" ({switch} switch)" if switch not in (None, "none") else "")
            + (", Balsara" if viscosity.get("balsara") else ""))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshot")
    parser.add_argument("--out", help="PNG path (default: next to the snapshot)")
    parser.add_argument("--window", type=float, default=0.5, help="shock tubes: half-width around the interface")
    args = parser.parse_args()
    snap = load(args.snapshot)
    scene = snap.scene
    t = snap.header["Time"]
    pos = snap.positions()
    coord, exact = exact_profiles(scene, pos, t)
    mine = simulated_profiles(scene, pos, snap.raw["Velocities"][:, :snap.dim], snap.raw["Density"],
                              snap.raw["Pressure"], snap.raw["InternalEnergy"])
    name = scene["scene"]["initial_conditions"]
    if name == "shocktube":
        centre = 0.5 * scene["initial_conditions"]["x_length"]
        mask = np.abs(coord - centre) < args.window
    else:
        mask = np.ones(len(coord), dtype=bool)
    norms = table(mine, exact, mask)
    print(f"{args.snapshot}: {scene['scene']['name']}, t = {t:g}, {snap.n} particles, {mask.sum()} compared")
    print(f"{'quantity':>28} {'L1':>10} {'L2':>10} {'Linf':>10}")
    for key, row in norms.items():
        print(f"{LABELS[key]:>28} {row['L1']:10.4g} {row['L2']:10.4g} {row['Linf']:10.4g}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    fine = np.linspace(coord[mask].min(), coord[mask].max(), 2000)
    if name == "shocktube":
        fine_pos = np.zeros((fine.size, snap.dim))
        fine_pos[:, 0] = fine
    else:
        fine_pos = np.zeros((fine.size, snap.dim))
        fine_pos[:, 0] = fine
        if name == "sedov":
            fine_pos += 0.5 * scene["initial_conditions"]["box_length"]
            fine_pos[:, 0] = 0.5 * scene["initial_conditions"]["box_length"] + fine
    _, exact_fine = exact_profiles(scene, fine_pos, t)
    front = shock_radius(scene, t)
    for ax, key in zip(axes.ravel(), ("rho", "v", "P", "u")):
        ax.plot(coord[mask], mine[key][mask], ".", ms=2, alpha=0.5, label="treesph (each particle)")
        ax.plot(fine, exact_fine[key], "k-", lw=1, label="exact")
        if front is not None:
            ax.axvline(front, color="C3", ls=":", lw=0.8, label=f"exact shock, r = {front:.4g}")
        label = LABELS[key] if key != "v" else ("velocity v$_x$" if name == "shocktube" else "radial velocity v$_r$")
        ax.set_ylabel(f"{label} {unit_label(scene, key)}")
        ax.set_title(f"L1 = {norms[key]['L1']:.3g} (mean |treesph − exact|)", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(("x" if name == "shocktube" else "radius r") + f" {unit_label(scene, 'length')}")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title(scene, t, snap.n), fontsize=10)
    fig.tight_layout()
    if args.out:
        out = pathlib.Path(args.out)
    else:                     # next to the run, so two runs' charts do not overwrite each other
        snapshot = pathlib.Path(args.snapshot)
        out = snapshot.parent / "analysis" / f"{snapshot.name.split('.')[0]}_profiles.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"chart: {out}")


if __name__ == "__main__":
    main()
