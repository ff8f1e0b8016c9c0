"""Re-run every script that writes a page of docs/validation/ (after a change that moves physics or speed).

    python analysis/regenerate_validation.py [--only tree sph ...] [--list]

Runs each command below in turn with --docs (one core each; a few hours in all, the
stability bench and the tidal-disruption studies most of it).  Each page is stamped with
the commit it was measured at.
"""
import argparse
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PY = sys.executable
COMMANDS = {
    "tree": [[PY, "analysis/bench_tree.py", "--docs"]],
    "sph": [[PY, "analysis/convergence.py", "--docs"], [PY, "analysis/bench_sph.py", "--docs"],
            [PY, "analysis/hydro_accuracy.py", "--docs"],
            [PY, "analysis/bench_sph.py", "--switch-cost", "--skip-pysph", "--docs"]],
    "switches": [[PY, "analysis/switches.py", "--docs"], [PY, "analysis/sod3d.py", "--docs"]],
    "evrard": [[PY, "analysis/evrard.py", "--docs"]],
    "stream": [[PY, "analysis/stream.py", "--docs"]],
    "asph": [[PY, "analysis/asph_vs_sph.py", "--docs"]],
    "nbody": [[PY, "analysis/nbody_rebound.py", "--docs"]],
    "cosmology": [[PY, "analysis/pancake_convergence.py", "--docs"]],
    "periodic": [[PY, "analysis/bench_periodic.py", "--docs"]],
    "stars": [[PY, "analysis/star_stability.py", "--pairing", "--docs"],
              [PY, "analysis/star_stability.py", "--study", "--docs"],
              [PY, "analysis/star_stability.py", "--study", "--relaxations", "--n", "2000", "--kernels", "wendland_c4",
               "--docs"],
              [PY, "analysis/star_stability.py", "--starts", "--docs"]],
    "tde": [[PY, "-m", "treesph", "run", "runs/tde.toml", "--out", "out/tde", "--overwrite"],
            [PY, "analysis/tde.py", "out/tde", "--docs"],
            [PY, "analysis/tde.py", "--cost", "--docs"],
            [PY, "analysis/tde.py", "--scan", "--n", "2000", "--docs"],
            [PY, "analysis/tde.py", "--resolution", "500", "1000", "2000", "4000", "--docs"],
            [PY, "analysis/tde.py", "--relativistic", "--docs"]],
    "kerr": [[PY, "analysis/kerr_geodesics.py", "--docs"], [PY, "analysis/kerr_geodesics.py", "--cost", "--docs"]],
    "stability": [[PY, "-m", "treesph", "stability", "--out", "analysis/out"],
                  [PY, "analysis/stability_summary.py", "--docs"]],
    "scaling": [[PY, "analysis/scaling.py", "--sizes", "100", "46", "--docs"],
                [PY, "analysis/scaling.py", "--individual", "3", "--docs"],
                [PY, "analysis/scaling.py", "--memory", "--steps", "2", "--docs"]],
    "faults": [[PY, "analysis/fault_audit.py", "--docs"]],
}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=sorted(COMMANDS))
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    for page in args.only or COMMANDS:
        for cmd in COMMANDS[page]:
            print(" ".join(c if c != PY else "python" for c in cmd), flush=True)
            if not args.list:
                # the stability bench exits 1 when a case's verdict fails: its tables are still written
                check = cmd[2:4] != ["treesph", "stability"]
                subprocess.run(cmd, cwd=ROOT, check=check)


if __name__ == "__main__":
    main()
