"""Profiles of a snapshot against its scene's exact solution, with L1/L2/Linf error norms.

    python analysis/profiles.py out/sod_1d/snapshot_0004.hdf5 [--out profile.png] [--window 0.5]

Shock tubes are plotted along x (the window is |x - interface| < window, the
clean middle of the periodic tube); Sedov and Noh against radius.
"""
import argparse
import pathlib

import numpy as np

from treesph.exact import exact_profiles, simulated_profiles
from treesph.exact.norms import table
from treesph.io import load

LABELS = {"rho": "density", "v": "velocity", "P": "pressure", "u": "internal energy"}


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
    print(f"{'quantity':>16} {'L1':>10} {'L2':>10} {'Linf':>10}")
    for key, row in norms.items():
        print(f"{LABELS[key]:>16} {row['L1']:10.4g} {row['L2']:10.4g} {row['Linf']:10.4g}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    order = np.argsort(coord)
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
    for ax, key in zip(axes.ravel(), ("rho", "v", "P", "u")):
        ax.plot(coord[mask], mine[key][mask], ".", ms=2, alpha=0.5, label="treesph")
        ax.plot(fine, exact_fine[key], "k-", lw=1, label="exact")
        ax.set_ylabel(LABELS[key])
        ax.set_title(f"L1 = {norms[key]['L1']:.3g}", fontsize=9)
    axes[1, 0].set_xlabel("x" if name == "shocktube" else "r")
    axes[1, 1].set_xlabel("x" if name == "shocktube" else "r")
    axes[0, 0].legend()
    fig.suptitle(f"{scene['scene']['name']}: t = {t:g}, N = {snap.n}")
    fig.tight_layout()
    out = args.out or str(pathlib.Path(args.snapshot).with_suffix(".png"))
    fig.savefig(out, dpi=110)
    print(f"chart: {out}")
    del order


if __name__ == "__main__":
    main()
