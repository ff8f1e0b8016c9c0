"""Zeldovich pancake snapshots: phase space (x, v) of gas and dark matter, gas density and
temperature across the pancake, against the analytic (pre-caustic) solution.

    python analysis/pancake.py out/pancake_1d/snapshot_0007.hdf5 [more snapshots] [--out pancake.png]

The chart goes next to the (first) run, OUTDIR/analysis/<snapshot>_pancake.png, unless --out says
elsewhere; its title gives a / a_c, the redshift, the caustic's redshift, N and gamma.

Several snapshots (e.g. a high-resolution 1D run and the 2D run at the same a)
are overlaid, so their profiles across the pancake can be compared.  For 2D
and 3D runs the coordinate is the one along the (first) wave vector and
particles are points.  The analytic curves are the Zeldovich solution, exact
before the caustic; after it, the dark matter streams cross and the gas
shocks.  Prints per snapshot the largest position error (wavelengths), the
density and temperature errors where the flow still diverges (away from the
forming pancake), and after the caustic the shock positions and the extent of
the dark matter's multistream region.
"""
import argparse
import pathlib

import numpy as np

from treesph.exact.zeldovich import multistream_region, shock_fronts, snapshot_errors
from treesph.io import load


def length_label(scene):
    """The comoving length unit of the scene's coordinates: its cosmology.length_unit over h."""
    return f"{scene.get('cosmology', {}).get('length_unit', 'Mpc')}/h"


def summary(path):
    snap = load(path)
    res = snapshot_errors(snap)
    lines = [f"{path}: {snap.dim}D, a = {res['a']:.5g}, a / a_caustic = {res['a_over_ac']:.3f}"]
    for name in ("gas", "dark matter"):
        if name not in res:
            continue
        e = res[name]
        line = f"  {name}: largest position error {e['position'].max():.2e} wavelengths"
        if name == "gas":
            away = e["away"]
            if away.any() and res["a_over_ac"] < 1.0:
                line += (f"; where the flow diverges: density {e['density'][away].max():.2e}, "
                         f"temperature {e['temperature'][away].max():.2e} (relative)")
            if res["a_over_ac"] > 1.0:
                left, right = shock_fronts(e["s"], e["entropy"])
                line += f"; shocks at {left} and {right} {length_label(snap.scene)}"
        elif res["a_over_ac"] > 1.0 and snap.dim == 1:
            L = snap.scene["initial_conditions"]["box_length"]
            region = multistream_region((e["q"][:, 0] + L / 2) % L - L / 2, e["s"])
            if region:
                line += f"; multistream for q in [{region[0]:.1f}, {region[1]:.1f}], {region[2]} streams at the plane"
        lines.append(line)
    return snap, res, "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshots", nargs="+")
    parser.add_argument("--out")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(2, 3, figsize=(15, 8.4))
    widest = 0.0
    for index, path in enumerate(args.snapshots):
        snap, res, text = summary(path)
        print(text)
        if "gas" in res and res["a_over_ac"] > 1.0:
            left, right = shock_fronts(res["gas"]["s"], res["gas"]["entropy"])
            widest = max(widest, abs(left or 0.0), abs(right or 0.0))
        tag = f"{snap.dim}D, N = {snap.scene['initial_conditions']['n_per_axis']}^{snap.dim}"
        for axes in grid:          # the whole wavelength, then the pancake itself
            for name, marker in (("dark matter", "x"), ("gas", ".")):
                if name in res:
                    e = res[name]
                    axes[0].plot(e["s"], e["v"], marker, ms=2, alpha=0.6, label=f"{name} ({tag})")
            if "gas" in res:
                g = res["gas"]
                axes[1].semilogy(g["s"], g["rho"], ".", ms=2, label=tag)
                axes[2].semilogy(g["s"], g["T"], ".", ms=2, label=tag)
            if index == 0 and res["a_over_ac"] < 1.0 and "gas" in res:
                g = res["gas"]
                o = np.argsort(g["s_exact"])
                axes[0].plot(g["s_exact"][o], g["v_exact"][o], "k-", lw=0.8, label="Zeldovich")
                axes[1].semilogy(g["s_exact"][o], g["rho_exact"][o], "k-", lw=0.8, label="Zeldovich")
                axes[2].semilogy(g["s_exact"][o], g["T_exact"][o], "k-", lw=0.8, label="adiabatic Zeldovich")
    zoom = 3.0 * widest if widest > 0 else 0.05 * res["wavelength"]
    for row, axes in enumerate(grid):
        axes[0].set_ylabel("peculiar velocity along k [km/s]")
        axes[1].set_ylabel("gas density / mean")
        axes[2].set_ylabel("gas temperature [K]")
        for ax in axes:
            ax.set_xlabel(f"distance from the pancake [{length_label(snap.scene)}]")
            if row == 1:
                ax.set_xlim(-zoom, zoom)
        axes[0].legend(fontsize=7)
        axes[1].legend(fontsize=7)
    scene = snap.scene
    ic = scene["initial_conditions"]
    z = 1.0 / float(snap.header["Time"]) - 1.0 if scene.get("cosmology", {}).get("enabled") else float("nan")
    waves = ic.get("waves") or []
    caustic = f", caustic at z = {waves[0]['z_caustic']:g}" if waves and "z_caustic" in waves[0] else ""
    fig.suptitle(f"Zeldovich pancake at a / a_c = {res['a_over_ac']:.3f} (z = {z:.4g}{caustic}); "
                 f"{tag}, γ = {scene['hydro']['gamma']:.4g}, wavelength {res['wavelength']:g} {length_label(scene)}")
    fig.tight_layout()
    if args.out:
        out = pathlib.Path(args.out)
    else:                     # next to the run, so two runs' charts do not overwrite each other
        first = pathlib.Path(args.snapshots[0])
        out = first.parent / "analysis" / f"{first.name.split('.')[0]}_pancake.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"chart: {out}")


if __name__ == "__main__":
    main()
