"""SPH throughput and a side-by-side with PySPH.

    python analysis/bench_sph.py                  # 3D Sedov, N ~ 1e5 (46^3), and the PySPH Sod comparison
    python analysis/bench_sph.py --n-per-axis 100 # N = 1e6 (long)
    python analysis/bench_sph.py --pysph-python /path/to/venv/bin/python   # PySPH in another environment
    python analysis/bench_sph.py --docs           # and write the tables to docs/validation/sph.md
    python analysis/bench_sph.py --switch-cost --skip-pysph --docs   # what the switches cost (only)

Part 1: runs/sedov_3d.toml (M4, ~58 neighbours, individual time steps with the
limiter) at n^3 particles to t = 0.05; prints particle updates per second
(one core) and where the time goes: tree build/refit, neighbour search,
density (h iteration), forces, time integration, output.

Part 2: Sod 1D at PySPH's resolution, treesph against PySPH's
gas_dynamics.sod_shocktube (its default scheme, cubic spline kernel) in the
same run: wall time per step and L1 errors of both outputs against the same
exact Riemann solution on |x| < 0.5 (PySPH's tube is centred on 0).

--switch-cost: the Sedov run of part 1 with constant alpha = 1, the Cullen-Dehnen switch, and
Cullen-Dehnen with the conductivity switch, interleaved (A B C A B C ...) `--repeats` times:
the median updates per second of each and its ratio to constant alpha (the switches change the
flow, hence the number of updates a little, so throughput is the measure).
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from treesph.exact import riemann
from treesph.exact.norms import norms
from treesph.simulation import Simulation

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"


SWITCHES = {
    "α = 1": {"viscosity": {"alpha": 1.0, "switch": "none"}},
    "Cullen–Dehnen": {"viscosity": {"alpha": 0.0, "switch": "cullen_dehnen", "alpha_min": 0.0}},
    "Cullen–Dehnen + conductivity switch": {"viscosity": {"alpha": 0.0, "switch": "cullen_dehnen", "alpha_min": 0.0},
                                            "conductivity": {"switch": "price2008"}},
}


def sedov(n, end_time, overrides=None, say=True):
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_scene(RUNS / "sedov_3d.toml", quiet=True, initial_conditions={"n_per_axis": n},
                                    run={"output_dir": tmp, "end_time": end_time, "output_interval": end_time},
                                    **(overrides or {}))
        t0 = time.perf_counter()
        sim.run()
        wall = time.perf_counter() - t0
    parts = dict(sim.timings)
    hydro = parts.pop("hydro")
    split = {"tree": parts["tree"], **sim.hydro.timings}
    split["other hydro (EOS, switches)"] = hydro - sum(sim.hydro.timings.values())
    split["time integration"] = parts["integrate"]
    split["output"] = parts["output"]
    if not say:
        return {"n": sim.particles.n, "updates": sim.updates, "wall_s": wall, "updates_per_s": sim.updates / wall}
    print(f"3D Sedov, N = {sim.particles.n} ({n}^3), t = {end_time}: {sim.step_number} steps, "
          f"{sim.updates} particle updates in {wall:.1f} s -> {sim.updates / wall:.3g} updates/s per core; "
          f"median neighbours {np.median(sim.particles.neighbours):.0f}")
    for key, value in split.items():
        print(f"    {key:>28}: {value:7.2f} s  ({100 * value / wall:4.1f}%)")
    return {"n": sim.particles.n, "steps": sim.step_number, "updates": sim.updates, "wall_s": wall,
            "updates_per_s": sim.updates / wall, "split_s": split}


def switch_cost(n, end_time, repeats):
    """Median throughput per switch setting, the settings interleaved (a shared machine's load
    drifts; interleaving spreads it over all of them)."""
    samples = {name: [] for name in SWITCHES}
    for _ in range(repeats):
        for name, overrides in SWITCHES.items():
            samples[name].append(sedov(n, end_time, overrides, say=False))
    base = float(np.median([s["updates_per_s"] for s in samples["α = 1"]]))
    rows = []
    for name, runs in samples.items():
        rate = float(np.median([s["updates_per_s"] for s in runs]))
        rows.append({"setting": name, "updates": int(np.median([s["updates"] for s in runs])), "rate": rate,
                     "ratio": rate / base, "repeats": len(runs)})
        print(f"{name:>36}: {rate:.4g} updates/s (median of {len(runs)}), {rate / base:.3f} of alpha = 1")
    return {"n": samples["α = 1"][0]["n"], "end_time": end_time, "rows": rows}


EXPORT = """
import sys, numpy as np
from pysph.solver.utils import load, get_files
d = load(get_files(sys.argv[1])[-1])
f = d["arrays"]["fluid"]
np.savez(sys.argv[2], x=f.x, rho=f.rho, v=f.u, p=f.p, t=d["solver_data"]["t"], steps=d["solver_data"]["count"])
"""


def l1_sod(x, rho, v, p, t, x0, window):
    rho_e, v_e, p_e = riemann.sample((x - x0) / t, (1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4)
    m = np.abs(x - x0) < window
    return {"rho": norms(rho[m], rho_e[m])["L1"], "v": norms(v[m], v_e[m])["L1"], "P": norms(p[m], p_e[m])["L1"]}


def sod_side_by_side(python, n_left, window=0.45):
    """PySPH's gas_dynamics.sod_shocktube (scheme mpm: Monaghan-Price-Morris, cubic spline, its
    defaults otherwise; n_left particles on its left half [-0.5, 0)) and runs/sod_1d.toml at the
    same spacing: 2 n_left on the left half [0, 1) of treesph's periodic tube, which holds the
    mirror fan as well, so treesph moves twice PySPH's particles."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [python, "-m", "pysph.tools.cli", "run", "gas_dynamics.sod_shocktube", "--scheme", "mpm",
               "--kernel", "CubicSpline", "--nl", str(n_left), "--tf", "0.2", "-d", tmp]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"PySPH failed: {res.stderr[-1500:]}")
        run_s = float(res.stdout.split("Run took:")[1].split()[0])
        dump = os.path.join(tmp, "last.npz")
        subprocess.run([python, "-c", EXPORT, tmp, dump], check=True)
        d = np.load(dump)
        theirs = {"n": int(d["x"].size), "steps": int(d["steps"]), "run_s": run_s,
                  "l1": l1_sod(d["x"], d["rho"], d["v"], d["p"], float(d["t"]), 0.0, window)}
        sim = Simulation.from_scene(RUNS / "sod_1d.toml", quiet=True, initial_conditions={"n_left": 2 * n_left},
                                    run={"output_dir": tmp, "output_interval": 0.2})
        t0 = time.perf_counter()
        sim.run()
        wall = time.perf_counter() - t0
        p = sim.particles
        ours = {"n": p.n, "steps": sim.step_number, "run_s": wall,
                "l1": l1_sod(p.pos[:, 0], p.rho, p.vel[:, 0], p.pressure, sim.time, 1.0, window)}
    print(f"\nSod 1D, t = 0.2, left-state spacing {0.5 / n_left:.3g}, L1 on |x - x0| < {window}:")
    print(f"{'code':>8} {'N':>6} {'steps':>6} {'run s':>8} {'ms/step':>8} {'L1 rho':>9} {'L1 v':>9} {'L1 P':>9}")
    for name, r in (("treesph", ours), ("PySPH", theirs)):
        print(f"{name:>8} {r['n']:6d} {r['steps']:6d} {r['run_s']:8.2f} {1e3 * r['run_s'] / r['steps']:8.3f} "
              f"{r['l1']['rho']:9.2e} {r['l1']['v']:9.2e} {r['l1']['P']:9.2e}")
    print(f"treesph / PySPH run time: {ours['run_s'] / theirs['run_s']:.3f}; L1(rho) ratio "
          f"{ours['l1']['rho'] / theirs['l1']['rho']:.2f}")
    return {"treesph": ours, "pysph": theirs}


def docs(results):
    from convergence import SPH_INTRO
    from report import table, write_page

    sections = {}
    if "sedov" in results:
        r = results["sedov"]
        split = [{"stage": k, "s": v, "share": 100 * v / r["wall_s"]} for k, v in r["split_s"].items()]
        sections["Throughput"] = (
            f"`runs/sedov_3d.toml` at N = {r['n']:,} (M4, ~58 neighbours, individual time steps with the limiter) "
            f"to t = 0.05 on one core: {r['steps']} steps, {r['updates']:,} particle updates in {r['wall_s']:.1f} s, "
            f"**{r['updates_per_s']:.3g} particle updates per second**.  A rate depends on the machine and its load "
            "(the stamp says which): two versions are compared side by side on one machine by "
            "`analysis/compare_checkouts.py`, never across stamps.\n\n"
            + table(split, [("stage", "stage"), ("s", "seconds"), ("share", "% of the run")],
                    {"s": ".2f", "share": ".1f"}))
    if "switch_cost" in results:
        r = results["switch_cost"]
        sections["What the switches cost"] = (
            f"`runs/sedov_3d.toml` at N = {r['n']:,} to t = {r['end_time']} on one core, the settings interleaved "
            f"(A B C A B C ...), median throughput of each against constant α = 1:\n\n"
            + table(r["rows"], [("setting", "viscosity / conductivity"), ("updates", "particle updates"),
                                ("rate", "updates/s"), ("ratio", "÷ α = 1"), ("repeats", "runs")],
                    {"rate": ".4g", "ratio": ".3f"}))
    if "sod_vs_pysph" in results:
        rows = []
        for pair in results["sod_vs_pysph"]:
            for code in ("treesph", "pysph"):
                x = pair[code]
                rows.append({"code": code, "n": x["n"], "steps": x["steps"], "run": x["run_s"],
                             "rho": x["l1"]["rho"], "v": x["l1"]["v"], "P": x["l1"]["P"]})
        sections["Sod 1D against PySPH"] = (
            "PySPH's `gas_dynamics.sod_shocktube --scheme mpm --kernel CubicSpline` and `runs/sod_1d.toml` at the "
            "same particle spacing, in the same run (treesph's periodic tube carries the mirror fan, so it moves "
            "twice the particles); L1 on |x − x0| < 0.45 against the same exact solution:\n\n"
            + table(rows, [("code", "code"), ("n", "N"), ("steps", "steps"), ("run", "run [s]"), ("rho", "L1(ρ)"),
                           ("v", "L1(v)"), ("P", "L1(P)")], {"run": ".2f", "rho": ".2e", "v": ".2e", "P": ".2e"}))
    write_page("sph", "SPH", SPH_INTRO, sections)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-per-axis", type=int, default=46)
    parser.add_argument("--end-time", type=float, default=0.05)
    parser.add_argument("--pysph-python", default=sys.executable, help="a Python with pysph installed")
    parser.add_argument("--skip-pysph", action="store_true")
    parser.add_argument("--sod-sizes", type=int, nargs="+", default=[200, 400, 800],
                        help="PySPH --nl values (left-state particles on its half-unit left side)")
    parser.add_argument("--out", default="analysis/out")
    parser.add_argument("--docs", action="store_true", help="write the tables to docs/validation/sph.md")
    parser.add_argument("--switch-cost", action="store_true", help="only the cost of the viscosity switches")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    if args.switch_cost:
        results = {"switch_cost": switch_cost(args.n_per_axis, args.end_time, args.repeats)}
        if args.docs:
            docs(results)
        return
    results = {"sedov": sedov(args.n_per_axis, args.end_time)}
    have_pysph = subprocess.run([args.pysph_python, "-c", "import pysph"], capture_output=True).returncode == 0
    if not args.skip_pysph and not have_pysph:
        print(f"\nPySPH is not importable by {args.pysph_python} (pip install pysph, or --pysph-python): "
              "the Sod comparison is skipped")
    if not args.skip_pysph and have_pysph:
        results["sod_vs_pysph"] = [sod_side_by_side(args.pysph_python, n) for n in args.sod_sizes]
    if args.docs:
        docs(results)
    with open(os.path.join(args.out, "bench_sph.json"), "w") as f:
        json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
