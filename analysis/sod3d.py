"""Sod 3D at the shipped spacing (runs/sod_3d.toml, 96 left-state particles per unit, 12 across)
on its lattices and on the glass arrangement, at gamma = 5/3 (SWIFT's example) and 1.4 (the
shipped scene): L1 on |x - 1| < 0.4 against the exact solution and the intermediate states.

    python analysis/sod3d.py [--schemes "α = 1" ...] [--n-left 96] [--docs]

The intermediate states: medians of rho, P and v in the left and right star regions of the exact
solution (3% of the tube's unit length in from each wave) against Toro's values.  Issue 16's
targets: L1(rho) <= 0.0159 (SWIFT SPHENIX on a jittered lattice at this spacing, gamma = 5/3) and
below it at gamma = 1.4, the intermediate states within 2%.  --docs writes the section "Sod 3D at
the shipped spacing" of docs/validation/switches.md.
"""
import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from switches import GLASS_CACHE, INTRO, RUNS, SCHEMES, prepare_glass  # noqa: E402
from treesph.exact import shocktube_l1  # noqa: E402
from treesph.exact.riemann import solve  # noqa: E402
from treesph.simulation import Simulation  # noqa: E402

MARGIN = 0.03


def star_states(gamma, left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1)):
    """Toro's star region: p*, u*, rho*_L (rarefaction), rho*_R (shock), and the wave speeds that
    bound the two regions (rarefaction tail, contact, shock)."""
    p_star, u_star = solve(left, right, gamma)
    c_left = np.sqrt(gamma * left[2] / left[0])
    c_right = np.sqrt(gamma * right[2] / right[0])
    c_star = c_left * (p_star / left[2]) ** ((gamma - 1.0) / (2.0 * gamma))
    g = (gamma - 1.0) / (gamma + 1.0)
    ratio = p_star / right[2]
    shock = right[1] + c_right * np.sqrt((gamma + 1.0) / (2.0 * gamma) * ratio + (gamma - 1.0) / (2.0 * gamma))
    return {"P": p_star, "v": u_star, "rho_left": left[0] * (p_star / left[2]) ** (1.0 / gamma),
            "rho_right": right[0] * (ratio + g) / (g * ratio + 1.0), "tail": u_star - c_star, "shock": shock}


def intermediate_errors(sim):
    p, t, x0 = sim.particles, sim.time, sim.info["interface"]
    exact = star_states(sim.scene["hydro"]["gamma"])
    x = p.pos[:, 0]
    left = (x > x0 + exact["tail"] * t + MARGIN) & (x < x0 + exact["v"] * t - MARGIN)
    right = (x > x0 + exact["v"] * t + MARGIN) & (x < x0 + exact["shock"] * t - MARGIN)
    both = left | right
    return {"rho_left": float(np.median(p.rho[left]) / exact["rho_left"] - 1.0),
            "rho_right": float(np.median(p.rho[right]) / exact["rho_right"] - 1.0),
            "P_star": float(np.median(p.pressure[both]) / exact["P"] - 1.0),
            "v_star": float(np.median(p.vel[both, 0]) / exact["v"] - 1.0)}


def run(gamma, arrangement, scheme, n_left, out):
    ic = {"n_left": n_left, "arrangement": arrangement, "glass_cache": str(GLASS_CACHE)}
    if arrangement == "glass":             # the glasses are made outside the timed run
        prepare_glass("sod_3d.toml", ic)
    sim = Simulation.from_scene(RUNS / "sod_3d.toml", quiet=True, overwrite=True, run={"output_dir": str(out)},
                                hydro={"gamma": gamma}, initial_conditions=ic, **SCHEMES[scheme])
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    l1 = shocktube_l1(sim, half_width=0.4)
    return {"gamma": gamma, "arrangement": arrangement, "scheme": scheme, "rho": l1["rho"], "P": l1["P"],
            **intermediate_errors(sim), "wall": wall}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--schemes", nargs="+", default=["α = 1"], choices=list(SCHEMES))
    ap.add_argument("--n-left", type=int, default=96)
    ap.add_argument("--docs", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for gamma in (5.0 / 3.0, 1.4):
            for arrangement in ("glass", "lattice"):
                for scheme in args.schemes:
                    out = pathlib.Path(tmp) / f"{len(rows)}"
                    rows.append(run(gamma, arrangement, scheme, args.n_left, out))
                    print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
    if not args.docs:
        return
    from report import table, write_page

    for row in rows:
        row["gamma_name"] = "5/3" if abs(row["gamma"] - 5.0 / 3.0) < 1e-12 else f"{row['gamma']:g}"
    text = (f"`runs/sod_3d.toml` at {args.n_left} left-state particles per unit (the shipped spacing, 12 across), "
            "t = 0.2, one core; L1 on |x − 1| < 0.4; the intermediate states are medians over the exact star "
            f"regions ({MARGIN} in from each wave) against Toro's values.  Issue 16's targets: L1(ρ) ≤ 0.0159 "
            "(SWIFT SPHENIX on a jittered lattice, γ = 5/3) and below it at γ = 1.4; intermediate states within "
            "2%.\n\n"
            + table(rows, [("gamma_name", "γ"), ("arrangement", "particles"), ("scheme", "viscosity"),
                           ("rho", "L1(ρ)"), ("P", "L1(P)"), ("rho_left", "ρ*L"), ("rho_right", "ρ*R"),
                           ("P_star", "P*"), ("v_star", "u*"), ("wall", "wall [s]")],
                    {"rho": ".4f", "P": ".4f", "rho_left": "+.1%", "rho_right": "+.1%", "P_star": "+.1%",
                     "v_star": "+.1%", "wall": ".0f"}))
    write_page("switches", "Viscosity and conductivity switches: speed against accuracy", INTRO,
               {"Sod 3D at the shipped spacing": text})


if __name__ == "__main__":
    main()
