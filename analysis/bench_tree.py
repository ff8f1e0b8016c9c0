"""Benchmark of the hashed oct-tree: gravity cost against accuracy, neighbour search, memory.

    python analysis/bench_tree.py                 # full run (N = 1e4, 1e5, 1e6; a few minutes)
    python analysis/bench_tree.py --quick         # N = 1e4 only, no 1e6 neighbour test (~1 minute)
    python analysis/bench_tree.py --docs          # full run, tables to docs/validation/tree.md

On a 3D Plummer sphere (G = 1, total mass 1, no softening) it prints for each N
the build time, the gravity time, interactions per particle, the 50th and 99th
percentile relative force error against direct summation on 1000 random
particles, the interaction rate and bytes per particle, sweeping the
Barnes-Hut angle theta and the Salmon-Warren tolerance.  On the same particles
in the same run it measures REBOUND's tree (monopole, opening_angle2 = theta^2)
and pytreegrav (quadrupole and monopole), and writes a chart of error against
time (speed and accuracy on one chart).  Ratios "at equal error" interpolate
each code's time-error curve (log-log) at a 99th-percentile error of 1e-3 and
5e-3.  Neighbours: N = 1e6 uniform points in a periodic unit box, ~50
neighbours each, treesph (build + CSR lists, both directions) against scipy's
cKDTree (build + query_pairs, each pair once).  Timings are medians of
repeats, one thread.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import ctypes
import json
import resource
import time

import numpy as np

from treesph import Tree, direct_gravity


def plummer(n, seed=1):
    rng = np.random.default_rng(seed)
    r = 1.0 / np.sqrt(rng.uniform(0.0, 1.0, n) ** (-2.0 / 3.0) - 1.0)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return r[:, None] * v, np.full(n, 1.0 / n)


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def errors(acc, sub, acc_ref):
    e = np.linalg.norm(acc[sub] - acc_ref, axis=1) / np.linalg.norm(acc_ref, axis=1)
    return float(np.percentile(e, 50)), float(np.percentile(e, 99))


def rebound_tree(pos, mass, theta):
    """REBOUND's tree gravity (pip build: monopole, one particle per leaf); seconds and (N, 3) accelerations."""
    import rebound

    sim = rebound.Simulation()
    sim.G = 1.0
    sim.root_size = 2.05 * float(np.abs(pos).max())
    sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    sim.gravity = "tree"
    sim.boundary = "open"
    sim.opening_angle2 = theta * theta
    for (x, y, z), m in zip(pos, mass):
        sim.add(m=float(m), x=float(x), y=float(y), z=float(z))
    t0 = time.perf_counter()
    rebound.clibrebound.reb_simulation_update_acceleration(ctypes.byref(sim))
    elapsed = time.perf_counter() - t0
    size = ctypes.sizeof(rebound.Particle)
    address = ctypes.cast(sim._particles, ctypes.c_void_p).value
    raw = np.frombuffer((ctypes.c_char * (sim.N * size)).from_address(address), dtype=np.float64)
    raw = raw.reshape(sim.N, size // 8)
    col = rebound.Particle.ax.offset // 8
    return elapsed, raw[:, col:col + 3].copy()


def time_at_error(points, target):
    """Interpolate a (time, p99 error) curve, log-log, at `target`; None if the curve does not reach it."""
    pts = sorted((e, t) for t, e in points)
    errs = np.array([p[0] for p in pts])
    times = np.array([p[1] for p in pts])
    if target < errs.min() or target > errs.max():
        return None
    # lower envelope: the cheapest time among runs at least as accurate as each error
    order = np.argsort(errs)
    le, lt = np.log(errs[order]), np.log(times[order])
    lt = np.minimum.accumulate(lt)
    return float(np.exp(np.interp(np.log(target), le, lt)))


def bench_gravity(n, args, results):
    pos, mass = plummer(n)
    rng = np.random.default_rng(3)
    sub = rng.choice(n, min(1000, n), replace=False)
    t0 = time.perf_counter()
    acc_ref, _ = direct_gravity(pos, mass, 0.0, targets=sub)
    t_direct = (time.perf_counter() - t0) * n / len(sub)
    repeats = 3 if n <= 100_000 else 1
    t_build, tree = median_time(lambda: Tree(pos, mass), repeats)
    row = {"n": n, "build_s": t_build, "direct_estimate_s": t_direct, "treesph_bh": [], "treesph_sw": []}
    thetas = args.thetas if n <= 100_000 else [0.4, 0.6, 0.8, 1.0]
    print(f"\nN = {n:.0e} Plummer sphere: build {t_build:.3f} s, direct summation (estimated) {t_direct:.1f} s")
    print(f"{'method':>22} {'time s':>8} {'p50 err':>9} {'p99 err':>9} {'inter/part':>10} {'rate /s':>9}")

    def report(label, seconds, acc, stats, bucket):
        p50, p99 = errors(acc, sub, acc_ref)
        inter = stats["particle_particle"] + stats["particle_cell"]
        rate = inter / seconds
        bucket.append({"label": label, "time_s": seconds, "p50": p50, "p99": p99,
                       "interactions_per_particle": inter / n, "rate": rate})
        print(f"{label:>22} {seconds:8.3f} {p50:9.2e} {p99:9.2e} {inter / n:10.0f} {rate:9.2e}")

    for theta in thetas:
        t, (acc, _) = median_time(lambda: tree.gravity(theta=theta), repeats)
        report(f"treesph bh theta={theta}", t, acc, tree.stats, row["treesph_bh"])
    reference, _ = tree.gravity(theta=0.7)
    tols = args.tolerances if n <= 100_000 else [1e-2, 1e-3]
    for tol in tols:
        t, (acc, _) = median_time(lambda: tree.gravity(criterion="sw", tolerance=tol,
                                                       reference_acceleration=reference), repeats)
        report(f"treesph sw tol={tol:g}", t, acc, tree.stats, row["treesph_sw"])
    tree.hot.build_moments()
    user_arrays = pos.nbytes + mass.nbytes + acc.nbytes + acc[:, 0].nbytes  # pos, mass, acc, pot
    row["bytes_per_particle"] = (tree.memory_bytes() + user_arrays) / n
    print(f"memory: {row['bytes_per_particle']:.0f} bytes per particle (input pos+mass, output acc+pot, "
          f"tree with key-ordered copies, cells, hash table, moments); peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")

    if n <= args.peer_max_n:
        row["rebound"] = []
        for theta in args.rebound_thetas:
            t, acc = rebound_tree(pos, mass, theta)
            p50, p99 = errors(acc, sub, acc_ref)
            row["rebound"].append({"label": f"rebound theta={theta}", "time_s": t, "p50": p50, "p99": p99})
            print(f"{'rebound theta=' + str(theta):>22} {t:8.3f} {p50:9.2e} {p99:9.2e}")
        try:
            from pytreegrav import Accel
        except ImportError:
            print("pytreegrav not installed (pip install -e '.[analysis]'): skipped")
        else:
            Accel(pos[:2000], mass[:2000], np.zeros(2000), theta=0.5, quadrupole=True, parallel=False)  # JIT
            Accel(pos[:2000], mass[:2000], np.zeros(2000), theta=0.5, quadrupole=False, parallel=False)
            for quad in (True, False):
                key = "pytreegrav_quadrupole" if quad else "pytreegrav_monopole"
                row[key] = []
                for theta in args.peer_thetas:
                    t, acc = median_time(lambda: Accel(pos, mass, np.zeros(n), theta=theta, G=1.0,
                                                       quadrupole=quad, parallel=False), 1)
                    p50, p99 = errors(acc, sub, acc_ref)
                    label = f"ptg {'quad' if quad else 'mono'} theta={theta}"
                    row[key].append({"label": label, "time_s": t, "p50": p50, "p99": p99})
                    print(f"{label:>22} {t:8.3f} {p50:9.2e} {p99:9.2e}")
        mine = [(p["time_s"], p["p99"]) for p in row["treesph_bh"] + row["treesph_sw"]]
        row["ratios"] = {}
        for target in (1e-3, 5e-3):
            t_mine = time_at_error(mine, target)
            for peer in ("rebound", "pytreegrav_quadrupole", "pytreegrav_monopole"):
                if peer not in row:
                    continue
                t_peer = time_at_error([(p["time_s"], p["p99"]) for p in row[peer]], target)
                ratio = t_peer / t_mine if (t_peer and t_mine) else None
                row["ratios"][f"{peer}@{target:g}"] = ratio
                if ratio:
                    print(f"at p99 error {target:g}: treesph is {ratio:.1f}x faster than {peer}")
                else:
                    who = "treesph's" if t_mine is None else f"{peer}'s"
                    print(f"at p99 error {target:g}: {who} sweep does not reach this error; no ratio")
    results["gravity"].append(row)
    return row


def chart(row, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    styles = {"treesph_bh": ("o-", "treesph, Barnes-Hut theta"), "treesph_sw": ("s-", "treesph, Salmon-Warren tol"),
              "rebound": ("^--", "REBOUND tree (monopole)"),
              "pytreegrav_quadrupole": ("v--", "pytreegrav quadrupole"),
              "pytreegrav_monopole": ("d--", "pytreegrav monopole")}
    for key, (style, label) in styles.items():
        if key in row and row[key]:
            pts = sorted(row[key], key=lambda p: p["time_s"])
            ax.loglog([p["time_s"] for p in pts], [p["p99"] for p in pts], style, label=label)
    for target in (1e-3, 5e-3):
        ax.axhline(target, color="grey", lw=0.5)
    ax.set_xlabel("gravity time, one core [s]")
    ax.set_ylabel("99th percentile relative force error")
    ax.set_title(f"Plummer sphere, N = {row['n']:.0e}: error against cost")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"chart: {path}")


def bench_neighbors(n, results, repeats=3):
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 1.0, (n, 3))
    radius = (50.0 * 3.0 / (4.0 * np.pi * n)) ** (1.0 / 3.0)

    def mine():
        tree = Tree(pos, 1.0, box=1.0)
        return tree.neighbors(radius)

    def theirs():
        return cKDTree(pos, boxsize=1.0).query_pairs(radius, output_type="ndarray")

    t_mine, (offsets, index) = median_time(mine, repeats)
    t_theirs, pairs = median_time(theirs, repeats)
    assert index.size == 2 * len(pairs), "treesph and cKDTree disagree on the number of pairs"
    row = {"n": n, "neighbors_per_particle": index.size / n, "treesph_s": t_mine, "ckdtree_s": t_theirs,
           "ratio": t_theirs / t_mine}
    print(f"\nneighbours, N = {n:.0e} uniform periodic, {index.size / n:.1f} per particle: "
          f"treesph build + lists {t_mine:.2f} s, cKDTree build + query_pairs {t_theirs:.2f} s "
          f"-> {t_theirs / t_mine:.1f}x")
    results["neighbors"].append(row)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="N = 1e4 only; small neighbour test")
    parser.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    parser.add_argument("--peer-max-n", type=float, default=1e5, help="largest N to run the peers on")
    parser.add_argument("--out", default="analysis/out")
    parser.add_argument("--docs", action="store_true", help="write the tables to docs/validation/tree.md")
    args = parser.parse_args()
    args.thetas = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0]
    args.tolerances = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4]
    args.rebound_thetas = [0.2, 0.25, 0.35, 0.5, 0.7, 1.0]
    args.peer_thetas = [0.3, 0.4, 0.5, 0.7, 1.0]
    sizes = [int(1e4)] if args.quick else [int(s) for s in args.sizes]
    os.makedirs(args.out, exist_ok=True)
    results = {"gravity": [], "neighbors": []}
    for n in sizes:
        row = bench_gravity(n, args, results)
        if "rebound" in row:
            chart(row, os.path.join(args.out, f"gravity_error_vs_time_N{n:.0e}.png".replace("+", "")))
    bench_neighbors(100_000 if args.quick else 1_000_000, results)
    with open(os.path.join(args.out, "bench_tree.json"), "w") as f:
        json.dump(results, f, indent=1)
    print(f"results: {os.path.join(args.out, 'bench_tree.json')}")
    if args.docs:
        docs(results)


def docs(results):
    from report import table, write_page

    parts = []
    names = {"treesph_bh": "treesph Barnes–Hut", "treesph_sw": "treesph Salmon–Warren", "rebound": "REBOUND tree",
             "pytreegrav_quadrupole": "pytreegrav quadrupole", "pytreegrav_monopole": "pytreegrav monopole"}
    for row in results["gravity"]:
        rows = [{"code": names[key], **p} for key in names for p in row.get(key, [])]
        parts.append(f"### N = {row['n']:.0e}\n\nBuild {row['build_s']:.3f} s; direct summation would take "
                     f"{row['direct_estimate_s']:.0f} s; {row['bytes_per_particle']:.0f} bytes per particle "
                     "(positions, masses, accelerations, potentials and the whole tree with moments).\n\n"
                     + table(rows, [("label", "method"), ("time_s", "time [s]"), ("p50", "p50 error"),
                                    ("p99", "p99 error"), ("interactions_per_particle", "interactions per particle"),
                                    ("rate", "interactions/s")],
                             {"time_s": ".3f", "p50": ".1e", "p99": ".1e", "interactions_per_particle": ".0f",
                              "rate": ".2e"}))
        ratios = {k: v for k, v in row.get("ratios", {}).items() if v}
        if ratios:
            parts.append("At equal 99th-percentile error (each code's time-error curve interpolated): treesph is "
                         + ", ".join(f"**{v:.1f}×** faster than {k.split('@')[0]} at {k.split('@')[1]}"
                                     for k, v in ratios.items()) + ".\n")
    for row in results["neighbors"]:
        parts.append(f"### Neighbours\n\nN = {row['n']:.0e} uniform points in a periodic unit box, "
                     f"{row['neighbors_per_particle']:.1f} neighbours each: treesph build + CSR lists (both "
                     f"directions) {row['treesph_s']:.2f} s, scipy cKDTree build + query_pairs {row['ckdtree_s']:.2f} s: "
                     f"**{row['ratio']:.1f}×**.\n")
    write_page("tree", "Tree gravity and neighbours", (
        "A 3D Plummer sphere (G = 1, no softening); errors against direct summation on 1000 random particles; "
        "one thread; medians of 3 at N ≤ 1e5; the peers on the same particles in the same run.  Method: "
        "[gravity](../schemes/gravity.md).\n\n" + "\n".join(parts)))


if __name__ == "__main__":
    main()
