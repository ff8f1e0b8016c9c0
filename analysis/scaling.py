"""Strong and weak scaling from 1 to 2 ranks (a benchmark, not a test).

    python analysis/scaling.py                     # N ~ 1e5 and 1e6, strong and weak, ~5 minutes
    python analysis/scaling.py --sizes 46 --steps 3   # quick
    python analysis/scaling.py --individual 3         # whole runs with individual time steps
    python analysis/scaling.py --individual 3 --large-individual   # ... and Sedov 100^3 once (~35 min more)
    python analysis/scaling.py --memory               # peak memory slope per particle, 50^3 -> 100^3 (~10 min)
    python analysis/scaling.py --large 216 --steps 3  # one 2-rank run of 216^3 ~ 1e7 particles, per stage

Workload: runs/sedov_gravity_3d.toml (3D Sedov blast with self-gravity in an
isolated cube: tree gravity with the Salmon-Warren criterion, SPH with M4),
n^3 particles, global time steps so every step moves every particle; after
the first force evaluation, `--steps` steps are timed.  Each rank count runs
in its own `mpiexec -n R`.  The table follows the seed's Warren et al. "SPH
Performance" table: seconds per step for the tree build (with the domain
decomposition), density (with the halo exchange), forces (SPH and gravity
with the locally essential tree), the imbalance (largest minus mean busy
time of the ranks), the communication (time inside treesph's collectives,
waiting included) and the total, and the parallel efficiency
T(1) / (R T(R)) (weak scaling: T(1, N) / T(R, R N)).  Writes
analysis/out/scaling.png and scaling.json; --docs the tables to docs/validation/scaling.md.
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def worker(args):
    import numpy as np
    from mpi4py import MPI

    from treesph.parallel import mpi
    from treesph.parallel.mpi import install_abort_hook
    from treesph.simulation import Simulation

    comm = MPI.COMM_WORLD
    install_abort_hook(comm)
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_scene(ROOT / "runs" / "sedov_gravity_3d.toml", comm=comm, quiet=True,
                                    initial_conditions={"n_per_axis": args.n},
                                    integrator={"timestep": "global"},
                                    run={"output_dir": tmp if comm.rank == 0 else tmp, "end_time": 1.0,
                                         "output_interval": 1.0})
        sim.run(until=0.0)  # the first force evaluation and snapshot 0, not timed
        for key in sim.timings:
            sim.timings[key] = 0.0
        for key in sim.hydro.timings:
            sim.hydro.timings[key] = 0.0
        mpi.timers["communication"] = 0.0
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            sim.step()
        comm.Barrier()
        wall = (time.perf_counter() - t0) / args.steps
        t = {k: v / args.steps for k, v in sim.timings.items()}
        h = {k: v / args.steps for k, v in sim.hydro.timings.items()}
        comm_s = mpi.timers["communication"] / args.steps
        busy = t["tree"] + t["hydro"] + t["gravity"] + t["integrate"] - comm_s
        import resource

        row = {"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               "tree": t["tree"], "density": h["neighbour search"] + h["density"],
               "force": h["forces"] + t["gravity"], "hydro_total": t["hydro"], "communication": comm_s,
               "busy": busy, "n_local": sim.particles.n}
        rows = comm.gather(row, root=0)
        n_total = comm.allreduce(sim.particles.n)
    if comm.rank == 0:
        mean_busy = float(np.mean([r["busy"] for r in rows]))
        out = {"ranks": comm.size, "n": int(n_total), "steps": args.steps, "total": wall,
               "tree": float(np.max([r["tree"] for r in rows])),
               "density": float(np.max([r["density"] for r in rows])),
               "force": float(np.max([r["force"] for r in rows])),
               "communication": float(np.max([r["communication"] for r in rows])),
               "imbalance": float(np.max([r["busy"] for r in rows]) - mean_busy),
               "particles_per_rank": [r["n_local"] for r in rows],
               "peak_rss_mb_per_rank": [r["peak_rss_mb"] for r in rows]}
        print("RESULT " + json.dumps(out), flush=True)


def launch(ranks, n, steps, extra_env=None):
    here = pathlib.Path(sys.executable).parent / "mpiexec"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", **(extra_env or {}))
    cmd = [str(here) if here.exists() else "mpiexec", "-n", str(ranks), sys.executable, __file__, "--worker",
           "--n", str(n), "--steps", str(steps)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if res.returncode != 0:
        raise RuntimeError(res.stdout[-2000:] + res.stderr[-3000:])
    line = [l for l in res.stdout.splitlines() if l.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def table(title, rows, base):
    print(f"\n{title}")
    print(f"{'ranks':>5} {'N':>9} {'tree':>7} {'density':>8} {'force':>7} {'imbal.':>7} {'comm.':>7} "
          f"{'total':>7} {'speed-up':>8} {'effic.':>7}")
    for r in rows:
        speedup = base["total"] / r["total"] * (r["n"] / base["n"])
        eff = speedup / r["ranks"]
        r["speedup"], r["efficiency"] = speedup, eff
        print(f"{r['ranks']:5d} {r['n']:9d} {r['tree']:7.2f} {r['density']:8.2f} {r['force']:7.2f} "
              f"{r['imbalance']:7.2f} {r['communication']:7.2f} {r['total']:7.2f} {speedup:8.2f} {eff:7.0%}"
              f"   peak memory {max(r['peak_rss_mb_per_rank']):.0f} MB/rank "
              f"({max(r['peak_rss_mb_per_rank']) * 2 ** 20 / max(r['particles_per_rank']):.0f} B/particle)")


def docs(results, steps):
    from report import table as markdown, write_page

    rows = []
    for kind, group in [(f"strong, N = {r[0]['n']:,}", r) for r in results["strong"].values()] + \
            [(f"weak, N/rank ≈ {results['weak'][0]['n']:,}", results["weak"])]:
        for r in group:
            rows.append({"case": kind, **r, "memory": max(r["peak_rss_mb_per_rank"]) * 2 ** 20
                         / max(r["particles_per_rank"])})
    columns = [("case", "case"), ("ranks", "ranks"), ("n", "N"), ("tree", "tree"), ("density", "density"),
               ("force", "force"), ("imbalance", "imbalance"), ("communication", "comm."), ("total", "total"),
               ("speedup", "speed-up"), ("efficiency", "efficiency"), ("memory", "peak B/particle (largest rank)")]
    fmt = {k: ".2f" for k in ("tree", "density", "force", "imbalance", "communication", "total", "speedup")}
    fmt.update(efficiency=".0%", memory=".0f", n=",")
    write_page("scaling", "MPI scaling", INTRO, {"Global time steps": (
        "`runs/sedov_gravity_3d.toml` (3D Sedov blast with tree self-gravity, Salmon–Warren criterion, SPH with "
        f"M4), global time steps so every step moves every particle, {steps} timed steps; seconds per step of the "
        "slowest rank in the layout of the seed's Warren et al. \"SPH Performance\" table, each rank count in its "
        "own `mpiexec` on this machine.  Tree includes the domain decomposition; density the halo exchanges; force "
        "the SPH forces and gravity with the locally essential tree; communication is the time inside treesph's "
        "collectives (waiting included).  Peak memory per particle includes the interpreter.  Design: "
        "[MPI](../mpi.md).\n\n" + markdown(rows, columns, fmt))})


INTRO = ("Parallel efficiency from 1 to 2 ranks on this 2-core machine, each section written by the mode of "
         "`analysis/scaling.py` named in its stamp.")
#: the whole-run cases with individual time steps: (label, scene, settings)
INDIVIDUAL = (("Sedov 3D, 48^3, hydro only", "runs/sedov_3d.toml", ["initial_conditions.n_per_axis=48"]),
              ("Sedov 3D with self-gravity, 46^3", "runs/sedov_gravity_3d.toml",
               ["initial_conditions.n_per_axis=46", "integrator.timestep=individual"]))
#: the issue's larger case (10^6 particles, ~20 minutes serial): with --large-individual, run once each
INDIVIDUAL_LARGE = (("Sedov 3D, 100^3, hydro only", "runs/sedov_3d.toml", ["initial_conditions.n_per_axis=100"]),)


def _command(ranks, scene, sets, out):
    launch = [sys.executable] if ranks == 1 else ["mpiexec", "-n", str(ranks), sys.executable]
    return launch + ["-m", "treesph", "run", scene, "--out", out, "--overwrite"] + [a for k in sets for a in ("--set", k)]


def _summary(stdout):
    import re

    line = [x for x in stdout.splitlines() if x.startswith("done:")][-1]
    steps, updates = re.search(r"(\d+) steps, (\d+) particle updates", line).groups()
    return int(steps), int(updates)


def whole_run(ranks, scene, sets, out):
    """Wall time of one whole run (the process, start to end) and its printed steps and updates."""
    t0 = time.perf_counter()
    done = subprocess.run(_command(ranks, scene, sets, out), cwd=ROOT, check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    steps, updates = _summary(done)
    return {"wall": wall, "steps": steps, "updates": updates}


def serial_pair(scene, sets, out):
    """Mean wall time of two serial runs of the same scene started together, one per core: what
    each core delivers while the other is busy too (shared memory bandwidth and cache, the host's
    own load), the ceiling a 2-rank run of the same work can reach."""
    t0 = time.perf_counter()
    logs = [tempfile.TemporaryFile(mode="w+") for _ in range(2)]
    procs = [subprocess.Popen(_command(1, scene, sets, f"{out}_{k}"), cwd=ROOT, stdout=logs[k],
                              stderr=subprocess.STDOUT, text=True) for k in range(2)]
    walls = [None, None]
    try:
        while None in walls:                   # each process's own wall, whichever ends first
            for k, proc in enumerate(procs):
                if walls[k] is None and proc.poll() is not None:
                    walls[k] = time.perf_counter() - t0
                    if proc.returncode:
                        logs[k].seek(0)
                        raise subprocess.CalledProcessError(proc.returncode, proc.args, logs[k].read())
            time.sleep(0.02)
    finally:
        for proc in procs:                     # a failed run does not leave the other one running
            if proc.poll() is None:
                proc.terminate()
                proc.wait()
        for log in logs:
            log.close()
    return 0.5 * (walls[0] + walls[1])


def individual(repeats, out, large=False):
    """Whole runs with individual time steps -- serial, on 2 ranks, and two serial runs at once --
    in turn, `repeats` times each (the large case once): the median walls, the efficiency
    T1 / (2 T2), the machine's ceiling T1 / T1(two at once) and the efficiency against it."""
    rows = []
    for label, scene, sets in INDIVIDUAL + (INDIVIDUAL_LARGE if large else ()):
        runs = 1 if (label, scene, sets) in INDIVIDUAL_LARGE else repeats
        walls = {1: [], 2: [], "pair": []}
        info = {}
        for _ in range(runs):
            for ranks in (1, 2):
                r = whole_run(ranks, scene, sets, os.path.join(tempfile.gettempdir(), f"treesph_scaling_{ranks}"))
                walls[ranks].append(r["wall"])
                info[ranks] = r
            walls["pair"].append(serial_pair(scene, sets, os.path.join(tempfile.gettempdir(), "treesph_scaling_pair")))
        t1, t2, tp = (float(sorted(walls[k])[len(walls[k]) // 2]) for k in (1, 2, "pair"))
        rows.append({"case": label, "steps": info[1]["steps"], "updates": info[1]["updates"],
                     "active": info[1]["updates"] / info[1]["steps"], "serial": t1, "two": t2,
                     "efficiency": t1 / (2.0 * t2), "pair": tp, "ceiling": t1 / tp, "loaded": tp / (2.0 * t2),
                     "repeats": runs})
        print(f"{label}: {info[1]['steps']} steps, {info[1]['updates']} updates; serial {t1:.1f} s, 2 ranks "
              f"{t2:.1f} s, two serial at once {tp:.1f} s (medians of {runs}): efficiency {t1 / (2 * t2):.0%}, "
              f"ceiling {t1 / tp:.0%}, against the ceiling {tp / (2 * t2):.0%}", flush=True)
    return rows


#: the memory slope's two sizes (n per axis): the interpreter's fixed cost drops out of the difference
MEMORY_SIZES = (50, 100)


#: glibc's allocator with a fixed mmap threshold: arrays above 1 MB go back to the system when freed
MMAP_ENV = {"MALLOC_MMAP_THRESHOLD_": "1048576"}


def memory(steps):
    """Peak resident memory of the largest rank at 50^3 and 100^3 (the scaling workload, global steps),
    serial and on 2 ranks, with glibc's default allocator settings and with MMAP_ENV; the slope
    (difference over the particle difference, per rank) is what a particle costs.  Returns the rows
    and the slopes {(allocator, ranks): B per particle per rank}."""
    rows, slopes = [], {}
    for allocator, extra in (("default", None), ("mmap 1 MB", MMAP_ENV)):
        for ranks in (1, 2):
            peaks = []
            for n in MEMORY_SIZES:
                r = launch(ranks, n, steps, extra)
                peak = max(r["peak_rss_mb_per_rank"]) * 2 ** 20
                peaks.append((r["n"], peak))
                rows.append({"allocator": allocator, "ranks": ranks, "n": r["n"], "peak": peak / 2 ** 20,
                             "per_particle": peak / (r["n"] / ranks)})
                print(f"{allocator}, {ranks} rank(s), N = {r['n']}: peak {peak / 2 ** 20:.0f} MB on the largest rank",
                      flush=True)
            (n0, p0), (n1, p1) = peaks
            slopes[allocator, ranks] = (p1 - p0) / ((n1 - n0) / ranks)
            print(f"{allocator}, {ranks} rank(s): {slopes[allocator, ranks]:.0f} B per particle per rank (slope)",
                  flush=True)
    return rows, slopes


def memory_docs(rows, slopes, steps):
    from report import table as markdown, write_page

    columns = [("allocator", "allocator"), ("ranks", "ranks"), ("n", "N"), ("peak", "peak MB (largest rank)"),
               ("per_particle", "B/particle")]
    fmt = {"n": ",", "peak": ".0f", "per_particle": ".0f"}

    def slope_line(allocator):
        serial, two = slopes[allocator, 1], slopes[allocator, 2]
        return (f"serial {serial:.0f} B/particle; 2 ranks {two:.0f} B per particle per rank, i.e. the largest rank "
                f"grows by {two / 2:.0f} B per particle of the whole run: **{two / 2 / serial:.2f} x the serial slope**")

    body = (f"The scaling workload (`runs/sedov_gravity_3d.toml`, global steps, {steps} steps after the first force "
            f"evaluation) at {MEMORY_SIZES[0]}^3 and {MEMORY_SIZES[1]}^3 particles; the peak resident memory of the "
            "largest rank (`ru_maxrss`), and its slope: the difference between the two sizes over the difference in "
            "particles per rank, so the interpreter's and the libraries' fixed cost drops out.  Target (issue 17): "
            "serial slope <= 400 B/particle, 2-rank slope <= 0.6 x the serial one.  Each size is run twice: with "
            "glibc's allocator as it comes, and with `MALLOC_MMAP_THRESHOLD_=1048576` exported (every array above "
            "1 MB from mmap, given back when freed; by default glibc raises that threshold as big blocks are freed, "
            "and a step's freed temporaries then stay resident behind a live block).\n\n"
            + markdown(rows, columns, fmt)
            + f"\n\n**Slope**, default allocator: {slope_line('default')} (the target's measure: 0.5 would be a "
            "perfect split; the rest is what a rank holds beyond its share -- the SPH ghosts, the gravity walk's "
            "essential tree).  With the fixed mmap threshold: " + slope_line("mmap 1 MB") + ".  The SPH ghosts live "
            "in spare rows of the particles' own arrays, with a tree of their own (the loops copy none of the rank's "
            "particles); the gravity walk builds its merged local + essential tree at every evaluation; a tree "
            "rebuild moves the particles one field at a time.  On 2 ranks the 50^3 run's 62 500 particles per rank hold their "
            "neighbour lists whole (fewer than `hydro.list_chunk`), the 100^3 run's hold 131 072 rows at a time: "
            "part of the 2-rank slope is that fixed cost.")
    write_page("scaling", "MPI scaling", INTRO, {"Memory per particle": body})


def large(n, steps):
    """One 2-rank run of n^3 particles (the scaling workload, global steps): the per-stage seconds per
    step and the peak memory of each rank, as the strong-scaling rows give them."""
    r = launch(2, n, steps)
    print(f"2 ranks, N = {r['n']:,}: {r['total']:.1f} s per step (tree {r['tree']:.1f}, density {r['density']:.1f}, "
          f"force {r['force']:.1f}, imbalance {r['imbalance']:.1f}, communication {r['communication']:.1f}); peak "
          f"{max(r['peak_rss_mb_per_rank']):.0f} MB on the largest rank", flush=True)
    return r


def large_docs(r, steps):
    from report import table as markdown, write_page

    row = dict(r, memory=max(r["peak_rss_mb_per_rank"]) * 2 ** 20 / max(r["particles_per_rank"]),
               peak=max(r["peak_rss_mb_per_rank"]) / 1024, updates=r["n"] / r["total"])
    columns = [("ranks", "ranks"), ("n", "N"), ("tree", "tree"), ("density", "density"), ("force", "force"),
               ("imbalance", "imbalance"), ("communication", "comm."), ("total", "total"),
               ("updates", "particle updates/s"), ("peak", "peak GB (largest rank)"),
               ("memory", "peak B/particle (largest rank)")]
    fmt = {k: ".1f" for k in ("tree", "density", "force", "imbalance", "communication", "total")}
    fmt.update(n=",", updates=".3g", peak=".1f", memory=".0f")
    body = (f"The scaling workload (`runs/sedov_gravity_3d.toml`: SPH + tree self-gravity, global steps) at "
            f"{r['n']:,} particles on the machine's 2 ranks, {steps} timed steps after the first force evaluation; "
            "seconds per step of the slowest rank, as in the strong-scaling table above.  Each rank built only its "
            "own share of the initial conditions.\n\n" + markdown([row], columns, fmt))
    write_page("scaling", "MPI scaling", INTRO, {"Ten million particles": body})


def individual_docs(rows):
    from report import table as markdown, write_page

    write_page("scaling", "MPI scaling", INTRO, {"Individual time steps": (
        "Whole runs as users run them (individual block steps, each `treesph run` process timed from start to "
        "end, output included), serial, on 2 ranks, and two serial runs of the same scene started together, in "
        "turn on this machine, medians.  Efficiency = T(1) / (2 T(2)), the target's measure.  The two serial "
        "runs at once show what a core of this machine delivers while the other one is busy as well (the "
        "memory bandwidth and cache they share, the host's own load): ceiling = T(1) / T(two at once) is the "
        "best efficiency a 2-rank run of the same work could reach here, and T(two at once) / (2 T(2)) is the "
        "efficiency against that ceiling -- what the parallel code itself loses (halo exchanges, waiting in "
        "collectives for the slower rank, the distributed tree).  Particles active per step = updates / "
        "steps.\n\n"
        + markdown(rows, [("case", "case"), ("steps", "steps"), ("updates", "particle updates"),
                          ("active", "active per step"), ("serial", "serial [s]"), ("two", "2 ranks [s]"),
                          ("pair", "two serial at once [s]"), ("efficiency", "efficiency"),
                          ("ceiling", "ceiling"), ("loaded", "against the ceiling"), ("repeats", "runs each")],
                   {"active": ".0f", "serial": ".1f", "two": ".1f", "pair": ".1f", "efficiency": ".0%",
                    "ceiling": ".0%", "loaded": ".0%"}))})


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, default=46, help=argparse.SUPPRESS)
    parser.add_argument("--sizes", type=int, nargs="+", default=[46, 100], help="n per axis (N = n^3)")
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--out", default="analysis/out")
    parser.add_argument("--docs", action="store_true", help="write the tables to docs/validation/scaling.md")
    parser.add_argument("--large", type=int, metavar="N_PER_AXIS", default=0,
                        help="instead: one 2-rank run of N_PER_AXIS^3 particles (216: 1e7), per-stage timing and memory")
    parser.add_argument("--memory", action="store_true",
                        help="instead: the peak memory slope per particle between 50^3 and 100^3, serial and 2 ranks")
    parser.add_argument("--individual", type=int, metavar="REPEATS", default=0,
                        help="instead: whole runs with individual time steps, serial against 2 ranks, REPEATS each")
    parser.add_argument("--large-individual", action="store_true",
                        help="with --individual: also Sedov 3D at 100^3 (once each; ~35 minutes)")
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return
    if args.large:
        r = large(args.large, args.steps)
        if args.docs:
            large_docs(r, args.steps)
        return
    if args.memory:
        rows, slopes = memory(args.steps)
        if args.docs:
            memory_docs(rows, slopes, args.steps)
        return
    if args.individual:
        rows = individual(args.individual, args.out, args.large_individual)
        if args.docs:
            individual_docs(rows)
        return
    os.makedirs(args.out, exist_ok=True)
    results = {"strong": {}, "weak": []}
    for n in args.sizes:
        rows = [launch(r, n, args.steps) for r in (1, 2)]
        table(f"strong scaling, N = {rows[0]['n']} (seconds per step, global time steps, {args.steps} steps)",
              rows, rows[0])
        results["strong"][str(n)] = rows
    n0 = args.sizes[0]
    n2 = int(round(n0 * 2 ** (1 / 3)))
    weak = [results["strong"][str(n0)][0], launch(2, n2, args.steps)]
    table(f"weak scaling, N / rank ~ {weak[0]['n']}", weak, weak[0])
    results["weak"] = weak
    with open(os.path.join(args.out, "scaling.json"), "w") as f:
        json.dump(results, f, indent=1)
    if args.docs:
        docs(results, args.steps)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for n, rows in results["strong"].items():
        ax.plot([r["ranks"] for r in rows], [r["speedup"] for r in rows], "o-", label=f"strong, N = {rows[0]['n']}")
    ax.plot([1, 2], [1, weak[1]["speedup"] / 1.0 * 1.0], "s--", label=f"weak, N/rank = {weak[0]['n']}")
    ax.plot([1, 2], [1, 2], "k:", label="ideal")
    ax.set_xlabel("MPI ranks")
    ax.set_ylabel("speed-up")
    ax.set_xticks([1, 2])
    ax.legend(fontsize=8)
    ax.set_title("3D Sedov with self-gravity")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "scaling.png"), dpi=110)
    print(f"chart: {os.path.join(args.out, 'scaling.png')}")


if __name__ == "__main__":
    main()
