"""treesph's gravity and block-step leapfrog against REBOUND's IAS15 on the same initial states.

    python analysis/nbody_rebound.py [--scenes runs/triple_nbody.toml runs/plummer_nbody.toml]
                                     [--samples 64] [--out analysis/out]

For each scene: treesph with direct summation (and, for the Plummer sphere,
the tree at its scene's opening angle), REBOUND IAS15 with direct gravity and
no softening (the scenes have none), the same particles in Cartesian form.
At `--samples` synchronisation times: the relative energy error of each code
and the largest position difference between treesph and REBOUND in units of
the system's size (the outer semi-major axis, or the Plummer virial radius);
the time until which they agree to 1e-6.  The Plummer sphere runs with 256
particles at acceleration_factor 5e-4 for a quarter crossing time (it has no
softening, so close encounters need short steps).  Writes nbody_rebound.json and .png.
"""
import argparse
import json
import os
import pathlib


from treesph.exact.nbody_reference import compare

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=[str(ROOT / "runs" / "triple_nbody.toml"),
                                                         str(ROOT / "runs" / "plummer_nbody.toml")])
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--out", default=str(ROOT / "analysis" / "out"))
    parser.add_argument("--docs", action="store_true", help="write the table to docs/validation/nbody.md")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    results = []
    for scene in args.scenes:
        end = None
        variants = [["physics.gravity=direct"]]
        if "plummer" in scene:
            # unsoftened: close encounters need short steps; a quarter crossing time
            common = ["initial_conditions.n_particles=256", "integrator.acceleration_factor=0.0005"]
            variants = [["physics.gravity=direct", *common], ["physics.gravity=tree", *common]]
            end = 0.707107
        for sets in variants:
            r = compare(scene, sets, args.samples, end=end, outdir=os.path.join(args.out, "nbody_runs"))
            results.append(r)
            last = r["rows"][-1]
            print(f"{pathlib.Path(scene).name:20s} {sets[0]:24s} {r['steps']:7d} steps, treesph {r['wall_treesph_s']:6.1f} s, "
                  f"REBOUND {r['wall_rebound_s']:6.1f} s | agree to 1e-6 until t = {r['agree_1e-6_until']:.4g} | "
                  f"at t = {last['t']:.4g}: dE/E treesph {last['energy_treesph']:.2e}, REBOUND "
                  f"{last['energy_rebound']:.2e}, position difference {last['position_difference']:.2e}", flush=True)
    with open(os.path.join(args.out, "nbody_rebound.json"), "w") as f:
        json.dump(results, f, indent=1, default=float)
    if args.docs:
        from report import table, write_page

        rows = []
        for r in results:
            last = r["rows"][-1]
            factor = [x.split("=")[1] for x in r["sets"] if x.startswith("integrator.acceleration_factor")]
            rows.append({"scene": f"`{pathlib.Path(r['scene']).name}`", "gravity": r["gravity"]["criterion"]
                         if r["sets"][0].endswith("tree") else "direct",
                         "eta": factor[0] if factor else r.get("info", {}).get("acceleration_factor", "scene's"),
                         "steps": r["steps"], "agree": r["agree_1e-6_until"], "t": last["t"],
                         "e_mine": last["energy_treesph"], "e_reb": last["energy_rebound"],
                         "dx": last["position_difference"], "wall": r["wall_treesph_s"],
                         "wall_reb": r["wall_rebound_s"]})
        write_page("nbody", "N-body against REBOUND", (
            "treesph's gravity and block-step leapfrog against REBOUND's IAS15 on the same bodies in Cartesian "
            "form, no softening in either; position differences in units of the system's size (the outer "
            "semi-major axis, or the Plummer virial radius), energies relative to the start; one core.\n\n"
            + table(rows, [("scene", "scene"), ("gravity", "treesph gravity"), ("eta", "acceleration factor"),
                           ("steps", "steps"), ("agree", "agree to 1e-6 until t ="), ("t", "end t"),
                           ("e_mine", "treesph dE/E"), ("e_reb", "REBOUND dE/E"), ("dx", "position difference"),
                           ("wall", "treesph [s]"), ("wall_reb", "REBOUND [s]")],
                    {"agree": ".3g", "t": ".3g", "e_mine": ".1e", "e_reb": ".1e", "dx": ".1e", "wall": ".1f",
                     "wall_reb": ".1f"})))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for r in results:
        label = f"{pathlib.Path(r['scene']).stem} ({r['sets'][0].split('=')[1]})"
        t = [x["t"] for x in r["rows"]]
        line, = axes[0].semilogy(t, [max(abs(x["energy_treesph"]), 1e-17) for x in r["rows"]], label=f"treesph, {label}")
        axes[0].semilogy(t, [max(abs(x["energy_rebound"]), 1e-17) for x in r["rows"]], ":", color=line.get_color(),
                         label=f"REBOUND IAS15, {label}")
        axes[1].semilogy(t, [max(x["position_difference"], 1e-17) for x in r["rows"]], color=line.get_color(), label=label)
    axes[1].axhline(1e-6, color="k", lw=0.8, ls="--")
    axes[0].set_ylabel("|relative energy error|")
    axes[1].set_ylabel("max |x_treesph - x_REBOUND| / system size")
    for ax in axes:
        ax.set_xlabel("time (G = 1 units)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    png = os.path.join(args.out, "nbody_rebound.png")
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")


if __name__ == "__main__":
    main()
