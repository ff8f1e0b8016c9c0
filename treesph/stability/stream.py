"""Numerical heating of a cold, shock-free stream through pericentre (the encounters' failure
case; Nixon, Coughlin et al. 2026, arXiv:2605.20327).

The shipped `runs/stream_2d.toml`: a Mach-100 stream on confocal parabolas about a point mass (no
self-gravity), falling in from r = 10 q0 and back out (`treesph/scenes/stream.py`).  Its exact
flow is adiabatic, yet it is stretched along its length as it falls and compressed as it climbs
out, and narrowed across it towards pericentre: div v changes sign there, which is what a
viscosity switch reads as a shock.  Measured: each particle's entropy A = P / rho^gamma against
its own at the start (mass-weighted mean of A / A0 - 1; exact 0) at the centre's pericentre
passage and at the end, the rms spread of specific orbital energy and of the pericentres (the
stream's width in orbit space), read against the inviscid run's (pressure at the free edges
spreads them a little: 3e-4 G M / q0 and 0.029 -> 0.046 q0).  Methods: no viscosity
(the scheme's own entropy error, the baseline), constant alpha = 1, Morris & Monaghan, Cullen &
Dehnen, and ASPH with Owen's suppressed viscosity (pairs closing at the rate the linear velocity
gradient predicts get none).  The verdict reads the viscosity's share, the mean gain minus the
inviscid run's, at the end: below 1e-2 = no spurious heating.
"""
import numpy as np

from treesph.config import load_scene
from treesph.errors import RunError
from treesph.scenes import shipped
from treesph.scenes.stream import entropy, orbital_elements, start_time, stream_measures
from treesph.simulation import Simulation
from treesph.stability.common import pyplot, save, scratch

NAME = "stream"
DESCRIPTION = "spurious heating of a cold stream through pericentre, per viscosity (2D)"
THRESHOLD = 1e-2

NONE = {"alpha": 0.0, "switch": "none", "balsara": False}
METHODS = {
    "no viscosity": ("sph", NONE),
    "alpha=1": ("sph", {"alpha": 1.0, "switch": "none", "balsara": False}),
    "morris_monaghan": ("sph", {"alpha": 0.1, "switch": "morris_monaghan", "alpha_min": 0.1}),
    "cullen_dehnen": ("sph", {"alpha": 0.0, "switch": "cullen_dehnen", "alpha_min": 0.0}),
    "asph + suppressed": ("asph", {"alpha": 1.0, "switch": "none", "suppressed": True}),
}


def stream_run(method, n_across=12, samples=34):
    """Run the shipped stream with `method` to its end, measuring at `samples` even times and at
    the centre's pericentre passage; returns the measures there and at the end, the history and
    the wall time."""
    import time

    hydro, viscosity = METHODS[method]
    scene = load_scene(shipped.find("stream_2d"), overrides={
        "physics": {"hydro": hydro}, "viscosity": viscosity, "initial_conditions": {"n_across": n_across},
        "run": {"output_dir": scratch("stream")}})
    sim = Simulation.from_config(scene, quiet=True, overwrite=True)
    sim.initialise()
    ic, gamma = scene["initial_conditions"], scene["hydro"]["gamma"]
    mu = scene["gravity"]["G"] * scene["external"]["mass"]
    q0 = ic["pericentre"]
    p = sim.particles
    entropy0 = np.empty(p.n)
    entropy0[p.ids] = entropy(p.u, p.rho, gamma)

    def measure():
        p = sim.particles
        order = np.argsort(p.ids)
        out = stream_measures(p.pos[order], p.vel[order], p.mass[order], p.u[order], p.rho[order], entropy0, mu,
                              q0, gamma)
        out["q_spread"] = float(np.std(orbital_elements(p.pos, p.vel, mu)[1]) / q0)
        return out

    end = scene["run"]["end_time"]
    passage = -start_time(ic, mu)
    times = sorted(set(np.linspace(0.0, end, samples + 1)[1:].tolist()) | {passage})
    history, at_passage, outcome = [(0.0, measure())], None, "ran to the end"
    t0 = time.perf_counter()
    for t in times:
        try:
            sim.run(until=t)
        except RunError as exc:      # a method that breaks down here is a result, not a crash
            outcome = f"stopped at t = {sim.time:.4g}: " + str(exc).split(": ", 2)[-1]
            break
        history.append((sim.time, measure()))
        if t == passage:
            at_passage = history[-1][1]
    return {"passage": at_passage or history[-1][1], "end": history[-1][1], "history": history,
            "wall": time.perf_counter() - t0, "n": sim.particles.n, "passage_time": passage, "outcome": outcome,
            "end_time": history[-1][0]}


def run(fast=False, out=None):
    n_across = 6 if fast else 12
    results = {method: stream_run(method, n_across) for method in METHODS}
    baseline = results["no viscosity"]["end"]["entropy_gain"]
    rows = []
    for method, r in results.items():
        viscous = r["end"]["entropy_gain"] - baseline
        rows.append({"method": method, "measure": "mean A/A0 - 1 at the end", "value": r["end"]["entropy_gain"],
                     "threshold": f"abs(. - inviscid) < {THRESHOLD:g}",
                     "verdict": ("no spurious heating" if abs(viscous) < THRESHOLD else "heats")
                     + ("" if r["outcome"] == "ran to the end" else f" ({r['outcome']})"), "wall": r["wall"],
                     "name": method, "viscous_share": viscous, "n": r["n"],
                     **{f"{k}_passage": v for k, v in r["passage"].items()}, **r["end"]})
    by = {row["name"]: row for row in rows}
    # reproduced: constant alpha heats the adiabatic stream; the inviscid scheme keeps its entropy
    verdict = by["alpha=1"]["verdict"].startswith("heats") and abs(baseline) < THRESHOLD
    result = {"rows": rows, "verdict": verdict, "n_across": n_across, "histories": {
        m: r["history"] for m, r in results.items()}, "passage_time": results["no viscosity"]["passage_time"]}
    if out is not None:
        chart(result, out)
    return result


def chart(result, out):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for method, history in result["histories"].items():
        t = [h[0] for h in history]
        axes[0].semilogy(t, [max(h[1]["entropy_gain"], 1e-6) for h in history], label=method)
        axes[1].plot(t, [h[1]["q_spread"] for h in history], label=method)
    for ax in axes:
        ax.axvline(result["passage_time"], color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("t (the centre's pericentre passage dotted)")
    axes[0].axhline(THRESHOLD, color="k", ls=":")
    axes[0].set_ylabel("mean A / A0 - 1 (exact: 0)")
    axes[1].set_ylabel("rms spread of pericentres / q0")
    axes[0].set_title(f"cold stream, {result['n_across']} parabolas across")
    axes[0].legend(fontsize=7)
    save(fig, out, NAME)
