"""Spurious viscous heating in a homologous, shock-free compression (and expansion).

A uniform sphere with v = H r (scene 'homologous'): every pair approaches at the linear
rate, so the exact flow keeps each particle's entropy A = P / rho^gamma; any gain is the
artificial viscosity's (Benz: "fix artificial viscosity to remove heating in homologous
flows", seed proceedings).  Collapse H = -1 to t = 0.5 (density 8x), expansion H = +1 to
t = 0.5; cold gas (c_s = 0.1 |H| R); 3D, 20 lattice points across (12 fast).  Measured:
the mean A / A_0 - 1 of the particles that started inside 0.6 R (away from the surface
rarefaction).  Methods: no viscosity (the scheme's own entropy error), constant
alpha = 1 (Monaghan 1997 signal-velocity form), the Balsara factor (no help: the flow is
curl-free), Morris & Monaghan's switch (its source is -div v, which a compression feeds),
Cullen & Dehnen's (2010) switch (its shock indicator is the rate at which div v grows more
negative, which a uniform compression also feeds: (1 + H t)^-1 steepens), and ASPH with Owen's
suppressed viscosity (pairs closing at the rate the linear velocity gradient predicts get none).
The verdict
reads the viscosity's share, A / A_0 minus the inviscid run's A / A_0 of the same flow and
scheme (ASPH against inviscid ASPH): below 1e-2 = no spurious heating.
"""
import numpy as np

from treesph.stability.common import pyplot, save, scratch, simulate

NAME = "homologous"
DESCRIPTION = "spurious heating in homologous compression/expansion, per viscosity (3D)"
THRESHOLD = 1e-2

METHODS = {
    "no viscosity": ("sph", {"alpha": 0.0, "switch": "none"}),
    "alpha=1": ("sph", {"alpha": 1.0, "switch": "none"}),
    "balsara": ("sph", {"alpha": 1.0, "switch": "balsara"}),
    "morris_monaghan": ("sph", {"alpha": 1.0, "switch": "morris_monaghan"}),
    "cullen_dehnen": ("sph", {"alpha": 0.0, "switch": "cullen_dehnen", "alpha_min": 0.0}),
    "asph + suppressed": ("asph", {"alpha": 1.0, "switch": "none", "suppressed": True}),
    "asph inviscid": ("asph", {"alpha": 0.0, "switch": "none"}),      # the ASPH rows' baseline
}


def homologous_run(method, hubble_rate=-1.0, n_across=20, end_time=0.5):
    hydro, viscosity = METHODS[method]
    raw = {
        "scene": {"dimension": 3, "initial_conditions": "homologous", "name": "homologous"},
        "initial_conditions": {"hubble_rate": hubble_rate, "n_across": n_across},
        "physics": {"hydro": hydro, "gravity": "none", "boundary": "open"},
        "hydro": {"kernel": "wendland_c4", "eos": "ideal", "gamma": 5.0 / 3.0},
        "viscosity": viscosity,
        "integrator": {"timestep": "individual", "courant": 0.3},
        "run": {"end_time": end_time, "output_interval": end_time, "output_dir": scratch("homologous")},
    }
    sim, wall = simulate(raw, f"homologous {method}")
    p = sim.particles
    g = sim.scene["hydro"]["gamma"]
    r0 = sim.info["initial_radius"][p.ids - sim.info["first_id"]]
    inner = r0 < 0.6 * sim.scene["initial_conditions"]["radius"]
    entropy = p.pressure / p.rho ** g
    ic = sim.scene["initial_conditions"]
    exact_rho = ic["density"] * (1.0 + hubble_rate * sim.time) ** -3
    return {"entropy_change": float(np.mean(entropy[inner]) / sim.info["entropy"] - 1.0),
            "density_error": float(np.median(p.rho[inner]) / exact_rho - 1.0), "wall": wall, "n": p.n}



def run(fast=False, out=None):
    n_across = 12 if fast else 20
    rows = []
    for flow, rate in (("collapse", -1.0), ("expansion", 1.0)):
        inviscid = homologous_run("no viscosity", rate, n_across)
        # ASPH's share is judged against an inviscid ASPH run (its own entropy error)
        inviscid_asph = homologous_run("asph inviscid", rate, n_across) if flow == "collapse" else None
        for method in METHODS:
            if method == "asph inviscid" or (flow == "expansion"
                                             and method not in ("no viscosity", "alpha=1", "morris_monaghan", "cullen_dehnen")):
                continue
            r = inviscid if method == "no viscosity" else homologous_run(method, rate, n_across)
            baseline = inviscid_asph if method.startswith("asph") else inviscid
            viscous = r["entropy_change"] - baseline["entropy_change"]
            rows.append({"method": f"{flow}, {method}", "measure": "A/A0 - 1 (inner)", "value": r["entropy_change"],
                         "threshold": f"abs(. - inviscid) < {THRESHOLD:g}",
                         "verdict": "no spurious heating" if abs(viscous) < THRESHOLD else "heats",
                         "wall": r["wall"], "flow": flow, "name": method, "viscous_share": viscous, **r})
    # the case passes when the failure shows (alpha = 1 heats the collapse) and the remedy cures it
    by = {row["method"]: row for row in rows}
    verdict = (by["collapse, alpha=1"]["verdict"] == "heats"
               and by["collapse, asph + suppressed"]["verdict"] == "no spurious heating"
               and by["expansion, alpha=1"]["verdict"] == "no spurious heating")
    result = {"rows": rows, "verdict": verdict, "n_across": n_across}
    if out is not None:
        _chart(result, out)
    return result


def _chart(result, out):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for flow, marker in (("collapse", "o"), ("expansion", "s")):
        rows = [r for r in result["rows"] if r["flow"] == flow]
        ax.scatter([r["wall"] for r in rows], [max(abs(r["value"]), 1e-8) for r in rows], marker=marker, label=flow)
        for r in rows:
            ax.annotate(r["name"], (r["wall"], max(abs(r["value"]), 1e-8)), fontsize=7)
    ax.axhline(THRESHOLD, color="k", ls=":")
    ax.set(xscale="log", yscale="log", xlabel="wall [s]", ylabel="|A / A0 - 1|, inner particles",
           title="spurious heating in homologous flow (ideal: 0)")
    ax.legend()
    save(fig, out, NAME)
