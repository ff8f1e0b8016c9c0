"""Zeldovich pancakes at increasing resolution: errors against N and against wall time.

    python analysis/pancake_convergence.py [--sizes-1d 64 128 256 512 1024] [--sizes-2d 16 32 64 128]
                                           [--out analysis/out]

Each run is runs/pancake_1d.toml or runs/pancake_2d.toml with n_per_axis = N,
stopped at a = 0.9 a_caustic (z = 276.8).  Errors against the Zeldovich
solution: the largest position error of the dark matter and of the gas (in
wavelengths), and where the gas flow still diverges (away from the forming
pancake) the largest relative density and temperature errors.  Writes a JSON
table and a PNG with every error against N and against wall-clock time; --docs writes
the table to docs/validation/cosmology.md ("Zeldovich pancakes before the caustic").
"""
import argparse
import json
import os
import pathlib
import tempfile
import time

from treesph.exact.zeldovich import snapshot_errors
from treesph.io import load
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"
Z_END = 1.0 / (0.9 / 250.0) - 1.0
COSMOLOGY_INTRO = ("Comoving runs against the Zeldovich solution; each section is written by the script named in its "
                   "stamp.  Method: [cosmology](../schemes/cosmology.md).")


def one(scene, n, outdir):
    sim = Simulation.from_scene(RUNS / scene, quiet=True, initial_conditions={"n_per_axis": n},
                                cosmology={"z_end": Z_END, "outputs": 1}, run={"output_dir": str(outdir)})
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    e = snapshot_errors(load(pathlib.Path(outdir) / "snapshot_0001.hdf5"))
    g, d = e["gas"], e["dark matter"]
    return {"scene": scene, "n_per_axis": n, "particles": sim.particles.n, "wall_s": wall,
            "steps": sim.step_number, "dm_position": float(d["position"].max()),
            "gas_position": float(g["position"].max()), "gas_position_away": float(g["position"][g["away"]].max()),
            "density_away": float(g["density"][g["away"]].max()),
            "temperature_away": float(g["temperature"][g["away"]].max())}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes-1d", type=int, nargs="+", default=[64, 128, 256, 512, 1024])
    parser.add_argument("--sizes-2d", type=int, nargs="+", default=[16, 32, 64, 128])
    parser.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "out"))
    parser.add_argument("--docs", action="store_true", help="write the table to docs/validation/cosmology.md")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene, sizes in (("pancake_1d.toml", args.sizes_1d), ("pancake_2d.toml", args.sizes_2d)):
            for n in sizes:
                r = one(scene, n, pathlib.Path(tmp) / f"{scene}_{n}")
                rows.append(r)
                print(f"{scene:16s} N = {n:5d}^d ({r['particles']:7d} particles) {r['wall_s']:7.2f} s "
                      f"{r['steps']:6d} steps | DM x {r['dm_position']:.2e}  gas x {r['gas_position']:.2e} "
                      f"(away {r['gas_position_away']:.2e}) | away: rho {r['density_away']:.2e} "
                      f"T {r['temperature_away']:.2e}", flush=True)
    if args.docs:
        from report import table, write_page

        for r in rows:
            r["run"] = f"{'1D' if '1d' in r['scene'] else '2D'}, {r['n_per_axis']}{'' if '1d' in r['scene'] else '²'}"
        write_page("cosmology", "Cosmology", COSMOLOGY_INTRO, {"Zeldovich pancakes before the caustic": (
            "`runs/pancake_1d.toml` and `runs/pancake_2d.toml` (gas + dark matter, the same particle count of "
            "each) at a = 0.9 a_c (z = 276.8), errors against the Zeldovich solution: the largest position error "
            "(wavelengths λ) of the dark matter and the gas, and where the gas flow still diverges (away from "
            "the forming pancake) the largest relative density and temperature errors; one core.\n\n"
            + table(rows, [("run", "run (per species)"), ("particles", "particles"), ("wall_s", "wall [s]"),
                           ("steps", "steps"), ("dm_position", "DM position [λ]"), ("gas_position", "gas position [λ]"),
                           ("density_away", "gas ρ, diverging"), ("temperature_away", "gas T, diverging")],
                    {"wall_s": ".2f", "dm_position": ".1e", "gas_position": ".1e", "density_away": ".1e",
                     "temperature_away": ".1e"}))})
    with open(os.path.join(args.out, "pancake_convergence.json"), "w") as f:
        json.dump(rows, f, indent=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for scene, style in (("pancake_1d.toml", "-"), ("pancake_2d.toml", "--")):
        sub = [r for r in rows if r["scene"] == scene]
        if not sub:
            continue
        for key, label in (("dm_position", "DM position / lambda"), ("gas_position", "gas position / lambda"),
                           ("density_away", "gas density (diverging flow)"),
                           ("temperature_away", "gas temperature (diverging flow)")):
            axes[0].loglog([r["particles"] for r in sub], [r[key] for r in sub], "o" + style,
                           label=f"{scene[8:10]}: {label}")
            axes[1].loglog([r["wall_s"] for r in sub], [r[key] for r in sub], "o" + style)
    axes[0].set_xlabel("particles (gas + dark matter)")
    axes[1].set_xlabel("wall-clock time [s], one core")
    for ax in axes:
        ax.set_ylabel("largest error at a = 0.9 a_c")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    png = os.path.join(args.out, "pancake_convergence.png")
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")


if __name__ == "__main__":
    main()
