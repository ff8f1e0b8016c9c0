"""Periodic gravity: cost against accuracy of TreePM and the mesh alone, against Ewald sums.

    python analysis/bench_periodic.py [--n3d 32768] [--n2d 16384] [--targets 500] [--repeat 3]
                                      [--out analysis/out]

Particles: half uniform, half in a Gaussian clump of width 0.05 L (so both the
near and the far field matter), in a unit periodic cube (3D) or square of rods
(2D).  The reference is the direct Ewald sum (treesph.exact.ewald) on random
targets; the error is |a - a_Ewald| / |a_Ewald| per target.  Each method is
timed over every particle (median of --repeat runs, one core).  Writes a JSON
table and a PNG of the 99th-percentile error against time; --docs writes the table to
docs/validation/periodic.md.
"""
import argparse
import json
import os
import pathlib
import time

import numpy as np

from treesph.exact.ewald import ewald_gravity
from treesph.gravity.periodic import PeriodicGravity

METHODS = [
    ("TreePM, TSC interlaced, tol 1e-2", dict(method="treepm", tolerance=1e-2)),
    ("TreePM, TSC interlaced, tol 1e-3", dict(method="treepm", tolerance=1e-3)),
    ("TreePM, TSC interlaced, tol 1e-4", dict(method="treepm", tolerance=1e-4)),
    ("TreePM, TSC interlaced, tol 1e-5", dict(method="treepm", tolerance=1e-5)),
    ("TreePM, TSC interlaced, r_s = 2 cells", dict(method="treepm", tolerance=1e-4, split_cells=2.0)),
    ("TreePM, CIC (GADGET-2's mesh), cut 4.5 r_s", dict(method="treepm", tolerance=1e-4, assignment="cic",
                                                        interlace=False, cut=4.5)),
    ("PM alone, TSC interlaced", dict(method="pm")),
    ("PM alone, CIC", dict(method="pm", assignment="cic", interlace=False)),
]


def field(rng, n, dim):
    x = rng.random((n, dim))
    x[: n // 2] = np.mod(0.5 + 0.05 * rng.normal(size=(n // 2, dim)), 1.0)
    return x, rng.random(n) + 0.5


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n3d", type=int, default=32768)
    parser.add_argument("--n2d", type=int, default=16384)
    parser.add_argument("--targets", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "out"))
    parser.add_argument("--docs", action="store_true", help="write the table to docs/validation/periodic.md")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rng = np.random.default_rng(2026)
    rows = []
    for dim, n in ((3, args.n3d), (2, args.n2d)):
        x, m = field(rng, n, dim)
        targets = rng.choice(n, size=args.targets, replace=False)
        t0 = time.perf_counter()
        exact, _ = ewald_gravity(x, m, 1.0, targets=targets, chunk=16)
        print(f"{dim}D, N = {n}: Ewald reference on {args.targets} targets in {time.perf_counter() - t0:.1f} s",
              flush=True)
        pos = np.zeros((n, 3))
        pos[:, :dim] = x
        for label, kw in METHODS:
            solver = PeriodicGravity(dim, [1.0] * dim, 1.0, **kw)
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                acc, _ = solver.accelerations(pos, m)
                times.append(time.perf_counter() - t0)
            err = np.linalg.norm(acc[targets, :dim] - exact, axis=1) / np.linalg.norm(exact, axis=1)
            row = {"dim": dim, "n": n, "method": label, "time_s": float(np.median(times)),
                   "median_error": float(np.median(err)), "p99_error": float(np.percentile(err, 99)),
                   "mesh": int(solver._mesh_size(n)[0]),
                   "interactions_per_particle": float(np.median(solver.work)) if solver.work is not None else 0.0}
            rows.append(row)
            print(f"  {label:45s} mesh {row['mesh']:4d}  {row['time_s']:7.3f} s  median {row['median_error']:.2e}"
                  f"  p99 {row['p99_error']:.2e}  ({row['interactions_per_particle']:.0f} short-range "
                  "interactions per particle)", flush=True)
    with open(os.path.join(args.out, "bench_periodic.json"), "w") as f:
        json.dump(rows, f, indent=1)
    if args.docs:
        from report import table, write_page

        for r in rows:
            r["case"] = f"{r['dim']}D, N = {r['n']}, mesh {r['mesh']}^{r['dim']}"
        write_page("periodic", "Periodic gravity", (
            "TreePM and the mesh alone against direct Ewald sums (`treesph.exact.ewald`) on a clustered field "
            f"(half uniform, half a Gaussian clump of width 0.05 L), {args.targets} random targets, every particle "
            f"timed (median of {args.repeat}), one core.  Method: [gravity](../schemes/gravity.md).\n\n"
            + table(rows, [("case", "case"), ("method", "method"), ("time_s", "time [s]"),
                           ("median_error", "median error"), ("p99_error", "p99 error"),
                           ("interactions_per_particle", "short-range interactions per particle")],
                    {"time_s": ".3f", "median_error": ".1e", "p99_error": ".1e",
                     "interactions_per_particle": ".0f"})))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, dim in zip(axes, (3, 2)):
        for r in [r for r in rows if r["dim"] == dim]:
            ax.loglog(r["time_s"], r["p99_error"], "o")
            ax.annotate(r["method"], (r["time_s"], r["p99_error"]), fontsize=6)
        ax.set_xlabel("time for all particles [s]")
        ax.set_ylabel("99th-percentile relative force error vs Ewald")
        ax.set_title(f"{dim}D, N = {rows[0 if dim == 3 else -1]['n']}")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    png = os.path.join(args.out, "bench_periodic.png")
    fig.savefig(png, dpi=110)
    print(f"chart: {png}")


if __name__ == "__main__":
    main()
