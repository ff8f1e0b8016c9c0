"""Sod 1D at increasing resolution: L1 errors against N and against wall time.

    python analysis/convergence.py [--sizes 50 100 200 400 800 1600] [--out analysis/out] [--docs]

Each run is runs/sod_1d.toml with initial_conditions.n_left = N (N left-state
particles, N/8 on the right), t = 0.2; errors on |x - 1| < 0.5.  Prints the
table and the fitted convergence rate (L1 ~ N^-p), writes a PNG with error
against N and against wall-clock time; --docs writes the table to
docs/validation/sph.md ("Sod 1D convergence").
"""
import argparse
import os
import pathlib
import tempfile
import time

import numpy as np

from treesph.exact import exact_profiles, simulated_profiles
from treesph.exact.norms import norms
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"
SPH_INTRO = ("Shock tubes, blasts and implosions against their exact solutions, and SPH's throughput; each "
             "section is written by the script named in its stamp.  Method: [SPH](../schemes/sph.md).")


def run_sod(n, outdir, scene="sod_1d.toml", **overrides):
    sim = Simulation.from_scene(RUNS / scene, quiet=True, initial_conditions={"n_left": n},
                                run={"output_dir": str(outdir), "output_interval": 0.2}, **overrides)
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    p = sim.particles
    pos = p.pos[:, :1]
    x, exact = exact_profiles(sim.scene, pos, sim.time)
    mine = simulated_profiles(sim.scene, pos, p.vel[:, :1], p.rho, p.pressure, p.u)
    window = np.abs(x - 1.0) < 0.5
    return sim, wall, {k: norms(mine[k][window], exact[k][window])["L1"] for k in exact}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 200, 400, 800, 1600])
    parser.add_argument("--out", default="analysis/out")
    parser.add_argument("--docs", action="store_true", help="write the table to docs/validation/sph.md")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            sim, wall, l1 = run_sod(n, pathlib.Path(tmp) / str(n))
            rows.append((sim.particles.n, wall, l1))
            print(f"N = {sim.particles.n:6d}: L1 rho {l1['rho']:.4e}  v {l1['v']:.4e}  P {l1['P']:.4e}  "
                  f"u {l1['u']:.4e}   wall {wall:.2f} s", flush=True)
    ns = np.array([r[0] for r in rows], dtype=float)
    l1 = np.array([r[2]["rho"] for r in rows])
    walls = np.array([r[1] for r in rows])
    rate = -np.polyfit(np.log(ns), np.log(l1), 1)[0]
    print(f"convergence rate of L1(rho): N^-{rate:.2f}")
    if args.docs:
        from report import table, write_page

        body = table([{"n": int(n), "wall": w, **{k: v for k, v in r.items()}} for n, w, r in
                      ((r[0], r[1], r[2]) for r in rows)],
                     [("n", "particles"), ("wall", "wall [s]"), ("rho", "L1(ρ)"), ("v", "L1(v)"), ("P", "L1(P)"),
                      ("u", "L1(u)")], {"wall": ".2f", "rho": ".2e", "v": ".2e", "P": ".2e", "u": ".2e"})
        write_page("sph", "SPH", SPH_INTRO, {"Sod 1D convergence": (
            "`runs/sod_1d.toml` (M4, α = 1, γ = 1.4) at increasing resolution, t = 0.2, L1 errors on "
            "|x − 1| < 0.5 against the exact Riemann solution, one core:\n\n" + body +
            f"\nL1(ρ) converges as **N^-{rate:.2f}**.")})

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for key, style in (("rho", "o-"), ("v", "s-"), ("P", "^-"), ("u", "d-")):
        e = [r[2][key] for r in rows]
        a.loglog(ns, e, style, label=key)
        b.loglog(walls, e, style, label=key)
    a.loglog(ns, l1[0] * (ns / ns[0]) ** -rate, "k:", label=f"N^-{rate:.2f}")
    a.set_xlabel("particles")
    b.set_xlabel("wall time [s], one core")
    for ax in (a, b):
        ax.set_ylabel("L1 error, t = 0.2")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Sod 1D (SPH, M4, alpha = 1): error against resolution and cost")
    fig.tight_layout()
    path = os.path.join(args.out, "sod_convergence.png")
    fig.savefig(path, dpi=110)
    print(f"chart: {path}")


if __name__ == "__main__":
    main()
