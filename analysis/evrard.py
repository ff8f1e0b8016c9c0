"""The Evrard collapse (runs/evrard_3d.toml) against a converged 1D spherical Lagrangian run.

    python analysis/evrard.py [--n 10000 20000] [--n-others 10000] [--schemes cd mm alpha1] [--shells 2000]
                              [--end-time 1.5] [--docs]

Per scheme and particle number: the run to --end-time (through the bounce) on one core (wall time), the energies
against time (kinetic, thermal, potential, total) from the snapshots, and the radial profiles at
t = 0.8 (density, radial velocity, entropy P / rho^gamma in logarithmic radial bins) against the
1D reference (`treesph.exact.evrard`, `--shells` equal-width shells; the page gives how far its
profiles move when the shells are halved).  Errors:
  energy   max |E(t) - E(0)| / |E(0)| over the run (through the bounce)
  L1 log rho   mean |log10 rho_3D - log10 rho_1D| over bins in 0.05 < r < 0.8 at t = 0.8
  L1 v_r   the same for the radial velocity (in sqrt(G M / R))
  E_th peak    the thermal energy's maximum and when, against the reference's
  A/A_1D ahead the median entropy of the still-infalling gas (0.2 < r < 0.6) over the 1D run's
--docs writes docs/validation/evrard.md with the charts.
"""
import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from treesph.exact.evrard import EvrardReference        # noqa: E402
from treesph.io import load                             # noqa: E402
from treesph.simulation import Simulation               # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENE = ROOT / "runs" / "evrard_3d.toml"
GAMMA = 5.0 / 3.0
PROFILE_TIME = 0.8
WINDOW = (0.05, 0.8)
SCHEMES = {
    "cd": ("Cullen–Dehnen", {"alpha": 0.0, "switch": "cullen_dehnen", "alpha_min": 0.0}),
    "mm": ("Morris–Monaghan", {"alpha": 0.1, "switch": "morris_monaghan", "alpha_min": 0.1}),
    "alpha1": ("α = 1", {"alpha": 1.0, "switch": "none"}),
    # the diagnostic row: no shock capturing, so it is wrong behind the shock, but it shows what
    # the infall ahead of the shock does without viscosity
    "inviscid": ("α = 0 (no viscosity)", {"alpha": 0.0, "switch": "none"}),
}
PRE_SHOCK = (0.2, 0.6)       # at t = 0.8 the 1D shock is at r = 0.14: this gas is still falling in


def softening(n):
    """The shipped 0.02 at 10^4 particles, scaled with the mean spacing as N^(-1/3)."""
    return 0.02 * (1e4 / n) ** (1.0 / 3.0)


def run_3d(n, viscosity, out, end_time=3.0):
    sim = Simulation.from_scene(SCENE, quiet=True, overwrite=True,
                                initial_conditions={"n_particles": n}, viscosity=viscosity,
                                gravity={"softening": softening(n)},
                                run={"output_dir": str(out), "end_time": end_time, "output_interval": 0.1})
    sim.initialise()          # the glass (cached) and first densities outside the timed part
    t0 = time.perf_counter()
    sim.run()
    return sim, time.perf_counter() - t0


def snapshot_energies(out):
    rows = []
    for path in sorted(pathlib.Path(out).glob("snapshot_*.hdf5")):
        snap = load(path)
        raw = snap.raw
        m = np.asarray(raw["Masses"])
        v = np.asarray(raw["Velocities"])
        rows.append((float(snap.header["Time"]), 0.5 * np.sum(m * np.einsum("ij,ij->i", v, v)), np.sum(m * np.asarray(raw["InternalEnergy"])),
                     0.5 * np.sum(m * np.asarray(raw["Potential"]))))
    return np.asarray(rows)


def binned_profiles(snap_path, edges):
    raw = load(snap_path).raw
    pos, vel = np.asarray(raw["Coordinates"]), np.asarray(raw["Velocities"])
    m, rho, u = np.asarray(raw["Masses"]), np.asarray(raw["Density"]), np.asarray(raw["InternalEnergy"])
    com = np.sum(m[:, None] * pos, axis=0) / m.sum()
    d = pos - com
    r = np.linalg.norm(d, axis=1)
    vr = np.einsum("ij,ij->i", d, vel - np.sum(m[:, None] * vel, axis=0) / m.sum()) / np.maximum(r, 1e-300)
    entropy = (GAMMA - 1.0) * u * rho ** (1.0 - GAMMA)
    which = np.digitize(r, edges) - 1
    out = {"r": [], "rho": [], "v": [], "entropy": []}
    for b in range(len(edges) - 1):
        inside = which == b
        if inside.sum() < 5:
            continue
        out["r"].append(np.sqrt(edges[b] * edges[b + 1]))
        out["rho"].append(np.mean(rho[inside]))
        out["v"].append(np.mean(vr[inside]))
        out["entropy"].append(np.mean(entropy[inside]))
    return {k: np.asarray(v) for k, v in out.items()}


def at(reference, r, key):
    """The reference's `key` at radii r (log-log in density and entropy, linear in velocity)."""
    if key == "v":
        return np.interp(r, reference["r"], reference["v"])
    return np.exp(np.interp(np.log(r), np.log(reference["r"]), np.log(reference[key])))


def profile_errors(measured, reference):
    inside = (measured["r"] > WINDOW[0]) & (measured["r"] < WINDOW[1])
    r = measured["r"][inside]
    ahead = (measured["r"] > PRE_SHOCK[0]) & (measured["r"] < PRE_SHOCK[1])
    return {"pre_shock_entropy": float(np.median(measured["entropy"][ahead] / at(reference, measured["r"][ahead],
                                                                                  "entropy"))),
            "l1_logrho": float(np.mean(np.abs(np.log10(measured["rho"][inside] / at(reference, r, "rho"))))),
            "l1_v": float(np.mean(np.abs(measured["v"][inside] - at(reference, r, "v")))),
            "l1_logA": float(np.mean(np.abs(np.log10(measured["entropy"][inside] / at(reference, r, "entropy")))))}


def reference_run(shells, end_time=3.0):
    t0 = time.perf_counter()
    snapshots, history = EvrardReference(shells).run([PROFILE_TIME, max(end_time, PROFILE_TIME)])
    return snapshots[PROFILE_TIME], history, time.perf_counter() - t0


def peak(history, column):
    i = int(np.argmax(history[:, column]))
    return float(history[i, column]), float(history[i, 0])


def chart(reference, history, runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    ax = axes[0, 0]
    names = ("kinetic", "thermal", "potential", "total")
    for column, name in enumerate(names, start=1):
        values = history[:, 1:].sum(1) if name == "total" else history[:, column]
        line, = ax.plot(history[:, 0], values, lw=1.5, label=f"{name} (1D reference)")
        for run in runs[:1]:
            e = run["energies"]
            ax.plot(e[:, 0], e[:, 1:].sum(1) if name == "total" else e[:, column], "o", ms=3, color=line.get_color())
    ax.set_xlabel("t")
    ax.set_ylabel("energy")
    ax.set_title(f"energies: lines 1D, dots {runs[0]['label']}" if runs else "energies")
    ax.legend(fontsize=7)
    for ax, key, label in ((axes[0, 1], "rho", "density"), (axes[1, 0], "v", "radial velocity"),
                           (axes[1, 1], "entropy", "entropy P / ρ^γ")):
        ax.plot(reference["r"], reference[key], "k-", lw=1.2, label="1D reference")
        for run in runs:
            ax.plot(run["profile"]["r"], run["profile"][key], "o-", ms=3, lw=0.8, label=run["label"])
        ax.set_xscale("log")
        if key != "v":
            ax.set_yscale("log")
        ax.set_xlim(0.01, 1.0)
        ax.set_xlabel("r")
        ax.set_ylabel(label)
        ax.set_title(f"{label} at t = {PROFILE_TIME}")
        ax.axvspan(*WINDOW, color="0.93", zorder=0)
    axes[0, 1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cost_chart(rows, path):
    from report import cost_chart as chart_of

    chart_of(rows, "l1_logrho", "L1(log10 ρ) at t = 0.8, 0.05 < r < 0.8", "Evrard collapse: error against cost "
             "(labels: N)", path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[10000, 20000], help="particle numbers of the first scheme")
    ap.add_argument("--n-others", type=int, nargs="+", default=None,
                    help="particle numbers of the other schemes (default: the smallest of --n)")
    ap.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=list(SCHEMES))
    ap.add_argument("--shells", type=int, default=2000)
    ap.add_argument("--end-time", type=float, default=1.5,
                    help="through the bounce (the thermal peak is at t = 1.07); the scene runs to 3")
    ap.add_argument("--docs", action="store_true")
    args = ap.parse_args()
    reference, history, ref_wall = reference_run(args.shells, args.end_time)
    coarse, _, _ = reference_run(args.shells // 2, PROFILE_TIME)
    ref_check = profile_errors({k: coarse[k] for k in ("r", "rho", "v", "entropy")}, reference)
    e = history[:, 1:].sum(1)
    print(f"1D reference, {args.shells} shells: {ref_wall:.0f} s, max |dE/E| {np.max(np.abs(e - e[0])) / abs(e[0]):.1e}, "
          f"thermal peak {peak(history, 2)}; {args.shells // 2} shells against it: {ref_check}", flush=True)
    rows, runs = [], []
    edges = np.logspace(-2, 0, 25)
    with tempfile.TemporaryDirectory() as tmp:
        for key in args.schemes:
            label, viscosity = SCHEMES[key]
            for n in (args.n if key == args.schemes[0] else args.n_others or [min(args.n)]):
                out = pathlib.Path(tmp) / f"{key}-{n}"
                sim, wall = run_3d(n, viscosity, out, args.end_time)
                energies = snapshot_energies(out)
                total = energies[:, 1:].sum(1)
                snap = out / f"snapshot_{int(round(PROFILE_TIME / 0.1)):04d}.hdf5"
                profile = binned_profiles(snap, edges)
                thermal, when = peak(energies, 2)
                row = {"scheme": label, "n": n, "energy": float(np.max(np.abs(total - total[0])) / abs(total[0])),
                       "thermal_peak": thermal, "peak_time": when, "wall": wall, "updates": sim.updates,
                       "softening": softening(n), **profile_errors(profile, reference)}
                rows.append(row)
                runs.append({"label": f"{label}, N = {n}", "energies": energies, "profile": profile})
                print(f"{label} N = {n}: {row}", flush=True)
    if not args.docs:
        return
    from report import PAGES, table, write_page

    chart(reference, history, [r for r in runs if r["label"].startswith(SCHEMES[args.schemes[0]][0])],
          PAGES / "evrard_profiles.png")
    cost_chart(rows, PAGES / "evrard_cost.png")
    ref_thermal, ref_when = peak(history, 2)
    body = f"""`runs/evrard_3d.toml` (G = M = R = 1, ρ = 1/(2πr), u = 0.05, γ = 5/3; Wendland C2, tree gravity to
relative force error 1e-3, Plummer softening 0.02 (10⁴/N)^(1/3), individual time steps) run
to t = {args.end_time:g} (through the bounce) per viscosity scheme and particle number, one core, one run
after another (compare rows, not pages).  The reference is treesph's own 1D spherical Lagrangian code (`treesph.exact.evrard`,
{args.shells} equal-width shells, von Neumann–Richtmyer viscosity; its total energy holds to
{np.max(np.abs(e - e[0])) / abs(e[0]):.1e}), the role Steinmetz & Müller's (1993) 1D PPM run plays in
Springel (2005, fig. 11); halving its shells moves its t = 0.8 profiles by L1(log ρ) =
{ref_check['l1_logrho']:.3f}, L1(v_r) = {ref_check['l1_v']:.3f} on 0.05 < r < 0.8.  Its thermal
energy peaks at {ref_thermal:.3f} at t = {ref_when:.2f}.  Targets (issue 16): total energy to 1%
through the bounce.

{table(rows, [("scheme", "scheme"), ("n", "N"), ("energy", "max dE/E"), ("l1_logrho", "L1(log ρ)"),
              ("l1_v", "L1(v_r)"), ("l1_logA", "L1(log A)"), ("pre_shock_entropy", "A/A_1D ahead"),
              ("thermal_peak", "E_th peak"),
              ("peak_time", "at t"), ("updates", "updates"), ("wall", "wall [s]")],
       {"energy": ".1e", "l1_logrho": ".3f", "l1_v": ".3f", "l1_logA": ".3f", "pre_shock_entropy": ".2f",
        "thermal_peak": ".3f",
        "peak_time": ".1f", "wall": ".0f"})}
"A/A_1D ahead" is the median entropy of the gas still falling in (0.2 < r < 0.6 at t = 0.8, ahead of
the 1D shock at r = 0.14) over the 1D run's: the exact infall is adiabatic, and a viscosity that
heats this converging, shock-free flow (the stability bench's homologous and stream cases) raises
its pressure and slows the collapse; the inviscid row (a diagnostic: no shock capturing, so wrong
behind the shock) shows how much of the gap to the 1D profiles that heating is.

The energies are summed from the snapshots (every 0.1; the potential is 1/2 Σ m φ of the tree), so
a peak between outputs is missed by up to the output interval.

![Evrard energies and profiles at t = 0.8](evrard_profiles.png)

![Evrard: error against wall time](evrard_cost.png)
"""
    write_page("evrard", "Evrard collapse", body)


if __name__ == "__main__":
    main()
