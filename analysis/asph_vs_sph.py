"""The 2D Zeldovich pancake with SPH, ASPH (with and without Owen's suppressed viscosity) and
tensor SPH at several N: error against wall time, before and after the caustic.

    python analysis/asph_vs_sph.py [--sizes 16 32 64] [--reference 1024] [--out analysis/out]

Before the caustic (a = 0.9 a_c, runs/pancake_2d.toml): the largest gas
position error (wavelengths), the largest density error where the flow still
diverges, and the spurious pre-shock heating: the largest T / T_exact - 1 of
the converging gas (exactly adiabatic flow has 0).
After it (a = 5 = 1.25 a_c): against a 1D run of the same scene at
`--reference` particles per axis (an exact solution no longer exists): the
peak gas density, the width of the accretion shocks (the distance over which
ln entropy climbs from 10% to 90% of its way from the pre-shock to the
post-shock level, 95th percentiles of the particles' positions, mean of both
shocks) and the pre-shock entropy (median over the infalling gas within
lambda/10 of the shock, over the initial entropy).
Writes asph_vs_sph.json and asph_vs_sph.png (errors against wall time); --docs writes
the table to docs/validation/asph.md ("2D pancake").
"""
import argparse
import json
import os
import pathlib
import tempfile
import time

import numpy as np

from treesph.exact.zeldovich import shock_fronts, snapshot_errors
from treesph.io import load
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"
ASPH_INTRO = ("The anisotropic schemes against SPH; each section is written by the script named in its stamp.  "
              "Method: [ASPH and tensor SPH](../schemes/asph.md).")
Z_PRE = 1.0 / (0.9 / 250.0) - 1.0
SCHEMES = {
    "SPH": ["physics.hydro=sph"],
    "ASPH": ["physics.hydro=asph"],
    "ASPH suppressed": ["physics.hydro=asph", "viscosity.suppressed=true"],
    "tensor SPH": ["physics.hydro=tensor"],
}


def run(scene, n, sets, outdir, z_end):
    sim = Simulation.from_scene(RUNS / scene, sets=[f"initial_conditions.n_per_axis={n}", *sets], quiet=True,
                                cosmology={"z_end": z_end, "outputs": 1}, run={"output_dir": str(outdir)})
    t0 = time.perf_counter()
    sim.run()
    return time.perf_counter() - t0, load(pathlib.Path(outdir) / "snapshot_0001.hdf5")


def pre_caustic(snap):
    g = snapshot_errors(snap)["gas"]
    converging = ~g["away"]
    return {"gas_position": float(g["position"].max()), "density_away": float(g["density"][g["away"]].max()),
            "preheating": float((g["T"][converging] / g["T_exact"][converging] - 1.0).max())}


def shock_profile(snap):
    """Peak density, shock width (wavelengths) and pre-shock entropy / initial entropy."""
    e = snapshot_errors(snap)
    g = e["gas"]
    s, entropy, lam = g["s"] / e["wavelength"], g["entropy"], 1.0
    left, right = shock_fronts(s, entropy)
    if left is None:
        return {"peak_density": float(g["rho"].max()), "shock_width": float("nan"), "preshock_entropy": float("nan")}
    far = np.abs(s) > 0.4 * lam
    initial = float(np.median(entropy[far]))
    post = float(np.median(entropy[np.abs(s) < 0.25 * min(-left, right)]))
    widths, pre = [], []
    for sign, front in ((-1.0, left), (1.0, right)):
        side = sign * s > 0
        f = (np.log(entropy[side]) - np.log(initial)) / (np.log(post) - np.log(initial))
        out = sign * s[side]
        widths.append(np.percentile(out[f > 0.1], 95) - np.percentile(out[f > 0.9], 95))
        ahead = (out > abs(front)) & (out < abs(front) + 0.1 * lam)
        pre.append(np.median(entropy[side][ahead]) / initial if ahead.any() else np.nan)
    return {"peak_density": float(g["rho"].max()), "shock_width": float(np.mean(widths)),
            "preshock_entropy": float(np.nanmean(pre)), "shocks": [left, right]}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 32, 64])
    parser.add_argument("--reference", type=int, default=1024, help="1D reference particles per axis")
    parser.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "out"))
    parser.add_argument("--docs", action="store_true", help="write the table to docs/validation/asph.md")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        wall, ref_snap = run("pancake_1d.toml", args.reference, [], pathlib.Path(tmp) / "ref", 199.0)
        ref = shock_profile(ref_snap)
        print(f"1D reference N = {args.reference}: {wall:.1f} s | peak rho {ref['peak_density']:.1f}, shock width "
              f"{ref['shock_width']:.2e} lambda, pre-shock entropy {ref['preshock_entropy']:.3g} x initial",
              flush=True)
        for name, sets in SCHEMES.items():
            for n in args.sizes:
                wall_pre, snap = run("pancake_2d.toml", n, sets, pathlib.Path(tmp) / f"{name}{n}pre", Z_PRE)
                wall_post, snap_post = run("pancake_2d.toml", n, sets, pathlib.Path(tmp) / f"{name}{n}post", 199.0)
                r = {"scheme": name, "n_per_axis": n, "wall_pre_s": wall_pre, "wall_post_s": wall_post,
                     **pre_caustic(snap), **shock_profile(snap_post)}
                r["peak_density_error"] = abs(r["peak_density"] / ref["peak_density"] - 1.0)
                rows.append(r)
                print(f"{name:16s} {n:4d}^2 | a=0.9ac {wall_pre:6.1f} s: gas x {r['gas_position']:.2e}, rho away "
                      f"{r['density_away']:.2e}, pre-heating {r['preheating']:.2e} | a=5 {wall_post:6.1f} s: peak rho "
                      f"{r['peak_density']:.1f}, shock width {r['shock_width']:.2e}, pre-shock entropy "
                      f"{r['preshock_entropy']:.3g}", flush=True)
    with open(os.path.join(args.out, "asph_vs_sph.json"), "w") as f:
        json.dump({"reference": ref, "rows": rows}, f, indent=1)
    if args.docs:
        from report import table, write_page

        for r in rows:
            r["n"] = f"{r['n_per_axis']}²"
        write_page("asph", "ASPH and tensor SPH", ASPH_INTRO, {"2D pancake": (
            "`runs/pancake_2d.toml` (gas + dark matter, k = (0, 1)) per scheme and resolution, one core.  Before "
            "the caustic (a = 0.9 a_c) against the Zeldovich solution: the largest gas position error (in "
            "wavelengths λ) and the spurious pre-shock heating, the largest T/T_exact − 1 of the converging gas "
            f"(exactly adiabatic flow: 0).  After it (a = 1.25 a_c) against a 1D run at {args.reference} sheets "
            f"(peak ρ/ρ̄ {ref['peak_density']:.0f}, shock width {ref['shock_width']:.2e} λ): the peak density "
            "and the width of the accretion shocks.\n\n" + table(rows, [
                ("scheme", "scheme"), ("n", "N"), ("gas_position", "gas position error [λ]"),
                ("preheating", "pre-shock heating"), ("peak_density", "peak ρ/ρ̄, a = 1.25 a_c"),
                ("shock_width", "shock width [λ]"), ("wall_post_s", "wall to a = 1.25 a_c [s]")],
                {"gas_position": ".2e", "preheating": ".2g", "peak_density": ".0f", "shock_width": ".2e",
                 "wall_post_s": ".1f"}))})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    panels = ((0, "wall_pre_s", "gas_position", "gas position error / lambda, a = 0.9 a_c"),
              (1, "wall_pre_s", "preheating", "spurious pre-shock heating max T/T_exact - 1"),
              (2, "wall_post_s", "peak_density_error", "peak density vs 1D reference, a = 1.25 a_c"))
    for k, wall_key, key, title in panels:
        for name in SCHEMES:
            sub = [r for r in rows if r["scheme"] == name]
            axes[k].loglog([r[wall_key] for r in sub], [max(r[key], 1e-12) for r in sub], "o-", label=name)
        axes[k].set_title(title, fontsize=9)
        axes[k].set_xlabel("wall-clock time [s], one core")
        axes[k].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    png = os.path.join(args.out, "asph_vs_sph.png")
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")


if __name__ == "__main__":
    main()
