"""ASPH's angular momentum: the rotating ring of the ASPH issue (runs/ring_2d.toml, the
Gresho-Chan vortex cut out as an isolated disc), |L / L_0 - 1| after one orbit of the ring
at r = 0.2, for SPH, ASPH (with and without suppressed viscosity) and tensor SPH.

Isotropic SPH's pair forces act along the line of centres, so L is conserved to the time
integrator's error; the ellipsoidal kernels' pair forces are not central (the seed's
warning about ASPH), and nothing in treesph cures that yet: the verdict records the
failure.  Threshold: |dL / L| < 1e-3 per orbit.  64^2 particles (32^2 fast).
"""

from treesph.config import load_scene
from treesph.scenes.vortex import ORBIT, angular_momentum
from treesph.simulation import Simulation
from treesph.stability.common import pyplot, save, scratch

NAME = "angular_momentum"
DESCRIPTION = "angular-momentum drift per orbit on a rotating ring: SPH, ASPH, tensor SPH (2D)"
THRESHOLD = 1e-3
METHODS = {"sph": ["physics.hydro=sph"], "asph": ["physics.hydro=asph"],
           "asph + suppressed": ["physics.hydro=asph", "viscosity.suppressed=true"],
           "tensor": ["physics.hydro=tensor"]}


def ring_run(method, n_per_axis):
    import time

    sets = METHODS[method] + [f"initial_conditions.n_per_axis={n_per_axis}"]
    from treesph.scenes.shipped import path_of

    scene = load_scene(path_of("ring_2d"), sets=sets, overrides={"run": {"end_time": ORBIT, "output_interval": ORBIT,
                                                           "output_dir": scratch(NAME)}})
    sim = Simulation.from_config(scene, quiet=True)
    p = sim.particles
    L0 = angular_momentum(p.pos, p.vel, p.mass)
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    p = sim.particles
    return {"drift": abs(angular_momentum(p.pos, p.vel, p.mass) / L0 - 1.0), "wall": wall}


def run(fast=False, out=None):
    n = 32 if fast else 64
    rows = []
    for method in METHODS:
        r = ring_run(method, n)
        rows.append({"method": method, "measure": "abs(dL/L) per orbit", "value": r["drift"],
                     "threshold": f"< {THRESHOLD:g}", "verdict": "conserves" if r["drift"] < THRESHOLD else "drifts",
                     "wall": r["wall"]})
    by = {row["method"]: row for row in rows}
    # reproduced: SPH conserves L, the anisotropic kernels do not
    verdict = by["sph"]["verdict"] == "conserves" and by["asph"]["verdict"] == "drifts"
    result = {"rows": rows, "verdict": verdict, "n_per_axis": n}
    if out is not None:
        _chart(result, out)
    return result


def _chart(result, out):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for row in result["rows"]:
        ax.scatter(row["wall"], row["value"])
        ax.annotate(row["method"], (row["wall"], row["value"]), fontsize=8)
    ax.axhline(THRESHOLD, color="k", ls=":")
    ax.set(xscale="log", yscale="log", xlabel="wall [s]", ylabel="|dL / L| after one orbit",
           title=f"rotating ring, {result['n_per_axis']}^2")
    save(fig, out, NAME)
