"""Is a relaxed star stable?  Central density and total energy of a star left alone.

    python analysis/star_stability.py OUTDIR [--out analysis/out]   # after treesph run runs/star_stability.toml
    python analysis/star_stability.py --study [--n 1000 4000] [--kernels wendland_c4 wendland_c2]
    python analysis/star_stability.py --centre [--n 500 2000 20000] --docs   # the central temperature

For one run (a scene with initial_conditions.relaxed = true): against time, the
central density (mean SPH density of the inner 5% of the mass,
treesph.scenes.star.central_density), the total energy (kinetic + thermal +
gravitational) and E_kin / |E_grav|; their drift over the run against the
targets, 2% and 1e-3 over 10 dynamical times.  --study runs the stability scene
for each N and kernel (relaxing each star once into the cache) and tabulates the
drifts and wall times.  Writes star_stability.json and .png.
"""
import argparse
import json
import pathlib
import subprocess
import sys
import time

import numpy as np

from treesph.io import load
from treesph.io.snapshot import series
from treesph.scenes.star import central_density

ROOT = pathlib.Path(__file__).resolve().parents[1]
DENSITY_TARGET, ENERGY_TARGET = 0.02, 1e-3
#: (method, time steps, duration in t_dyn, start) of each relaxation compared
RELAXATIONS = (("damping", "global", 30.0, "random"), ("damping", "individual", 30.0, "random"),
               ("damping", "individual", 15.0, "random"), ("shift", "global", 10.0, "random"),
               ("damping", "individual", 5.0, "random"), ("damping", "individual", 5.0, "glass"),
               ("damping", "individual", 3.0, "glass"), ("damping", "individual", 2.0, "glass"),
               ("shift", "individual", 3.0, "glass"))
STARS_INTRO = ("Relaxed polytropes left alone; each section is written by the run of `analysis/star_stability.py` "
               "named in its stamp.  Method: [stars](../schemes/external.md#polytropic-stars-initial_conditions-star-"
               "relaxation).")


def history(outdir):
    rows = []
    for path in series(outdir):
        snap = load(path)
        g = snap.raw
        m, x, v, u, phi, rho = (np.asarray(g[k], dtype=np.float64) for k in
                                ("Masses", "Coordinates", "Velocities", "InternalEnergy", "Potential", "Density"))
        vc = np.sum(m[:, None] * v, axis=0) / m.sum()
        kinetic = 0.5 * np.sum(m * np.einsum("ij,ij->i", v - vc, v - vc))
        grav = 0.5 * np.sum(m * phi)
        rows.append({"t": float(snap.header["Time"]), "central_density": central_density(x, m, rho),
                     "energy": kinetic + grav + float(np.sum(m * u)), "virial": kinetic / abs(grav)})
    if not rows:
        raise SystemExit(f"no snapshots in {outdir}")
    return rows


def drifts(rows):
    rho = np.array([r["central_density"] for r in rows])
    e = np.array([r["energy"] for r in rows])
    return {"density_drift": float(np.abs(rho / rho[0] - 1.0).max()),
            "energy_drift": float(np.abs(e / e[0] - 1.0).max()),
            "duration": rows[-1]["t"] - rows[0]["t"], "final_virial": rows[-1]["virial"]}


#: the cached stars' relaxation as shipped (initial_conditions.relax_* defaults)
SHIPPED = ("damping", "individual", 3.0, "glass")


def study(ns, kernels, out, relaxations=(SHIPPED,), ranks=1):
    """The stability scene for each kernel, N and relaxation (method, time steps, duration in t_dyn,
    start), each star relaxed into its own cache (so the wall time includes the relaxation and the
    glass)."""
    results = []
    launch = [sys.executable] if ranks == 1 else ["mpiexec", "-n", str(ranks), sys.executable]
    for method, timestep, relax_time, start, *rest in relaxations:
        entropy = rest[0] if rest else "fixed"
        for kernel in kernels:
            for n in ns:
                label = f"{kernel}_{n}_{method}_{timestep}_{relax_time:g}_{start}" + ("" if entropy == "fixed" else
                                                                                    f"_{entropy}")
                outdir = out / f"star_stability_{label}"
                t0 = time.perf_counter()
                subprocess.run(launch + ["-m", "treesph", "run", str(ROOT / "runs" / "star_stability.toml"),
                                "--out", str(outdir), "--set", f"initial_conditions.n_particles={n}",
                                "--set", f"hydro.kernel={kernel}", "--set", f"initial_conditions.relax_method={method}",
                                "--set", f"initial_conditions.relax_timestep={timestep}",
                                "--set", f"initial_conditions.relax_time={relax_time}",
                                "--set", f"initial_conditions.relax_start={start}",
                                "--set", f"initial_conditions.relax_entropy={entropy}",
                                "--set", f"initial_conditions.star_cache={out / ('stars_' + label)}"],
                               check=True, stdout=subprocess.DEVNULL)
                wall = time.perf_counter() - t0
                rows = history(outdir)
                results.append({"kernel": kernel, "n": n, "ranks": ranks,
                                "relaxation": f"{method}, {timestep} steps, {relax_time:g} t_dyn, from {start}"
                                              + ("" if entropy == "fixed" else f", entropy {entropy}"),
                                "wall_incl_relaxation": wall, **drifts(rows), **start_centre(outdir), "rows": rows})
                r = results[-1]
                print(f"{kernel:12s} N = {n:6d} ({r['relaxation']}): central density drift {r['density_drift']:.2%}, "
                      f"energy {r['energy_drift']:.2e} over {r['duration']:.3g} t_dyn; wall {wall:.0f} s (incl. "
                      f"relaxation)", flush=True)
    return results


def start_centre(outdir):
    """The relaxed star at t = 0: its hottest particle's u (T at fixed composition) and that particle's
    density against the polytrope's centre."""
    from treesph.exact.lane_emden import Polytrope

    snap = load(sorted(series(outdir))[0])
    ic, hydro, g = snap.scene["initial_conditions"], snap.scene["hydro"], snap.raw
    star = Polytrope(ic["polytropic_index"], ic["mass"], ic["radius"], snap.scene["gravity"]["G"])
    u, rho = np.asarray(g["InternalEnergy"]), np.asarray(g["Density"])
    hottest = int(np.argmax(u))
    u_c = star.internal_energy(star.rho_c, hydro["gamma"])
    return {"centre_u": float(u[hottest] / u_c - 1.0), "centre_rho": float(rho[hottest] / star.rho_c - 1.0)}


def starts(ns, kernel, out):
    """Each start of the star scene before any relaxation: its SPH density against Lane-Emden's over
    10-80% of the mass (median and rms of the ratio), the closest pair against the mean spacing at
    the centre; for the glass, the glass's own density scatter and the time to make it."""
    from scipy.spatial import cKDTree

    from treesph.scenes import glass
    from treesph.simulation import Simulation

    results = []
    for n in ns:
        for start in ("glass", "lattice", "random"):
            cache = out / f"stars_starts_{kernel}"
            t0 = time.perf_counter()
            sim = Simulation.from_scene(ROOT / "runs" / "star_relax.toml", quiet=True, overwrite=True,
                                        run={"output_dir": str(out / f"starts_{start}_{n}")},
                                        sets=[f"initial_conditions.n_particles={n}", f"initial_conditions.start={start}",
                                              f"hydro.kernel={kernel}", f"initial_conditions.star_cache={cache}"])
            sim.initialise()
            wall = time.perf_counter() - t0
            p, star = sim.particles, sim.info["polytrope"]
            r = np.linalg.norm(p.pos, axis=1)
            order = np.argsort(r)
            fraction = (np.arange(p.n) + 0.5) / p.n
            ratio = (p.rho[order] / star.density(r[order]))[(fraction > 0.1) & (fraction < 0.8)]
            inner = order[:max(p.n // 20, 2)]
            spacing = float(np.mean((p.mass[inner] / p.rho[inner]) ** (1.0 / 3.0)))
            closest = float(cKDTree(p.pos[inner]).query(p.pos[inner], 2)[0][:, 1].min()) / spacing
            row = {"start": start, "n": p.n, "kernel": kernel, "median": float(np.median(ratio)),
                   "rms": float(np.sqrt(np.mean((ratio - 1.0) ** 2))), "closest": closest, "wall": wall}
            if start == "glass":
                path = glass.glass_file(sim.scene["hydro"], glass.glass_side(n), cache, claim=False)
                rho = np.asarray(load(path).raw["Density"])
                row["glass"] = f"{glass.glass_side(n)}^3, density scatter {np.std(rho) / np.mean(rho):.2%}"
            results.append(row)
            print(f"{start:8s} N = {p.n:6d}: SPH / Lane-Emden median {row['median']:.3f}, rms {row['rms']:.2%}, "
                  f"closest pair {closest:.2f} spacings; {wall:.0f} s", flush=True)
    return results


PAIRING = (("softening = 0.01", ["gravity.softening_per_h=0", "gravity.softening=0.01"]),
           ("softening_per_h = 0.5", ["gravity.softening_per_h=0.5"]),
           ("softening_per_h = 0.7 (shipped)", ["gravity.softening_per_h=0.7"]))


def pairing(ns, out):
    """Relax the stability scene's star (30 t_dyn of damping from random points, global steps: the
    relaxation the softening was chosen under) under each softening and measure its closest pairs
    (scipy's k-d tree) and its inner mass shell against Lane-Emden."""
    from scipy.spatial import cKDTree

    from treesph.exact.lane_emden import Polytrope

    results = []
    for label, sets in PAIRING:
        for n in ns:
            tag = f"{n}_{label.split()[0]}_{sets[-1].split('=')[1]}"
            outdir, cache = out / f"pairing_{tag}", out / f"stars_pairing_{tag}"
            sets_n = [f"initial_conditions.n_particles={n}", f"initial_conditions.star_cache={cache}",
                      "run.end_time=0.5", "run.output_interval=0.5", "initial_conditions.relax_start=random",
                      "initial_conditions.relax_time=30", "initial_conditions.relax_timestep=global", *sets]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "treesph", "run", str(ROOT / "runs" / "star_stability.toml"),
                            "--out", str(outdir), "--overwrite"] + [a for k in sets_n for a in ("--set", k)],
                           check=True, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
            snap = load(outdir / "snapshot_0000.hdf5")
            g, scene = snap.raw, snap.scene         # the run's own resolved softening and star
            x, m, h = (np.asarray(g[k], dtype=np.float64) for k in ("Coordinates", "Masses", "SmoothingLength"))
            nearest = cKDTree(x).query(x, 2)[0][:, 1]
            ic = scene["initial_conditions"]
            star = Polytrope(ic["polytropic_index"], ic["mass"], ic["radius"], scene["gravity"]["G"])
            com = np.sum(m[:, None] * x, axis=0) / m.sum()
            r = np.sort(np.linalg.norm(x - com, axis=1))
            results.append({"softening": label, "n": n, "eps": scene["gravity"]["softening"],
                            "closest": float((nearest / h).min()), "paired": float(np.mean(nearest < 0.1 * h)),
                            "coincident": float(np.mean(nearest < 1e-8)),
                            "r10": float(r[int(0.1 * n)] / star.radius_of_mass(0.1) - 1.0), "wall": wall})
            q = results[-1]
            print(f"{label:32s} N = {n:5d}: eps {q['eps']:.4f}, closest pair {q['closest']:.3g} h, "
                  f"{q['paired']:.1%} closer than h/10, r(10% mass) {q['r10']:+.1%}", flush=True)
    return results


def centre(ns, out, cache=None):
    """The main job's star (runs/tde.toml, its own relaxation) at each N: the hottest particle's
    temperature at t = 0 against the polytrope's central temperature, exact and as the central
    particle's kernel sees it (Polytrope.kernel_averaged_density), and the centre's support."""
    from astropy import constants, units as u

    from treesph.exact.lane_emden import Polytrope
    from treesph.simulation import Simulation

    cache = str(cache or out / "stars")
    rows = []
    for n in ns:
        run = out / f"centre_{n}"
        sim = Simulation.from_scene(ROOT / "runs" / "tde.toml", quiet=True, run={"output_dir": str(run)}, overwrite=True,
                                    sets=[f"initial_conditions.n_particles={n}", f"initial_conditions.star_cache={cache}",
                                          "run.end_time=0.1", "run.output_interval=0.1"])
        sim.run()
        scene, snap = sim.scene, load(run / "snapshot_0000.hdf5")
        ic, hydro = scene["initial_conditions"], scene["hydro"]
        star = Polytrope(ic["polytropic_index"], ic["star_mass"], ic["star_radius"])
        velocity = snap.units["velocity"].to(u.cm / u.s).value
        # T = mu m_p P / (rho k_B): the polytrope's, in K, from astropy's constants
        to_kelvin = hydro["mean_molecular_weight"] * constants.m_p.cgs.value * velocity ** 2 / constants.k_B.cgs.value
        # SmoothingLengthH is h; SmoothingLength is GADGET's, the kernel's support
        temperature, h, support = snap.raw["Temperature"], snap.raw["SmoothingLengthH"], snap.raw["SmoothingLength"]
        hottest = int(np.argmax(temperature))
        exact = to_kelvin * star.K * star.rho_c ** (star.gamma - 1.0)
        averaged = star.kernel_averaged_density(hydro["kernel"], h[hottest])
        seen = to_kelvin * star.K * averaged ** (star.gamma - 1.0)
        rows.append({"n": n, "T": float(temperature[hottest]), "exact": exact, "vs_exact": temperature[hottest] / exact - 1.0,
                     "vs_seen": temperature[hottest] / seen - 1.0,
                     "support": support[hottest] / ic["star_radius"], "density": snap.raw["Density"][hottest] / star.rho_c - 1.0,
                     "kernel_density": averaged / star.rho_c - 1.0})
        print(rows[-1], flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("outdir", nargs="?")
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--kernels", nargs="+", default=["wendland_c4", "wendland_c2"])
    ap.add_argument("--out", default=str(ROOT / "analysis" / "out"))
    ap.add_argument("--docs", action="store_true", help="--study: write the table to docs/validation/stars.md")
    ap.add_argument("--pairing", action="store_true",
                    help="relax stars under three softenings and measure their closest pairs (--n, default 500 2000)")
    ap.add_argument("--relaxations", action="store_true",
                    help="--study: compare relaxation methods (damping / shift, global / individual steps, duration)")
    ap.add_argument("--relax", nargs="+", metavar="METHOD:STEPS:T_DYN:START",
                    help="--study --relaxations: these relaxations instead of the standard list, e.g. "
                         "damping:individual:3:glass or shift:individual:3:glass:profile (relax_entropy)")
    ap.add_argument("--section", default="Relaxation methods",
                    help="--study --relaxations --docs: the section of docs/validation/stars.md to write")
    ap.add_argument("--ranks", type=int, default=1, help="--study: run each star on this many MPI ranks")
    ap.add_argument("--starts", action="store_true",
                    help="each start (glass, lattice, random) against Lane-Emden before relaxation (--n, default 2000 "
                         "20000 100000; first kernel of --kernels, default wendland_c2)")
    ap.add_argument("--centre", action="store_true",
                    help="the main job's star at t = 0: its central temperature against the polytrope's (--n, default "
                         "500 2000 20000)")
    ap.add_argument("--cache", help="--centre: the star cache (default OUT/stars)")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.centre:
        rows = centre(args.n if args.n != [1000, 4000] else [500, 2000, 20000], out, args.cache)
        if args.docs:
            from report import table, write_page

            write_page("stars", "Polytropic stars", STARS_INTRO, {"The centre at t = 0": (
                "The README's main job (`runs/tde.toml`: n = 1.5, μ = 0.62, Wendland C2, its own relaxation from "
                "the glass) at each N: the hottest particle's temperature at t = 0 against the polytrope's central "
                "temperature, exact and as the central particle's kernel sees it (the Lane–Emden density averaged "
                "over that kernel, `Polytrope.kernel_averaged_density`), that particle's density against ρ_c and "
                "against the kernel's average, and the kernel's support at the centre.  The kernel's averaging "
                "is only part of the deficit: the relaxed SPH star's own equilibrium (softened gravity, the "
                "resolution of its core) holds a lower central density still; both shrink with N.\n\n"
                + table(rows, [("n", "N"), ("T", "T_hottest [K]"), ("exact", "T_c exact [K]"),
                               ("vs_exact", "T against exact"), ("vs_seen", "T against the kernel's view"),
                               ("density", "ρ against ρ_c"), ("kernel_density", "kernel's average against ρ_c"),
                               ("support", "support / R")],
                        {"T": ".4g", "exact": ".4g", "vs_exact": "+.2%", "vs_seen": "+.2%", "density": "+.2%",
                         "kernel_density": "+.2%", "support": ".3f"}))})
        return
    if args.pairing:
        rows = pairing(args.n if args.n != [1000, 4000] else [500, 2000], out)
        if args.docs:
            from report import table, write_page

            write_page("stars", "Polytropic stars", STARS_INTRO, {"Softening and pairing": (
                "The star of `runs/star_stability.toml` relaxed (damping, 30 t_dyn from random points) under three "
                "gravitational softenings: its closest pair against the smoothing length, the fraction of particles "
                "with a neighbour closer than h/10, and the radius enclosing 10% of the mass against Lane–Emden's.  "
                "A softening far below h lets close pairs bind by gravity where pressure cannot part them "
                "([gravity](../schemes/gravity.md)); wall time includes the relaxation.\n\n"
                + table(rows, [("softening", "softening"), ("n", "N"), ("eps", "eps"), ("closest", "closest pair / h"),
                               ("paired", "closer than h/10"), ("coincident", "coincident"),
                               ("r10", "r(10% mass) / Lane-Emden - 1"), ("wall", "wall [s]")],
                        {"eps": ".4f", "closest": ".3g", "paired": ".1%", "coincident": ".1%", "r10": "+.1%",
                         "wall": ".0f"}))})
        return
    if args.starts:
        kernel = args.kernels[0] if args.kernels != ["wendland_c4", "wendland_c2"] else "wendland_c2"
        rows = starts(args.n if args.n != [1000, 4000] else [2000, 20000, 100000], kernel, out)
        if args.docs:
            from report import table, write_page

            write_page("stars", "Polytropic stars", STARS_INTRO, {"Starts": (
                "Each `initial_conditions.start` of an n = 1.5 star (`runs/star_relax.toml`, "
                f"{kernel}) stretch-mapped onto Lane–Emden, before any relaxation: the SPH density against "
                "Lane–Emden's over 10–80% of the mass (median and rms of the ratio), the closest pair in the "
                "inner 5% of the mass against the mean spacing there, and the wall time to build the star and "
                "its first densities (the glass's includes making it, once per kernel; later stars reuse it).\n\n"
                + table(rows, [("start", "start"), ("n", "N"), ("median", "median SPH / Lane-Emden"),
                               ("rms", "rms deviation"), ("closest", "closest pair / spacing"),
                               ("glass", "glass"), ("wall", "wall [s]")],
                        {"median": ".3f", "rms": ".2%", "closest": ".2f", "wall": ".0f"}))})
        return
    if args.study and args.relaxations:
        chosen = RELAXATIONS
        if args.relax:
            chosen = [(m, steps, float(t), start, *rest) for m, steps, t, start, *rest in
                      (spec.split(":") for spec in args.relax)]
        runs = study(args.n, args.kernels, out, chosen, args.ranks)
    elif args.study:
        runs = study(args.n, args.kernels, out, ranks=args.ranks)
    elif args.outdir:
        rows = history(args.outdir)
        runs = [{"kernel": "", "n": 0, **drifts(rows), "rows": rows}]
        r = runs[0]
        print(f"central density drift {r['density_drift']:.2%} (target {DENSITY_TARGET:.0%}), energy "
              f"{r['energy_drift']:.2e} (target {ENERGY_TARGET:g}) over {r['duration']:.3g} time units")
    else:
        ap.error("give OUTDIR or --study")
    (out / "star_stability.json").write_text(json.dumps(runs, indent=1))
    if args.docs and args.study and args.relaxations:
        from report import table, write_page

        write_page("stars", "Polytropic stars", STARS_INTRO, {args.section: (
            "How the star is relaxed (`initial_conditions.relax_method`, `relax_timestep`, `relax_time`, "
            "`relax_entropy`) against how still it then stays: the relaxed star of `runs/star_stability.toml` left "
            "alone for 10 t_dyn, the largest drift of its central density and total energy; at t = 0, the hottest "
            "particle's u (its temperature) against the polytrope's central u and its density against ρ_c; wall "
            "time on one core, relaxation included."
            "\n\n" + table(runs, [("relaxation", "relaxation"), ("kernel", "kernel"), ("n", "N"),
                                   ("centre_u", "hottest u vs u_c (t = 0)"), ("centre_rho", "its ρ vs ρ_c"),
                                   ("density_drift", "central density drift"), ("energy_drift", "energy drift"),
                                   ("wall_incl_relaxation", "wall [s]")],
                            {"density_drift": ".2%", "energy_drift": ".1e", "wall_incl_relaxation": ".0f",
                             "centre_u": "+.2%", "centre_rho": "+.2%"}))})
    elif args.docs and args.study:
        from report import table, write_page

        write_page("stars", "Polytropic stars", STARS_INTRO, {"Stability against resolution and kernel": (
            "A relaxed n = 1.5 polytrope (`runs/star_stability.toml`: G = M = R = 1, tree gravity softened at 0.7 "
            "of the central smoothing length, Morris–Monaghan viscosity; the star relaxed at fixed entropy from the stretch-mapped "
            "glass for 3 t_dyn with individual time steps, as shipped, and cached) left alone for 10 dynamical times: the largest drift of its central density (mean SPH "
            "density of the inner 5% of the mass) and of its total energy; wall time on one core, including the "
            "relaxation.  Targets: 2% and 1e-3.\n\n"
            + table(runs, [("kernel", "kernel"), ("n", "N"), ("density_drift", "central density drift"),
                           ("energy_drift", "energy drift"), ("final_virial", "final E_kin/|E_grav|"),
                           ("wall_incl_relaxation", "wall [s]")],
                    {"density_drift": ".2%", "energy_drift": ".1e", "final_virial": ".1e",
                     "wall_incl_relaxation": ".0f"}))})
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for r in runs:
        t = [row["t"] - r["rows"][0]["t"] for row in r["rows"]]
        label = f"{r['kernel']} N={r['n']}" if r["n"] else "run"
        axes[0].plot(t, [row["central_density"] / r["rows"][0]["central_density"] - 1 for row in r["rows"]],
                     label=label)
        axes[1].semilogy(t, [max(abs(row["energy"] / r["rows"][0]["energy"] - 1), 1e-12) for row in r["rows"]],
                         label=label)
    for sign in (1, -1):
        axes[0].axhline(sign * DENSITY_TARGET, color="k", ls=":")
    axes[1].axhline(ENERGY_TARGET, color="k", ls=":")
    axes[0].set(xlabel="t [t_dyn]", ylabel="central density / initial - 1")
    axes[1].set(xlabel="t [t_dyn]", ylabel="|E / E_0 - 1|")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "star_stability.png", dpi=120)


if __name__ == "__main__":
    main()
